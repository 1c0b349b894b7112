//! Multi-person cost per frame set: association of every camera's unlabelled 2D persons with the
//! tracks plus every track's particle-filter fusion, with 1, 2 and 3 people on the bundled Panoptic
//! ground truth (4 cameras, simulated detections: noise 3 px, dropout 0.2, outliers 0.05), all
//! people's detections in every camera together. The tracks are born before measuring, so each
//! figure is the steady state of tracking n people.

mod panoptic_fixture;

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use hrc_guard::fusion::FusionConfig;
use hrc_guard::sim::{SimConfig, Simulator};
use hrc_guard::tracking::{CameraPersons, Tracker, TrackerConfig};

fn benches(c: &mut Criterion) {
    let (rig, frames) = panoptic_fixture::load();
    let mut g = c.benchmark_group("tracking");
    for people in 1..=3 {
        let mut sim = Simulator::new(SimConfig { noise_px: 3.0, dropout: 0.2, outliers: 0.05, seed: 1 });
        // Forwards then backwards, so the motion stays continuous while criterion loops.
        let sets: Vec<Vec<CameraPersons>> = frames
            .iter()
            .chain(frames.iter().rev())
            .map(|f| {
                let mut set: Vec<CameraPersons> = (0..rig.cameras.len()).map(|_| CameraPersons::empty(0)).collect();
                for (_, truth) in f.bodies.iter().take(people).rev() {
                    for (c, cam) in rig.cameras.iter().enumerate() {
                        set[c].push(sim.detect(cam, truth));
                    }
                }
                set
            })
            .collect();
        let mut tracker =
            Tracker::new(&rig, TrackerConfig::default(), FusionConfig::default(), || ()).expect("tracker");
        let (mut i, mut t_ns, period) = (0usize, 0u64, 33_366_700u64);
        let mut set = sets[0].clone();
        let mut step = |tracker: &mut Tracker, i: &mut usize, t_ns: &mut u64| {
            *t_ns += period;
            for (dst, src) in set.iter_mut().zip(&sets[*i % sets.len()]) {
                dst.reset(*t_ns);
                src.persons.iter().for_each(|p| dst.push(*p));
            }
            *i += 1;
            tracker.update(&set).births
        };
        for _ in 0..5 {
            step(&mut tracker, &mut i, &mut t_ns);
        }
        let live = tracker.tracks().iter().filter(|t| t.is_live()).count();
        assert_eq!(live, people, "all {people} people must be tracked before measuring");
        g.bench_with_input(BenchmarkId::from_parameter(format!("{people}person_4cam")), &people, |b, _| {
            b.iter(|| black_box(step(&mut tracker, &mut i, &mut t_ns)))
        });
    }
    g.finish();
}

criterion_group! {
    name = tracking;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1));
    targets = benches
}
criterion_main!(tracking);
