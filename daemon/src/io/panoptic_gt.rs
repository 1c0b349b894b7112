//! CMU Panoptic `hdPose3d_stage1_coco19` ground truth: one `body3DScene_<frame>.json` per HD frame,
//! each body `{id, joints19: 19 x (x, y, z, confidence)}` in centimetres, COCO-19 order, world Y
//! down. Converted to metres and hrc-guard's Z-up world exactly as the calibration importer does
//! ([`calibration::formats::panoptic`]). COCO-19 has no toes: the foot joints are missing.

use std::path::Path;

use calibration::formats::panoptic::{PANOPTIC_TO_WORLD, PANOPTIC_UNIT_M};
use serde_json::Value;

use super::{DataError, numbered_files, read_text};
use crate::skeleton::NUM_JOINTS;

/// COCO-19 index for each of the 15 joints (`None`: not in COCO-19).
pub const COCO19_MAP: [Option<usize>; NUM_JOINTS] = [
    Some(1),
    Some(3),
    Some(9),
    Some(4),
    Some(10),
    Some(5),
    Some(11),
    Some(6),
    Some(12),
    Some(7),
    Some(13),
    Some(8),
    Some(14),
    None,
    None,
];

/// Ground-truth joints with a confidence below this are not visible (Panoptic writes -1 for joints
/// its reconstruction lacks).
pub const MIN_VISIBLE_CONFIDENCE: f64 = 0.1;

/// Panoptic HD video frame rate (`hd_29_97`).
pub const HD_FPS: f64 = 29.97;

/// One ground-truth 3D pose: joint positions in metres, `None` where not visible.
pub type GtPose = crate::skeleton::Positions;

/// One ground-truth frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GtFrame {
    /// HD frame number.
    pub frame: u64,
    /// Time of the frame, monotonic nanoseconds from frame 0.
    pub timestamp_ns: u64,
    /// (body id, pose) for every body in the frame.
    pub bodies: Vec<(i64, GtPose)>,
}

/// Parses one `body3DScene` file.
pub fn parse_frame(path: &Path, frame: u64, text: &str) -> Result<GtFrame, DataError> {
    let doc: Value = serde_json::from_str(text).map_err(|e| DataError::content(path, "JSON", e.to_string()))?;
    let bodies = doc
        .get("bodies")
        .and_then(Value::as_array)
        .ok_or_else(|| DataError::content(path, "bodies", "missing or not an array"))?;
    let mut out = Vec::with_capacity(bodies.len());
    for (i, b) in bodies.iter().enumerate() {
        let id = b
            .get("id")
            .and_then(Value::as_i64)
            .ok_or_else(|| DataError::content(path, format!("bodies[{i}].id"), "missing or not a whole number"))?;
        let place = format!("bodies[{i}].joints19");
        let j = b
            .get("joints19")
            .and_then(Value::as_array)
            .ok_or_else(|| DataError::content(path, &place, "missing or not an array"))?;
        if j.len() != 76 {
            return Err(DataError::content(
                path,
                &place,
                format!("expected 76 numbers (19 joints x, y, z, confidence), found {}", j.len()),
            ));
        }
        let mut v = [0.0; 76];
        for (k, x) in j.iter().enumerate() {
            v[k] = x
                .as_f64()
                .filter(|x| x.is_finite())
                .ok_or_else(|| DataError::content(path, &place, format!("element {k} is not a finite number")))?;
        }
        let mut pose: GtPose = [None; NUM_JOINTS];
        for (joint, src) in COCO19_MAP.iter().enumerate() {
            let Some(s) = *src else { continue };
            let q = &v[4 * s..4 * s + 4];
            if q[3] >= MIN_VISIBLE_CONFIDENCE {
                pose[joint] = Some(to_world([q[0], q[1], q[2]]));
            }
        }
        out.push((id, pose));
    }
    let timestamp_ns = (frame as f64 * super::frame_period_ns(HD_FPS)).round() as u64;
    Ok(GtFrame { frame, timestamp_ns, bodies: out })
}

/// A Panoptic point (cm, Y down) in hrc-guard's world (m, Z up).
pub fn to_world(p: [f64; 3]) -> [f64; 3] {
    let m = PANOPTIC_TO_WORLD;
    let r = |row: [f64; 3]| (row[0] * p[0] + row[1] * p[1] + row[2] * p[2]) * PANOPTIC_UNIT_M;
    [r(m[0]), r(m[1]), r(m[2])]
}

/// Reads every `body3DScene_*.json` of a folder, sorted by frame; timestamps count from the first.
pub fn read_dir(dir: &Path) -> Result<Vec<GtFrame>, DataError> {
    let files = numbered_files(dir, ".json")?;
    if files.is_empty() {
        return Err(DataError::content(dir, "folder", "no body3DScene_*.json files"));
    }
    let first = files[0].0;
    let mut frames = Vec::with_capacity(files.len());
    for (n, p) in &files {
        let mut f = parse_frame(p, *n, &read_text(p)?)?;
        f.timestamp_ns = ((n - first) as f64 * super::frame_period_ns(HD_FPS)).round() as u64;
        frames.push(f);
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_joint_count_is_named() {
        let text = r#"{"bodies":[{"id":0,"joints19":[1,2,3]}]}"#;
        let e = parse_frame(Path::new("b.json"), 1, text).unwrap_err().to_string();
        assert!(e.contains("bodies[0].joints19") && e.contains("found 3"), "{e}");
    }

    #[test]
    fn invalid_joints_are_missing_and_units_are_metres_z_up() {
        let mut j = vec![0.0; 76];
        j[4..8].copy_from_slice(&[10.0, -150.0, 20.0, 0.9]); // joint 1 = nose, 1.5 m above the floor
        j[12..16].copy_from_slice(&[0.0, 0.0, 0.0, -1.0]); // left shoulder invalid
        let text = format!(r#"{{"bodies":[{{"id":3,"joints19":{j:?}}}]}}"#);
        let f = parse_frame(Path::new("b.json"), 0, &text).unwrap();
        let (id, pose) = &f.bodies[0];
        assert_eq!(*id, 3);
        let nose = pose[0].unwrap();
        assert!(
            (nose[0] - 0.1).abs() < 1e-12 && (nose[1] - 0.2).abs() < 1e-12 && (nose[2] - 1.5).abs() < 1e-12,
            "{nose:?}"
        );
        assert!(pose[1].is_none());
        assert!(pose[13].is_none() && pose[14].is_none());
    }
}
