//! TRC marker files (OpenSim/Pose2Sim): a 5-line header (`PathFileType`, names, values with
//! `DataRate` and `Units`, marker names, X/Y/Z labels), then one line per frame: frame number, time,
//! and X Y Z per marker. Markers are matched to the 15 joints by name (Pose2Sim's names; the foot
//! is the big toe). A marker a file lacks, or an empty/NaN cell, is a missing joint.
//!
//! Pose2Sim writes TRC Y-up; hrc-guard's world is Z up: with [`TrcAxes::Pose2SimYUp`],
//! world X = trc Z, world Y = trc X, world Z = trc Y.

use std::path::Path;

use super::{DataError, read_text};
use crate::skeleton::{NUM_JOINTS, Positions};

/// Marker names for each of the 15 joints, in joint order.
pub const MARKER_NAMES: [&str; NUM_JOINTS] = [
    "Nose",
    "LShoulder",
    "RShoulder",
    "LElbow",
    "RElbow",
    "LWrist",
    "RWrist",
    "LHip",
    "RHip",
    "LKnee",
    "RKnee",
    "LAnkle",
    "RAnkle",
    "LBigToe",
    "RBigToe",
];

/// How a TRC file's axes map onto the world's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrcAxes {
    /// Pose2Sim's Y-up files: world (X, Y, Z) = trc (Z, X, Y).
    Pose2SimYUp,
    /// Already Z up.
    ZUp,
}

/// A TRC sequence mapped onto the 15 joints.
#[derive(Debug, Clone, PartialEq)]
pub struct TrcSequence {
    /// Frame rate from the header, Hz.
    pub rate_hz: f64,
    /// (frame number, time s, joints in metres) per data line.
    pub frames: Vec<(u64, f64, Positions)>,
}

/// Reads a TRC file.
pub fn read(path: &Path, axes: TrcAxes) -> Result<TrcSequence, DataError> {
    parse(path, &read_text(path)?, axes)
}

/// Parses a TRC file's text; `path` is only for messages.
pub fn parse(path: &Path, text: &str, axes: TrcAxes) -> Result<TrcSequence, DataError> {
    let lines: Vec<&str> = text.lines().collect();
    let line = |i: usize| {
        lines
            .get(i)
            .copied()
            .ok_or_else(|| DataError::content(path, format!("line {}", i + 1), "file ends inside the header"))
    };
    let keys: Vec<&str> = line(1)?.split('\t').map(str::trim).collect();
    let vals: Vec<&str> = line(2)?.split('\t').map(str::trim).collect();
    let field = |name: &str| keys.iter().position(|k| *k == name).and_then(|i| vals.get(i).copied());
    let rate_hz: f64 = field("DataRate")
        .and_then(|v| v.parse().ok())
        .filter(|r: &f64| *r > 0.0)
        .ok_or_else(|| DataError::content(path, "line 3: DataRate", "missing or not a positive number"))?;
    let scale = match field("Units") {
        Some("m") => 1.0,
        Some("mm") => 1e-3,
        Some("cm") => 1e-2,
        other => {
            return Err(DataError::content(path, "line 3: Units", format!("expected m, cm or mm, found {other:?}")));
        }
    };
    let names: Vec<&str> = line(3)?.split('\t').skip(2).map(str::trim).filter(|s| !s.is_empty()).collect();
    let columns: [Option<usize>; NUM_JOINTS] =
        MARKER_NAMES.map(|m| names.iter().position(|n| *n == m).map(|i| 2 + 3 * i));
    let mut frames = Vec::new();
    for (i, l) in lines.iter().enumerate().skip(5) {
        if l.trim().is_empty() {
            continue;
        }
        let place = || format!("line {}", i + 1);
        let cells: Vec<&str> = l.split('\t').map(str::trim).collect();
        let frame: u64 = cells[0].parse().map_err(|_| {
            DataError::content(path, place(), format!("frame number '{}' is not a whole number", cells[0]))
        })?;
        let time: f64 = cells
            .get(1)
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| DataError::content(path, place(), "time is missing or not a number"))?;
        let mut joints = [None; NUM_JOINTS];
        for (j, col) in columns.iter().enumerate() {
            let Some(c) = *col else { continue };
            let get = |k: usize| cells.get(c + k).and_then(|s| s.parse::<f64>().ok()).filter(|x| x.is_finite());
            if let (Some(x), Some(y), Some(z)) = (get(0), get(1), get(2)) {
                let (x, y, z) = (x * scale, y * scale, z * scale);
                joints[j] = Some(match axes {
                    TrcAxes::Pose2SimYUp => [z, x, y],
                    TrcAxes::ZUp => [x, y, z],
                });
            }
        }
        frames.push((frame, time, joints));
    }
    if frames.is_empty() {
        return Err(DataError::content(path, "data", "no frames after the header"));
    }
    Ok(TrcSequence { rate_hz, frames })
}

/// A TRC source as written on the command line: `trc:<file>` (Pose2Sim, Y up) or `trc-zup:<file>`.
pub fn parse_spec(spec: &str) -> Result<(std::path::PathBuf, TrcAxes), String> {
    match spec.split_once(':') {
        Some(("trc", p)) => Ok((p.into(), TrcAxes::Pose2SimYUp)),
        Some(("trc-zup", p)) => Ok((p.into(), TrcAxes::ZUp)),
        _ => Err(format!("unknown reference source '{spec}': use trc:<file> (Pose2Sim, Y up) or trc-zup:<file>")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n60\t60\t1\t2\tmm\nFrame#\tTime\tNose\t\t\tLShoulder\t\t\nX1\tY1\tZ1\tX2\tY2\tZ2\n";

    #[test]
    fn axes_and_units_are_converted() {
        let s = parse(Path::new("x.trc"), &format!("{HEAD}1\t0.0\t1000\t2000\t3000\t\t\t\n"), TrcAxes::Pose2SimYUp)
            .unwrap();
        assert_eq!(s.rate_hz, 60.0);
        assert_eq!(s.frames[0].2[0], Some([3.0, 1.0, 2.0]));
        assert_eq!(s.frames[0].2[1], None, "empty cells are missing");
    }

    #[test]
    fn bad_units_and_bad_lines_are_named() {
        let e = parse(Path::new("x.trc"), &HEAD.replace("\tmm", "\tfeet"), TrcAxes::ZUp).unwrap_err().to_string();
        assert!(e.contains("Units") && e.contains("feet"), "{e}");
        let e = parse(Path::new("x.trc"), &format!("{HEAD}one\t0.0\n"), TrcAxes::ZUp).unwrap_err().to_string();
        assert!(e.contains("line 6"), "{e}");
        let e = parse(Path::new("x.trc"), "PathFileType\n", TrcAxes::ZUp).unwrap_err().to_string();
        assert!(e.contains("header"), "{e}");
    }
}
