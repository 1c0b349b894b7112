//! The output thread, which is also the supervisor. Every tick it takes the engine's published
//! decision, overrides it with STOP when the supervisor sees a fault (a thread past its deadline
//! or dead, an output that failed, shutdown), drives GPIO, and sends the CAN safety message every
//! cycle and at once on a change. It is the only thread that touches the outputs.
//!
//! If this thread itself panics, the process aborts: the kernel then releases the GPIO lines
//! (they fall to STOP) and the CAN stream stops (the receiver times out to STOP). A process that
//! hangs is caught the same way from outside: the dynamic GPIO wave stops, the CAN receiver
//! times out, and systemd's watchdog restarts the service.

use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::time::Duration;

use hal::can::{CanOutput, Reason, SafetyMessage};
use hal::clock::kernel_monotonic_ns;
use hal::gpio::GpioOutput;

use super::notify::Notifier;
use super::shared::{Shared, stop_message};
use super::wire;

/// Aborts the process if the thread holding it unwinds.
struct AbortOnPanic;

impl Drop for AbortOnPanic {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("hrc-guard: the output thread panicked; aborting so every output falls to STOP");
            std::process::abort();
        }
    }
}

/// The outputs and the supervisor's deadlines.
#[derive(Debug)]
pub struct Outputs {
    /// GPIO, if configured.
    pub gpio: Option<GpioOutput>,
    /// CAN, if configured.
    pub can: Option<CanOutput>,
    /// CAN cycle, ns.
    pub cycle_ns: u64,
    /// Loop tick, ns.
    pub tick_ns: u64,
    /// Pipeline deadline, ns.
    pub pipeline_deadline_ns: u64,
    /// Capture-thread deadline, ns.
    pub capture_deadline_ns: u64,
}

fn same(a: &SafetyMessage, b: &SafetyMessage) -> bool {
    SafetyMessage { counter: 0, ..*a } == SafetyMessage { counter: 0, ..*b }
}

impl Outputs {
    /// What the supervisor sees wrong now, if anything.
    fn supervise(&self, shared: &Shared, now: u64) -> Option<(Reason, String)> {
        if shared.pipeline_dead.load(Relaxed) {
            return Some((Reason::StageFault, "pipeline thread died".into()));
        }
        let age = now.saturating_sub(shared.pipeline_heartbeat_ns.load(Relaxed));
        if age > self.pipeline_deadline_ns {
            return Some((Reason::StageFault, format!("pipeline missed its deadline ({} ms)", age / 1_000_000)));
        }
        for cam in &shared.cameras {
            if cam.dead.load(Relaxed) {
                return Some((Reason::StageFault, format!("capture thread of {} died", cam.name)));
            }
            let age = now.saturating_sub(cam.heartbeat_ns.load(Relaxed));
            if age > self.capture_deadline_ns {
                return Some((
                    Reason::StageFault,
                    format!("capture thread of {} missed its deadline ({} ms)", cam.name, age / 1_000_000),
                ));
            }
        }
        None
    }

    /// Runs until shutdown; the last thing it does is drive STOP.
    pub fn run(mut self, shared: Arc<Shared>, notifier: Notifier) {
        let _abort = AbortOnPanic;
        super::realtime::raise("outputs", 60);
        let mut last_sent: Option<SafetyMessage> = None;
        let mut next_can_ns = 0;
        let mut output_fault: Option<String> = None;
        let mut supervisor_fault = false;
        let mut ready = false;
        let mut last_wd_ns = 0;
        let mut last_wd_sets = 0;
        let wd_ns = notifier.watchdog_interval().map(|d| d.as_nanos() as u64);
        loop {
            let now = kernel_monotonic_ns();
            let shutdown = shared.shutdown.load(Relaxed);
            let mut msg = shared.decision.load();
            let sup = self.supervise(&shared, now);
            if let Some((reason, why)) = &sup {
                if !supervisor_fault {
                    tracing::error!("supervisor: {why}: STOP on every output");
                    shared.supervisor_faults.fetch_add(1, Relaxed);
                }
                msg = stop_message(*reason);
            }
            supervisor_fault = sup.is_some();
            if output_fault.is_some() {
                msg = stop_message(Reason::OutputFault);
            }
            if shutdown {
                msg = stop_message(Reason::Shutdown);
            }
            if let Some(g) = &mut self.gpio
                && let Err(e) = g.drive(wire::output_state(msg.state), now)
            {
                shared.output_errors.fetch_add(1, Relaxed);
                if output_fault.is_none() {
                    tracing::error!("{e}: output fault, STOP on every output");
                    output_fault = Some(e.to_string());
                }
            }
            let changed = last_sent.is_none_or(|l| !same(&l, &msg));
            if let Some(c) = &mut self.can
                && (changed || now >= next_can_ns)
            {
                if let Err(e) = c.send(msg) {
                    shared.output_errors.fetch_add(1, Relaxed);
                    if output_fault.is_none() {
                        tracing::error!("{e}: output fault, STOP on every output");
                        output_fault = Some(e.to_string());
                    }
                }
                next_can_ns = now + self.cycle_ns;
            }
            if changed {
                let frame_ns = shared.decision_frame_ns.load(Relaxed);
                if frame_ns > 0 {
                    shared.last_change_latency_us.store(now.saturating_sub(frame_ns) / 1000, Relaxed);
                }
                shared.output_changes.fetch_add(1, Relaxed);
                shared.output.store(&msg);
                tracing::info!(state = ?msg.state, reason = msg.reason.name(), "outputs");
                notifier.send(&format!("STATUS={:?} ({})", msg.state, msg.reason.name()));
                last_sent = Some(msg);
            }
            if shutdown {
                notifier.send("STOPPING=1");
                return;
            }
            let cameras_deliver = shared.cameras.iter().all(|c| c.connected.load(Relaxed));
            if !ready && cameras_deliver {
                ready = true;
                notifier.send("READY=1");
                tracing::info!("ready: every camera delivers, outputs driven");
            }
            if let Some(wd) = wd_ns
                && now.saturating_sub(last_wd_ns) >= wd
            {
                // WATCHDOG=1 only while frame sets keep flowing and no supervisor fault stands.
                let sets = shared.sets.load(Relaxed);
                if sets > last_wd_sets && sup.is_none() {
                    notifier.send("WATCHDOG=1");
                    last_wd_ns = now;
                }
                last_wd_sets = sets;
            }
            let spent = kernel_monotonic_ns().saturating_sub(now);
            std::thread::sleep(Duration::from_nanos(self.tick_ns.saturating_sub(spent)));
        }
    }
}
