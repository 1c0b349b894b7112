//! The safety engine: from each frame's fused 3D poses (with their uncertainty), activities, stage
//! health and robot state to RUN / WARN / STOP with its reason, the minimum separation and the
//! required protective distance S_p (ISO/TS 15066). It sees joints, never pixels.
//!
//! Files, one concern each: `inputs` (what a decision is told), `decision` (what it answers),
//! `config` (the TOML file and its validation), `zones` (geometry), `separation` (S_p, Z_d, joint
//! speeds), `rules` (activity rules), `faults` (fault checks), `interlock` (hysteresis and restart),
//! `engine` (the decision itself), `replay` (a recording through the engine, and scenario files).
//!
//! Wiring: load and validate the config once at start-up, then call [`Engine::decide`] once per
//! fused frame set; it allocates nothing and returns a `Copy` [`Decision`].
//!
//! ```
//! use hrc_guard::safety::{ActivityEstimate, DecisionInput, Engine, PersonInput, RobotState, SafetyConfig, StageHealth, State};
//! use hrc_guard::skeleton::Pose3D;
//!
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../systemd/hrc-guard.toml");
//! let mut engine = Engine::new(SafetyConfig::load(std::path::Path::new(path)).unwrap());
//! let t_ns = 1_000_000_000;
//! let health = StageHealth::healthy(4, t_ns, 60.0);
//! let person = PersonInput { id: 0, pose: Pose3D::empty(t_ns), activity: ActivityEstimate::UNKNOWN };
//! let input = DecisionInput { timestamp_ns: t_ns, persons: &[person], health: &health, robot: RobotState::default(), manual_reset: false };
//! let d = engine.decide(&input);
//! assert_eq!(d.state, State::Stop); // every engine starts in STOP until the interlock releases it
//! ```

pub mod config;
pub mod decision;
pub mod engine;
pub mod faults;
pub mod inputs;
pub mod interlock;
pub mod replay;
pub mod rules;
pub mod separation;
pub mod zones;

pub use config::{ConfigError, SafetyConfig, config_check};
pub use decision::{Cause, Decision, Hold, State, Transition};
pub use engine::{Engine, Proximity};
pub use faults::{Fault, Stage};
pub use inputs::{
    Activity, ActivityEstimate, CameraHealth, DecisionInput, MAX_CAMERAS, PersonInput, RobotState, StageHealth,
};
pub use replay::{ReplayFrame, Scenario, replay};
pub use separation::{MAX_PERSONS, SpTerms};
