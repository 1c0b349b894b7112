//! MSR Action3D skeletons (`aAA_sSS_eEE_skeleton3D.txt`): 20 lines per frame, `x y z confidence`
//! each, Kinect-like camera space (y up, z depth, metres) recorded at 15 Hz. Converted to the world
//! frame, grounded on a floor fitted to its feet ([`super::motion::Floor`]; a foot under it is dropped) and
//! resampled to [`BOX_FPS`]. The action code is the label (`a03` -> `hammer`,
//! ...; the full list of the dataset's 20 names is here so that any file maps to a name).
//!
//! MSR's joint order differs from the Kinect SDK's: 1 right shoulder ... 20 head (1-based). The
//! side naming was checked against the data (left = up x forward, with the toes giving forward):
//! MSR's "left" is the subject's right in the coordinates as stored, so the columns are swapped here.

use std::path::Path;

use super::motion::{BOX_FPS, Floor, MotionClip, finite, kinect_to_world, resample};
use super::{DataError, read_text};
use crate::skeleton::{NUM_JOINTS, Positions};

/// MSR joint (0-based) for each of the 15 joints, after the side check above.
pub const MSR_JOINTS: [usize; NUM_JOINTS] = [19, 0, 1, 7, 8, 9, 10, 4, 5, 13, 14, 15, 16, 17, 18];

/// The dataset's frame rate, Hz.
pub const SOURCE_FPS: f64 = 15.0;

/// The 20 action names of MSR Action3D, `a01`..`a20`.
pub const ACTIONS: [&str; 20] = [
    "highArmWave",
    "horizontalArmWave",
    "hammer",
    "handCatch",
    "forwardPunch",
    "highThrow",
    "drawX",
    "drawTick",
    "drawCircle",
    "handClap",
    "twoHandWave",
    "sideBoxing",
    "bend",
    "forwardKick",
    "sideKick",
    "jogging",
    "tennisSwing",
    "tennisServe",
    "golfSwing",
    "pickUpThrow",
];

/// Reads every `*_skeleton3D.txt` of a folder, sorted by name.
pub fn read_dir(dir: &Path) -> Result<Vec<MotionClip>, DataError> {
    let io = |source| DataError::Io { path: dir.to_owned(), source };
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_str().is_some_and(|s| s.ends_with("_skeleton3D.txt")))
        .collect();
    paths.sort();
    paths.iter().map(|p| read(p)).collect()
}

/// Reads one file.
pub fn read(path: &Path) -> Result<MotionClip, DataError> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let parts: Vec<&str> = name.split('_').collect();
    let bad_name = || DataError::content(path, "file name", "expected aNN_sNN_eNN_skeleton3D.txt");
    if parts.len() < 4 || !parts[0].starts_with('a') || !parts[1].starts_with('s') {
        return Err(bad_name());
    }
    let action: usize = parts[0][1..].parse().map_err(|_| bad_name())?;
    let label = ACTIONS.get(action.wrapping_sub(1)).ok_or_else(bad_name)?;
    let frames = parse(path, &read_text(path)?)?;
    let times: Vec<f64> = (0..frames.len()).map(|i| i as f64 / SOURCE_FPS).collect();
    let mut frames = resample(&times, &frames, BOX_FPS, 0.1);
    if let Some(floor) = Floor::fit(&frames) {
        floor.apply(&mut frames);
    }
    Ok(MotionClip {
        source: format!("msr:{}", name.trim_end_matches("_skeleton3D.txt")),
        subject: format!("msr:{}", parts[1]),
        label: (*label).to_owned(),
        fps: BOX_FPS,
        frames,
    })
}

/// Parses a file's text into frames of the 15 joints. A joint at the origin (the tracker's "not
/// found") or with a non-finite coordinate is missing.
pub fn parse(path: &Path, text: &str) -> Result<Vec<Positions>, DataError> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let cols: Vec<&str> = line.split_whitespace().collect();
        if cols.is_empty() {
            continue;
        }
        if cols.len() != 4 {
            return Err(DataError::content(path, format!("line {}", i + 1), "expected `x y z confidence`"));
        }
        let p = match (finite(cols[0]), finite(cols[1]), finite(cols[2])) {
            (Some(x), Some(y), Some(z)) if (x, y, z) != (0.0, 0.0, 0.0) => Some(kinect_to_world([x, y, z])),
            _ => None,
        };
        rows.push(p);
    }
    if rows.len() % 20 != 0 {
        return Err(DataError::content(
            path,
            "end of file",
            format!("{} joint lines, not a multiple of 20", rows.len()),
        ));
    }
    Ok(rows.chunks(20).map(|c| std::array::from_fn(|j| c[MSR_JOINTS[j]])).collect())
}
