//! Hysteresis and the restart interlock: how the instantaneous demand of each frame becomes the
//! output state without chatter, and how a STOP is left.
//!
//! - Entering a more severe state is immediate (never delayed by hysteresis).
//! - A state is left only when the frame is clear by the hysteresis distance (`release` is
//!   evaluated with every threshold widened by `separation.hysteresis_m`), and then:
//!   WARN -> RUN after `warn_hold_ms` of continuous clearance;
//!   STOP -> (RUN or WARN) after `clear_time_ms` of continuous clearance (`restart = "auto"`), or
//!   on a rising edge of the manual reset while clear (`"manual"`). A STOP that saw any fault uses
//!   `fault_restart` instead. A frame that is not clear restarts the count.

use super::config::{InterlockConfig, ResetMode};
use super::decision::{Cause, Hold, State};

/// What one frame demands, with its cause.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Level {
    /// Nothing.
    Run,
    /// Slow down.
    Warn(Cause),
    /// Stop.
    Stop(Cause),
}

impl Level {
    /// The state this level demands.
    pub const fn state(&self) -> State {
        match self {
            Level::Run => State::Run,
            Level::Warn(_) => State::Warn,
            Level::Stop(_) => State::Stop,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Latch {
    Run,
    Warn { cause: Cause, clear_since_ns: Option<u64> },
    Stop { cause: Cause, fault_seen: bool, clear_since_ns: Option<u64> },
}

/// The interlock's state: starts in STOP (cause `PowerUp`), so a restarted box first proves the
/// area clear.
#[derive(Debug, Clone)]
pub struct Interlock {
    latch: Latch,
}

impl Default for Interlock {
    fn default() -> Self {
        Interlock { latch: Latch::Stop { cause: Cause::PowerUp, fault_seen: false, clear_since_ns: None } }
    }
}

fn elapsed_ms(now_ns: u64, since_ns: u64) -> f64 {
    now_ns.saturating_sub(since_ns) as f64 * 1e-6
}

impl Interlock {
    /// One step: `engage` is the frame's demand at the plain thresholds, `release` at the widened
    /// ones (so `release` is at least as severe); `reset_edge` a rising edge of the reset input.
    pub fn step(
        &mut self,
        cfg: &InterlockConfig,
        now_ns: u64,
        engage: Level,
        release: Level,
        reset_edge: bool,
    ) -> (State, Option<Cause>, Hold) {
        if let Level::Stop(cause) = engage {
            let fault_seen =
                matches!(self.latch, Latch::Stop { fault_seen: true, .. }) || matches!(cause, Cause::Fault(_));
            self.latch = Latch::Stop { cause, fault_seen, clear_since_ns: None };
            return (State::Stop, Some(cause), Hold::None);
        }
        match &mut self.latch {
            Latch::Stop { cause, fault_seen, clear_since_ns } => {
                if matches!(release, Level::Stop(_)) {
                    *clear_since_ns = None;
                    return (State::Stop, Some(*cause), Hold::Hysteresis);
                }
                let since = *clear_since_ns.get_or_insert(now_ns);
                let mode = if *fault_seen { cfg.fault_restart } else { cfg.restart };
                let hold = match mode {
                    ResetMode::Manual if !reset_edge => Some(Hold::ManualReset),
                    ResetMode::Auto if elapsed_ms(now_ns, since) < cfg.clear_time_ms => {
                        Some(Hold::ClearTime { remaining_ms: cfg.clear_time_ms - elapsed_ms(now_ns, since) })
                    }
                    _ => None,
                };
                if let Some(hold) = hold {
                    return (State::Stop, Some(*cause), hold);
                }
                // Released: go to what the widened thresholds allow (WARN if still in its band).
                self.latch = match release {
                    Level::Warn(cause) => Latch::Warn { cause, clear_since_ns: None },
                    _ => Latch::Run,
                };
                match (self.latch, engage) {
                    (Latch::Warn { .. }, Level::Warn(now_cause)) => (State::Warn, Some(now_cause), Hold::None),
                    (Latch::Warn { cause, .. }, _) => (State::Warn, Some(cause), Hold::Hysteresis),
                    _ => (State::Run, None, Hold::None),
                }
            }
            Latch::Warn { cause, clear_since_ns } => {
                if let Level::Warn(now_cause) = engage {
                    *cause = now_cause;
                    *clear_since_ns = None;
                    return (State::Warn, Some(now_cause), Hold::None);
                }
                if matches!(release, Level::Warn(_)) {
                    *clear_since_ns = None;
                    return (State::Warn, Some(*cause), Hold::Hysteresis);
                }
                let waited_ms = elapsed_ms(now_ns, *clear_since_ns.get_or_insert(now_ns));
                if waited_ms < cfg.warn_hold_ms {
                    return (State::Warn, Some(*cause), Hold::WarnHold { remaining_ms: cfg.warn_hold_ms - waited_ms });
                }
                self.latch = Latch::Run;
                (State::Run, None, Hold::None)
            }
            Latch::Run => match engage {
                Level::Warn(cause) => {
                    self.latch = Latch::Warn { cause, clear_since_ns: None };
                    (State::Warn, Some(cause), Hold::None)
                }
                _ => (State::Run, None, Hold::None),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::faults::Fault;

    const MS: u64 = 1_000_000;

    fn cfg() -> InterlockConfig {
        InterlockConfig {
            restart: ResetMode::Auto,
            fault_restart: ResetMode::Manual,
            clear_time_ms: 100.0,
            warn_hold_ms: 50.0,
        }
    }

    #[test]
    fn a_fault_anywhere_in_a_stop_episode_makes_it_manual() {
        let mut il = Interlock::default();
        let fault = Cause::Fault(Fault::ModelMissing);
        il.step(&cfg(), 0, Level::Stop(fault), Level::Stop(fault), false);
        // A person-caused stop follows the fault within the same episode: still manual.
        il.step(&cfg(), MS, Level::Stop(Cause::PowerUp), Level::Stop(Cause::PowerUp), false);
        for t in 2..1000 {
            let (state, _, hold) = il.step(&cfg(), t * MS, Level::Run, Level::Run, false);
            assert_eq!((state, hold), (State::Stop, Hold::ManualReset));
        }
        assert_eq!(il.step(&cfg(), 1000 * MS, Level::Run, Level::Run, true).0, State::Run);
    }

    #[test]
    fn release_goes_to_warn_when_still_in_its_band_and_stop_is_immediate() {
        let mut il = Interlock::default();
        let warn = Cause::PowerUp;
        il.step(&cfg(), 0, Level::Run, Level::Warn(warn), false);
        let (state, _, hold) = il.step(&cfg(), 100 * MS, Level::Run, Level::Warn(warn), false);
        assert_eq!((state, hold), (State::Warn, Hold::Hysteresis));
        let (state, cause, hold) = il.step(&cfg(), 101 * MS, Level::Stop(warn), Level::Stop(warn), false);
        assert_eq!((state, cause, hold), (State::Stop, Some(warn), Hold::None));
    }
}
