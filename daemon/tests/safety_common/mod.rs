//! Helpers shared by the safety integration tests: a small test config, synthetic people, and a
//! clock of frames. Not a test target itself (a subdirectory of tests/).
#![allow(dead_code)]

use hrc_guard::safety::{
    ActivityEstimate, Decision, DecisionInput, Engine, PersonInput, RobotState, SafetyConfig, StageHealth,
};
use hrc_guard::skeleton::{Joint3D, NUM_JOINTS, Pose3D};

/// 30 frames per second.
pub const FRAME_NS: u64 = 33_333_333;

/// The robot at the origin reaching 1 m, 0.5 m/s, T_r = 20 + 100 + latency ms, T_s = 300 ms; two
/// cameras minimum of four; no extra zones unless `extra` adds them.
pub fn config_text(extra: &str) -> String {
    format!(
        r#"
[robot]
base_m = [0.0, 0.0, 0.0]
reach_m = 1.0
z_max_m = 2.5
max_speed_mps = 0.5
reaction_ms = 100
stop_time_ms = 300

[cameras]
min_usable = 2
[[cameras.camera]]
name = "c1"
device = "/dev/v4l/by-id/usb-cam1-video-index0"
[[cameras.camera]]
name = "c2"
device = "/dev/v4l/by-id/usb-cam2-video-index0"
[[cameras.camera]]
name = "c3"
device = "/dev/v4l/by-id/usb-cam3-video-index0"
[[cameras.camera]]
name = "c4"
device = "/dev/v4l/by-id/usb-cam4-video-index0"

[outputs.can]
interface = "can0"
id = 0x180
period_ms = 20
{extra}
"#
    )
}

pub fn config(extra: &str) -> SafetyConfig {
    SafetyConfig::from_toml_str(&config_text(extra), "test").expect("test config is valid")
}

/// Pipeline latency the tests report (ms).
pub const LATENCY_MS: f64 = 50.0;

/// S_p of the test config for a joint at rest, sigma <= 1 cm, no activity margin, CAN speed absent:
/// v_h 1.6 * (0.17 + 0.3) + 0.5 * 0.17 + 0.5 * 0.3 + C 0.2 + Z_d 0.03 + Z_r 0.05.
pub const SP_REST_M: f64 = 1.6 * 0.47 + 0.5 * 0.17 + 0.5 * 0.3 + 0.2 + 0.03 + 0.05;

/// Joint offsets of an upright person facing -x, relative to the point between the feet.
pub const BODY: [[f64; 3]; NUM_JOINTS] = [
    [-0.10, 0.00, 1.65], // nose
    [0.00, 0.20, 1.45],
    [0.00, -0.20, 1.45],
    [0.00, 0.25, 1.15],
    [0.00, -0.25, 1.15],
    [-0.05, 0.25, 0.90], // wrists: the body's front is the nose at -0.10
    [-0.05, -0.25, 0.90],
    [0.00, 0.12, 0.95],
    [0.00, -0.12, 0.95],
    [0.00, 0.12, 0.50],
    [0.00, -0.12, 0.50],
    [0.02, 0.12, 0.10],
    [0.02, -0.12, 0.10],
    [-0.08, 0.12, 0.03],
    [-0.08, -0.12, 0.03],
];

/// A person standing at `(x, 0)` facing the robot, every joint with isotropic `sigma_m`.
/// Their nearest joint (the nose) lies at x - 0.10 - 1.0 from the reach envelope (for x > 1.1).
pub fn person_at(t_ns: u64, x_m: f64, sigma_m: f64) -> Pose3D {
    let mut pose = Pose3D::empty(t_ns);
    let var = sigma_m * sigma_m;
    for (j, off) in BODY.iter().enumerate() {
        pose.joints[j] = Some(Joint3D {
            position_m: [x_m + off[0], off[1], off[2]],
            covariance_m2: [[var, 0.0, 0.0], [0.0, var, 0.0], [0.0, 0.0, var]],
            confidence: 0.9,
        });
    }
    pose
}

/// The x at which the person's nearest joint is `d_m` from the test robot's envelope.
pub fn x_for_separation(d_m: f64) -> f64 {
    d_m + 1.0 + 0.10
}

/// Drives an engine frame by frame.
pub struct Rig {
    pub engine: Engine,
    pub t_ns: u64,
    pub health: StageHealth,
    pub robot: RobotState,
    pub reset: bool,
}

impl Rig {
    pub fn new(cfg: SafetyConfig) -> Rig {
        Rig {
            engine: Engine::new(cfg),
            t_ns: 1_000_000_000,
            health: StageHealth::healthy(4, 0, LATENCY_MS),
            robot: RobotState::default(),
            reset: false,
        }
    }

    /// One frame `FRAME_NS` after the last, with these people; cameras fresh at this instant.
    pub fn step(&mut self, persons: &[PersonInput]) -> Decision {
        self.t_ns += FRAME_NS;
        self.step_at(self.t_ns, persons)
    }

    /// One frame at an explicit time (cameras fresh at that time).
    pub fn step_at(&mut self, t_ns: u64, persons: &[PersonInput]) -> Decision {
        for c in self.health.cameras.iter_mut().take(self.health.num_cameras) {
            c.last_frame_ns = t_ns;
        }
        let input = DecisionInput {
            timestamp_ns: t_ns,
            persons,
            health: &self.health,
            robot: self.robot,
            manual_reset: self.reset,
        };
        self.engine.decide(&input)
    }

    /// Frames with nobody until the power-up interlock releases; panics if it never does.
    pub fn start(cfg: SafetyConfig) -> Rig {
        let mut rig = Rig::new(cfg);
        for _ in 0..200 {
            let d = rig.step(&[]);
            if d.state == hrc_guard::safety::State::Run {
                rig.reset = false;
                return rig;
            }
            // Under restart = "manual" the power-up STOP needs a press too.
            rig.reset = d.hold == hrc_guard::safety::Hold::ManualReset;
        }
        panic!("never left the power-up STOP");
    }

    /// Now, with a person `id` at `x_m`.
    pub fn person(&self, id: u32, x_m: f64, sigma_m: f64, activity: ActivityEstimate) -> PersonInput {
        PersonInput { id, pose: person_at(self.t_ns + FRAME_NS, x_m, sigma_m), activity }
    }
}
