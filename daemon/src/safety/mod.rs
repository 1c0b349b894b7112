//! The safety engine: from each frame's fused 3D poses (with their uncertainty), activities, stage
//! health and robot state to RUN / WARN / STOP with its reason, the minimum separation and the
//! required protective distance S_p (ISO/TS 15066). It sees joints, never pixels.
//!
//! Files, one concern each: `inputs` (what a decision is told), `decision` (what it answers),
//! `config` (the TOML file and its validation), `zones` (geometry), `separation` (S_p, Z_d, joint
//! speeds), `rules` (activity rules), `faults` (fault checks), `interlock` (hysteresis and restart),
//! `engine` (the decision itself), `replay` (a recording through the engine, and scenario files).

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
pub use engine::Engine;
pub use faults::{Fault, Stage};
pub use inputs::{
    Activity, ActivityEstimate, CameraHealth, DecisionInput, MAX_CAMERAS, PersonInput, RobotState, StageHealth,
};
pub use replay::{ReplayFrame, Scenario, replay};
pub use separation::{MAX_PERSONS, SpTerms};
