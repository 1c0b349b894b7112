//! The decision: one function from a frame's inputs to RUN / WARN / STOP with its reason. It reads
//! top to bottom as: faults, then the separation/zone/rule assessment, then hysteresis and the
//! restart interlock. It allocates nothing: the state is fixed-size and every loop runs over the
//! caller's slices and the config.

use crate::skeleton::{Joint, NUM_JOINTS};

use super::config::{REACH_ZONE, SafetyConfig};
use super::decision::{Cause, Decision, State};
use super::faults::{Fault, FaultMonitor};
use super::inputs::{DecisionInput, PersonInput};
use super::interlock::{Interlock, Level};
use super::rules;
use super::separation::{SpContext, SpTerms, SpeedTracker, protective_distance, z_d};
use super::zones::ZoneKind;

/// The safety engine: the validated config and the little state that decisions carry over
/// (speed history, fault timers, interlock). Create it once at start-up.
#[derive(Debug, Clone)]
pub struct Engine {
    cfg: SafetyConfig,
    monitor: FaultMonitor,
    speeds: SpeedTracker,
    interlock: Interlock,
    reset_was_high: bool,
}

impl Engine {
    /// A new engine, in STOP (cause `PowerUp`) until the interlock releases it.
    pub fn new(cfg: SafetyConfig) -> Engine {
        Engine {
            cfg,
            monitor: FaultMonitor::default(),
            speeds: SpeedTracker::default(),
            interlock: Interlock::default(),
            reset_was_high: true, // a reset line already high at start is not a press
        }
    }

    /// The config it runs on.
    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }

    /// How near `person` is to making the engine act, with the speeds of the last decision and
    /// the measured pipeline latency and robot speed as [`DecisionInput`] gives them. The same
    /// assessment as a decision's, for one person; allocates nothing.
    pub fn proximity(&self, person: &PersonInput, pipeline_latency_ms: f64, robot_speed_mps: Option<f64>) -> Proximity {
        let ctx = SpContext::new(&self.cfg.separation, &self.cfg.robot, pipeline_latency_ms, robot_speed_mps);
        let mut a = Assessment::empty();
        let (reach_m, confidence) = assess_person(&self.cfg, &self.speeds, &ctx, person, &mut a);
        Proximity { margin_m: a.engage_margin_m(&self.cfg), reach_m, confidence }
    }

    /// Decides one frame.
    pub fn decide(&mut self, input: &DecisionInput<'_>) -> Decision {
        self.decide_with(input, None)
    }

    /// Decides one frame with a fault found upstream of the engine (the multi-person tracker's
    /// [`crate::tracking::doubt_fault`]), which stops like the engine's own faults and ranks after them.
    pub fn decide_with(&mut self, input: &DecisionInput<'_>, upstream: Option<Fault>) -> Decision {
        let now = input.timestamp_ns;
        let reset_edge = input.manual_reset && !self.reset_was_high;
        self.reset_was_high = input.manual_reset;
        let fault = self.monitor.check(&self.cfg, input).or(upstream);
        self.speeds.update(now, self.cfg.separation.speed_window_ms, input.persons);
        let a = assess(&self.cfg, &self.speeds, input);
        let (engage, release) = match fault.or(a.low_confidence) {
            Some(f) => (Level::Stop(Cause::Fault(f)), Level::Stop(Cause::Fault(f))),
            None => (a.level(&self.cfg, 0.0), a.level(&self.cfg, self.cfg.separation.hysteresis_m)),
        };
        let (state, cause, hold) = self.interlock.step(&self.cfg.interlock, now, engage, release, reset_edge);
        let instant = engage.state();
        Decision { timestamp_ns: now, state, cause, hold, instant, min_separation_m: a.min_separation_m, s_p: a.s_p }
    }
}

/// How near one person is to making the engine act ([`Engine::proximity`]): what the 2D stage's
/// scheduling needs to know to let a person wait for a landmark run (issue 8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    /// By how much, m, the person is short of a WARN or STOP condition: the least of their
    /// separation margin beyond the warn band, their distance to a stop or warn zone and to an
    /// activity rule's distance; at most 0 while one holds; infinite for a pose with no joint.
    pub margin_m: f64,
    /// Distance of the nearest joint to the reach envelope, m (infinite for a pose with no joint).
    pub reach_m: f64,
    /// Mean joint confidence over all joints (missing ones count 0), as
    /// `faults.min_pose_confidence` is checked.
    pub confidence: f64,
}

/// The smallest margin of one kind of condition and what produced it. The condition holds at a
/// threshold offset `h` when `margin_m <= h`.
#[derive(Debug, Clone, Copy)]
struct Worst {
    margin_m: f64,
    cause: Option<Cause>,
}

impl Worst {
    const NONE: Worst = Worst { margin_m: f64::INFINITY, cause: None };

    fn offer(&mut self, margin_m: f64, cause: Cause) {
        if margin_m < self.margin_m {
            *self = Worst { margin_m, cause: Some(cause) };
        }
    }

    fn hit(&self, offset_m: f64) -> Option<Cause> {
        self.cause.filter(|_| self.margin_m <= offset_m)
    }
}

/// One frame's people against the zones and rules.
#[derive(Debug, Clone, Copy)]
struct Assessment {
    /// Joint distance to a hazard minus its S_p.
    separation: Worst,
    /// Joint distance to a stop zone.
    stop_zone: Worst,
    /// Joint distance to a warn zone.
    warn_zone: Worst,
    /// Person distance to the reach envelope minus a stop rule's `within_m`.
    stop_rule: Worst,
    /// The same for warn rules.
    warn_rule: Worst,
    min_separation_m: f64,
    s_p: SpTerms,
    low_confidence: Option<Fault>,
}

impl Assessment {
    fn empty() -> Assessment {
        Assessment {
            separation: Worst::NONE,
            stop_zone: Worst::NONE,
            warn_zone: Worst::NONE,
            stop_rule: Worst::NONE,
            warn_rule: Worst::NONE,
            min_separation_m: f64::INFINITY,
            s_p: SpTerms::default(),
            low_confidence: None,
        }
    }

    /// The smallest offset at which [`Assessment::level`] would no longer be RUN: every
    /// condition of `level` holds at offset `h` exactly when its margin is at most `h`.
    fn engage_margin_m(&self, cfg: &SafetyConfig) -> f64 {
        (self.separation.margin_m - cfg.separation.warn_margin_m)
            .min(self.stop_zone.margin_m)
            .min(self.warn_zone.margin_m)
            .min(self.stop_rule.margin_m)
            .min(self.warn_rule.margin_m)
    }

    /// The frame's demand with every threshold widened by `offset_m`.
    fn level(&self, cfg: &SafetyConfig, offset_m: f64) -> Level {
        let stop = self.separation.hit(offset_m).or(self.stop_zone.hit(offset_m)).or(self.stop_rule.hit(offset_m));
        let warn_band = offset_m + cfg.separation.warn_margin_m;
        let warn = self.separation.hit(warn_band).or(self.warn_zone.hit(offset_m)).or(self.warn_rule.hit(offset_m));
        match (stop, warn) {
            (Some(c), _) => Level::Stop(c),
            (None, Some(c)) => Level::Warn(c),
            (None, None) => Level::Run,
        }
    }
}

fn assess(cfg: &SafetyConfig, speeds: &SpeedTracker, input: &DecisionInput<'_>) -> Assessment {
    let ctx = SpContext::new(&cfg.separation, &cfg.robot, input.health.pipeline_latency_ms, input.robot.speed_mps);
    let mut a = Assessment::empty();
    for p in input.persons {
        assess_person(cfg, speeds, &ctx, p, &mut a);
    }
    a
}

/// Adds one person's conditions to `a`; returns their distance to the reach envelope (infinite
/// without a joint) and their mean joint confidence.
fn assess_person(
    cfg: &SafetyConfig,
    speeds: &SpeedTracker,
    ctx: &SpContext,
    p: &PersonInput,
    a: &mut Assessment,
) -> (f64, f64) {
    let extra_c_m = rules::activity_margin_m(cfg, &p.activity);
    let mut reach_m = f64::INFINITY;
    let mut confidence_sum = 0.0;
    for (j, joint) in p.pose.joints.iter().enumerate().filter_map(|(j, x)| x.as_ref().map(|x| (j, x))) {
        confidence_sum += joint.confidence;
        let speed_mps = speeds.speed_mps(p.id, j);
        let (person_id, joint_id) = (p.id, Joint::ALL[j]);
        for (z, zone) in cfg.zones.iter().enumerate() {
            let (d, towards) = zone.shape.distance(joint.position_m);
            let zone_id = z as u8;
            match zone.kind {
                ZoneKind::Hazard => {
                    let sp = protective_distance(
                        &cfg.separation,
                        ctx,
                        speed_mps,
                        z_d(&cfg.separation, joint, towards),
                        extra_c_m,
                    );
                    let s_p_m = sp.total_m();
                    if d - s_p_m < a.separation.margin_m {
                        a.s_p = sp;
                    }
                    let cause = Cause::Separation { person_id, joint: joint_id, zone: zone_id, distance_m: d, s_p_m };
                    a.separation.offer(d - s_p_m, cause);
                    a.min_separation_m = a.min_separation_m.min(d);
                    if z == REACH_ZONE {
                        reach_m = reach_m.min(d);
                    }
                }
                ZoneKind::Stop => a.stop_zone.offer(d, Cause::Zone { person_id, joint: joint_id, zone: zone_id }),
                ZoneKind::Warn => a.warn_zone.offer(d, Cause::Zone { person_id, joint: joint_id, zone: zone_id }),
            }
        }
    }
    if reach_m.is_infinite() {
        return (reach_m, 0.0); // nobody: no joint at all
    }
    for (rule, state, within_m) in rules::limit_rules(cfg, &p.activity) {
        let cause = Cause::Rule { person_id: p.id, rule, activity: p.activity.class };
        let target = if state == State::Stop { &mut a.stop_rule } else { &mut a.warn_rule };
        target.offer(reach_m - within_m, cause);
    }
    let confidence = confidence_sum / NUM_JOINTS as f64;
    if a.low_confidence.is_none()
        && confidence < cfg.faults.min_pose_confidence
        && reach_m <= cfg.faults.low_confidence_within_m
    {
        a.low_confidence = Some(Fault::LowPoseConfidence { person_id: p.id, confidence });
    }
    (reach_m, confidence)
}
