//! The pipeline thread: frame events -> frame sets -> 2D stage -> fusion -> safety engine ->
//! published decision. It decides on every new set and, when no set comes, at least once a frame
//! period with the health it sees (so a dead camera reaches the engine as `camera_stale`). After
//! start-up it allocates nothing.

use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use hal::can::WireState;
use hal::clock::kernel_monotonic_ns;

use crate::fusion::{Fusion, ParticleFilter};
use crate::safety::{
    ActivityEstimate, CameraHealth, DecisionInput, Engine, MAX_CAMERAS, PersonInput, RobotState, StageHealth,
};
use crate::skeleton::{EMPTY_POSE2D, Pose2D, Pose3D};

use super::capture::FrameEvent;
use super::frameset::Assembler;
use super::incident::IncidentRecorder;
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
    /// Incident records on every STOP, if configured.
    pub incident: Option<IncidentRecorder>,
}

impl std::fmt::Debug for Pipeline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pipeline").field("stage", &self.stage.name()).field("fps", &self.fps).finish()
    }
}

fn us(t: Instant) -> u64 {
    t.elapsed().as_micros() as u64
}

/// The pipeline after start-up: every buffer it needs, made once.
#[derive(Debug)]
pub struct Running {
    p: Pipeline,
    n: usize,
    period: Duration,
    assembler: Assembler,
    poses: [Pose2D; MAX_CAMERAS],
    person: PersonInput,
    have_person: bool,
    pose2d_over: bool,
    fusion_over: bool,
    latency_ms: f64,
    last_decision: Instant,
    last_state: crate::safety::State,
    last_cause: Option<&'static str>,
    stale_ns: u64,
}

impl Pipeline {
    /// Runs until shutdown or until every capture thread is gone.
    pub fn run(self) {
        let shared = Arc::clone(&self.shared);
        let _dead = DeathFlag(&shared.pipeline_dead);
        let mut r = self.start();
        while !shared.shutdown.load(Relaxed) {
            if !r.step() {
                return;
            }
        }
    }

    /// Makes the per-cycle state (allocations happen here, not in [`Running::step`]).
    pub fn start(self) -> Running {
        let n = self.shared.cameras.len();
        let stale_ns = (self.engine.config().faults.camera_stale_ms * 1e6) as u64;
        Running {
            n,
            period: Duration::from_nanos(1_000_000_000 / u64::from(self.fps)),
            assembler: Assembler::new(n, self.tolerance_ns),
            poses: [EMPTY_POSE2D; MAX_CAMERAS],
            person: PersonInput { id: 0, pose: Pose3D::empty(0), activity: ActivityEstimate::UNKNOWN },
            have_person: false,
            pose2d_over: false,
            fusion_over: false,
            latency_ms: 0.0,
            last_decision: Instant::now(),
            last_state: crate::safety::State::Stop,
            last_cause: None,
            stale_ns,
            p: self,
        }
    }
}

impl Running {
    /// The incident recorder, if any.
    pub fn incident(&self) -> Option<&IncidentRecorder> {
        self.p.incident.as_ref()
    }

    /// One cycle: waits up to a frame period for frame events, takes all that came, and decides
    /// on a new set (or, without one, once a period). False when every capture thread is gone.
    pub fn step(&mut self) -> bool {
        let shared = &*self.p.shared;
        let n = self.n;
        match self.p.rx.recv_timeout(self.period) {
            Ok((c, m)) => self.assembler.push(c, m),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return false,
        }
        while let Ok((c, m)) = self.p.rx.try_recv() {
            self.assembler.push(c, m);
        }
        for (c, cam) in shared.cameras.iter().enumerate() {
            if !cam.connected.load(Relaxed) {
                self.assembler.clear(c);
            }
        }
        let set = self.assembler.assemble(1);
        if let Some(set) = &set {
            let t0 = Instant::now();
            self.p.stage.detect(set, shared, &mut self.poses);
            let pose2d_us = us(t0);
            let t1 = Instant::now();
            if let Some((pf, rig_idx)) = &mut self.p.fusion {
                // Oldest first: the filter cannot go back in time.
                let mut order: [usize; MAX_CAMERAS] = std::array::from_fn(|i| i);
                order[..n].sort_unstable_by_key(|&c| set.members[c].map_or(u64::MAX, |m| m.timestamp_ns));
                for &c in &order[..n] {
                    if let Some(m) = set.members[c] {
                        pf.update(rig_idx[c], m.timestamp_ns, &self.poses[c]);
                    }
                }
                self.person.pose = pf.estimate();
                self.have_person = self.person.pose.joints.iter().any(Option::is_some);
            }
            let fusion_us = us(t1);
            self.pose2d_over = pose2d_us > self.p.pose2d_budget_us;
            self.fusion_over = fusion_us > self.p.fusion_budget_us;
            shared.pose2d_us.store(pose2d_us, Relaxed);
            shared.fusion_us.store(fusion_us, Relaxed);
            shared.last_skew_us.store(set.skew_ns / 1000, Relaxed);
            shared.sets.fetch_add(1, Relaxed);
            shared.decision_frame_ns.store(set.reference_ns, Relaxed);
            self.latency_ms = kernel_monotonic_ns().saturating_sub(set.reference_ns) as f64 * 1e-6;
        }
        if set.is_none() && self.last_decision.elapsed() < self.period {
            shared.pipeline_heartbeat_ns.store(kernel_monotonic_ns(), Relaxed);
            return true;
        }
        let now = kernel_monotonic_ns();
        let mut health = StageHealth {
            cameras: [CameraHealth::default(); MAX_CAMERAS],
            num_cameras: n,
            pose2d_overrun: self.pose2d_over,
            fusion_overrun: self.fusion_over,
            activity_overrun: false,
            model_present: self.p.stage.present(),
            calibration_present: self.p.fusion.is_some(),
            clock_monotonic: true,
            pipeline_latency_ms: self.latency_ms,
        };
        for (h, cam) in health.cameras.iter_mut().zip(&shared.cameras) {
            let last = cam.last_frame_ns.load(Relaxed);
            h.last_frame_ns = last;
            h.frozen = cam.frozen_frames.load(Relaxed) >= self.p.frozen_after_frames;
            h.usable = cam.connected.load(Relaxed) && now.saturating_sub(last) <= self.stale_ns;
        }
        let t2 = Instant::now();
        let persons = if self.have_person { std::slice::from_ref(&self.person) } else { &[] };
        let input = DecisionInput {
            timestamp_ns: now,
            persons,
            health: &health,
            robot: RobotState::default(),
            manual_reset: false,
        };
        let d = self.p.engine.decide(&input);
        shared.engine_us.store(us(t2), Relaxed);
        if d.state != self.last_state || d.cause.map(|c| c.kind()) != self.last_cause {
            // Transitions only (rare): the text allocates, the steady state does not.
            let why = d.cause.map(|c| c.describe(self.p.engine.config())).unwrap_or_default();
            tracing::info!(state = d.state.name(), "decision: {why}");
            self.last_state = d.state;
            self.last_cause = d.cause.map(|c| c.kind());
        }
        let msg = wire::message(&d, None);
        shared.decision.store(&msg);
        if let Some(inc) = &mut self.p.incident {
            if let Some(set) = &set {
                inc.record(set, &self.poses, &msg, shared);
            }
            // The engine's STOP, or the supervisor's (what the outputs show).
            let out = shared.output.load();
            let seen = if out.state == WireState::Stop && msg.state != WireState::Stop { out } else { msg };
            inc.observe(&seen, now, shared);
        }
        if set.is_none() {
            // No set: the decision reflects the cameras' state now.
            shared.decision_frame_ns.store(now, Relaxed);
        }
        self.last_decision = Instant::now();
        shared.pipeline_heartbeat_ns.store(kernel_monotonic_ns(), Relaxed);
        true
    }
}
