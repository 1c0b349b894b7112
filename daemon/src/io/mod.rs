//! Importers of recorded poses, each mapping its source skeleton onto the 15 joints:
//! OpenPose JSON 2D detections, CMU Panoptic 3D ground truth, TRC marker files, and the labelled
//! skeleton sequences for activity training (UTKinect-Action3D, MSR Action3D, BVH).
//!
//! Every error names the file and what in it is wrong ([`DataError`]).

pub mod bvh;
pub mod motion;
pub mod msr_action3d;
pub mod openpose;
pub mod panoptic_gt;
pub mod trc;
pub mod utkinect;

use std::path::{Path, PathBuf};

/// A recorded-data file could not be read or makes no sense.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file or folder could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file's content is wrong; `place` says where (a field, a person, a line).
    #[error("{}: {place}: {problem}", path.display())]
    Content {
        /// The file.
        path: PathBuf,
        /// Where in the file: a field name, `person 2`, `line 17`.
        place: String,
        /// What is wrong.
        problem: String,
    },
}

impl DataError {
    /// Shorthand for [`DataError::Content`].
    pub fn content(path: &Path, place: impl Into<String>, problem: impl Into<String>) -> Self {
        DataError::Content { path: path.to_owned(), place: place.into(), problem: problem.into() }
    }
}

pub(crate) fn read_text(path: &Path) -> Result<String, DataError> {
    std::fs::read_to_string(path).map_err(|source| DataError::Io { path: path.to_owned(), source })
}

/// The files of a folder whose names end with `suffix`, sorted by the last number in the name
/// (OpenPose's and Panoptic's frame numbers), with that number.
pub(crate) fn numbered_files(dir: &Path, suffix: &str) -> Result<Vec<(u64, PathBuf)>, DataError> {
    let io = |source| DataError::Io { path: dir.to_owned(), source };
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let p = entry.map_err(io)?.path();
        let Some(name) = p.file_name().and_then(|n| n.to_str()) else { continue };
        if !name.ends_with(suffix) || !p.is_file() {
            continue;
        }
        let stem = &name[..name.len() - suffix.len()];
        let digits: String = {
            let rev: String =
                stem.chars().rev().skip_while(|c| !c.is_ascii_digit()).take_while(|c| c.is_ascii_digit()).collect();
            rev.chars().rev().collect()
        };
        let Ok(n) = digits.parse::<u64>() else {
            return Err(DataError::content(&p, "file name", "no frame number in the name"));
        };
        out.push((n, p));
    }
    out.sort();
    if let Some(w) = out.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(DataError::content(
            &w[1].1,
            "file name",
            format!("frame number {} appears twice in {}", w[0].0, dir.display()),
        ));
    }
    Ok(out)
}

/// Frame period of a frame rate, in nanoseconds.
pub fn frame_period_ns(fps: f64) -> f64 {
    1e9 / fps
}
