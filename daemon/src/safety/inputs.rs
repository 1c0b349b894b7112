//! What the safety engine is told each decision: the tracked people (fused 3D pose with per-joint
//! uncertainty, and their activity), the health of every upstream stage, and the robot's state.
//!
//! Every type here is `Copy` and of fixed size, so a decision needs no allocation.

use crate::skeleton::Pose3D;

/// The ten activity classes of DESIGN.md, plus `Unknown` (what the engine gets until the activity
/// stage lands, and whenever the classifier has no answer yet).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Activity {
    /// Standing.
    Standing,
    /// Sitting.
    Sitting,
    /// Walking.
    Walking,
    /// Lifting a load.
    Lifting,
    /// Moving an object (carrying, pushing).
    MovingObject,
    /// Kneeling.
    Kneeling,
    /// Hammering.
    Hammering,
    /// Measuring.
    Measuring,
    /// Climbing a ladder.
    ClimbingLadder,
    /// Working overhead (arms above the head).
    WorkingOverhead,
    /// No classification available.
    Unknown,
}

impl Activity {
    /// Every class, `Unknown` last.
    pub const ALL: [Activity; 11] = [
        Activity::Standing,
        Activity::Sitting,
        Activity::Walking,
        Activity::Lifting,
        Activity::MovingObject,
        Activity::Kneeling,
        Activity::Hammering,
        Activity::Measuring,
        Activity::ClimbingLadder,
        Activity::WorkingOverhead,
        Activity::Unknown,
    ];

    /// snake_case name, as in DESIGN.md, the config file and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Activity::Standing => "standing",
            Activity::Sitting => "sitting",
            Activity::Walking => "walking",
            Activity::Lifting => "lifting",
            Activity::MovingObject => "moving_object",
            Activity::Kneeling => "kneeling",
            Activity::Hammering => "hammering",
            Activity::Measuring => "measuring",
            Activity::ClimbingLadder => "climbing_ladder",
            Activity::WorkingOverhead => "working_overhead",
            Activity::Unknown => "unknown",
        }
    }

    /// The class named `name` (snake_case), if any.
    pub fn from_name(name: &str) -> Option<Activity> {
        Activity::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// The activity stage's answer for one person: the most likely class and its probability.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActivityEstimate {
    /// Most likely class.
    pub class: Activity,
    /// Its probability in [0, 1].
    pub probability: f64,
}

impl ActivityEstimate {
    /// "No classification": what every person carries until the activity stage exists.
    pub const UNKNOWN: ActivityEstimate = ActivityEstimate { class: Activity::Unknown, probability: 0.0 };
}

/// One tracked person at this decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonInput {
    /// Track id, stable across frames for the same person (the engine estimates joint speeds per id).
    pub id: u32,
    /// The fused pose. A pose with no joint at all counts as "nobody there".
    pub pose: Pose3D,
    /// What the person is doing.
    pub activity: ActivityEstimate,
}

/// Most cameras a rig may have (fixed so that [`StageHealth`] is `Copy` and allocation-free).
pub const MAX_CAMERAS: usize = 8;

/// One camera's health as its capture thread reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CameraHealth {
    /// Monotonic ns of the newest frame received.
    pub last_frame_ns: u64,
    /// The capture thread saw the same image content repeated (a frozen driver or cable); the
    /// engine turns it into a fault once it has lasted the configured deadline.
    pub frozen: bool,
    /// The camera's frames are used by the pose stage (false, e.g., when the supervisor took it out).
    pub usable: bool,
}

/// The state of every stage upstream of safety, filled by the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageHealth {
    /// Per camera, in the config's `[[cameras.camera]]` order; only the first `num_cameras` count.
    pub cameras: [CameraHealth; MAX_CAMERAS],
    /// How many entries of `cameras` are filled.
    pub num_cameras: usize,
    /// The 2D pose stage missed its deadline on this frame set.
    pub pose2d_overrun: bool,
    /// The fusion stage missed its deadline.
    pub fusion_overrun: bool,
    /// The activity stage missed its deadline.
    pub activity_overrun: bool,
    /// The pose model files were found and loaded.
    pub model_present: bool,
    /// The camera calibration (rig file) was found and loaded.
    pub calibration_present: bool,
    /// The supervisor's check that the monotonic clock behaves (no jump seen).
    pub clock_monotonic: bool,
    /// Measured latency of the pipeline, ms: part of the reaction time T_r. `hrc-guard run` gives
    /// the time from the capture of the previous frame set decided on to this decision (an event
    /// just after one set's capture is first seen in the next: sampling period + processing).
    pub pipeline_latency_ms: f64,
}

impl StageHealth {
    /// Everything healthy: `num_cameras` cameras whose newest frame is at `now_ns`, all usable.
    pub fn healthy(num_cameras: usize, now_ns: u64, pipeline_latency_ms: f64) -> StageHealth {
        let mut cameras = [CameraHealth::default(); MAX_CAMERAS];
        for c in cameras.iter_mut().take(num_cameras) {
            *c = CameraHealth { last_frame_ns: now_ns, frozen: false, usable: true };
        }
        StageHealth {
            cameras,
            num_cameras: num_cameras.min(MAX_CAMERAS),
            pose2d_overrun: false,
            fusion_overrun: false,
            activity_overrun: false,
            model_present: true,
            calibration_present: true,
            clock_monotonic: true,
            pipeline_latency_ms,
        }
    }
}

/// The robot's state as far as the box knows it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotState {
    /// Robot speed towards the person from the controller's CAN frame, m/s; `None` when no frame is
    /// available, in which case the configured maximum speed is used.
    pub speed_mps: Option<f64>,
}

/// Everything one decision is made from.
#[derive(Debug, Clone, Copy)]
pub struct DecisionInput<'a> {
    /// Monotonic ns of this decision.
    pub timestamp_ns: u64,
    /// Every tracked person (at most [`crate::safety::MAX_PERSONS`]; more is a fault).
    pub persons: &'a [PersonInput],
    /// Upstream stage health.
    pub health: &'a StageHealth,
    /// Robot state.
    pub robot: RobotState,
    /// The manual-reset input (button line or CLI) at this instant; its rising edge counts.
    pub manual_reset: bool,
}
