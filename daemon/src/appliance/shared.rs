//! State the threads share, as atomics only: the capture threads, the pipeline and the outputs
//! never wait on one another's locks on the safety path.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering::Relaxed};

use hal::can::{Reason, SafetyMessage, WireState, codec::SEPARATION_NONE_MM};
use hal::frame::Frame;

/// One camera's live state.
#[derive(Debug)]
pub struct CameraShared {
    /// Config name.
    pub name: String,
    /// Device path.
    pub device: String,
    /// Kernel timestamp of the newest frame, ns (0: none yet).
    pub last_frame_ns: AtomicU64,
    /// Frames captured.
    pub frames: AtomicU64,
    /// Frames the driver skipped (sequence gaps).
    pub dropped: AtomicU64,
    /// Frames whose kernel timestamp lay ahead of their dequeue time (capped).
    pub future_stamps: AtomicU64,
    /// Consecutive identical frames.
    pub frozen_frames: AtomicU32,
    /// Open and streaming.
    pub connected: AtomicBool,
    /// Times the device was (re)opened.
    pub opens: AtomicU64,
    /// The thread's last sign of life, monotonic ns.
    pub heartbeat_ns: AtomicU64,
    /// The thread ended (it never should).
    pub dead: AtomicBool,
    /// The newest decoded frame, for a 2D stage that reads pixels.
    pub latest: Mutex<Frame>,
}

/// The published decision, packed in one word so readers see a consistent value.
#[derive(Debug, Default)]
pub struct PublishedDecision(AtomicU64);

impl PublishedDecision {
    /// Stores `m` (its counter is ignored).
    pub fn store(&self, m: &SafetyMessage) {
        let w = u64::from(m.state as u8)
            | u64::from(m.reason as u8) << 8
            | u64::from(m.min_separation_mm) << 16
            | u64::from(m.activity) << 32
            | u64::from(m.fault) << 40
            | u64::from(m.reset_required) << 41
            | 1 << 63;
        self.0.store(w, Relaxed);
    }

    /// The last stored message; STOP/power-up until one was stored.
    pub fn load(&self) -> SafetyMessage {
        let w = self.0.load(Relaxed);
        if w >> 63 == 0 {
            return stop_message(Reason::PowerUp);
        }
        let state = match w & 0xFF {
            0 => WireState::Run,
            1 => WireState::Warn,
            _ => WireState::Stop,
        };
        SafetyMessage {
            state,
            reason: Reason::from_code((w >> 8) as u8).unwrap_or(Reason::OtherFault),
            min_separation_mm: (w >> 16) as u16,
            activity: (w >> 32) as u8,
            counter: 0,
            fault: (w >> 40) & 1 != 0,
            reset_required: (w >> 41) & 1 != 0,
        }
    }
}

/// A STOP message for `reason`.
pub fn stop_message(reason: Reason) -> SafetyMessage {
    SafetyMessage {
        state: WireState::Stop,
        reason,
        min_separation_mm: SEPARATION_NONE_MM,
        activity: 0xFF,
        counter: 0,
        fault: !matches!(reason, Reason::PowerUp | Reason::Shutdown),
        reset_required: false,
    }
}

/// Everything shared.
#[derive(Debug)]
pub struct Shared {
    /// Cameras, config order.
    pub cameras: Vec<CameraShared>,
    /// The pipeline's last completed cycle, monotonic ns.
    pub pipeline_heartbeat_ns: AtomicU64,
    /// The pipeline thread ended.
    pub pipeline_dead: AtomicBool,
    /// Frame sets processed.
    pub sets: AtomicU64,
    /// Skew of the last set, µs.
    pub last_skew_us: AtomicU64,
    /// Last 2D stage time, µs.
    pub pose2d_us: AtomicU64,
    /// Last fusion time, µs.
    pub fusion_us: AtomicU64,
    /// Last engine time, µs.
    pub engine_us: AtomicU64,
    /// Persons tracked after the last set.
    pub persons: AtomicU64,
    /// The tracker's doubts in the last set (persons it could not account for).
    pub doubts: AtomicU64,
    /// The newest frame-set reference time behind the published decision, ns.
    pub decision_frame_ns: AtomicU64,
    /// The engine's decision.
    pub decision: PublishedDecision,
    /// What the outputs show now (after the supervisor's override).
    pub output: PublishedDecision,
    /// Kernel timestamp of the frame behind the last output change, and the latency from it to
    /// that change, µs.
    pub last_change_latency_us: AtomicU64,
    /// Output changes.
    pub output_changes: AtomicU64,
    /// Faults the supervisor raised.
    pub supervisor_faults: AtomicU64,
    /// Output write errors.
    pub output_errors: AtomicU64,
    /// Incident records written.
    pub incidents_written: AtomicU64,
    /// Incident records that failed to write (logged; the decision is not touched).
    pub incident_errors: AtomicU64,
    /// STOPs with no incident record because the previous one was still being written.
    pub incidents_skipped: AtomicU64,
    /// Set on SIGTERM/SIGINT: outputs go to STOP and the threads end.
    pub shutdown: AtomicBool,
}

impl Shared {
    /// For cameras `(name, device)` of `width` x `height`.
    pub fn new(cameras: &[(String, String)], width: u32, height: u32) -> Shared {
        Shared {
            cameras: cameras
                .iter()
                .map(|(name, device)| CameraShared {
                    name: name.clone(),
                    device: device.clone(),
                    last_frame_ns: AtomicU64::new(0),
                    frames: AtomicU64::new(0),
                    dropped: AtomicU64::new(0),
                    future_stamps: AtomicU64::new(0),
                    frozen_frames: AtomicU32::new(0),
                    connected: AtomicBool::new(false),
                    opens: AtomicU64::new(0),
                    heartbeat_ns: AtomicU64::new(hal::clock::kernel_monotonic_ns()),
                    dead: AtomicBool::new(false),
                    latest: Mutex::new(Frame::new(width, height)),
                })
                .collect(),
            pipeline_heartbeat_ns: AtomicU64::new(hal::clock::kernel_monotonic_ns()),
            pipeline_dead: AtomicBool::new(false),
            sets: AtomicU64::new(0),
            last_skew_us: AtomicU64::new(0),
            pose2d_us: AtomicU64::new(0),
            fusion_us: AtomicU64::new(0),
            engine_us: AtomicU64::new(0),
            persons: AtomicU64::new(0),
            doubts: AtomicU64::new(0),
            decision_frame_ns: AtomicU64::new(0),
            decision: PublishedDecision::default(),
            output: PublishedDecision::default(),
            last_change_latency_us: AtomicU64::new(0),
            output_changes: AtomicU64::new(0),
            supervisor_faults: AtomicU64::new(0),
            output_errors: AtomicU64::new(0),
            incidents_written: AtomicU64::new(0),
            incident_errors: AtomicU64::new(0),
            incidents_skipped: AtomicU64::new(0),
            shutdown: AtomicBool::new(false),
        }
    }
}

/// Marks a flag when dropped, so a thread that panics is seen as dead.
#[derive(Debug)]
pub struct DeathFlag<'a>(pub &'a AtomicBool);

impl Drop for DeathFlag<'_> {
    fn drop(&mut self) {
        self.0.store(true, Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_decision_round_trips_and_starts_in_stop() {
        let p = PublishedDecision::default();
        assert_eq!(p.load().state, WireState::Stop);
        assert_eq!(p.load().reason, Reason::PowerUp);
        let m = SafetyMessage {
            state: WireState::Warn,
            reason: Reason::Zone,
            min_separation_mm: 4321,
            activity: 7,
            counter: 0,
            fault: false,
            reset_required: true,
        };
        p.store(&m);
        assert_eq!(p.load(), m);
    }
}
