//! `hrc-guard can-monitor <iface>`: receives the CAN safety stream as a robot controller would,
//! validates every pair (CRC, inverted copy, rolling counter, pair window, receiver timeout) and
//! reports what it saw; `--json` prints one summary document at the end.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;
use hal::can::codec::RECEIVER_TIMEOUT_MS;
use hal::can::{CanListener, Received, Receiver, StreamError, WireState};
use serde::Serialize;

/// Options of `can-monitor`.
#[derive(Debug, Args)]
pub struct CanMonitorArgs {
    /// CAN interface, e.g. can0.
    pub iface: String,
    /// Identifier of the normal frame (the inverted copy is +1), e.g. 0x1A0.
    #[arg(long, default_value = "0x1A0", value_parser = parse_id)]
    pub base_id: u16,
    /// Receiver timeout, ms (the documented one by default).
    #[arg(long, default_value_t = RECEIVER_TIMEOUT_MS)]
    pub timeout_ms: u32,
    /// Stop after this many seconds (0: run until interrupted).
    #[arg(long, default_value_t = 0.0)]
    pub duration_s: f64,
    /// Print one JSON summary on stdout at the end.
    #[arg(long)]
    pub json: bool,
}

fn parse_id(s: &str) -> Result<u16, String> {
    let v = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u16::from_str_radix(h, 16),
        None => s.parse(),
    };
    v.ok().filter(|&v| v < 0x7FF).ok_or_else(|| format!("{s}: not an 11-bit CAN id below 0x7FF"))
}

/// The summary.
#[derive(Debug, Default, Serialize)]
pub struct Summary {
    /// Interface.
    pub iface: String,
    /// Seconds monitored.
    pub seconds: f64,
    /// Accepted pairs.
    pub accepted: u64,
    /// Accepted pairs per second.
    pub pairs_per_s: f64,
    /// Pairs per state (run, warn, stop).
    pub by_state: [u64; 3],
    /// Last state accepted.
    pub last_state: Option<String>,
    /// Last reason accepted.
    pub last_reason: Option<String>,
    /// Refused frames or pairs, by kind.
    pub errors: std::collections::BTreeMap<String, u64>,
    /// The first few errors in words.
    pub first_errors: Vec<String>,
    /// Receiver timeouts (each one: the receiver must STOP).
    pub timeouts: u64,
    /// Largest gap between accepted pairs, ms.
    pub max_gap_ms: f64,
}

fn kind(e: &StreamError) -> &'static str {
    match e {
        StreamError::Frame(hal::can::codec::CodecError::Crc { .. }) => "crc",
        StreamError::Frame(hal::can::codec::CodecError::NotInverse { .. }) => "not_inverse",
        StreamError::Frame(_) => "malformed",
        StreamError::Unpaired(_) => "unpaired",
        StreamError::CounterRepeated { .. } => "counter_repeated",
        StreamError::CounterJump { .. } => "counter_jump",
        StreamError::Timeout { .. } => "timeout",
    }
}

/// Runs the monitor.
pub fn run(a: CanMonitorArgs) -> Result<()> {
    let listener = CanListener::open(&a.iface, a.base_id).with_context(|| format!("can-monitor on {}", a.iface))?;
    let mut rx = Receiver::new(a.base_id, a.timeout_ms);
    let mut s = Summary { iface: a.iface.clone(), ..Summary::default() };
    let start = Instant::now();
    let start_ns = hal::clock::kernel_monotonic_ns();
    let mut last_ok_ns: Option<u64> = None;
    let mut in_timeout = false;
    let note = |s: &mut Summary, k: &str, text: String| {
        *s.errors.entry(k.to_string()).or_default() += 1;
        if s.first_errors.len() < 10 {
            s.first_errors.push(text.clone());
        }
        if !a.json {
            eprintln!("{text}");
        }
    };
    while a.duration_s <= 0.0 || start.elapsed().as_secs_f64() < a.duration_s {
        let got = listener.recv(Duration::from_millis(10)).with_context(|| format!("reading {}", a.iface))?;
        let now = hal::clock::kernel_monotonic_ns();
        match got {
            // Judged by the kernel's arrival stamps, as a receiver on the bus would judge it.
            Some(Received::Data { id, data, len, arrival_ns }) => match rx.feed(id, &data[..len], arrival_ns) {
                Ok(Some(m)) => {
                    s.accepted += 1;
                    s.by_state[m.state as usize] += 1;
                    if let Some(l) = last_ok_ns {
                        s.max_gap_ms = s.max_gap_ms.max(arrival_ns.saturating_sub(l) as f64 * 1e-6);
                    }
                    last_ok_ns = Some(arrival_ns);
                    in_timeout = false;
                    let state = match m.state {
                        WireState::Run => "run",
                        WireState::Warn => "warn",
                        WireState::Stop => "stop",
                    };
                    if !a.json && s.last_state.as_deref() != Some(state) {
                        eprintln!("state {state} (reason {})", m.reason.name());
                    }
                    s.last_state = Some(state.into());
                    s.last_reason = Some(m.reason.name().into());
                }
                Ok(None) => {}
                Err(e) => note(&mut s, kind(&e), e.to_string()),
            },
            Some(Received::Error(what)) => note(&mut s, "controller", format!("controller error frame: {what}")),
            None => {}
        }
        if let Err(e) = rx.check_timeout(start_ns, now) {
            if !in_timeout {
                s.timeouts += 1;
                note(&mut s, "timeout", e.to_string());
            }
            in_timeout = true;
        }
    }
    s.seconds = start.elapsed().as_secs_f64();
    s.pairs_per_s = s.accepted as f64 / s.seconds.max(1e-9);
    if a.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        eprintln!(
            "{}: {} pairs in {:.1} s ({:.1}/s), {} refused, {} timeouts, largest gap {:.1} ms",
            s.iface,
            s.accepted,
            s.seconds,
            s.pairs_per_s,
            s.errors.values().sum::<u64>(),
            s.timeouts,
            s.max_gap_ms
        );
    }
    Ok(())
}
