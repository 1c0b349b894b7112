//! Table-driven scenarios of the safety engine: approach at walking and running speed, standing at
//! a boundary (no chatter), uncertainty growing as cameras drop, each activity rule, robot speed
//! and latency in S_p, several people.

mod safety_common;

use hrc_guard::safety::{Activity, ActivityEstimate, Cause, Decision, Hold, State};
use safety_common::*;

fn est(class: Activity, probability: f64) -> ActivityEstimate {
    ActivityEstimate { class, probability }
}

/// Walks a person from `from_x` towards the robot at `speed_mps` until `to_x`; returns every
/// decision with the person's nearest-joint separation computed by the test.
fn approach(rig: &mut Rig, from_x: f64, to_x: f64, speed_mps: f64) -> Vec<(f64, Decision)> {
    let mut out = Vec::new();
    let mut x = from_x;
    while x > to_x {
        let p = rig.person(1, x, 0.01, ActivityEstimate::UNKNOWN);
        out.push((x - 1.1, rig.step(&[p])));
        x -= speed_mps * FRAME_NS as f64 * 1e-9;
    }
    out
}

fn transitions(ds: &[(f64, Decision)]) -> Vec<(State, f64)> {
    let mut last = State::Run;
    let mut out = Vec::new();
    for (d_m, dec) in ds {
        if dec.state != last {
            out.push((dec.state, *d_m));
            last = dec.state;
        }
    }
    out
}

#[test]
fn approach_walking_and_running() {
    // (name, speed m/s, v_h the engine must use, the S_p it must stop at)
    let running_sp = 3.0 * 0.47 + 0.5 * 0.17 + 0.5 * 0.3 + 0.2 + 0.03 + 0.05;
    let cases = [("walking", 1.4, 1.6, SP_REST_M), ("running", 3.0, 3.0, running_sp)];
    for (name, speed, v_h, sp) in cases {
        let mut rig = Rig::start(config(""));
        let ds = approach(&mut rig, 5.0, 1.2, speed);
        let tr = transitions(&ds);
        assert_eq!(tr.iter().map(|t| t.0).collect::<Vec<_>>(), [State::Warn, State::Stop], "{name}: {tr:?}");
        let step_m = speed * FRAME_NS as f64 * 1e-9;
        // WARN within S_p + 0.5 m and no later than one frame's travel after crossing it.
        assert!(tr[0].1 <= sp + 0.5 + 1e-9 && tr[0].1 > sp + 0.5 - step_m - 1e-9, "{name}: warn at {tr:?}");
        assert!(tr[1].1 <= sp + 1e-9 && tr[1].1 > sp - step_m - 1e-9, "{name}: stop at {tr:?}, S_p {sp}");
        // Every frame inside S_p is a STOP, with the cause naming the person, the nose and the envelope.
        for (d_m, dec) in ds.iter().filter(|(d, _)| *d <= sp) {
            assert_eq!(dec.state, State::Stop, "{name} at {d_m}");
            assert!((dec.s_p.v_h_mps - v_h).abs() < 0.15, "{name}: v_h {}", dec.s_p.v_h_mps);
            assert!(matches!(dec.cause, Some(Cause::Separation { person_id: 1, zone: 0, .. })), "{:?}", dec.cause);
            assert!((dec.min_separation_m - d_m).abs() < 1e-6);
        }
    }
}

/// Deterministic jitter in [-a, a] (a linear congruential sequence; no rand dependency needed).
fn jitter(seed: &mut u64, a: f64) -> f64 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * a
}

#[test]
fn standing_at_a_boundary_does_not_chatter() {
    // (boundary name, separation the person jitters around, the state it must settle in,
    //  hysteresis config, maximum number of transitions over 10 s)
    let no_hysteresis = "[separation]\nhysteresis_m = 0.0\n[interlock]\nwarn_hold_ms = 0\nclear_time_ms = 100";
    let cases = [
        ("warn boundary", SP_REST_M + 0.5, State::Warn, "", 1),
        ("stop boundary", SP_REST_M, State::Stop, "", 2),
        // The contrast: without hysteresis and hold times the same jitter does chatter.
        ("warn boundary, no hysteresis", SP_REST_M + 0.5, State::Warn, no_hysteresis, usize::MAX),
    ];
    for (name, d_m, settles, extra, max_transitions) in cases {
        let mut rig = Rig::start(config(extra));
        let mut seed = 7;
        let mut states = Vec::new();
        for _ in 0..300 {
            let x = x_for_separation(d_m + jitter(&mut seed, 0.03));
            let p = rig.person(1, x, 0.01, ActivityEstimate::UNKNOWN);
            states.push(rig.step(&[p]).state);
        }
        let changes = states.windows(2).filter(|w| w[0] != w[1]).count() + usize::from(states[0] != State::Run);
        if max_transitions == usize::MAX {
            assert!(changes > 20, "{name}: expected chatter without hysteresis, got {changes} changes");
        } else {
            assert!(changes <= max_transitions, "{name}: {changes} changes");
            assert_eq!(*states.last().unwrap(), settles, "{name}");
        }
    }
}

#[test]
fn uncertainty_growing_as_cameras_drop() {
    // Standing still 0.55 m beyond S_p (at sigma 1 cm): RUN. Each camera lost widens the fused
    // covariance, Z_d = 3 sigma grows, and the same position becomes WARN, then STOP.
    // (usable cameras, sigma m, expected state)
    let cases = [(4, 0.01, State::Run), (3, 0.04, State::Warn), (2, 0.25, State::Stop)];
    let mut rig = Rig::start(config(""));
    let x = x_for_separation(SP_REST_M + 0.55);
    let mut last_z_d = 0.0;
    for (usable, sigma, expected) in cases {
        for (i, c) in rig.health.cameras.iter_mut().take(4).enumerate() {
            c.usable = i < usable;
        }
        let p = rig.person(1, x, sigma, ActivityEstimate::UNKNOWN);
        let d = rig.step(&[p]);
        assert_eq!(d.state, expected, "{usable} cameras, sigma {sigma}: {d:?}");
        assert!(d.s_p.z_d_m >= last_z_d && (d.s_p.z_d_m - (3.0 * sigma).max(0.03)).abs() < 1e-9);
        last_z_d = d.s_p.z_d_m;
        if expected != State::Run {
            assert!(matches!(d.cause, Some(Cause::Separation { .. })), "a separation, not a fault: {d:?}");
        }
    }
    // One more camera lost is below min_usable = 2: a fault, whatever the distance.
    rig.health.cameras[1].usable = false;
    let p = rig.person(1, 10.0, 0.01, ActivityEstimate::UNKNOWN);
    let d = rig.step(&[p]);
    assert!(matches!(d.cause, Some(Cause::Fault(hrc_guard::safety::Fault::TooFewCameras { usable: 1, required: 2 }))));
}

#[test]
fn each_activity_rule() {
    let hammering_warn = "[[rules]]\nactivity = \"hammering\"\naction = \"warn\"\nwithin_m = 3.0";
    // (activity, probability, extra config, separation of the nearest joint, expected state,
    //  expected cause kind, expected C in the S_p terms)
    let cases: [(Activity, f64, &str, f64, State, &str, f64); 9] = [
        (Activity::Standing, 0.9, "", SP_REST_M + 0.1, State::Warn, "separation", 0.2),
        // Kneeling adds 0.3 m to C: the same place becomes a STOP.
        (Activity::Kneeling, 0.9, "", SP_REST_M + 0.1, State::Stop, "separation", 0.5),
        (Activity::Lifting, 0.9, "", SP_REST_M + 0.3, State::Stop, "separation", 0.7),
        (Activity::MovingObject, 0.9, "", SP_REST_M + 0.3, State::Stop, "separation", 0.7),
        // Below activity.min_probability (0.6) no rule fires.
        (Activity::Lifting, 0.5, "", SP_REST_M + 0.3, State::Warn, "separation", 0.2),
        // A ladder or overhead work within 2 m of the envelope stops, even beyond S_p + warn margin.
        (Activity::ClimbingLadder, 0.9, "", 1.9, State::Stop, "rule", 0.2),
        (Activity::WorkingOverhead, 0.9, "", 1.9, State::Stop, "rule", 0.2),
        (Activity::ClimbingLadder, 0.9, "", 2.2, State::Run, "", 0.2),
        // A configured warn rule (replacing the defaults).
        (Activity::Hammering, 0.9, hammering_warn, 2.9, State::Warn, "rule", 0.2),
    ];
    for (activity, prob, extra, d_m, expected, kind, c_m) in cases {
        let mut rig = Rig::start(config(extra));
        let p = rig.person(3, x_for_separation(d_m), 0.01, est(activity, prob));
        let d = rig.step(&[p]);
        assert_eq!(d.state, expected, "{activity:?} {prob} at {d_m}: {d:?}");
        assert_eq!(d.cause.map_or("", |c| c.kind()), kind, "{activity:?}: {d:?}");
        assert!((d.s_p.c_m - c_m).abs() < 1e-12, "{activity:?}: C {}", d.s_p.c_m);
        if let Some(Cause::Rule { person_id, activity: a, .. }) = d.cause {
            assert_eq!((person_id, a), (3, activity));
        }
    }
}

#[test]
fn robot_speed_and_latency_enter_s_p() {
    // (CAN speed, pipeline latency ms, expected S_p)
    let at = |v_r: f64, lat_ms: f64| {
        let t_r = (20.0 + 100.0 + lat_ms) / 1000.0;
        1.6 * (t_r + 0.3) + v_r * t_r + v_r * 0.3 + 0.2 + 0.03 + 0.05
    };
    let cases = [(None, 50.0, at(0.5, 50.0)), (Some(0.0), 50.0, at(0.0, 50.0)), (Some(1.5), 250.0, at(1.5, 250.0))];
    for (speed, lat, sp) in cases {
        let mut rig = Rig::start(config(""));
        rig.robot.speed_mps = speed;
        rig.health.pipeline_latency_ms = lat;
        let p = rig.person(1, 6.0, 0.01, ActivityEstimate::UNKNOWN);
        let d = rig.step(&[p]);
        assert!((d.s_p.total_m() - sp).abs() < 1e-9, "{speed:?} {lat}: {} vs {sp}", d.s_p.total_m());
    }
}

#[test]
fn zones_and_several_people() {
    let zones = r#"
[[zones]]
name = "rack"
kind = "stop"
shape = "box"
min_m = [-1.0, 4.0, 0.0]
max_m = [1.0, 5.0, 2.0]
[[zones]]
name = "aisle"
kind = "warn"
shape = "cylinder"
center_m = [-6.0, 0.0]
radius_m = 1.0
z_min_m = 0.0
z_max_m = 2.0
[[zones]]
name = "press"
kind = "hazard"
shape = "box"
min_m = [0.0, -8.0, 0.0]
max_m = [1.0, -7.0, 2.0]
"#;
    let cfg = config(zones);
    let mut rig = Rig::start(cfg.clone());
    let far = rig.person(1, 8.0, 0.01, ActivityEstimate::UNKNOWN);
    let mut in_rack = rig.person(2, 0.0, 0.01, ActivityEstimate::UNKNOWN);
    for j in in_rack.pose.joints.iter_mut().flatten() {
        j.position_m[1] += 4.5;
    }
    let d = rig.step(&[far, in_rack]);
    assert_eq!(d.state, State::Stop);
    match d.cause {
        Some(Cause::Zone { person_id: 2, zone, .. }) => assert_eq!(cfg.zone_name(zone), "rack"),
        other => panic!("{other:?}"),
    }
    // A warn zone alone.
    let mut rig = Rig::start(cfg.clone());
    let in_aisle = rig.person(4, -6.0, 0.01, ActivityEstimate::UNKNOWN);
    let d = rig.step(&[in_aisle]);
    assert_eq!((d.state, d.cause.map(|c| c.kind())), (State::Warn, Some("zone")));
    // S_p is kept from a configured hazard too.
    let mut rig = Rig::start(cfg.clone());
    let mut near_press = rig.person(5, 0.5, 0.01, ActivityEstimate::UNKNOWN);
    for j in near_press.pose.joints.iter_mut().flatten() {
        j.position_m[1] -= 6.5;
    }
    let d = rig.step(&[near_press]);
    match d.cause {
        Some(Cause::Separation { zone, .. }) => assert_eq!(cfg.zone_name(zone), "press"),
        other => panic!("{other:?}"),
    }
    assert_eq!(d.hold, Hold::None);
}
