//! The latest 2D observation of every joint in every camera, with its timestamp: what the fusion
//! methods triangulate from when a joint must be (re)initialised, or, for the DLT baselines, every
//! frame. Fixed size, allocated once.

use calibration::Rig;
use nalgebra::Point2;

use super::triangulate::{MAX_VIEWS, View};
use crate::skeleton::{NUM_JOINTS, Pose2D};

/// One cached observation.
#[derive(Debug, Clone, Copy)]
pub struct Observation {
    /// Detected pixel.
    pub px: Point2<f64>,
    /// Detector confidence.
    pub confidence: f64,
    /// When the frame was taken, monotonic ns.
    pub timestamp_ns: u64,
}

/// Latest observation per camera and joint.
#[derive(Debug, Clone)]
pub struct ObservationCache {
    latest: Vec<[Option<Observation>; NUM_JOINTS]>,
}

impl ObservationCache {
    /// An empty cache for `cameras` cameras.
    pub fn new(cameras: usize) -> Self {
        ObservationCache { latest: vec![[None; NUM_JOINTS]; cameras] }
    }

    /// Number of cameras.
    pub fn cameras(&self) -> usize {
        self.latest.len()
    }

    /// Replaces a camera's observations with this frame's (a joint not detected is cleared).
    pub fn store(&mut self, camera: usize, timestamp_ns: u64, pose: &Pose2D, min_confidence: f64) {
        for (slot, kp) in self.latest[camera].iter_mut().zip(pose) {
            *slot = kp
                .filter(|k| k.confidence >= min_confidence && k.x_px.is_finite() && k.y_px.is_finite())
                .map(|k| Observation { px: Point2::new(k.x_px, k.y_px), confidence: k.confidence, timestamp_ns });
        }
    }

    /// The cached observation of a joint in a camera.
    pub fn get(&self, camera: usize, joint: usize) -> Option<&Observation> {
        self.latest[camera][joint].as_ref()
    }

    /// The views of one joint no older than `max_age_ns` before `now_ns`, and for each the camera
    /// index (fixed capacity: no allocation).
    pub fn views<'a>(
        &self,
        rig: &'a Rig,
        joint: usize,
        now_ns: u64,
        max_age_ns: u64,
    ) -> (heapless::Vec<View<'a>, MAX_VIEWS>, heapless::Vec<usize, MAX_VIEWS>) {
        let mut views = heapless::Vec::new();
        let mut cams = heapless::Vec::new();
        for (c, per_cam) in self.latest.iter().enumerate() {
            if let Some(o) = &per_cam[joint] {
                if now_ns.saturating_sub(o.timestamp_ns) <= max_age_ns
                    && o.timestamp_ns <= now_ns.saturating_add(max_age_ns)
                {
                    // Capacity is MAX_VIEWS; a rig with more cameras uses the first MAX_VIEWS.
                    if views.push(View { camera: &rig.cameras[c], px: o.px, confidence: o.confidence }).is_err() {
                        break;
                    }
                    let _ = cams.push(c);
                }
            }
        }
        (views, cams)
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        for c in &mut self.latest {
            *c = [None; NUM_JOINTS];
        }
    }
}
