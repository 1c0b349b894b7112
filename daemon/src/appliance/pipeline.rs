//! The pipeline thread: frame events -> frame sets -> 2D stage -> fusion -> safety engine ->
//! published decision. It decides on every new set and, when no set comes, at least once a frame
//! period with the health it sees (so a dead camera reaches the engine as `camera_stale`). After
//! start-up it allocates nothing.

use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use hal::clock::kernel_monotonic_ns;

use crate::fusion::{Fusion, ParticleFilter};
use crate::safety::{
    ActivityEstimate, CameraHealth, DecisionInput, Engine, MAX_CAMERAS, PersonInput, RobotState, StageHealth,
};
use crate::skeleton::{EMPTY_POSE2D, Pose2D, Pose3D};

use super::capture::FrameEvent;
use super::frameset::Assembler;
use super::shared::{DeathFlag, Shared};
use super::stage::Pose2dStage;
use super::wire;

/// What the pipeline needs.
pub struct Pipeline {
    /// Shared state.
    pub shared: Arc<Shared>,
    /// Frame events from the capture threads.
    pub rx: Receiver<FrameEvent>,
    /// The 2D stage.
    pub stage: Box<dyn Pose2dStage>,
    /// Fusion and, per appliance camera, its rig index (absent without a calibration).
    pub fusion: Option<(ParticleFilter, [usize; MAX_CAMERAS])>,
    /// The safety engine.
    pub engine: Engine,
    /// Capture rate, Hz.
    pub fps: u32,
    /// Frame-set tolerance, ns.
    pub tolerance_ns: u64,
    /// Identical frames in a row that flag a camera frozen.
    pub frozen_after_frames: u32,
    /// 2D stage budget, µs.
    pub pose2d_budget_us: u64,
    /// Fusion budget, µs.
    pub fusion_budget_us: u64,
}

impl std::fmt::Debug for Pipeline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pipeline").field("stage", &self.stage.name()).field("fps", &self.fps).finish()
    }
}

fn us(t: Instant) -> u64 {
    t.elapsed().as_micros() as u64
}

impl Pipeline {
    /// Runs until shutdown or until every capture thread is gone.
    pub fn run(mut self) {
        let shared = Arc::clone(&self.shared);
        let _dead = DeathFlag(&shared.pipeline_dead);
        let n = shared.cameras.len();
        let period = Duration::from_nanos(1_000_000_000 / u64::from(self.fps));
        let mut assembler = Assembler::new(n, self.tolerance_ns);
        let mut poses: [Pose2D; MAX_CAMERAS] = [EMPTY_POSE2D; MAX_CAMERAS];
        let mut person = PersonInput { id: 0, pose: Pose3D::empty(0), activity: ActivityEstimate::UNKNOWN };
        let mut have_person = false;
        let (mut pose2d_over, mut fusion_over) = (false, false);
        let mut latency_ms = 0.0;
        let mut last_decision = Instant::now();
        let mut last_state = crate::safety::State::Stop;
        let mut last_cause: Option<&'static str> = None;
        let stale_ns = (self.engine.config().faults.camera_stale_ms * 1e6) as u64;
        while !shared.shutdown.load(Relaxed) {
            match self.rx.recv_timeout(period) {
                Ok((c, m)) => assembler.push(c, m),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
            while let Ok((c, m)) = self.rx.try_recv() {
                assembler.push(c, m);
            }
            for (c, cam) in shared.cameras.iter().enumerate() {
                if !cam.connected.load(Relaxed) {
                    assembler.clear(c);
                }
            }
            let mut new_set = false;
            if let Some(set) = assembler.assemble(1) {
                new_set = true;
                let t0 = Instant::now();
                self.stage.detect(&set, &shared, &mut poses);
                let pose2d_us = us(t0);
                let t1 = Instant::now();
                if let Some((pf, rig_idx)) = &mut self.fusion {
                    // Oldest first: the filter cannot go back in time.
                    let mut order: [usize; MAX_CAMERAS] = std::array::from_fn(|i| i);
                    order[..n].sort_unstable_by_key(|&c| set.members[c].map_or(u64::MAX, |m| m.timestamp_ns));
                    for &c in &order[..n] {
                        if let Some(m) = set.members[c] {
                            pf.update(rig_idx[c], m.timestamp_ns, &poses[c]);
                        }
                    }
                    person.pose = pf.estimate();
                    have_person = person.pose.joints.iter().any(Option::is_some);
                }
                let fusion_us = us(t1);
                pose2d_over = pose2d_us > self.pose2d_budget_us;
                fusion_over = fusion_us > self.fusion_budget_us;
                shared.pose2d_us.store(pose2d_us, Relaxed);
                shared.fusion_us.store(fusion_us, Relaxed);
                shared.last_skew_us.store(set.skew_ns / 1000, Relaxed);
                shared.sets.fetch_add(1, Relaxed);
                shared.decision_frame_ns.store(set.reference_ns, Relaxed);
                latency_ms = kernel_monotonic_ns().saturating_sub(set.reference_ns) as f64 * 1e-6;
            }
            if !new_set && last_decision.elapsed() < period {
                shared.pipeline_heartbeat_ns.store(kernel_monotonic_ns(), Relaxed);
                continue;
            }
            let now = kernel_monotonic_ns();
            let mut health = StageHealth {
                cameras: [CameraHealth::default(); MAX_CAMERAS],
                num_cameras: n,
                pose2d_overrun: pose2d_over,
                fusion_overrun: fusion_over,
                activity_overrun: false,
                model_present: self.stage.present(),
                calibration_present: self.fusion.is_some(),
                clock_monotonic: true,
                pipeline_latency_ms: latency_ms,
            };
            for (h, cam) in health.cameras.iter_mut().zip(&shared.cameras) {
                let last = cam.last_frame_ns.load(Relaxed);
                h.last_frame_ns = last;
                h.frozen = cam.frozen_frames.load(Relaxed) >= self.frozen_after_frames;
                h.usable = cam.connected.load(Relaxed) && now.saturating_sub(last) <= stale_ns;
            }
            let t2 = Instant::now();
            let persons = if have_person { std::slice::from_ref(&person) } else { &[] };
            let input = DecisionInput {
                timestamp_ns: now,
                persons,
                health: &health,
                robot: RobotState::default(),
                manual_reset: false,
            };
            let d = self.engine.decide(&input);
            shared.engine_us.store(us(t2), Relaxed);
            if d.state != last_state || d.cause.map(|c| c.kind()) != last_cause {
                // Transitions only (rare): the text allocates, the steady state does not.
                let why = d.cause.map(|c| c.describe(self.engine.config())).unwrap_or_default();
                tracing::info!(state = d.state.name(), "decision: {why}");
                last_state = d.state;
                last_cause = d.cause.map(|c| c.kind());
            }
            shared.decision.store(&wire::message(&d, None));
            if !new_set {
                // No set: the decision reflects the cameras' state now.
                shared.decision_frame_ns.store(now, Relaxed);
            }
            last_decision = Instant::now();
            shared.pipeline_heartbeat_ns.store(kernel_monotonic_ns(), Relaxed);
        }
    }
}
