//! Fault detection: every way the engine's inputs can stop being trustworthy. Each fault forces
//! STOP with itself as the reason; leaving that STOP goes through the restart interlock.
//!
//! The supervisor reports flags (frozen, overrun, present); the deadlines that turn a flag or an
//! age into a fault are the engine's, from `[faults]`, so they are in one place and tested here.

use crate::skeleton::Joint3D;

use super::config::SafetyConfig;
use super::inputs::{DecisionInput, MAX_CAMERAS};
use super::separation::MAX_PERSONS;

/// An upstream stage with a deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// 2D pose estimation.
    Pose2d,
    /// 3D fusion.
    Fusion,
    /// Activity recognition.
    Activity,
}

/// Why the inputs cannot be trusted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// The camera's newest frame is older than `faults.camera_stale_ms`.
    CameraStale {
        /// Camera index (config order).
        camera: u8,
        /// Age of its newest frame, ms.
        age_ms: f64,
    },
    /// The camera has repeated the same image for longer than `faults.camera_frozen_ms`.
    CameraFrozen {
        /// Camera index.
        camera: u8,
    },
    /// Fewer usable cameras than `cameras.min_usable` (or fewer reported than configured).
    TooFewCameras {
        /// Usable now.
        usable: u8,
        /// Required.
        required: u8,
    },
    /// A stage missed its deadline.
    StageOverrun(Stage),
    /// The pose model is not loaded.
    ModelMissing,
    /// The calibration is not loaded.
    CalibrationMissing,
    /// The clock jumped: the supervisor says so, or a decision's timestamp went back.
    ClockJump,
    /// Two decisions further apart than `faults.max_frame_gap_ms`: the loop stalled.
    FrameGap {
        /// The gap, ms.
        gap_ms: f64,
    },
    /// A pose older than `faults.max_pose_age_ms`, or from the future.
    PoseStale {
        /// The person.
        person_id: u32,
    },
    /// A person's pose confidence is below `faults.min_pose_confidence` while near the robot.
    LowPoseConfidence {
        /// The person.
        person_id: u32,
        /// Their confidence.
        confidence: f64,
    },
    /// More people than can be tracked (more than the engine takes, a full track pool near the
    /// robot, or more than the 2D stage reports in a camera).
    TooManyPersons,
    /// A person near the robot that the tracker cannot associate with a track (seen by one camera
    /// only, or not yet confirmed by two).
    UnassociatedPerson {
        /// The camera that sees them.
        camera: u8,
    },
    /// A track jumped farther than a body moves (a gross association error); it was ended.
    TrackJump {
        /// The track's id.
        person_id: u32,
    },
    /// An input value that cannot be used (non-finite number, negative variance, duplicate id).
    InvalidInput {
        /// What was wrong.
        what: &'static str,
    },
}

impl Fault {
    /// snake_case name for logs and metrics.
    pub const fn name(&self) -> &'static str {
        match self {
            Fault::CameraStale { .. } => "camera_stale",
            Fault::CameraFrozen { .. } => "camera_frozen",
            Fault::TooFewCameras { .. } => "too_few_cameras",
            Fault::StageOverrun(Stage::Pose2d) => "pose2d_overrun",
            Fault::StageOverrun(Stage::Fusion) => "fusion_overrun",
            Fault::StageOverrun(Stage::Activity) => "activity_overrun",
            Fault::ModelMissing => "model_missing",
            Fault::CalibrationMissing => "calibration_missing",
            Fault::ClockJump => "clock_jump",
            Fault::FrameGap { .. } => "frame_gap",
            Fault::PoseStale { .. } => "pose_stale",
            Fault::LowPoseConfidence { .. } => "low_pose_confidence",
            Fault::TooManyPersons => "too_many_persons",
            Fault::UnassociatedPerson { .. } => "unassociated_person",
            Fault::TrackJump { .. } => "track_jump",
            Fault::InvalidInput { .. } => "invalid_input",
        }
    }
}

/// The state the fault checks need across decisions (fixed size).
#[derive(Debug, Clone, Default)]
pub struct FaultMonitor {
    last_ns: Option<u64>,
    frozen_since_ns: [Option<u64>; MAX_CAMERAS],
}

fn ms(ns: u64) -> f64 {
    ns as f64 * 1e-6
}

fn joint_valid(j: &Joint3D) -> bool {
    j.position_m.iter().all(|v| v.is_finite())
        && j.covariance_m2.iter().flatten().all(|v| v.is_finite())
        && (0..3).all(|a| j.covariance_m2[a][a] >= 0.0)
        && (0.0..=1.0).contains(&j.confidence)
}

impl FaultMonitor {
    /// The first fault of this input, in a fixed order (clock, stages, cameras, people, robot),
    /// or `None`. `LowPoseConfidence` needs distances and is checked with the separation.
    pub fn check(&mut self, cfg: &SafetyConfig, input: &DecisionInput<'_>) -> Option<Fault> {
        let now = input.timestamp_ns;
        let last = self.last_ns.replace(now);
        let h = input.health;
        let f = &cfg.faults;
        // Frozen durations are tracked every decision, whatever fault is reported first.
        for (i, since) in self.frozen_since_ns.iter_mut().enumerate() {
            let frozen = i < h.num_cameras && h.cameras[i].frozen;
            *since = if frozen { Some(since.unwrap_or(now)) } else { None };
        }
        if !h.clock_monotonic || last.is_some_and(|l| now < l) {
            return Some(Fault::ClockJump);
        }
        if let Some(gap_ms) = last.map(|l| ms(now - l)).filter(|&g| g > f.max_frame_gap_ms) {
            return Some(Fault::FrameGap { gap_ms });
        }
        if !h.model_present {
            return Some(Fault::ModelMissing);
        }
        if !h.calibration_present {
            return Some(Fault::CalibrationMissing);
        }
        for (overrun, stage) in [
            (h.pose2d_overrun, Stage::Pose2d),
            (h.fusion_overrun, Stage::Fusion),
            (h.activity_overrun, Stage::Activity),
        ] {
            if overrun {
                return Some(Fault::StageOverrun(stage));
            }
        }
        if !h.pipeline_latency_ms.is_finite() || h.pipeline_latency_ms < 0.0 {
            return Some(Fault::InvalidInput { what: "pipeline latency" });
        }
        let required = cfg.cameras.min_usable;
        let configured = cfg.cameras.camera.len();
        let reported = h.num_cameras.min(configured);
        for (i, cam) in h.cameras[..reported].iter().enumerate() {
            let age_ms = ms(now.saturating_sub(cam.last_frame_ns));
            if age_ms > f.camera_stale_ms {
                return Some(Fault::CameraStale { camera: i as u8, age_ms });
            }
            if self.frozen_since_ns[i].is_some_and(|s| ms(now.saturating_sub(s)) >= f.camera_frozen_ms) {
                return Some(Fault::CameraFrozen { camera: i as u8 });
            }
        }
        let usable = h.cameras[..reported].iter().filter(|c| c.usable).count();
        if usable < required || h.num_cameras < configured {
            return Some(Fault::TooFewCameras { usable: usable as u8, required: required as u8 });
        }
        if input.persons.len() > MAX_PERSONS {
            return Some(Fault::TooManyPersons);
        }
        for (i, p) in input.persons.iter().enumerate() {
            if input.persons[..i].iter().any(|q| q.id == p.id) {
                return Some(Fault::InvalidInput { what: "duplicate person id" });
            }
            if !p.pose.joints.iter().flatten().all(joint_valid) {
                return Some(Fault::InvalidInput { what: "pose value" });
            }
            let has_joints = p.pose.joints.iter().any(Option::is_some);
            if has_joints && (p.pose.timestamp_ns > now || ms(now - p.pose.timestamp_ns) > f.max_pose_age_ms) {
                return Some(Fault::PoseStale { person_id: p.id });
            }
        }
        if input.robot.speed_mps.is_some_and(|v| !v.is_finite() || v < 0.0) {
            return Some(Fault::InvalidInput { what: "robot speed" });
        }
        None
    }
}
