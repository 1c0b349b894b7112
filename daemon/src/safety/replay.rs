//! Replay: a recording (one person's fused poses with activity, health and robot state per frame)
//! through a fresh engine, reduced to its state transitions; and scenario files, which place zones
//! (and any other config section) over a base config and list the transitions a recording must
//! produce.
//!
//! Scenario file (TOML):
//! ```toml
//! description = "walker approaches the robot and leaves"
//! config_file = "../../../../systemd/hrc-guard.toml" # relative to the scenario file
//! # Any config section given here replaces the base's whole (`zones` included).
//! [[zones]]
//! name = "bench"
//! kind = "stop"
//! shape = "box"
//! min_m = [1.0, 1.0, 0.0]
//! max_m = [2.0, 2.0, 1.0]
//! # The transitions, in order; times in seconds from the first frame; cause and zone optional.
//! [[expect]]
//! to = "run"
//! after_s = 1.9
//! before_s = 2.5
//! [[expect]]
//! to = "stop"
//! cause = "separation"
//! zone = "robot_reach"
//! after_s = 3.0
//! before_s = 6.0
//! ```

use std::path::Path;

use serde::Deserialize;

use crate::skeleton::Pose3D;

use super::config::{ConfigError, SafetyConfig};
use super::decision::{State, Transition};
use super::engine::Engine;
use super::inputs::{ActivityEstimate, DecisionInput, PersonInput, RobotState, StageHealth};

/// One recorded frame: the person's pose (its timestamp is the decision's; a pose without any
/// joint means nobody is there), their activity, the stage health and the robot state.
pub type ReplayFrame = (Pose3D, ActivityEstimate, StageHealth, RobotState);

/// Runs `frames` through a new engine on `cfg`; returns every change of output state. The engine
/// starts in STOP, so the first transition is normally STOP -> RUN once the area proved clear.
pub fn replay<I: IntoIterator<Item = ReplayFrame>>(cfg: SafetyConfig, frames: I) -> Vec<Transition> {
    let mut engine = Engine::new(cfg);
    let mut state = State::Stop;
    let mut out = Vec::new();
    for (pose, activity, health, robot) in frames {
        let person = [PersonInput { id: 0, pose, activity }];
        let present = pose.joints.iter().any(Option::is_some);
        let persons: &[PersonInput] = if present { &person } else { &[] };
        let input =
            DecisionInput { timestamp_ns: pose.timestamp_ns, persons, health: &health, robot, manual_reset: false };
        let d = engine.decide(&input);
        if d.state != state {
            out.push(Transition { timestamp_ns: d.timestamp_ns, from: state, to: d.state, cause: d.cause });
            state = d.state;
        }
    }
    out
}

fn io(file: &str) -> impl Fn(std::io::Error) -> ConfigError + '_ {
    move |source| ConfigError::Io { file: file.to_string(), source }
}

fn parse(file: &str) -> impl Fn(toml::de::Error) -> ConfigError + '_ {
    move |e| ConfigError::Parse { file: file.to_string(), message: e.to_string() }
}

/// One expected transition of a scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expected {
    /// State entered: `run`, `warn` or `stop`.
    pub to: String,
    /// Cause kind (`power_up`, `separation`, `zone`, `rule`, `fault`); unchecked when absent.
    pub cause: Option<String>,
    /// Zone name of the cause; unchecked when absent.
    pub zone: Option<String>,
    /// Earliest time, s from the first frame.
    pub after_s: f64,
    /// Latest time, s from the first frame.
    pub before_s: f64,
}

/// A scenario: the config to replay with and the transitions expected.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// What it shows.
    pub description: String,
    /// Base config with the scenario's sections in place of the base's, validated.
    pub config: SafetyConfig,
    /// Expected transitions, in order.
    pub expect: Vec<Expected>,
}

impl Scenario {
    /// Reads a scenario file; `config_file` is resolved relative to it.
    pub fn load(path: &Path) -> Result<Scenario, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(io(&file))?;
        let invalid = |key: &str, problem: &str| ConfigError::Invalid {
            file: file.clone(),
            key: key.into(),
            problem: problem.into(),
        };
        let mut table: toml::Table = text.parse().map_err(parse(&file))?;
        let description = match table.remove("description") {
            Some(toml::Value::String(s)) => s,
            _ => return Err(invalid("description", "required, a string")),
        };
        let base_name = match table.remove("config_file") {
            Some(toml::Value::String(s)) => s,
            _ => return Err(invalid("config_file", "required, a path relative to the scenario file")),
        };
        let expect: Vec<Expected> = match table.remove("expect") {
            Some(v) => v.try_into().map_err(parse(&file))?,
            None => return Err(invalid("expect", "required, an array of [[expect]] tables")),
        };
        for (i, e) in expect.iter().enumerate() {
            if State::from_name(&e.to).is_none() {
                return Err(invalid(&format!("expect[{i}].to"), "expected run, warn or stop"));
            }
            if !(e.after_s.is_finite() && e.before_s.is_finite() && e.after_s <= e.before_s) {
                return Err(invalid(&format!("expect[{i}].before_s"), "needs finite after_s <= before_s"));
            }
        }
        let base_path = path.parent().unwrap_or(Path::new(".")).join(&base_name);
        let base_file = base_path.display().to_string();
        let base_text = std::fs::read_to_string(&base_path).map_err(io(&base_file))?;
        let mut base: toml::Table = base_text.parse().map_err(parse(&base_file))?;
        // Whole sections replace the base's: a scenario states its zones completely, so no zone of
        // the site config (an approach zone, say) changes the expected transitions unseen.
        base.extend(table);
        let config = SafetyConfig::from_table(base, &format!("{file} over {base_file}"))?;
        Ok(Scenario { description, config, expect })
    }

    /// Whether `transitions` (times relative to `start_ns`) are exactly the expected ones; the
    /// error says which differs and lists what happened.
    pub fn check(&self, transitions: &[Transition], start_ns: u64) -> Result<(), String> {
        let listing = || {
            transitions
                .iter()
                .map(|t| {
                    let secs = t.timestamp_ns.saturating_sub(start_ns) as f64 * 1e-9;
                    let why = t.cause.map_or("clear".to_string(), |c| c.describe(&self.config));
                    format!("  {secs:.3} s: {} -> {} ({why})", t.from.name(), t.to.name())
                })
                .collect::<Vec<_>>()
                .join("\n")
        };
        if transitions.len() != self.expect.len() {
            return Err(format!(
                "expected {} transitions, got {}:\n{}",
                self.expect.len(),
                transitions.len(),
                listing()
            ));
        }
        for (i, (t, e)) in transitions.iter().zip(&self.expect).enumerate() {
            let secs = t.timestamp_ns.saturating_sub(start_ns) as f64 * 1e-9;
            let kind = t.cause.map(|c| c.kind());
            let zone = t.cause.and_then(|c| c.zone()).map(|z| self.config.zone_name(z));
            let ok = t.to.name() == e.to
                && (e.after_s..=e.before_s).contains(&secs)
                && e.cause.as_deref().is_none_or(|c| Some(c) == kind)
                && e.zone.as_deref().is_none_or(|z| Some(z) == zone);
            if !ok {
                return Err(format!("transition {i} differs from {e:?}:\n{}", listing()));
            }
        }
        Ok(())
    }
}
