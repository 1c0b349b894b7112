//! Each fault stops the robot with its own reason, and leaving that STOP goes through the restart
//! interlock; the interlock's timing (auto clear time, manual reset, power-up) is measured here.

mod safety_common;

use hrc_guard::safety::{ActivityEstimate, Cause, Fault, Hold, PersonInput, Stage, State};
use safety_common::*;

type Mutate = fn(&mut Rig, &mut Vec<PersonInput>) -> Option<u64>;

/// Applies a fault on one frame: `mutate` changes the rig and the people, and may return an
/// explicit timestamp for the frame.
fn fault_frame(extra: &str, mutate: Mutate) -> (hrc_guard::safety::Decision, Rig) {
    let mut rig = Rig::start(config(extra));
    let mut persons = vec![rig.person(1, 8.0, 0.01, ActivityEstimate::UNKNOWN)];
    assert_eq!(rig.step(&persons).state, State::Run);
    persons = vec![rig.person(1, 8.0, 0.01, ActivityEstimate::UNKNOWN)];
    let t = mutate(&mut rig, &mut persons).unwrap_or(rig.t_ns + FRAME_NS);
    rig.t_ns = t;
    let d = rig.step_at(t, &persons);
    (d, rig)
}

#[test]
fn each_fault_stops_with_its_reason() {
    let cases: [(&str, Mutate); 16] = [
        ("pose2d_overrun", |r, _| {
            r.health.pose2d_overrun = true;
            None
        }),
        ("fusion_overrun", |r, _| {
            r.health.fusion_overrun = true;
            None
        }),
        ("activity_overrun", |r, _| {
            r.health.activity_overrun = true;
            None
        }),
        ("model_missing", |r, _| {
            r.health.model_present = false;
            None
        }),
        ("calibration_missing", |r, _| {
            r.health.calibration_present = false;
            None
        }),
        ("clock_jump", |r, _| {
            r.health.clock_monotonic = false;
            None
        }),
        // A decision timestamp going back is a clock jump too.
        ("clock_jump", |r, _| Some(r.t_ns - 1)),
        ("frame_gap", |r, _| Some(r.t_ns + 300_000_000)),
        ("too_few_cameras", |r, _| {
            r.health.cameras[0].usable = false;
            r.health.cameras[1].usable = false;
            r.health.cameras[2].usable = false;
            None
        }),
        // The supervisor reporting fewer cameras than configured.
        ("too_few_cameras", |r, _| {
            r.health.num_cameras = 3;
            None
        }),
        ("pose_stale", |_, p| {
            p[0].pose.timestamp_ns -= 300_000_000;
            None
        }),
        ("low_pose_confidence", |_, p| {
            *p = vec![PersonInput { id: 1, pose: person_at(p[0].pose.timestamp_ns, 3.0, 0.01), ..p[0] }];
            for j in p[0].pose.joints.iter_mut().flatten() {
                j.confidence = 0.2;
            }
            None
        }),
        ("too_many_persons", |r, p| {
            *p = (0..9).map(|i| r.person(i, 8.0 + f64::from(i), 0.01, ActivityEstimate::UNKNOWN)).collect();
            None
        }),
        ("invalid_input", |_, p| {
            p[0].pose.joints[3].as_mut().unwrap().position_m[0] = f64::NAN;
            None
        }),
        ("invalid_input", |r, _| {
            r.robot.speed_mps = Some(-1.0);
            None
        }),
        ("invalid_input", |_, p| {
            let twin = p[0];
            p.push(twin);
            None
        }),
    ];
    for (name, mutate) in cases {
        let (d, _) = fault_frame("", mutate);
        assert_eq!(d.state, State::Stop, "{name}: {d:?}");
        match d.cause {
            Some(Cause::Fault(f)) => assert_eq!(f.name(), name, "{d:?}"),
            other => panic!("{name}: {other:?}"),
        }
    }
}

#[test]
fn low_confidence_far_away_is_no_fault() {
    let (d, _) = fault_frame("", |_, p| {
        for j in p[0].pose.joints.iter_mut().flatten() {
            j.confidence = 0.2;
        }
        None
    });
    // The person stands 6.9 m from the envelope, beyond low_confidence_within_m = 3 m.
    assert_eq!(d.state, State::Run, "{d:?}");
}

#[test]
fn stale_and_frozen_cameras_after_their_deadlines() {
    // Stale: camera 2's newest frame stops advancing; STOP once it is older than 200 ms, not before.
    let mut rig = Rig::start(config(""));
    let frozen_at = rig.t_ns;
    let mut first_stop = None;
    for _ in 0..20 {
        rig.t_ns += FRAME_NS;
        for (i, c) in rig.health.cameras.iter_mut().take(4).enumerate() {
            c.last_frame_ns = if i == 2 { frozen_at } else { rig.t_ns };
        }
        let input = hrc_guard::safety::DecisionInput {
            timestamp_ns: rig.t_ns,
            persons: &[],
            health: &rig.health,
            robot: rig.robot,
            manual_reset: false,
        };
        let d = rig.engine.decide(&input);
        if d.state == State::Stop && first_stop.is_none() {
            first_stop = Some((rig.t_ns - frozen_at, d.cause));
        }
    }
    let (age_ns, cause) = first_stop.expect("a stale camera must stop the robot");
    assert!(age_ns > 200_000_000 && age_ns <= 200_000_000 + FRAME_NS, "stopped at {age_ns} ns");
    assert!(matches!(cause, Some(Cause::Fault(Fault::CameraStale { camera: 2, .. }))), "{cause:?}");

    // Frozen: the flag must last 500 ms before it is a fault.
    let mut rig = Rig::start(config(""));
    rig.health.cameras[1].frozen = true;
    let since = rig.t_ns + FRAME_NS;
    let mut first_stop = None;
    for _ in 0..30 {
        let d = rig.step(&[]);
        if d.state == State::Stop && first_stop.is_none() {
            first_stop = Some((rig.t_ns - since, d.cause));
        }
    }
    let (dt, cause) = first_stop.expect("a frozen camera must stop the robot");
    assert!((500_000_000..500_000_000 + FRAME_NS).contains(&dt), "stopped after {dt} ns");
    assert_eq!(cause, Some(Cause::Fault(Fault::CameraFrozen { camera: 1 })));
}

#[test]
fn fault_recovery_needs_the_manual_reset_by_default() {
    let (d, mut rig) = fault_frame("", |r, _| {
        r.health.fusion_overrun = true;
        None
    });
    assert_eq!(d.cause, Some(Cause::Fault(Fault::StageOverrun(Stage::Fusion))));
    rig.health.fusion_overrun = false;
    // Clear for 10 s: still STOP, waiting for the reset, and the reason still names the fault.
    for _ in 0..300 {
        let d = rig.step(&[]);
        assert_eq!((d.state, d.hold), (State::Stop, Hold::ManualReset));
        assert_eq!(d.cause, Some(Cause::Fault(Fault::StageOverrun(Stage::Fusion))));
    }
    rig.reset = true;
    assert_eq!(rig.step(&[]).state, State::Run);
}

#[test]
fn fault_recovery_auto_when_configured() {
    let (_, mut rig) = fault_frame("[interlock]\nfault_restart = \"auto\"", |r, _| {
        r.health.model_present = false;
        None
    });
    rig.health.model_present = true;
    let start = rig.t_ns;
    let mut run_after = None;
    for _ in 0..100 {
        if rig.step(&[]).state == State::Run {
            run_after = Some(rig.t_ns - start);
            break;
        }
    }
    let dt = run_after.expect("auto fault restart");
    // The first clear frame starts the count; RUN once 2000 ms have passed since it.
    assert!((2_000_000_000 + FRAME_NS..2_000_000_000 + 2 * FRAME_NS).contains(&dt), "{dt}");
}

/// The frame (1-based) that is the first at least `wait_ns` after frame 1.
fn frames_after(wait_ns: u64) -> usize {
    1 + wait_ns.div_ceil(FRAME_NS) as usize
}

/// Brings a rig into a separation STOP, then moves the person out of the hysteresis band.
fn stopped_by_person(extra: &str) -> Rig {
    let mut rig = Rig::start(config(extra));
    let p = rig.person(1, x_for_separation(0.5), 0.01, ActivityEstimate::UNKNOWN);
    assert_eq!(rig.step(&[p]).state, State::Stop);
    rig
}

#[test]
fn interlock_auto_clear_time_and_restart_of_the_count() {
    // People in these tests appear at a position under a new id rather than jump there: a jump
    // under one id reads as a very high joint speed, which (rightly) widens S_p.
    let mut rig = stopped_by_person("");
    let clear_x = x_for_separation(SP_REST_M + 0.5 + 0.2); // beyond S_p + warn + hysteresis
    let mut frames_to_run = None;
    for k in 1..=120 {
        let p = rig.person(2, clear_x, 0.01, ActivityEstimate::UNKNOWN);
        let d = rig.step(&[p]);
        if d.state == State::Run {
            frames_to_run = Some(k);
            break;
        }
        assert_eq!(d.cause.map(|c| c.kind()), Some("separation"), "the held STOP names what tripped it");
        assert!(matches!(d.hold, Hold::ClearTime { .. }));
    }
    // Frame 1 starts the count; RUN on the first frame at least 2000 ms later.
    assert_eq!(frames_to_run, Some(frames_after(2_000_000_000)));

    // Re-entering the hysteresis band during the count restarts it.
    let mut rig = stopped_by_person("");
    for _ in 0..30 {
        let p = rig.person(2, clear_x, 0.01, ActivityEstimate::UNKNOWN);
        rig.step(&[p]);
    }
    let band_x = x_for_separation(SP_REST_M + 0.05); // clear at the plain threshold, not by 0.1 m
    let p = rig.person(3, band_x, 0.01, ActivityEstimate::UNKNOWN);
    let d = rig.step(&[p]);
    assert_eq!((d.state, d.instant, d.hold), (State::Stop, State::Warn, Hold::Hysteresis));
    let mut frames = 0;
    loop {
        frames += 1;
        let p = rig.person(4, clear_x, 0.01, ActivityEstimate::UNKNOWN);
        if rig.step(&[p]).state == State::Run {
            break;
        }
        assert!(frames < 100);
    }
    assert_eq!(frames, frames_after(2_000_000_000));
}

#[test]
fn interlock_manual_reset() {
    let mut rig = stopped_by_person("[interlock]\nrestart = \"manual\"");
    // A press while the person is still inside S_p is ignored.
    rig.reset = true;
    let p = rig.person(1, x_for_separation(0.5), 0.01, ActivityEstimate::UNKNOWN);
    assert_eq!(rig.step(&[p]).state, State::Stop);
    // Holding the button while the area clears is no press: the edge must come while clear.
    for _ in 0..100 {
        let d = rig.step(&[]);
        assert_eq!((d.state, d.hold), (State::Stop, Hold::ManualReset));
    }
    rig.reset = false;
    assert_eq!(rig.step(&[]).state, State::Stop);
    rig.reset = true;
    assert_eq!(rig.step(&[]).state, State::Run);
}

#[test]
fn power_up_is_a_stop_released_by_the_interlock() {
    let mut rig = Rig::new(config(""));
    let first = rig.step(&[]);
    assert_eq!((first.state, first.cause), (State::Stop, Some(Cause::PowerUp)));
    let mut n = 1;
    while rig.step(&[]).state == State::Stop {
        n += 1;
        assert!(n < 200);
    }
    assert_eq!(n + 1, frames_after(2_000_000_000), "RUN once the 2000 ms clear time has passed");
}

#[test]
fn warn_returns_to_run_after_hold() {
    let mut rig = Rig::start(config(""));
    let p = rig.person(1, x_for_separation(SP_REST_M + 0.3), 0.01, ActivityEstimate::UNKNOWN);
    assert_eq!(rig.step(&[p]).state, State::Warn);
    let mut n = 0;
    loop {
        n += 1;
        let d = rig.step(&[]);
        if d.state == State::Run {
            break;
        }
        assert!(matches!(d.hold, Hold::WarnHold { .. }));
        assert!(n < 100);
    }
    // 500 ms hold: frame 1 starts it; RUN on the first frame at least 500 ms later.
    assert_eq!(n, frames_after(500_000_000));
}
