//! A folder of still images (PNG or JPEG) as a frame source, in file-name order: the way a
//! recording exported frame by frame, or a set of calibration photos, enters the pipeline. Every
//! image must have the first one's size; a file that does not decode names itself in the error.

use std::path::{Path, PathBuf};

use crate::frame::Frame;

/// Why an image folder could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ImageFolderError {
    /// The folder cannot be listed.
    #[error("{path}: cannot read the image folder: {source}")]
    Folder {
        /// The folder.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// No .png/.jpg/.jpeg file in the folder.
    #[error("{path}: no PNG or JPEG image in the folder")]
    Empty {
        /// The folder.
        path: PathBuf,
    },
    /// An image does not decode.
    #[error("{path}: not a readable image: {detail}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        detail: String,
    },
    /// An image has another size than the first one.
    #[error("{path}: image is {got_w}x{got_h}, the folder's first image is {want_w}x{want_h}")]
    Size {
        /// The file.
        path: PathBuf,
        /// Its width.
        got_w: u32,
        /// Its height.
        got_h: u32,
        /// The folder's width.
        want_w: u32,
        /// The folder's height.
        want_h: u32,
    },
}

/// The images of a folder, read one at a time.
#[derive(Debug)]
pub struct ImageFolder {
    files: Vec<PathBuf>,
    next: usize,
    width: u32,
    height: u32,
    frame_period_ns: u64,
}

impl ImageFolder {
    /// Lists the folder's images (sorted by name) and reads the first one's size. `fps` sets the
    /// timestamps (index / fps).
    pub fn open(dir: &Path, fps: f64) -> Result<ImageFolder, ImageFolderError> {
        let entries =
            std::fs::read_dir(dir).map_err(|source| ImageFolderError::Folder { path: dir.to_owned(), source })?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
            })
            .collect();
        files.sort();
        let first = files.first().ok_or_else(|| ImageFolderError::Empty { path: dir.to_owned() })?;
        let (width, height) = image::image_dimensions(first)
            .map_err(|e| ImageFolderError::Decode { path: first.clone(), detail: e.to_string() })?;
        let fps = if fps.is_finite() && fps > 0.0 { fps } else { 1.0 };
        Ok(ImageFolder { files, next: 0, width, height, frame_period_ns: (1e9 / fps).round() as u64 })
    }

    /// Width and height of the images, px.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether the folder has no image (never true after a successful open).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// A frame buffer of the images' size.
    pub fn new_frame(&self) -> Frame {
        Frame::new(self.width, self.height)
    }

    /// Decodes the next image into `frame`; `Ok(false)` after the last one. (Decoding a still image
    /// allocates; this source is for offline work, not the camera hot path.)
    pub fn read_into(&mut self, frame: &mut Frame) -> Result<bool, ImageFolderError> {
        let Some(path) = self.files.get(self.next) else { return Ok(false) };
        let img =
            image::open(path).map_err(|e| ImageFolderError::Decode { path: path.clone(), detail: e.to_string() })?;
        let rgb = img.into_rgb8();
        if rgb.dimensions() != (self.width, self.height) {
            return Err(ImageFolderError::Size {
                path: path.clone(),
                got_w: rgb.width(),
                got_h: rgb.height(),
                want_w: self.width,
                want_h: self.height,
            });
        }
        frame.width = self.width;
        frame.height = self.height;
        frame.rgb.clear();
        frame.rgb.extend_from_slice(rgb.as_raw());
        frame.sequence = self.next as u64;
        frame.timestamp_ns = self.next as u64 * self.frame_period_ns;
        self.next += 1;
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_in_name_order_and_refuses_a_size_change() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = image::RgbImage::new(4, 3);
        a.put_pixel(1, 2, image::Rgb([9, 8, 7]));
        a.save(dir.path().join("b.png")).unwrap();
        image::RgbImage::new(4, 3).save(dir.path().join("a.png")).unwrap();
        image::RgbImage::new(5, 3).save(dir.path().join("c.png")).unwrap();
        std::fs::write(dir.path().join("notes.txt"), "not an image").unwrap();
        let mut src = ImageFolder::open(dir.path(), 10.0).unwrap();
        assert_eq!((src.size(), src.len()), ((4, 3), 3));
        let mut f = src.new_frame();
        assert!(src.read_into(&mut f).unwrap());
        assert_eq!(f.pixel(1, 2), Some([0, 0, 0]));
        assert!(src.read_into(&mut f).unwrap());
        assert_eq!((f.pixel(1, 2), f.sequence, f.timestamp_ns), (Some([9, 8, 7]), 1, 100_000_000));
        let err = src.read_into(&mut f).unwrap_err().to_string();
        assert!(err.contains("c.png") && err.contains("5x3"), "{err}");
    }

    #[test]
    fn a_broken_image_names_itself() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("x.jpg"), b"\xff\xd8 not really").unwrap();
        let err = ImageFolder::open(dir.path(), 1.0).unwrap_err().to_string();
        assert!(err.contains("x.jpg"), "{err}");
        let empty = tempfile::tempdir().unwrap();
        assert!(matches!(ImageFolder::open(empty.path(), 1.0), Err(ImageFolderError::Empty { .. })));
    }
}
