//! Activity inference cost: one classification (a 100-frame window, int8 weights) for the LSTM
//! sizes considered (16-500 units), the float reference, and the streaming alternative (one LSTM
//! step per frame). Also prints each size's model file bytes and the peak heap of building and
//! running a classifier (a counting allocator tracks live bytes).

use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};

use criterion::{Criterion, criterion_group, criterion_main};
use hrc_guard::activity::features::{FeatureVec, NUM_FEATURES};
use hrc_guard::activity::infer::Network;
use hrc_guard::activity::model::{InputKind, random_model};
use hrc_guard::activity::{ActivityClassifier, ModelFile, WINDOW};
use hrc_guard::skeleton::{Joint3D, Pose3D};

struct Tracking;
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call unchanged to the system allocator; only counts bytes in atomics.
unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let now = LIVE.fetch_add(l.size(), Ordering::Relaxed) + l.size();
        PEAK.fetch_max(now, Ordering::Relaxed);
        // SAFETY: the caller's contract for `alloc` is passed on.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        // SAFETY: `p` came from `System.alloc` with layout `l`.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Tracking = Tracking;

fn frames() -> Vec<FeatureVec> {
    (0..WINDOW).map(|t| std::array::from_fn(|k| ((t * NUM_FEATURES + k) as f32 * 0.37).sin())).collect()
}

fn pose(i: usize) -> Pose3D {
    let mut p = Pose3D::empty(i as u64 * 33_333_333);
    for (j, s) in p.joints.iter_mut().enumerate() {
        *s = Some(Joint3D {
            position_m: [2.0 + 0.01 * i as f64, 2.0 + 0.05 * j as f64, 0.1 * j as f64],
            covariance_m2: [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-4]],
            confidence: 0.9,
        });
    }
    p
}

fn peak_bytes(model: &ModelFile) -> usize {
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let mut c = ActivityClassifier::new(model, 30.0, 1);
    for i in 0..150 {
        black_box(c.push(&pose(i)));
    }
    let peak = PEAK.load(Ordering::Relaxed) - before;
    drop(c);
    peak
}

fn bench(c: &mut Criterion) {
    let x = frames();
    let shipped = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/models/activity-3d.postcard"));
    for hidden in [16, 32, 64, 128, 500] {
        let m = random_model(InputKind::Fused3D, hidden, 1);
        eprintln!(
            "activity model, {hidden} units: file {} bytes, classifier peak heap {} bytes",
            m.to_bytes().len(),
            peak_bytes(&m)
        );
        let mut q = Network::int8(m.hidden, &m.members[0]);
        c.bench_function(&format!("activity_window_int8_h{hidden}"), |b| b.iter(|| black_box(q.window(black_box(&x)))));
        if hidden == 64 || hidden == 500 {
            let mut f = Network::float(m.hidden, &m.members[0]);
            c.bench_function(&format!("activity_window_float_h{hidden}"), |b| {
                b.iter(|| black_box(f.window(black_box(&x))))
            });
            c.bench_function(&format!("activity_stream_step_int8_h{hidden}"), |b| {
                b.iter(|| {
                    q.step(black_box(&x[0]));
                    black_box(q.head())
                })
            });
        }
    }
    if let Ok(m) = ModelFile::load(shipped) {
        eprintln!(
            "shipped model {}: {} member(s) of {} units, file {} bytes, peak heap {} bytes",
            shipped.display(),
            m.members.len(),
            m.hidden,
            m.to_bytes().len(),
            peak_bytes(&m)
        );
        let mut cl = ActivityClassifier::new(&m, 30.0, 1);
        for i in 0..WINDOW {
            cl.push(&pose(i));
        }
        let mut i = WINDOW;
        c.bench_function("activity_classifier_push_shipped", |b| {
            b.iter(|| {
                i += 1;
                black_box(cl.push(&pose(i)))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
