//! What `run` keeps per tracked person beside the tracker's filter: that person's own activity
//! window (issue 7's int8 LSTM), fed the person's fused poses at the classifier's 30 Hz. One per
//! pool slot, made at start-up; a new person in the slot starts a new window.
//!
//! The capture rate must be the box rate or a whole multiple of it (then every k-th pose is fed):
//! a window of 100 poses at another rate would span another duration than the model learnt.
//! Without a model, or at another rate, every person's activity is unknown, and the safety engine
//! applies its base separation (no activity rule).

use crate::activity::infer::ActivityClassifier;
use crate::activity::model::{InputKind, ModelFile};
use crate::io::motion::BOX_FPS;
use crate::safety::ActivityEstimate;
use crate::skeleton::Pose3D;
use crate::tracking::PersonSlot;

/// One person's activity window.
pub struct PersonState {
    classifier: Option<ActivityClassifier>,
    every: u32,
    since: u32,
}

impl std::fmt::Debug for PersonState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PersonState").field("activity", &self.classifier.is_some()).field("every", &self.every).finish()
    }
}

/// Why a model cannot be used at the capture rate.
pub fn check_activity_rate(model: &ModelFile, fps: u32) -> Result<u32, String> {
    if model.input != InputKind::Fused3D {
        return Err("the activity model reads one camera's 2D joints; `run` fuses 3D poses and needs a 3D model".into());
    }
    let every = f64::from(fps) / BOX_FPS;
    if every < 1.0 || (every - every.round()).abs() > 1e-9 {
        return Err(format!(
            "capture.fps = {fps}: the activity model runs at {BOX_FPS} Hz, so the capture rate must be {BOX_FPS} Hz or a whole multiple of it"
        ));
    }
    Ok(every.round() as u32)
}

impl PersonState {
    /// A slot without activity (unknown for the engine).
    pub fn without_activity() -> PersonState {
        PersonState { classifier: None, every: 1, since: 0 }
    }

    /// A slot classifying with `model`, fed every `every`-th pose (see [`check_activity_rate`]).
    pub fn with_model(model: &ModelFile, every: u32) -> PersonState {
        PersonState { classifier: Some(ActivityClassifier::new(model, BOX_FPS, 1)), every: every.max(1), since: 0 }
    }
}

impl PersonSlot for PersonState {
    fn on_birth(&mut self) {
        if let Some(c) = &mut self.classifier {
            c.reset();
        }
        self.since = 0;
    }

    fn on_pose(&mut self, pose: &Pose3D) {
        let Some(c) = &mut self.classifier else { return };
        if self.since == 0 {
            c.push(pose);
        }
        self.since = (self.since + 1) % self.every;
    }

    fn activity(&self) -> ActivityEstimate {
        self.classifier.as_ref().map_or(ActivityEstimate::UNKNOWN, ActivityClassifier::estimate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/models/activity-3d.postcard");

    #[test]
    fn the_rate_must_be_the_box_rate_or_a_multiple() {
        let m = ModelFile::load(std::path::Path::new(MODEL)).unwrap();
        assert_eq!(check_activity_rate(&m, 30), Ok(1));
        assert_eq!(check_activity_rate(&m, 60), Ok(2));
        for fps in [15, 25, 45] {
            let e = check_activity_rate(&m, fps).unwrap_err();
            assert!(e.contains(&format!("capture.fps = {fps}")), "{e}");
        }
        let m2 = ModelFile::load(std::path::Path::new(&MODEL.replace("3d.", "1cam."))).unwrap();
        assert!(check_activity_rate(&m2, 30).unwrap_err().contains("3D model"));
    }

    #[test]
    fn a_window_is_classified_after_100_fed_poses_and_a_birth_forgets_it() {
        let m = ModelFile::load(std::path::Path::new(MODEL)).unwrap();
        let mut s = PersonState::with_model(&m, 2);
        let body = crate::skeleton::Pose3D::empty(0);
        // 2x decimation: 199 poses feed 100; the window is full at the 100th fed pose.
        for i in 0..198u64 {
            let mut p = body;
            p.timestamp_ns = i * 16_666_667;
            s.on_pose(&p);
        }
        assert_eq!(s.activity(), ActivityEstimate::UNKNOWN, "99 poses fed");
        s.on_pose(&body);
        assert_ne!(s.activity(), ActivityEstimate::UNKNOWN, "100 poses fed");
        s.on_birth();
        assert_eq!(s.activity(), ActivityEstimate::UNKNOWN);
        assert_eq!(PersonState::without_activity().activity(), ActivityEstimate::UNKNOWN);
    }
}
