//! The 2D stage seam: per frame set, one 2D pose per camera. Two implementations today:
//!
//! - [`Absent`]: no 2D model is installed. It reports itself absent, the engine sees
//!   `model_present = false` (fault `model_missing`) and every output holds STOP. This is what
//!   `hrc-guard run` does until the BlazePose stage (issue 4) plugs in here.
//! - [`Recorded`]: replays recorded per-camera 2D detections (OpenPose JSON, e.g. a field
//!   recording) onto the live frame sets, forward then backward so the motion stays continuous.
//!   It exercises everything downstream of the detector (sets, fusion, engine, outputs, faults)
//!   on real detector output while the cameras run live. It does not look at the pixels and says
//!   so in the logs and metrics: it is for commissioning and tests, not for guarding people.

use std::path::Path;

use anyhow::{Context, Result};

use crate::eval::real::Recording;
use crate::io::openpose;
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
