//! Evaluation on a real recording: the detections of each camera are fused by each method; each
//! result is reprojected into every camera and compared with the detections (median px, per camera
//! and overall), and compared in 3D with a peer's reconstruction (Pose2Sim's TRC), which is itself
//! reprojected the same way so the two can be set side by side.

use std::collections::BTreeSet;
use std::time::Instant;

use calibration::Rig;
use nalgebra::Point3;
use serde_json::{Value, json};

use super::{mean, median, methods, num};
use crate::fusion::FusionConfig;
use crate::io::DataError;
use crate::io::openpose::OpenPoseCamera;
use crate::skeleton::{EMPTY_POSE2D, NUM_JOINTS, Pose2D, Pose3D};

/// Detections below this confidence are not scored against (Pose2Sim's triangulation threshold).
pub const SCORE_MIN_CONFIDENCE: f64 = 0.3;

/// A real recording aligned to the rig: per frame, per rig camera, one person's 2D pose.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Rig camera index for each detections camera, and that camera's folder name.
    pub cameras: Vec<(usize, String)>,
    /// Frame numbers, sorted.
    pub frame_numbers: Vec<u64>,
    /// `poses[f][k]`: the pose in detections camera `k` at frame `f` (empty where the camera has no
    /// file or no person).
    pub poses: Vec<Vec<Pose2D>>,
    /// Frames in which a camera saw more than one person (the first was used).
    pub crowded_frames: usize,
}

impl Recording {
    /// Aligns OpenPose cameras to the rig by name (ignoring case, `_` and `-`), one person per
    /// image: the first OpenPose lists (the participant, in Pose2Sim's `pose-associated`).
    pub fn align(rig: &Rig, cams: &[OpenPoseCamera], source: &std::path::Path) -> Result<Recording, DataError> {
        let mut cameras = Vec::with_capacity(cams.len());
        for c in cams {
            let idx = rig.index_of_loose(&c.name).ok_or_else(|| {
                let names: Vec<&str> = rig.cameras.iter().map(|c| c.name.as_str()).collect();
                DataError::content(
                    source,
                    format!("camera folder '{}'", c.name),
                    format!("no camera of that name in the rig (it has {})", names.join(", ")),
                )
            })?;
            cameras.push((idx, c.name.clone()));
        }
        let frame_numbers: Vec<u64> =
            cams.iter().flat_map(|c| c.frames.iter().map(|f| f.frame)).collect::<BTreeSet<_>>().into_iter().collect();
        let mut crowded_frames = 0;
        let poses = frame_numbers
            .iter()
            .map(|n| {
                cams.iter()
                    .map(|c| match c.frames.iter().find(|f| f.frame == *n) {
                        Some(f) => {
                            crowded_frames += usize::from(f.people.len() > 1);
                            f.people.first().copied().unwrap_or(EMPTY_POSE2D)
                        }
                        None => EMPTY_POSE2D,
                    })
                    .collect()
            })
            .collect();
        Ok(Recording { cameras, frame_numbers, poses, crowded_frames })
    }
}

/// One method's output over a recording.
#[derive(Debug, Clone)]
pub struct MethodRun {
    /// Method name.
    pub name: String,
    /// The estimate after each frame.
    pub poses: Vec<Pose3D>,
    /// Time per frame, µs.
    pub micros: Vec<f64>,
}

/// Runs every method over the recording at `fps`.
pub fn run(rig: &Rig, rec: &Recording, fps: f64, fusion: &FusionConfig) -> Vec<MethodRun> {
    let mut out = Vec::new();
    for mut m in methods(rig, fusion) {
        let mut run =
            MethodRun { name: m.name().to_owned(), poses: Vec::with_capacity(rec.poses.len()), micros: Vec::new() };
        let first = rec.frame_numbers.first().copied().unwrap_or(0);
        for (n, frame) in rec.frame_numbers.iter().zip(&rec.poses) {
            let t_ns = ((n - first) as f64 * 1e9 / fps).round() as u64;
            let t0 = Instant::now();
            for ((cam, _), pose) in rec.cameras.iter().zip(frame) {
                m.update(*cam, t_ns, pose);
            }
            run.poses.push(m.estimate());
            run.micros.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        out.push(run);
    }
    out
}

/// Joint positions per frame, `None` where missing.
pub type Track = Vec<[Option<[f64; 3]>; NUM_JOINTS]>;

/// Positions of a method's run.
pub fn positions(run: &MethodRun) -> Track {
    run.poses.iter().map(|p| p.joints.map(|j| j.map(|j| j.position_m))).collect()
}

/// Reprojection errors (px) of a track against the recording's confident detections, per
/// detections camera.
pub fn reprojection_errors(rig: &Rig, rec: &Recording, track: &Track) -> Vec<Vec<f64>> {
    let mut per_cam = vec![Vec::new(); rec.cameras.len()];
    for (frame, joints) in rec.poses.iter().zip(track) {
        for (k, ((cam, _), pose)) in rec.cameras.iter().zip(frame).enumerate() {
            let camera = &rig.cameras[*cam];
            for j in 0..NUM_JOINTS {
                let (Some(d), Some(p)) = (pose[j], joints[j]) else { continue };
                if d.confidence < SCORE_MIN_CONFIDENCE {
                    continue;
                }
                if let Some(q) = camera.project(&Point3::from(p)) {
                    per_cam[k].push(((q.x - d.x_px).powi(2) + (q.y - d.y_px).powi(2)).sqrt());
                }
            }
        }
    }
    per_cam
}

/// 3D distances (mm) between two tracks, frame by frame, over joints both have.
pub fn distances_mm(a: &Track, b: &Track) -> Vec<f64> {
    let mut out = Vec::new();
    for (fa, fb) in a.iter().zip(b) {
        for j in 0..NUM_JOINTS {
            if let (Some(p), Some(q)) = (fa[j], fb[j]) {
                out.push(1000.0 * ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt());
            }
        }
    }
    out
}

fn reprojection_json(rec: &Recording, per_cam: &[Vec<f64>]) -> (Value, Value) {
    let all: Vec<f64> = per_cam.iter().flatten().copied().collect();
    let by_cam: serde_json::Map<String, Value> =
        rec.cameras.iter().zip(per_cam).map(|((_, name), e)| (name.clone(), num(median(e)))).collect();
    (num(median(&all)), Value::Object(by_cam))
}

/// The report of the shape.
pub fn report(rig: &Rig, rec: &Recording, runs: &[MethodRun], reference: Option<&Track>) -> Value {
    let mut methods = serde_json::Map::new();
    for r in runs {
        let track = positions(r);
        let (overall, by_cam) = reprojection_json(rec, &reprojection_errors(rig, rec, &track));
        let joints_estimated: usize = track.iter().map(|f| f.iter().filter(|j| j.is_some()).count()).sum();
        let mut m = json!({
            "reproj_median_px": overall,
            "reproj_median_px_per_camera": by_cam,
            "us_per_frame": num(mean(&r.micros)),
            "joints_estimated": joints_estimated,
        });
        if let Some(reference) = reference {
            m["ref_distance_median_mm"] = num(median(&distances_mm(&track, reference)));
        }
        methods.insert(r.name.clone(), m);
    }
    let mut out = json!({ "methods": methods, "frames": rec.frame_numbers.len(), "cameras": rec.cameras.iter().map(|c| c.1.clone()).collect::<Vec<_>>() });
    if let Some(reference) = reference {
        let (overall, by_cam) = reprojection_json(rec, &reprojection_errors(rig, rec, reference));
        out["reference"] = json!({ "reproj_median_px": overall, "reproj_median_px_per_camera": by_cam });
    }
    out
}
