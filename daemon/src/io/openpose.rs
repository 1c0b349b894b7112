//! OpenPose JSON 2D detections (format 1.3): one file per camera per frame, several people per
//! file, `pose_keypoints_2d` = 25 x (x, y, confidence). Reads BODY_25 and BODY_25B (told apart
//! automatically, or named) and maps them onto the 15 joints. A keypoint OpenPose did not find is
//! written as confidence 0 and becomes a missing joint.

use std::path::{Path, PathBuf};

use serde_json::Value;

use super::{DataError, numbered_files, read_text};
use crate::skeleton::{EMPTY_POSE2D, Keypoint2D, NUM_JOINTS, Pose2D};

/// The two 25-keypoint OpenPose skeletons.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenPoseSkeleton {
    /// OpenPose's default BODY_25 (keypoint 1 is the neck, 8 the mid-hip).
    Body25,
    /// The experimental BODY_25B (COCO order for 0-16, then neck/head, then feet), as Pose2Sim uses.
    Body25B,
}

impl OpenPoseSkeleton {
    /// For each of the 15 joints, the OpenPose keypoint index (the foot joint is the big toe).
    pub const fn map(self) -> [usize; NUM_JOINTS] {
        match self {
            OpenPoseSkeleton::Body25 => [0, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11, 19, 22],
            OpenPoseSkeleton::Body25B => [0, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 19, 22],
        }
    }
}

/// All people OpenPose found in one camera image.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenPoseFrame {
    /// The frame number from the file name.
    pub frame: u64,
    /// One 15-joint pose per person, in file order.
    pub people: Vec<Pose2D>,
}

/// One camera's sequence of OpenPose files.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenPoseCamera {
    /// The camera's name: the folder name without a `_json` suffix.
    pub name: String,
    /// The skeleton the files were read as.
    pub skeleton: OpenPoseSkeleton,
    /// The frames, sorted by frame number.
    pub frames: Vec<OpenPoseFrame>,
}

/// Raw keypoints of one file: per person, 25 (x, y, c).
type RawPeople = Vec<[[f64; 3]; 25]>;

fn parse_raw(path: &Path, text: &str) -> Result<RawPeople, DataError> {
    let doc: Value = serde_json::from_str(text).map_err(|e| DataError::content(path, "JSON", e.to_string()))?;
    let people = doc
        .get("people")
        .and_then(Value::as_array)
        .ok_or_else(|| DataError::content(path, "people", "missing or not an array"))?;
    let mut out = Vec::with_capacity(people.len());
    for (i, p) in people.iter().enumerate() {
        let place = format!("people[{i}].pose_keypoints_2d");
        // Pose2Sim's association writes `{}` (or an empty array) for a person it dropped: no
        // detection, not a broken file.
        let k = match p.get("pose_keypoints_2d") {
            None if p.as_object().is_some_and(|o| o.is_empty()) => continue,
            Some(Value::Array(a)) if a.is_empty() => continue,
            Some(Value::Array(a)) => a,
            _ => return Err(DataError::content(path, &place, "missing or not an array")),
        };
        if k.len() != 75 {
            return Err(DataError::content(
                path,
                &place,
                format!("expected 75 numbers (25 keypoints x, y, confidence), found {}", k.len()),
            ));
        }
        let mut kp = [[0.0; 3]; 25];
        for (j, v) in k.iter().enumerate() {
            let x = v
                .as_f64()
                .filter(|x| x.is_finite())
                .ok_or_else(|| DataError::content(path, &place, format!("element {j} is not a finite number")))?;
            kp[j / 3][j % 3] = x;
        }
        out.push(kp);
    }
    Ok(out)
}

fn to_pose(raw: &[[f64; 3]; 25], skeleton: OpenPoseSkeleton) -> Pose2D {
    let mut pose = EMPTY_POSE2D;
    for (j, &k) in skeleton.map().iter().enumerate() {
        let [x, y, c] = raw[k];
        if c > 0.0 {
            pose[j] = Some(Keypoint2D { x_px: x, y_px: y, confidence: c.min(1.0) });
        }
    }
    pose
}

/// Tells BODY_25 from BODY_25B: in BODY_25, keypoint 8 (mid-hip) lies halfway between the hips
/// (9 and 12); in BODY_25B keypoint 8 is the right elbow, 9 the left wrist and 12 the right hip.
fn guess_skeleton(files: &[RawPeople]) -> OpenPoseSkeleton {
    let (mut body25, mut votes) = (0, 0);
    for p in files.iter().flatten() {
        let (m, a, b, neck) = (p[8], p[9], p[12], p[1]);
        if m[2] <= 0.0 || a[2] <= 0.0 || b[2] <= 0.0 || neck[2] <= 0.0 {
            continue;
        }
        let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        let off = ((m[0] - mid[0]).powi(2) + (m[1] - mid[1]).powi(2)).sqrt();
        let scale = ((neck[0] - m[0]).powi(2) + (neck[1] - m[1]).powi(2)).sqrt().max(1.0);
        votes += 1;
        if off < 0.15 * scale {
            body25 += 1;
        }
    }
    if votes > 0 && body25 * 2 > votes { OpenPoseSkeleton::Body25 } else { OpenPoseSkeleton::Body25B }
}

/// Reads one camera's folder of OpenPose JSON files; `skeleton: None` tells the skeleton apart
/// from the data.
pub fn read_camera(dir: &Path, skeleton: Option<OpenPoseSkeleton>) -> Result<OpenPoseCamera, DataError> {
    let files = numbered_files(dir, ".json")?;
    if files.is_empty() {
        return Err(DataError::content(dir, "folder", "no .json files"));
    }
    let mut raw = Vec::with_capacity(files.len());
    for (_, p) in &files {
        raw.push(parse_raw(p, &read_text(p)?)?);
    }
    let skeleton = skeleton.unwrap_or_else(|| guess_skeleton(&raw));
    let frames = files
        .iter()
        .zip(&raw)
        .map(|((n, _), people)| OpenPoseFrame {
            frame: *n,
            people: people.iter().map(|p| to_pose(p, skeleton)).collect(),
        })
        .collect();
    let base = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let name = base.strip_suffix("_json").unwrap_or(&base).to_owned();
    Ok(OpenPoseCamera { name, skeleton, frames })
}

/// Reads a folder holding one sub-folder per camera (Pose2Sim's `pose/` or `pose-associated/`),
/// cameras sorted by name.
pub fn read_cameras(dir: &Path, skeleton: Option<OpenPoseSkeleton>) -> Result<Vec<OpenPoseCamera>, DataError> {
    let io = |source| DataError::Io { path: dir.to_owned(), source };
    let mut subdirs: Vec<PathBuf> =
        std::fs::read_dir(dir).map_err(io)?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_dir()).collect();
    subdirs.sort();
    if subdirs.is_empty() {
        return Err(DataError::content(dir, "folder", "no camera sub-folders (expected e.g. cam01_json/)"));
    }
    subdirs.iter().map(|d| read_camera(d, skeleton)).collect()
}

/// A detections source as written on the command line: `openpose:<dir>` (skeleton told apart from
/// the data), `openpose-body25:<dir>` or `openpose-body25b:<dir>`.
pub fn parse_spec(spec: &str) -> Result<(PathBuf, Option<OpenPoseSkeleton>), String> {
    match spec.split_once(':') {
        Some(("openpose", p)) => Ok((p.into(), None)),
        Some(("openpose-body25", p)) => Ok((p.into(), Some(OpenPoseSkeleton::Body25))),
        Some(("openpose-body25b", p)) => Ok((p.into(), Some(OpenPoseSkeleton::Body25B))),
        _ => Err(format!(
            "unknown detections source '{spec}': use openpose:<dir>, openpose-body25:<dir> or openpose-body25b:<dir>"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(people: &[Vec<f64>]) -> String {
        let p: Vec<String> =
            people.iter().map(|k| format!("{{\"person_id\":[-1],\"pose_keypoints_2d\":{k:?}}}")).collect();
        format!("{{\"version\":1.3,\"people\":[{}]}}", p.join(","))
    }

    #[test]
    fn wrong_keypoint_count_names_the_person() {
        let err = parse_raw(Path::new("c.json"), &file(&[vec![0.0; 75], vec![1.0; 54]])).unwrap_err().to_string();
        assert!(err.contains("c.json") && err.contains("people[1]") && err.contains("found 54"), "{err}");
    }

    #[test]
    fn truncated_json_is_an_error_naming_the_file() {
        let text = file(&[vec![0.0; 75]]);
        let err = parse_raw(Path::new("t.json"), &text[..text.len() / 2]).unwrap_err().to_string();
        assert!(err.starts_with("t.json: JSON:"), "{err}");
    }

    #[test]
    fn an_emptied_person_is_no_detection() {
        let raw = parse_raw(Path::new("e.json"), r#"{"version":1.3,"people":[{}]}"#).unwrap();
        assert!(raw.is_empty());
        assert!(parse_raw(Path::new("e.json"), r#"{"people":[{"face_keypoints_2d":[]}]}"#).is_err());
    }

    #[test]
    fn nan_is_rejected() {
        let text = file(&[vec![0.0; 75]]).replacen("0.0", "NaN", 1);
        assert!(parse_raw(Path::new("n.json"), &text).is_err());
    }

    #[test]
    fn zero_confidence_is_missing_and_maps_follow_the_skeleton() {
        let mut k = vec![0.0; 75];
        // BODY_25B keypoint 6 = right shoulder -> joint 2; BODY_25 keypoint 6 = left elbow -> joint 3.
        k[18] = 10.0;
        k[19] = 20.0;
        k[20] = 0.9;
        let raw = parse_raw(Path::new("x"), &file(&[k])).unwrap();
        let b = to_pose(&raw[0], OpenPoseSkeleton::Body25B);
        assert_eq!(b.iter().filter(|j| j.is_some()).count(), 1);
        assert_eq!(b[2].unwrap().x_px, 10.0);
        let a = to_pose(&raw[0], OpenPoseSkeleton::Body25);
        assert_eq!(a[3].unwrap().y_px, 20.0);
    }
}
