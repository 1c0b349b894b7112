//! What the engine answers: RUN / WARN / STOP, why, the minimum separation and the required
//! protective distance. All `Copy`, so a decision allocates nothing; names (zones, joints) are
//! resolved against the config only when a human-readable text is asked for.

use std::fmt::Write as _;

use crate::skeleton::Joint;

use super::config::SafetyConfig;
use super::faults::Fault;
use super::inputs::Activity;
use super::separation::SpTerms;

/// The output state, ordered by severity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum State {
    /// The robot may work at full speed.
    Run,
    /// Slow down: someone is close to needing a stop.
    Warn,
    /// Protective stop.
    Stop,
}

impl State {
    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            State::Run => "run",
            State::Warn => "warn",
            State::Stop => "stop",
        }
    }

    /// The state named `name` (lower-case).
    pub fn from_name(name: &str) -> Option<State> {
        [State::Run, State::Warn, State::Stop].into_iter().find(|s| s.name() == name)
    }
}

/// What made the engine leave RUN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cause {
    /// The engine starts in STOP; leaving it needs the interlock like any other stop.
    PowerUp,
    /// A joint within S_p (STOP) or S_p + warn margin (WARN) of a hazard zone.
    Separation {
        /// The person.
        person_id: u32,
        /// The joint.
        joint: Joint,
        /// Index into [`SafetyConfig::zones`].
        zone: u8,
        /// Its distance to the zone, m.
        distance_m: f64,
        /// The S_p it had to keep, m.
        s_p_m: f64,
    },
    /// A joint inside a stop or warn zone.
    Zone {
        /// The person.
        person_id: u32,
        /// The joint.
        joint: Joint,
        /// Index into [`SafetyConfig::zones`].
        zone: u8,
    },
    /// An activity rule.
    Rule {
        /// The person.
        person_id: u32,
        /// Index into [`SafetyConfig::rules`].
        rule: u8,
        /// The activity that fired it.
        activity: Activity,
    },
    /// A fault.
    Fault(Fault),
}

impl Cause {
    /// Short kind: `power_up`, `separation`, `zone`, `rule` or `fault`.
    pub const fn kind(&self) -> &'static str {
        match self {
            Cause::PowerUp => "power_up",
            Cause::Separation { .. } => "separation",
            Cause::Zone { .. } => "zone",
            Cause::Rule { .. } => "rule",
            Cause::Fault(_) => "fault",
        }
    }

    /// The zone involved, if any.
    pub const fn zone(&self) -> Option<u8> {
        match self {
            Cause::Separation { zone, .. } | Cause::Zone { zone, .. } => Some(*zone),
            _ => None,
        }
    }

    /// One line for logs (allocates: not for the decision path).
    pub fn describe(&self, cfg: &SafetyConfig) -> String {
        let mut s = String::new();
        let _ = match *self {
            Cause::PowerUp => write!(s, "power-up"),
            Cause::Separation { person_id, joint, zone, distance_m, s_p_m } => write!(
                s,
                "separation: person {person_id} {} at {distance_m:.2} m from {} (S_p {s_p_m:.2} m)",
                joint.name(),
                cfg.zone_name(zone)
            ),
            Cause::Zone { person_id, joint, zone } => {
                write!(s, "zone: person {person_id} {} inside {}", joint.name(), cfg.zone_name(zone))
            }
            Cause::Rule { person_id, rule, activity } => {
                write!(s, "rule {rule}: person {person_id} {}", activity.name())
            }
            Cause::Fault(f) => write!(s, "fault: {} ({f:?})", f.name()),
        };
        s
    }
}

/// Why the state is held although this frame alone would allow less.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hold {
    /// Not held: the state is what this frame demands.
    None,
    /// Within the hysteresis band of the threshold that caused the state.
    Hysteresis,
    /// Clear, counting down the interlock's clear time.
    ClearTime {
        /// Time still to wait, ms.
        remaining_ms: f64,
    },
    /// Clear, waiting for the manual reset.
    ManualReset,
    /// WARN conditions clear, counting down `warn_hold_ms`.
    WarnHold {
        /// Time still to wait, ms.
        remaining_ms: f64,
    },
}

/// One decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The input's timestamp, monotonic ns.
    pub timestamp_ns: u64,
    /// What the outputs must do.
    pub state: State,
    /// Why (the cause now, or the one that tripped a held state); `None` in a clear RUN.
    pub cause: Option<Cause>,
    /// Whether and why the state is held by hysteresis or the interlock.
    pub hold: Hold,
    /// The state this frame alone demands (before hysteresis and interlock).
    pub instant: State,
    /// Smallest joint distance to any hazard zone, m (infinite with nobody there).
    pub min_separation_m: f64,
    /// S_p of the joint closest to violating it (the smallest distance minus S_p); all zero with
    /// nobody there.
    pub s_p: SpTerms,
}

/// A change of output state, as replay reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// When, monotonic ns.
    pub timestamp_ns: u64,
    /// State before.
    pub from: State,
    /// State after.
    pub to: State,
    /// The decision's cause.
    pub cause: Option<Cause>,
}
