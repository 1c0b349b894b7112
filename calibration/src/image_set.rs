//! A folder of board photos: lists the images, detects the board in each (in parallel), checks they
//! all have one size, and says for every image whether it is used and, if not, why and what to do.
//! This is what `hrc-guard calibrate intrinsics` and `verify` run on.

use std::path::{Path, PathBuf};

use nalgebra::Point2;

use crate::checkerboard::{BoardSpec, DetectOptions, NotFound, detect};
use crate::gray::GrayImage;

/// Extensions read as images.
pub const IMAGE_EXTENSIONS: [&str; 3] = ["jpg", "jpeg", "png"];

/// One image's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageDetection {
    /// The file.
    pub path: PathBuf,
    /// Image size (width, height) px, when it could be read.
    pub size_px: Option<(u32, u32)>,
    /// The board's corners when found and usable.
    pub corners: Option<Vec<Point2<f64>>>,
    /// Why the image is not used (`None` when used).
    pub reason: Option<String>,
    /// The detector's verdict when it did not find the board (for advice across images).
    pub not_found: Option<NotFound>,
}

impl ImageDetection {
    /// The file name for messages.
    pub fn file_name(&self) -> String {
        self.path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| self.path.display().to_string())
    }
}

/// The images of a folder (by extension, sorted by name); an error says what was there instead.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>, String> {
    if dir.is_file() {
        return Err(format!(
            "{}: is a file, not a folder of images (video input is not supported yet: extract frames first, \
             e.g. `ffmpeg -i {} -vf fps=1 frames/%03d.png`, and pass the folder)",
            dir.display(),
            dir.display()
        ));
    }
    let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: cannot read the folder: {e}", dir.display()))?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .is_some_and(|x| IMAGE_EXTENSIONS.contains(&x.to_string_lossy().to_ascii_lowercase().as_str()))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("{}: no .jpg, .jpeg or .png images in this folder", dir.display()));
    }
    Ok(files)
}

/// Detects the board in every image, `threads` at a time, calling `progress` after each image.
/// Images whose size differs from the most common size are marked unused, with the reason.
/// A step run on each board found, while its image is still in memory (so a second pass need not
/// read the photo again), e.g. renumbering the corners by the squares' colours. An error marks the
/// image unused, with the error as the reason.
pub type CornerStep<'a> = &'a (dyn Fn(&GrayImage, Vec<Point2<f64>>) -> Result<Vec<Point2<f64>>, String> + Sync);

/// Finds the board in every image, `threads` at a time, then marks images of a minority size
/// unused; `step` (if any) runs on each board found.
pub fn detect_all(
    files: &[PathBuf],
    spec: &BoardSpec,
    threads: usize,
    step: Option<CornerStep<'_>>,
    progress: &(dyn Fn(&ImageDetection) + Sync),
) -> Vec<ImageDetection> {
    let opts = DetectOptions::default();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(vec![None; files.len()]);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= files.len() {
                        break;
                    }
                    let d = detect_one(&files[i], spec, &opts, step);
                    progress(&d);
                    results.lock().expect("no panic while holding the lock")[i] = Some(d);
                }
            });
        }
    });
    let mut out: Vec<ImageDetection> =
        results.into_inner().expect("threads joined").into_iter().map(|d| d.expect("every image processed")).collect();
    check_sizes(&mut out);
    out
}

fn detect_one(path: &Path, spec: &BoardSpec, opts: &DetectOptions, step: Option<CornerStep<'_>>) -> ImageDetection {
    let img = match GrayImage::load(path) {
        Ok(g) => g,
        Err(e) => {
            return ImageDetection {
                path: path.to_owned(),
                size_px: None,
                corners: None,
                reason: Some(format!("cannot read the image: {}", e.message)),
                not_found: None,
            };
        }
    };
    let size_px = Some((img.width as u32, img.height as u32));
    match detect(&img, spec, opts) {
        Ok(c) => match step.map_or(Ok(c.clone()), |f| f(&img, c)) {
            Ok(c) => ImageDetection { path: path.to_owned(), size_px, corners: Some(c), reason: None, not_found: None },
            Err(reason) => {
                ImageDetection { path: path.to_owned(), size_px, corners: None, reason: Some(reason), not_found: None }
            }
        },
        Err(e) => ImageDetection {
            path: path.to_owned(),
            size_px,
            corners: None,
            reason: Some(e.to_string()),
            not_found: Some(e),
        },
    }
}

/// Marks images of a minority size unused: one calibration is for one resolution.
fn check_sizes(dets: &mut [ImageDetection]) {
    let mut counts: Vec<((u32, u32), usize)> = Vec::new();
    for s in dets.iter().filter_map(|d| d.size_px) {
        match counts.iter_mut().find(|(k, _)| *k == s) {
            Some((_, n)) => *n += 1,
            None => counts.push((s, 1)),
        }
    }
    let Some(&(common, _)) = counts.iter().max_by_key(|(_, n)| *n) else { return };
    for d in dets.iter_mut() {
        if let Some(s) = d.size_px.filter(|s| *s != common) {
            d.corners = None;
            d.reason = Some(format!(
                "image is {}x{} px but most images are {}x{} px: calibrate one camera at one resolution \
                 (remove this image or resize it)",
                s.0, s.1, common.0, common.1
            ));
        }
    }
}

/// The board size most images show instead of the one given, when the images agree on one: the
/// likely fix of a wrong `--board`.
pub fn suggested_board(dets: &[ImageDetection]) -> Option<(usize, usize)> {
    let sizes: Vec<(usize, usize)> = dets
        .iter()
        .filter_map(|d| match d.not_found {
            Some(NotFound::WrongSize { cols, rows }) => Some((cols, rows)),
            _ => None,
        })
        .collect();
    let first = *sizes.first()?;
    (sizes.iter().all(|s| *s == first) && sizes.len() * 2 > dets.len()).then_some(first)
}

/// The size shared by the used images.
pub fn common_size(dets: &[ImageDetection]) -> Option<(u32, u32)> {
    dets.iter().find(|d| d.corners.is_some()).and_then(|d| d.size_px)
}
