//! The GPIO stop outputs through the Linux GPIO character device (`gpiod` crate: pure Rust on the
//! kernel's uAPI, so it cross-compiles with no C library). De-energise to trip: a line is high only
//! while the robot may move, so a cut wire, a released line (the process died, the kernel frees
//! it and the pull-down wins) or a powered-off box all read as STOP.
//!
//! - STOP line, level mode: high in RUN and WARN, low in STOP.
//! - STOP line, dynamic mode: a square wave at `dynamic_hz` while RUN or WARN, held low in STOP;
//!   an external watchdog relay drops out when the wave stops, so a hung process stops the robot
//!   even though its line is still requested.
//! - WARN line (optional): high only in RUN (low = "slow down" or stopped).

use std::path::{Path, PathBuf};

use thiserror::Error;

/// What the outputs are told to show.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputState {
    /// May run.
    Run,
    /// Slow down.
    Warn,
    /// Protective stop.
    Stop,
}

/// How the STOP line signals "may run".
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopLineMode {
    /// Held high.
    Level,
    /// Toggled at this rate, Hz.
    Dynamic {
        /// Square-wave frequency, Hz.
        hz: f64,
    },
}

/// Where the lines are.
#[derive(Debug, Clone, PartialEq)]
pub struct GpioConfig {
    /// Chip device, e.g. `/dev/gpiochip0`.
    pub chip: PathBuf,
    /// Offset of the STOP line.
    pub stop_line: u32,
    /// Offset of the WARN line, if wired.
    pub warn_line: Option<u32>,
    /// STOP line mode.
    pub mode: StopLineMode,
}

/// A GPIO fault.
#[derive(Debug, Error)]
pub enum GpioError {
    /// The chip could not be opened.
    #[error("GPIO chip {path}: {source}")]
    Open {
        /// Chip.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The lines could not be requested (busy, out of range).
    #[error("GPIO chip {path}: requesting lines {lines:?}: {source}")]
    Request {
        /// Chip.
        path: PathBuf,
        /// Offsets.
        lines: Vec<u32>,
        /// Cause.
        source: std::io::Error,
    },
    /// Setting the values failed.
    #[error("GPIO chip {path}: setting lines: {source}")]
    Write {
        /// Chip.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A bad configuration value.
    #[error("GPIO config: {0}")]
    Config(String),
}

/// The requested lines; dropping it releases them (which reads as STOP).
pub struct GpioOutput {
    cfg: GpioConfig,
    lines: gpiod::Lines<gpiod::Output>,
    phase_high: bool,
    last_toggle_ns: u64,
    values: [bool; 2],
}

impl std::fmt::Debug for GpioOutput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpioOutput").field("cfg", &self.cfg).field("values", &self.values).finish()
    }
}

impl GpioOutput {
    /// Requests the lines, all low (STOP).
    pub fn open(cfg: GpioConfig) -> Result<GpioOutput, GpioError> {
        if let StopLineMode::Dynamic { hz } = cfg.mode
            && !(hz.is_finite() && hz > 0.0 && hz <= 500.0)
        {
            return Err(GpioError::Config(format!("dynamic_hz = {hz}: must be in (0, 500]")));
        }
        if cfg.warn_line == Some(cfg.stop_line) {
            return Err(GpioError::Config(format!("warn_line and stop_line are both {}", cfg.stop_line)));
        }
        let chip = gpiod::Chip::new(&cfg.chip).map_err(|source| GpioError::Open { path: cfg.chip.clone(), source })?;
        let offsets: Vec<u32> = std::iter::once(cfg.stop_line).chain(cfg.warn_line).collect();
        let opts = gpiod::Options::output(offsets.clone()).values(vec![false; offsets.len()]).consumer("hrc-guard");
        let lines = chip.request_lines(opts).map_err(|source| GpioError::Request {
            path: cfg.chip.clone(),
            lines: offsets,
            source,
        })?;
        Ok(GpioOutput { cfg, lines, phase_high: false, last_toggle_ns: 0, values: [false; 2] })
    }

    /// The chip path.
    pub fn chip(&self) -> &Path {
        &self.cfg.chip
    }

    /// Drives the lines for `state` at monotonic time `now_ns`; call it at least twice per
    /// dynamic period (the output thread does). Writes only when a value changes.
    pub fn drive(&mut self, state: OutputState, now_ns: u64) -> Result<(), GpioError> {
        let may_run = state != OutputState::Stop;
        let stop_value = match self.cfg.mode {
            StopLineMode::Level => may_run,
            StopLineMode::Dynamic { hz } => {
                let half_ns = (0.5e9 / hz) as u64;
                if !may_run {
                    self.phase_high = false;
                } else if now_ns.saturating_sub(self.last_toggle_ns) >= half_ns {
                    self.phase_high = !self.phase_high;
                    self.last_toggle_ns = now_ns;
                }
                self.phase_high
            }
        };
        let new = [stop_value, state == OutputState::Run];
        if new == self.values {
            return Ok(());
        }
        let written =
            if self.cfg.warn_line.is_some() { self.lines.set_values(new) } else { self.lines.set_values([new[0]]) };
        written.map_err(|source| GpioError::Write { path: self.cfg.chip.clone(), source })?;
        self.values = new;
        Ok(())
    }

    /// The values last written: (STOP line, WARN line).
    pub fn values(&self) -> (bool, bool) {
        (self.values[0], self.values[1])
    }
}
