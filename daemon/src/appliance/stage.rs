//! The 2D stage seam: per frame set, every person each camera sees ([`CameraPersons`]: unlabelled
//! 15-joint poses, bounded, with a count of those over the maximum). Three implementations:
//!
//! - [`BlazePose`]: the real detector (issue 4's `pose2d`, issue 8's multi-person schedule), one
//!   estimator per camera, on each member's newest frame, tracking each person's ROI from frame
//!   to frame. An inference error ends it: it reports itself absent from then on, and the engine
//!   holds STOP (model_missing).
//! - [`Absent`]: no 2D model is installed. It reports itself absent, the engine sees
//!   `model_present = false` (fault `model_missing`) and every output holds STOP.
//! - [`Recorded`]: replays recorded per-camera 2D detections (OpenPose JSON, e.g. a field
//!   recording), every person in each file, onto the live frame sets, forward then backward so the
//!   motion stays continuous.
//!   It exercises everything downstream of the detector (sets, fusion, engine, outputs, faults)
//!   on real detector output while the cameras run live. It does not look at the pixels and says
//!   so in the logs and metrics: it is for commissioning and tests, not for guarding people.

use std::path::Path;

use anyhow::{Context, Result};

use crate::eval::real::Recording;
use crate::io::openpose;
use crate::safety::MAX_CAMERAS;
use crate::tracking::CameraPersons;

use super::frameset::FrameSet;
use super::shared::Shared;

pub use super::blazepose::BlazePose;

/// A 2D stage.
pub trait Pose2dStage: Send {
    /// Short name for logs and metrics.
    fn name(&self) -> &'static str;
    /// Whether a real detector is loaded (false: the engine holds STOP).
    fn present(&self) -> bool;
    /// Fills `out[c]` with camera `c`'s persons for the set's members, stamped with the member's
    /// timestamp (others: reset, no person). May read the cameras' latest frames from `shared`.
    /// Must not allocate.
    fn detect(&mut self, set: &FrameSet, shared: &Shared, out: &mut [CameraPersons; MAX_CAMERAS]);
    /// The pipeline's hint after a set: camera `camera`'s persons of the last `detect` (by index
    /// into `out[camera]`) that the tracker puts near the robot, to be looked at on every frame
    /// whatever the stage's schedule. Stages without a schedule ignore it. Must not allocate.
    fn set_urgent(&mut self, _camera: usize, _urgent: &[bool]) {}
    /// The most sets in a row a tracked person the pipeline did not mark urgent can go unreported
    /// in one camera under the stage's schedule (0: everyone is reported on every set).
    fn max_wait_frames(&self) -> usize {
        0
    }
}

/// Resets every camera's list: members at their timestamps, the others at 0.
pub(super) fn reset_all(set: &FrameSet, out: &mut [CameraPersons; MAX_CAMERAS]) {
    for (c, o) in out.iter_mut().enumerate() {
        o.reset(set.members[c].map_or(0, |m| m.timestamp_ns));
    }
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
    fn detect(&mut self, set: &FrameSet, _shared: &Shared, out: &mut [CameraPersons; MAX_CAMERAS]) {
        reset_all(set, out);
    }
}

/// Recorded detections replayed onto live frame sets: every person of each recorded file.
#[derive(Debug)]
pub struct Recorded {
    /// `frames[f][c]`: appliance camera `c`'s persons at recorded frame `f`.
    frames: Vec<[CameraPersons; MAX_CAMERAS]>,
    next: usize,
    forward: bool,
}

impl Recorded {
    /// Loads OpenPose folders from `dir` and maps them to the appliance cameras by name.
    pub fn load(dir: &Path, rig: &calibration::rig::Rig, camera_names: &[String]) -> Result<Recorded> {
        let cams =
            openpose::read_cameras(dir, None).with_context(|| format!("{}: recorded detections", dir.display()))?;
        // The frame numbers and the rig mapping as the recording evaluation has them.
        let rec = Recording::align(rig, &cams, dir)?;
        let mut map = [None; MAX_CAMERAS];
        for (c, name) in camera_names.iter().enumerate() {
            let rig_idx = rig.index_of_loose(name).with_context(|| format!("camera {name}: not in the calibration"))?;
            map[c] = rec.cameras.iter().position(|(r, _)| *r == rig_idx);
            if map[c].is_none() {
                anyhow::bail!("camera {name}: no recorded detections for it in {}", dir.display());
            }
        }
        let frames: Vec<[CameraPersons; MAX_CAMERAS]> = rec
            .frame_numbers
            .iter()
            .map(|n| {
                std::array::from_fn(|c| {
                    let mut cp = CameraPersons::empty(0);
                    let people = map[c].and_then(|k| cams[k].frames.iter().find(|f| f.frame == *n));
                    for p in people.iter().flat_map(|f| &f.people) {
                        if p.iter().any(Option::is_some) {
                            cp.push(*p);
                        }
                    }
                    cp
                })
            })
            .collect();
        if frames.len() < 2 {
            anyhow::bail!("{}: fewer than 2 recorded frames", dir.display());
        }
        Ok(Recorded { frames, next: 0, forward: true })
    }
}

impl Pose2dStage for Recorded {
    fn name(&self) -> &'static str {
        "recorded"
    }
    fn present(&self) -> bool {
        true
    }
    fn detect(&mut self, set: &FrameSet, _shared: &Shared, out: &mut [CameraPersons; MAX_CAMERAS]) {
        reset_all(set, out);
        let frame = &self.frames[self.next];
        for (c, o) in out.iter_mut().enumerate() {
            if set.members[c].is_some() {
                o.persons.clone_from(&frame[c].persons);
                o.dropped = frame[c].dropped;
            }
        }
        if self.forward && self.next + 1 == self.frames.len() || !self.forward && self.next == 0 {
            self.forward = !self.forward;
        }
        self.next = if self.forward { self.next + 1 } else { self.next - 1 };
    }
}
