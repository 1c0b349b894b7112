//! The pipeline thread: frame events -> frame sets -> 2D stage (every person per camera) ->
//! tracker (cross-view association, one particle filter and one activity window per person) ->
//! safety engine (the most restrictive over all persons, plus the tracker's doubts: a person it
//! cannot account for near the robot stops it) -> published decision. After the decision, the 2D
//! stage is told which of each camera's persons fed a track the engine could put in WARN or STOP
//! before their next landmark run (or fed no track), so that its cap on landmark runs never makes
//! that person wait. It decides on every new set
//! and, when no set comes, at least once a frame period with the health it sees (so a dead camera
//! reaches the engine as `camera_stale`). After start-up it allocates nothing.

use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use hal::can::WireState;
use hal::clock::kernel_monotonic_ns;

use crate::safety::{
    CameraHealth, Cause, Decision, DecisionInput, Engine, Fault, MAX_CAMERAS, PersonInput, RobotState, StageHealth,
};
use crate::tracking::{
    CameraPersons, MAX_PERSONS_PER_CAMERA, MAX_TRACKS, Tracker, doubt_fault, is_urgent, urgency_band_m, urgent_persons,
};

use super::capture::FrameEvent;
use super::frameset::Assembler;
use super::incident::IncidentRecorder;
use super::person::PersonState;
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
    /// The tracker (fusion per person) and, per appliance camera, its rig index (absent without
    /// a calibration). Boxed: a pool of filters and activity windows is a few hundred KiB.
    pub tracker: Option<(Box<Tracker<PersonState>>, [usize; MAX_CAMERAS])>,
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

/// Doubts the tracker has away from the robot are logged at most this often.
pub const DOUBT_LOG_EVERY: Duration = Duration::from_secs(10);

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
    /// Per appliance camera: the 2D stage's persons.
    poses: [CameraPersons; MAX_CAMERAS],
    /// Per rig camera: what the tracker is given.
    rig_frame: Vec<CameraPersons>,
    /// Per appliance camera: which of its persons fed a track near the robot (the 2D stage's hint).
    urgent: [bool; MAX_PERSONS_PER_CAMERA],
    /// Per track of the tracker's pool: whether it is urgent ([`is_urgent`]).
    urgent_track: [bool; MAX_TRACKS],
    /// [`urgency_band_m`] for the stage's schedule, m.
    urgency_band_m: f64,
    persons: heapless::Vec<PersonInput, MAX_TRACKS>,
    doubt: Option<Fault>,
    doubt_logged: Option<Instant>,
    pose2d_over: bool,
    fusion_over: bool,
    /// The pipeline's part of the reaction time for the next decision, ms: see [`Running::step`].
    latency_ms: f64,
    /// Capture time of the last set decided on (the previous one, while deciding on a new one).
    last_set_ns: Option<u64>,
    last_decision: Instant,
    decision: Option<Decision>,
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
        let rig_cameras = self.tracker.as_ref().map_or(0, |(t, _)| t.rig_cameras());
        // A set that takes longer than both budgets is an overrun (a STOP), so a person's views
        // are at most this stale: the sets the stage may make them wait, and the next one.
        let set_s = (self.pose2d_budget_us + self.fusion_budget_us) as f64 * 1e-6;
        let stale_s = (self.stage.max_wait_frames() + 1) as f64 * set_s;
        let urgency_band_m = urgency_band_m(self.engine.config(), stale_s);
        tracing::info!(
            urgency_band_m,
            stale_ms = stale_s * 1e3,
            "pipeline: a tracked person within this of a WARN or STOP condition is looked at on every frame"
        );
        Running {
            n,
            period: Duration::from_nanos(1_000_000_000 / u64::from(self.fps)),
            assembler: Assembler::new(n, self.tolerance_ns),
            poses: std::array::from_fn(|_| CameraPersons::empty(0)),
            rig_frame: vec![CameraPersons::empty(0); rig_cameras],
            urgent: [false; MAX_PERSONS_PER_CAMERA],
            urgent_track: [false; MAX_TRACKS],
            urgency_band_m,
            persons: heapless::Vec::new(),
            doubt: None,
            doubt_logged: None,
            pose2d_over: false,
            fusion_over: false,
            latency_ms: 0.0,
            last_set_ns: None,
            last_decision: Instant::now(),
            decision: None,
            stale_ns,
            p: self,
        }
    }
}

impl Running {
    /// The tracker, if a calibration was given (its tracks: who is where).
    pub fn tracker(&self) -> Option<&Tracker<PersonState>> {
        self.p.tracker.as_ref().map(|(t, _)| &**t)
    }

    /// The engine's last decision (its cause names the person).
    pub fn decision(&self) -> Option<&Decision> {
        self.decision.as_ref()
    }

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
            if let Some((tracker, rig_idx)) = &mut self.p.tracker {
                // Rig cameras not in this set still get an entry at the set's time (nobody seen),
                // so their filters neither go back in time nor keep a stale view.
                for f in self.rig_frame.iter_mut() {
                    f.reset(set.reference_ns);
                }
                for (c, &r) in rig_idx.iter().enumerate().take(n) {
                    if set.members[c].is_some() {
                        self.rig_frame[r].clone_from(&self.poses[c]);
                    }
                }
                let report = tracker.update(&self.rig_frame);
                self.doubt = doubt_fault(self.p.engine.config(), report);
                shared.doubts.store(report.doubts.len() as u64, Relaxed);
                // Doubts away from the robot do not stop it, but are logged (at most every
                // DOUBT_LOG_EVERY: the text allocates, and a bystander can flicker every frame).
                if self.doubt.is_none()
                    && let Some(d) = report.doubts.first()
                    && self.doubt_logged.is_none_or(|t| t.elapsed() >= DOUBT_LOG_EVERY)
                {
                    tracing::info!(
                        doubts = report.doubts.len(),
                        first = ?d.kind,
                        "tracker: a person it cannot account for, away from the robot (no stop)"
                    );
                    self.doubt_logged = Some(Instant::now());
                }
                tracker.persons(&mut self.persons);
                shared.persons.store(self.persons.len() as u64, Relaxed);
            }
            let fusion_us = us(t1);
            self.pose2d_over = pose2d_us > self.p.pose2d_budget_us;
            self.fusion_over = fusion_us > self.p.fusion_budget_us;
            shared.pose2d_us.store(pose2d_us, Relaxed);
            shared.fusion_us.store(fusion_us, Relaxed);
            shared.last_skew_us.store(set.skew_ns / 1000, Relaxed);
            shared.sets.fetch_add(1, Relaxed);
            shared.decision_frame_ns.store(set.reference_ns, Relaxed);
            // The reaction time T_r holds the pipeline's part as the time from the capture of the
            // previous set to this decision, not from this set's: something that happens just
            // after one set's exposure is first seen in the next set (the sampling period, here
            // the stage's pace or the frame period, whichever is longer), then decided on. The
            // first set counts one frame period before it.
            let previous_ns = self
                .last_set_ns
                .filter(|&t| t < set.reference_ns)
                .unwrap_or(set.reference_ns.saturating_sub(self.period.as_nanos() as u64));
            self.last_set_ns = Some(set.reference_ns);
            self.latency_ms = kernel_monotonic_ns().saturating_sub(previous_ns) as f64 * 1e-6;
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
            calibration_present: self.p.tracker.is_some(),
            clock_monotonic: true,
            // Without a new set the newest data only gets older.
            pipeline_latency_ms: self
                .latency_ms
                .max(self.last_set_ns.map_or(0.0, |t| now.saturating_sub(t) as f64 * 1e-6)),
        };
        for (h, cam) in health.cameras.iter_mut().zip(&shared.cameras) {
            let last = cam.last_frame_ns.load(Relaxed);
            h.last_frame_ns = last;
            h.frozen = cam.frozen_frames.load(Relaxed) >= self.p.frozen_after_frames;
            h.usable = cam.connected.load(Relaxed) && now.saturating_sub(last) <= self.stale_ns;
        }
        let t2 = Instant::now();
        let input = DecisionInput {
            timestamp_ns: now,
            persons: &self.persons,
            health: &health,
            robot: RobotState::default(),
            manual_reset: false,
        };
        let d = self.p.engine.decide_with(&input, self.doubt);
        // With the engine's speeds of this set: persons it could put in WARN or STOP before their
        // next landmark run, or not yet accounted for, are looked at on every frame, whatever
        // the 2D stage's cap.
        if let (Some(set), Some((tracker, rig_idx))) = (&set, &self.p.tracker) {
            let cfg = self.p.engine.config();
            for (u, t) in self.urgent_track.iter_mut().zip(tracker.tracks()) {
                *u = t.is_live()
                    && self.persons.iter().find(|p| p.id == t.id()).is_none_or(|p| {
                        let latency_ms = input.health.pipeline_latency_ms;
                        let near = self.p.engine.proximity(p, latency_ms, input.robot.speed_mps);
                        is_urgent(cfg, &near, self.urgency_band_m)
                    });
            }
            for (c, &r) in rig_idx.iter().enumerate().take(n) {
                if set.members[c].is_some() {
                    let k = self.poses[c].persons.len().min(MAX_PERSONS_PER_CAMERA);
                    urgent_persons(tracker.tracks(), &self.urgent_track, r, &mut self.urgent[..k]);
                    self.p.stage.set_urgent(c, &self.urgent[..k]);
                }
            }
        }
        // Before the first decision the box is in STOP with no cause.
        let (was_state, was_cause) =
            self.decision.map_or((crate::safety::State::Stop, None), |p| (p.state, p.cause.map(|c| c.kind())));
        self.decision = Some(d);
        shared.engine_us.store(us(t2), Relaxed);
        if d.state != was_state || d.cause.map(|c| c.kind()) != was_cause {
            // Transitions only (rare): the text allocates, the steady state does not.
            let why = d.cause.map(|c| c.describe(self.p.engine.config())).unwrap_or_default();
            tracing::info!(state = d.state.name(), "decision: {why}");
        }
        // The activity on the bus is that of the person the cause names, if any.
        let named = match d.cause {
            Some(
                Cause::Separation { person_id, .. } | Cause::Zone { person_id, .. } | Cause::Rule { person_id, .. },
            ) => self.persons.iter().find(|p| p.id == person_id).map(|p| p.activity.class),
            _ => None,
        };
        let msg = wire::message(&d, named);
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
