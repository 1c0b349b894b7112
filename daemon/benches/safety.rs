//! Decision time of the safety engine per frame (target: under 50 microseconds): the shipped
//! default config (reach envelope, a stop and a warn zone, five activity rules), four cameras and
//! one, two or eight tracked people with full 15-joint poses and covariances.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use hrc_guard::safety::{
    Activity, ActivityEstimate, DecisionInput, Engine, PersonInput, RobotState, SafetyConfig, StageHealth,
};
use hrc_guard::skeleton::{Joint3D, NUM_JOINTS, Pose3D};

const FRAME_NS: u64 = 33_333_333;

fn person(id: u32, t_ns: u64, x_m: f64, y_m: f64) -> PersonInput {
    let mut pose = Pose3D::empty(t_ns);
    for j in 0..NUM_JOINTS {
        let z = 0.05 + 1.6 * j as f64 / NUM_JOINTS as f64;
        pose.joints[j] = Some(Joint3D {
            position_m: [x_m + 0.01 * j as f64, y_m, z],
            covariance_m2: [[4e-4, 1e-5, 0.0], [1e-5, 4e-4, 0.0], [0.0, 0.0, 9e-4]],
            confidence: 0.9,
        });
    }
    let activity = ActivityEstimate { class: Activity::ALL[id as usize % 10], probability: 0.8 };
    PersonInput { id, pose, activity }
}

fn bench_decide(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../systemd/hrc-guard.toml");
    let cfg = SafetyConfig::load(&path).expect("shipped default config");
    for n in [1usize, 2, 8] {
        let mut engine = Engine::new(cfg.clone());
        let mut health = StageHealth::healthy(4, 0, 60.0);
        let mut t = 1_000_000_000u64;
        let mut persons: Vec<PersonInput> = (0..n).map(|i| person(i as u32, t, 6.0 + i as f64, 0.5)).collect();
        c.bench_function(&format!("safety_decide_{n}_persons"), |b| {
            b.iter(|| {
                t += FRAME_NS;
                // A person walking in and out so that speeds, zones and the interlock all work.
                let phase = (t / FRAME_NS % 200) as f64 / 200.0;
                for (i, p) in persons.iter_mut().enumerate() {
                    *p = person(i as u32, t, 2.0 + 5.0 * (phase * std::f64::consts::TAU).cos().abs() + i as f64, 0.5);
                }
                for cam in health.cameras.iter_mut().take(4) {
                    cam.last_frame_ns = t;
                }
                let input = DecisionInput {
                    timestamp_ns: t,
                    persons: &persons,
                    health: &health,
                    robot: RobotState { speed_mps: None },
                    manual_reset: false,
                };
                black_box(engine.decide(black_box(&input)))
            })
        });
    }
}

criterion_group!(benches, bench_decide);
criterion_main!(benches);
