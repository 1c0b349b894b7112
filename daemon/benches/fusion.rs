//! Fusion time per frame set: the particle filter at its default pool size (256 particles x 15
//! joints) with 1, 2, 3 and 4 cameras, on the bundled Panoptic ground truth through the simulator
//! (noise 3 px, dropout 0.2, outliers 0.1), and the two triangulation baselines with 4 cameras.
//! The filter is first started with all four cameras (one view cannot start a joint), then fed
//! only the first n, so every figure is the cost of tracking with n views.

mod panoptic_fixture;

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use hrc_guard::fusion::{DltFusion, DltMode, Fusion, FusionConfig, ParticleFilter};
use hrc_guard::sim::{SimConfig, Simulator};
use hrc_guard::skeleton::Pose2D;

/// Per frame set: (timestamp, detections per camera) for body 0.
fn frame_sets() -> (calibration::Rig, Vec<(u64, Vec<Pose2D>)>) {
    let (rig, frames) = panoptic_fixture::load();
    let mut sim = Simulator::new(SimConfig { noise_px: 3.0, dropout: 0.2, outliers: 0.1, seed: 1 });
    // Loop the 20 frames forwards and backwards so the filter tracks a continuous motion for as
    // long as criterion runs.
    let sets = frames
        .iter()
        .chain(frames.iter().rev())
        .enumerate()
        .map(|(i, f)| {
            let truth = &f.bodies.iter().find(|b| b.0 == 0).expect("body 0").1;
            ((i as u64) * 33_366_700, rig.cameras.iter().map(|c| sim.detect(c, truth)).collect())
        })
        .collect();
    (rig, sets)
}

fn run(c: &mut Criterion, group: &str, make: impl Fn(&calibration::Rig) -> Box<dyn Fusion>, cams: &[usize]) {
    let mut g = c.benchmark_group(group);
    let (rig, sets) = frame_sets();
    for &n in cams {
        let mut f = make(&rig);
        let (mut i, mut t_ns, period) = (0usize, 0u64, 33_366_700u64);
        for (_, views) in sets.iter().take(3) {
            t_ns += period;
            for (cam, pose) in views.iter().enumerate() {
                f.update(cam, t_ns, pose);
            }
            i += 1;
        }
        g.bench_with_input(BenchmarkId::from_parameter(format!("{n}cam")), &n, |b, _| {
            b.iter(|| {
                let (_, views) = &sets[i % sets.len()];
                t_ns += period;
                for (cam, pose) in views.iter().enumerate().take(n) {
                    f.update(cam, t_ns, pose);
                }
                i += 1;
                black_box(f.estimate())
            })
        });
    }
    g.finish();
}

fn benches(c: &mut Criterion) {
    let cfg = FusionConfig::default();
    run(c, "particle_filter", |rig| Box::new(ParticleFilter::new(rig, cfg)), &[1, 2, 3, 4]);
    run(c, "dlt", |rig| Box::new(DltFusion::new(rig, DltMode::Plain, &cfg)), &[4]);
    run(c, "dlt_robust", |rig| Box::new(DltFusion::new(rig, DltMode::Robust, &cfg)), &[4]);
}

criterion_group! {
    name = fusion;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1));
    targets = benches
}
criterion_main!(fusion);
