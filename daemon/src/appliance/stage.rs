//! The 2D stage seam: per frame set, one 2D pose per camera. Three implementations:
//!
//! - [`BlazePose`]: the real detector (issue 4's `pose2d`), one estimator per camera, on each
//!   member's newest frame, tracking the ROI from frame to frame. An inference error ends it:
//!   it reports itself absent from then on, and the engine holds STOP (model_missing).
//! - [`Absent`]: no 2D model is installed. It reports itself absent, the engine sees
//!   `model_present = false` (fault `model_missing`) and every output holds STOP.
//! - [`Recorded`]: replays recorded per-camera 2D detections (OpenPose JSON, e.g. a field
//!   recording) onto the live frame sets, forward then backward so the motion stays continuous.
//!   It exercises everything downstream of the detector (sets, fusion, engine, outputs, faults)
//!   on real detector output while the cameras run live. It does not look at the pixels and says
//!   so in the logs and metrics: it is for commissioning and tests, not for guarding people.

use std::path::Path;

use anyhow::{Context, Result};

use hal::frame::Frame;

use crate::eval::real::Recording;
use crate::io::openpose;
use crate::pose2d::{Mode, PoseEstimator};
use crate::safety::MAX_CAMERAS;
use crate::skeleton::{EMPTY_POSE2D, Pose2D};

use super::frameset::FrameSet;
use super::shared::Shared;

/// A 2D stage.
pub trait Pose2dStage: Send {
    /// Short name for logs and metrics.
    fn name(&self) -> &'static str;
    /// Whether a real detector is loaded (false: the engine holds STOP).
    fn present(&self) -> bool;
    /// Fills `out[c]` with camera `c`'s pose for the set's members (others left empty). May read
    /// the cameras' latest frames from `shared`. Must not allocate.
    fn detect(&mut self, set: &FrameSet, shared: &Shared, out: &mut [Pose2D; MAX_CAMERAS]);
}

/// No 2D stage installed.
#[derive(Debug, Default)]
pub struct Absent;

impl Pose2dStage for Absent {
    fn name(&self) -> &'static str {
        "absent"
    }
    fn present(&self) -> bool {
        false
    }
    fn detect(&mut self, _set: &FrameSet, _shared: &Shared, out: &mut [Pose2D; MAX_CAMERAS]) {
        out.fill(EMPTY_POSE2D);
    }
}

/// Recorded detections replayed onto live frame sets.
#[derive(Debug)]
pub struct Recorded {
    /// `poses[f][c]`: appliance camera `c`'s pose at recorded frame `f`.
    poses: Vec<[Pose2D; MAX_CAMERAS]>,
    next: usize,
    forward: bool,
}

impl Recorded {
    /// Loads OpenPose folders from `dir` and maps them to the appliance cameras by name.
    pub fn load(dir: &Path, rig: &calibration::rig::Rig, camera_names: &[String]) -> Result<Recorded> {
        let cams =
            openpose::read_cameras(dir, None).with_context(|| format!("{}: recorded detections", dir.display()))?;
        let rec = Recording::align(rig, &cams, dir)?;
        let mut map = [None; MAX_CAMERAS];
        for (c, name) in camera_names.iter().enumerate() {
            let rig_idx = rig.index_of_loose(name).with_context(|| format!("camera {name}: not in the calibration"))?;
            map[c] = rec.cameras.iter().position(|(r, _)| *r == rig_idx);
            if map[c].is_none() {
                anyhow::bail!("camera {name}: no recorded detections for it in {}", dir.display());
            }
        }
        let poses: Vec<[Pose2D; MAX_CAMERAS]> = rec
            .poses
            .iter()
            .map(|frame| std::array::from_fn(|c| map[c].and_then(|k| frame.get(k).copied()).unwrap_or(EMPTY_POSE2D)))
            .collect();
        if poses.len() < 2 {
            anyhow::bail!("{}: fewer than 2 recorded frames", dir.display());
        }
        Ok(Recorded { poses, next: 0, forward: true })
    }
}

impl Pose2dStage for Recorded {
    fn name(&self) -> &'static str {
        "recorded"
    }
    fn present(&self) -> bool {
        true
    }
    fn detect(&mut self, set: &FrameSet, _shared: &Shared, out: &mut [Pose2D; MAX_CAMERAS]) {
        let frame = &self.poses[self.next];
        for (c, o) in out.iter_mut().enumerate() {
            *o = if set.members[c].is_some() { frame[c] } else { EMPTY_POSE2D };
        }
        if self.forward && self.next + 1 == self.poses.len() || !self.forward && self.next == 0 {
            self.forward = !self.forward;
        }
        self.next = if self.forward { self.next + 1 } else { self.next - 1 };
    }
}

/// BlazePose on the live frames: one estimator (its own ONNX Runtime sessions and ROI tracking)
/// and one frame buffer per camera, all made at start-up.
pub struct BlazePose {
    estimators: Vec<PoseEstimator>,
    frames: Vec<Frame>,
    failed: bool,
}

impl std::fmt::Debug for BlazePose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BlazePose").field("cameras", &self.estimators.len()).field("failed", &self.failed).finish()
    }
}

impl BlazePose {
    /// Loads the models once per camera; `width` x `height` is the capture size.
    pub fn load(
        cfg: &crate::pose2d::runtime::Pose2dConfig,
        cameras: usize,
        width: u32,
        height: u32,
    ) -> Result<BlazePose> {
        let mut estimators = Vec::with_capacity(cameras);
        let cfg = &cfg.for_cameras(cameras);
        for c in 0..cameras {
            estimators.push(PoseEstimator::new(cfg).with_context(|| format!("2D stage: BlazePose for camera {c}"))?);
        }
        Ok(BlazePose { estimators, frames: (0..cameras).map(|_| Frame::new(width, height)).collect(), failed: false })
    }
}

impl Pose2dStage for BlazePose {
    fn name(&self) -> &'static str {
        "blazepose"
    }
    fn present(&self) -> bool {
        !self.failed
    }
    fn detect(&mut self, set: &FrameSet, shared: &Shared, out: &mut [Pose2D; MAX_CAMERAS]) {
        out.fill(EMPTY_POSE2D);
        if self.failed {
            return;
        }
        for c in 0..self.estimators.len().min(shared.cameras.len()) {
            if set.members[c].is_none() {
                continue;
            }
            // Copy out under the lock (same size: no allocation) so capture is never held up by
            // inference.
            {
                let Ok(latest) = shared.cameras[c].latest.lock() else { continue };
                let buf = &mut self.frames[c];
                if latest.rgb.len() != buf.rgb.len() {
                    continue;
                }
                buf.rgb.copy_from_slice(&latest.rgb);
                buf.timestamp_ns = latest.timestamp_ns;
                buf.sequence = latest.sequence;
            }
            match self.estimators[c].estimate(&self.frames[c], Mode::Tracking) {
                Ok(Some(person)) => out[c] = person.pose2d(),
                Ok(None) => {}
                Err(e) => {
                    tracing::error!("2D stage: BlazePose failed on camera {c}: {e}; holding STOP (model_missing)");
                    self.failed = true;
                    out.fill(EMPTY_POSE2D);
                    return;
                }
            }
        }
    }
}
