//! Zero heap allocations per decision after start-up, shown with a counting global allocator.
//! It lives in its own test binary so the allocator affects nothing else; it counts only on
//! threads that set the thread-local flag, so the test harness's own allocations do not count.

mod counting_alloc;
mod safety_common;

use counting_alloc::counted;

use hrc_guard::safety::{
    Activity, ActivityEstimate, DecisionInput, Engine, PersonInput, RobotState, StageHealth, State,
};
use safety_common::*;

/// Allocations made by `f` on this thread, and its result.
fn count<R>(f: impl FnOnce() -> R) -> (usize, R) {
    let (r, n) = counted(f);
    (n, r)
}

#[test]
fn the_counter_sees_allocations() {
    let (n, v) = count(|| vec![1u8; 64]);
    assert!(n >= 1 && v.len() == 64, "the counting allocator must see a Vec");
}

#[test]
fn no_allocation_per_decision() {
    // Start-up (allocates: config, zones, rules).
    let zones = "[[zones]]\nname = \"rack\"\nkind = \"stop\"\nshape = \"box\"\nmin_m = [-1.0, 4.0, 0.0]\nmax_m = [1.0, 5.0, 2.0]";
    let mut engine = Engine::new(config(zones));
    let mut health = StageHealth::healthy(4, 0, LATENCY_MS);
    let lifting = ActivityEstimate { class: Activity::Lifting, probability: 0.9 };
    let ladder = ActivityEstimate { class: Activity::ClimbingLadder, probability: 0.9 };
    let mut persons = [
        PersonInput { id: 1, pose: person_at(0, 6.0, 0.02), activity: lifting },
        PersonInput { id: 2, pose: person_at(0, 3.0, 0.05), activity: ladder },
    ];
    let mut states = [0usize; 3];
    let (n, ()) = count(|| {
        // 20 s at 30 fps: the walker approaches, stops the robot, leaves; faults come and go;
        // every branch of the decision (rules, zones, faults, interlock, hysteresis) runs.
        for k in 0..600u64 {
            let t = 1_000_000_000 + k * FRAME_NS;
            let x = 6.0 - 4.0 * ((k as f64) * 0.01).sin().abs();
            persons[0].pose = person_at(t, x, 0.02);
            persons[1].pose = person_at(t, 3.0 + 0.001 * k as f64, 0.05);
            for c in health.cameras.iter_mut().take(4) {
                c.last_frame_ns = t;
            }
            health.fusion_overrun = k % 97 == 0;
            health.cameras[2].frozen = (300..330).contains(&k);
            let n_persons = if k % 50 < 40 { 2 } else { 1 };
            let input = DecisionInput {
                timestamp_ns: t,
                persons: &persons[..n_persons],
                health: &health,
                robot: RobotState { speed_mps: (k % 3 == 0).then_some(0.8) },
                manual_reset: k % 120 == 0,
            };
            let d = engine.decide(&input);
            states[d.state as usize] += 1;
        }
    });
    assert_eq!(n, 0, "decisions allocated {n} times");
    // The run exercised more than one state, so the zero above covers the interlock paths.
    assert!(
        states[State::Stop as usize] > 0 && states[State::Run as usize] + states[State::Warn as usize] > 0,
        "{states:?}"
    );
}
