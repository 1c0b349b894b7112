//! Properties of the safety engine over random inputs: a joint inside S_p of the hazard always
//! gives STOP, and any failed upstream stage always gives STOP. The S_p used here is a lower bound
//! computed by the test from the config's numbers alone (v_h = 1.6 m/s, Z_d at its floor), and the
//! distance is the test's own, so the property does not lean on the engine's arithmetic.

mod safety_common;

use hrc_guard::safety::{Activity, ActivityEstimate, Cause, DecisionInput, PersonInput, State};
use hrc_guard::skeleton::{Joint3D, NUM_JOINTS, Pose3D};
use proptest::prelude::*;
use safety_common::*;

/// Distance to the test robot's envelope: vertical cylinder at the origin, radius 1 m, z 0..2.5 m.
fn distance_to_envelope(p: [f64; 3]) -> f64 {
    let radial = ((p[0] * p[0] + p[1] * p[1]).sqrt() - 1.0).max(0.0);
    let vertical = (p[2] - 2.5).max(-p[2]).max(0.0);
    (radial * radial + vertical * vertical).sqrt()
}

/// S_p can be no smaller than this (test config: C 0.2, Z_d floor 0.03, Z_r 0.05, T_s 0.3 s).
fn s_p_lower_bound(latency_ms: f64, robot_speed_mps: Option<f64>) -> f64 {
    let t_r = (20.0 + 100.0 + latency_ms) / 1000.0;
    let v_r = robot_speed_mps.unwrap_or(0.5);
    1.6 * (t_r + 0.3) + v_r * (t_r + 0.3) + 0.2 + 0.03 + 0.05
}

fn joint_strategy() -> impl Strategy<Value = Option<Joint3D>> {
    let pos = (-5.0..5.0f64, -5.0..5.0f64, -0.2..3.0f64);
    let sigma = (0.001..0.3f64, 0.001..0.3f64, 0.001..0.3f64);
    proptest::option::weighted(0.8, (pos, sigma, 0.0..=1.0f64)).prop_map(|o| {
        o.map(|((x, y, z), (sx, sy, sz), confidence)| Joint3D {
            position_m: [x, y, z],
            covariance_m2: [[sx * sx, 0.0, 0.0], [0.0, sy * sy, 0.0], [0.0, 0.0, sz * sz]],
            confidence,
        })
    })
}

fn activity_strategy() -> impl Strategy<Value = ActivityEstimate> {
    (0..Activity::ALL.len(), 0.0..=1.0f64)
        .prop_map(|(i, probability)| ActivityEstimate { class: Activity::ALL[i], probability })
}

/// The ways an upstream stage can fail; `u8` picks a camera where one is involved.
#[derive(Debug, Clone, Copy)]
enum Failure {
    Pose2dOverrun,
    FusionOverrun,
    ActivityOverrun,
    ModelMissing,
    CalibrationMissing,
    ClockNotMonotonic,
    CameraStale(u8),
    CameraFrozen(u8),
    CamerasUnusable(u8),
    CameraMissing,
}

fn failure_strategy() -> impl Strategy<Value = Failure> {
    prop_oneof![
        Just(Failure::Pose2dOverrun),
        Just(Failure::FusionOverrun),
        Just(Failure::ActivityOverrun),
        Just(Failure::ModelMissing),
        Just(Failure::CalibrationMissing),
        Just(Failure::ClockNotMonotonic),
        (0..4u8).prop_map(Failure::CameraStale),
        (0..4u8).prop_map(Failure::CameraFrozen),
        (3..=4u8).prop_map(Failure::CamerasUnusable),
        Just(Failure::CameraMissing),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn a_joint_inside_s_p_is_always_stop(
        joints in proptest::array::uniform15(joint_strategy()),
        activity in activity_strategy(),
        latency_ms in 0.0..150.0f64,
        robot_speed in proptest::option::of(0.0..2.0f64),
    ) {
        let mut rig = Rig::start(config(""));
        rig.health.pipeline_latency_ms = latency_ms;
        rig.robot.speed_mps = robot_speed;
        let pose = Pose3D { timestamp_ns: rig.t_ns + FRAME_NS, joints };
        let d = rig.step(&[PersonInput { id: 1, pose, activity }]);
        let bound = s_p_lower_bound(latency_ms, robot_speed);
        let nearest = joints.iter().flatten().map(|j| distance_to_envelope(j.position_m)).fold(f64::INFINITY, f64::min);
        if nearest <= bound {
            prop_assert_eq!(d.state, State::Stop, "nearest {} <= S_p bound {}: {:?}", nearest, bound, d);
        }
        // And the reported S_p never undercuts the bound.
        if joints.iter().any(Option::is_some) && !matches!(d.cause, Some(Cause::Fault(_))) {
            prop_assert!(d.s_p.total_m() >= bound - 1e-9, "{:?}", d.s_p);
        }
    }

    #[test]
    fn any_failed_stage_is_stop(
        failure in failure_strategy(),
        x in 1.5..10.0f64,
        activity in activity_strategy(),
    ) {
        let mut rig = Rig::start(config(""));
        // The frozen flag becomes a fault after 500 ms; every other failure at once.
        let frames = if matches!(failure, Failure::CameraFrozen(_)) { 1 + 500_000_000u64.div_ceil(FRAME_NS) } else { 3 };
        let stale_since = rig.t_ns;
        for k in 0..frames {
            rig.t_ns += FRAME_NS;
            let h = &mut rig.health;
            for c in h.cameras.iter_mut().take(4) {
                c.last_frame_ns = rig.t_ns;
            }
            match failure {
                Failure::Pose2dOverrun => h.pose2d_overrun = true,
                Failure::FusionOverrun => h.fusion_overrun = true,
                Failure::ActivityOverrun => h.activity_overrun = true,
                Failure::ModelMissing => h.model_present = false,
                Failure::CalibrationMissing => h.calibration_present = false,
                Failure::ClockNotMonotonic => h.clock_monotonic = false,
                Failure::CameraStale(i) => h.cameras[usize::from(i)].last_frame_ns = stale_since - 200_000_001,
                Failure::CameraFrozen(i) => h.cameras[usize::from(i)].frozen = true,
                Failure::CamerasUnusable(n) => h.cameras.iter_mut().take(usize::from(n)).for_each(|c| c.usable = false),
                Failure::CameraMissing => h.num_cameras = 3,
            }
            let person = PersonInput { id: 1, pose: person_at(rig.t_ns, x, 0.01), activity };
            let input = DecisionInput { timestamp_ns: rig.t_ns, persons: &[person], health: &rig.health, robot: rig.robot, manual_reset: false };
            let d = rig.engine.decide(&input);
            if k + 1 == frames || !matches!(failure, Failure::CameraFrozen(_)) {
                prop_assert_eq!(d.state, State::Stop, "{:?}: {:?}", failure, d);
                prop_assert!(matches!(d.cause, Some(Cause::Fault(_))), "{:?}: {:?}", failure, d);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Arbitrary timestamp sequences (steps back, stalls, bursts) with cameras freezing and
    /// thawing never panic, and every step back in time is a STOP for a clock jump.
    #[test]
    fn timestamps_going_back_are_stop_and_never_panic(
        steps in proptest::collection::vec((-100_000_000i64..300_000_000, any::<bool>()), 1..60),
    ) {
        let mut rig = Rig::start(config(""));
        let mut t = rig.t_ns;
        for (dt, frozen) in steps {
            let back = dt < 0;
            t = t.saturating_add_signed(dt);
            rig.health.cameras[0].frozen = frozen;
            let d = rig.step_at(t, &[]);
            if back {
                prop_assert_eq!(d.cause, Some(Cause::Fault(hrc_guard::safety::Fault::ClockJump)));
            }
        }
    }
}

/// Zones and rules besides the hazard, so that every kind of margin takes part.
const ZONES_AND_RULES: &str = r#"
[[zones]]
name = "rack"
kind = "stop"
shape = "box"
min_m = [3.0, 2.0, 0.0]
max_m = [4.0, 3.0, 2.0]
[[zones]]
name = "aisle"
kind = "warn"
shape = "box"
min_m = [-4.0, -4.0, 0.0]
max_m = [-3.0, 4.0, 2.0]
[[rules]]
activity = "working_overhead"
action = "stop"
within_m = 2.0
[[rules]]
activity = "walking"
action = "warn"
within_m = 2.5
[[rules]]
activity = "lifting"
action = "margin"
extra_c_m = 0.5
"#;

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// The margin the 2D stage's schedule reads (issue 8) is the engine's own assessment: a person
    /// alone is short of every WARN and STOP condition (the instant demand is RUN) exactly when
    /// their proximity margin is positive, and a RUN holds at an offset below the margin.
    #[test]
    fn the_proximity_margin_is_positive_exactly_when_a_person_alone_demands_run(
        joints in proptest::array::uniform15(joint_strategy()),
        activity in activity_strategy(),
        latency_ms in 0.0..150.0f64,
        robot_speed in proptest::option::of(0.0..2.0f64),
    ) {
        let mut rig = Rig::start(config(ZONES_AND_RULES));
        rig.health.pipeline_latency_ms = latency_ms;
        rig.robot.speed_mps = robot_speed;
        let pose = Pose3D { timestamp_ns: rig.t_ns + FRAME_NS, joints };
        let person = PersonInput { id: 1, pose, activity };
        let d = rig.step(&[person]);
        let near = rig.engine.proximity(&person, latency_ms, robot_speed);
        let nearest = joints.iter().flatten().map(|j| distance_to_envelope(j.position_m)).fold(f64::INFINITY, f64::min);
        prop_assert!((near.reach_m - nearest).abs() < 1e-6 || near.reach_m == nearest, "{:?} vs {}", near, nearest);
        if !matches!(d.cause, Some(Cause::Fault(_))) {
            prop_assert_eq!(d.instant == State::Run, near.margin_m > 0.0, "{:?} {:?}", near, d);
        }
    }
}

#[test]
fn the_bound_is_tight_enough_to_matter() {
    // Guard against a vacuous property: a standing person just inside the bound is a STOP, just
    // outside S_p + warn margin + hysteresis is not.
    let bound = s_p_lower_bound(LATENCY_MS, None);
    assert!((bound - SP_REST_M).abs() < 1e-9);
    let mut rig = Rig::start(config(""));
    let inside = rig.person(1, x_for_separation(bound - 0.01), 0.01, ActivityEstimate::UNKNOWN);
    assert_eq!(rig.step(&[inside]).state, State::Stop);
    let mut rig = Rig::start(config(""));
    let outside = rig.person(2, x_for_separation(bound + 0.7), 0.01, ActivityEstimate::UNKNOWN);
    assert_eq!(rig.step(&[outside]).state, State::Run);
    assert_eq!(NUM_JOINTS, 15);
}
