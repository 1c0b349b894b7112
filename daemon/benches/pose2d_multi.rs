//! The multi-person 2D stage's time per camera-frame with 1, 2 and 3 people in view, from the
//! decoded RGB frame to every person's 15 joints, in its steady schedule (one landmark run per
//! tracked person per frame; the whole-frame + tiled detector every `detect_every_frames` = 10
//! frames). 1 person: cam03 (the participant alone); 2: cam01 (participant and the bystander at the
//! back); 3: cam01 with cam02's bystander (the same woman, seen from the other side) pasted onto
//! cam01's empty right-hand wall, frame by frame — a composite of two real frames, since no
//! bundled video shows three people steadily. Frames are decoded up front and replayed forwards
//! then backwards so that tracking follows a continuous motion. Also the single-person estimator
//! on cam03 in the same run, for comparison. Group `pose2d_multi_cpu` measures the calling thread's
//! CPU time instead of wall time (the figure that holds on a loaded shared machine).
//!
//! Both groups run without the cap on landmark runs (`max_landmark_runs = 0`), so that they measure
//! one run per person.
//!
//! Group `run_stage_4cams` is `hrc-guard run`'s 2D stage itself ([`BlazePose`]: one worker thread
//! per camera, all four cameras' frames of one set estimated side by side): wall time per 4-camera
//! frame set, the same frames in all four cameras, with 1, 2 and 3 people in each, without the cap
//! (`_nocap`) and with `max_landmark_runs` = 1 or 2 (`_cap1`, `_cap2`; the cameras stagger whom
//! they defer, as in `run`); `_urgentN`: after each set, the first N persons of each camera's list
//! are marked urgent, as the pipeline marks those within reach of a WARN or STOP. Each case also
//! prints the `detect` call's own time per set (what the pipeline checks against
//! `supervisor.pose2d_budget_ms`): median, p99, and how many sets were over the shipped 80 ms, of
//! which how many were sets of the detector's periodic turn (the budget is checked on every set).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use hal::frame::Frame;
use hal::video::VideoSource;
use hrc_guard::appliance::config::SupervisorConfig;
use hrc_guard::appliance::frameset::{FrameSet, Member};
use hrc_guard::appliance::shared::Shared;
use hrc_guard::appliance::stage::{BlazePose, Pose2dStage};
use hrc_guard::pose2d::{Mode, MultiPoseEstimator, Pose2dConfig, PoseEstimator};
use hrc_guard::safety::MAX_CAMERAS;
use hrc_guard::tracking::CameraPersons;

const FRAMES: usize = 40;

fn frames(cam: &str) -> Vec<Frame> {
    let path =
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pose2sim-demo/videos")).join(format!("{cam}.mp4"));
    let mut src = VideoSource::open(&path).expect("bundled video (needs ffmpeg)");
    let mut out = Vec::with_capacity(FRAMES);
    let mut f = src.new_frame();
    while out.len() < FRAMES && src.read_into(&mut f).expect("decodes") {
        out.push(f.clone());
    }
    out
}

fn there_and_back(mut f: Vec<Frame>) -> Vec<Frame> {
    let back: Vec<Frame> = f.iter().rev().cloned().collect();
    f.extend(back);
    f
}

/// cam02's bystander (x 720..880, y 430..930 px) pasted onto cam01 at x 900.
fn three_people() -> Vec<Frame> {
    let (mut a, b) = (frames("cam01"), frames("cam02"));
    for (fa, fb) in a.iter_mut().zip(&b) {
        let (wa, wb) = (fa.width as usize * 3, fb.width as usize * 3);
        for y in 430..930 {
            let src = &fb.rgb[y * wb + 720 * 3..y * wb + 880 * 3];
            fa.rgb[y * wa + 900 * 3..y * wa + 1060 * 3].copy_from_slice(src);
        }
    }
    a
}

/// CPU time this thread has run (Linux schedstat), for the `_cpu` group: with one intra-op thread
/// per session ONNX Runtime infers on the calling thread, so this is the stage's own cost, without
/// the time other processes on a loaded machine take from it.
fn thread_cpu() -> Duration {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").expect("Linux schedstat");
    Duration::from_nanos(text.split_whitespace().next().and_then(|v| v.parse().ok()).expect("schedstat ns"))
}

fn multi(c: &mut Criterion) {
    let cfg = Pose2dConfig { max_landmark_runs: 0, ..Pose2dConfig::default() };
    let sets = [
        ("1_person", there_and_back(frames("cam03"))),
        ("2_persons", there_and_back(frames("cam01"))),
        ("3_persons", there_and_back(three_people())),
    ];
    let mut g = c.benchmark_group("pose2d_multi_cpu");
    g.sample_size(20).measurement_time(Duration::from_secs(8)).warm_up_time(Duration::from_secs(2));
    for (name, f) in &sets {
        let mut est = MultiPoseEstimator::new(&cfg).expect("models and libonnxruntime (run scripts/provision-models)");
        let mut i = 0;
        g.bench_function(*name, |b| {
            b.iter_custom(|iters| {
                let t0 = thread_cpu();
                for _ in 0..iters {
                    black_box(est.estimate(&f[i % f.len()]).expect("inference").len());
                    i += 1;
                }
                thread_cpu() - t0
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("pose2d_multi");
    g.sample_size(20).measurement_time(Duration::from_secs(8)).warm_up_time(Duration::from_secs(2));
    for (name, f) in &sets {
        let mut est = MultiPoseEstimator::new(&cfg).expect("models and libonnxruntime (run scripts/provision-models)");
        let mut i = 0;
        g.bench_function(*name, |b| {
            b.iter(|| {
                let n = est.estimate(&f[i % f.len()]).expect("inference").len();
                i += 1;
                black_box(n)
            })
        });
        let c = est.counters();
        eprintln!(
            "{name}: {} frames, {:.2} persons/frame (most {}), {:.3} detector runs/frame, {:.2} landmark runs/frame, {} dropped",
            c.frames,
            c.persons as f64 / c.frames as f64,
            c.max_persons_in_frame,
            c.detector_runs as f64 / c.frames as f64,
            c.landmark_runs as f64 / c.frames as f64,
            c.dropped
        );
    }
    let f = there_and_back(frames("cam03"));
    let mut est = PoseEstimator::new(&cfg).expect("models");
    let mut i = 0;
    g.bench_function("single_person_estimator_cam03", |b| {
        b.iter(|| {
            let p = est.estimate(&f[i % f.len()], Mode::Tracking).expect("inference");
            i += 1;
            black_box(p)
        })
    });
    g.finish();
}

/// `run`'s stage on 4 cameras showing the same frames, per frame set (wall time).
fn run_stage(c: &mut Criterion) {
    let (one, two, three) =
        (there_and_back(frames("cam03")), there_and_back(frames("cam01")), there_and_back(three_people()));
    let sets = [
        ("1_person_each_nocap", &one, 0, 0),
        ("2_persons_each_nocap", &two, 0, 0),
        ("3_persons_each_nocap", &three, 0, 0),
        ("2_persons_each_cap1", &two, 1, 0),
        ("2_persons_each_cap2", &two, 2, 0),
        ("3_persons_each_cap1", &three, 1, 0),
        ("3_persons_each_cap2", &three, 2, 0),
        ("3_persons_each_cap2_urgent1", &three, 2, 1),
        ("3_persons_each_cap2_urgent2", &three, 2, 2),
    ];
    // The shipped `supervisor.pose2d_budget_ms`: a set over it is an overrun, a STOP.
    let budget_ms = SupervisorConfig::default().pose2d_budget_ms;
    let mut g = c.benchmark_group("run_stage_4cams");
    g.sample_size(10).measurement_time(Duration::from_secs(10)).warm_up_time(Duration::from_secs(2));
    for (name, f, cap, urgent) in sets {
        let cfg = Pose2dConfig { max_landmark_runs: cap, ..Pose2dConfig::default() };
        let (w, h) = (f[0].width, f[0].height);
        let cams: Vec<(String, String)> = (0..4).map(|k| (format!("cam{k}"), String::new())).collect();
        let shared = Shared::new(&cams, w, h);
        let mut stage = BlazePose::load(&cfg, 4, w, h).expect("models and libonnxruntime");
        let mut set = FrameSet { reference_ns: 0, members: [None; MAX_CAMERAS], count: 4, skew_ns: 0 };
        let mut out: [CameraPersons; MAX_CAMERAS] = std::array::from_fn(|_| CameraPersons::empty(0));
        let (mut i, mut persons, mut sets_done) = (0usize, 0usize, 0usize);
        let mut walls: Vec<f64> = Vec::with_capacity(4096);
        let mut detector_walls: Vec<f64> = Vec::with_capacity(1024);
        g.bench_function(name, |b| {
            b.iter(|| {
                let frame = &f[i % f.len()];
                let ts = 1 + i as u64 * 33_333_333;
                for (k, cam) in shared.cameras.iter().enumerate() {
                    cam.latest.lock().unwrap().rgb.copy_from_slice(&frame.rgb);
                    set.members[k] = Some(Member { timestamp_ns: ts, slot: i as u32 });
                }
                set.reference_ns = ts;
                // What the pipeline checks against the budget: the stage's call alone.
                let t0 = std::time::Instant::now();
                stage.detect(&set, &shared, &mut out);
                let wall_ms = t0.elapsed().as_secs_f64() * 1e3;
                for (k, o) in out.iter().enumerate().take(4) {
                    let hint: [bool; 8] = std::array::from_fn(|j| j < urgent);
                    stage.set_urgent(k, &hint[..o.persons.len().min(8)]);
                }
                persons += out.iter().map(|o| o.persons.len()).sum::<usize>();
                sets_done += 1;
                i += 1;
                black_box(&out);
                walls.push(wall_ms);
                // Every `detect_every_frames` frames the detectors take their turn.
                if (i - 1) % cfg.detect_every_frames as usize == 0 {
                    detector_walls.push(wall_ms);
                }
            })
        });
        walls.sort_by(f64::total_cmp);
        let q = |f: f64| walls.get(((walls.len() as f64 * f) as usize).min(walls.len().saturating_sub(1))).copied();
        let over = walls.iter().filter(|&&w| w > budget_ms).count();
        let over_det = detector_walls.iter().filter(|&&w| w > budget_ms).count();
        eprintln!(
            "{name}: {:.2} persons per 4-camera set; `detect` per set median {:.1} ms, p99 {:.1}, max {:.1}; {over} of {} sets over {budget_ms} ms, of which {over_det} of the {} with the detector's periodic turn",
            persons as f64 / sets_done.max(1) as f64,
            q(0.5).unwrap_or(f64::NAN),
            q(0.99).unwrap_or(f64::NAN),
            walls.last().copied().unwrap_or(f64::NAN),
            walls.len(),
            detector_walls.len()
        );
    }
    g.finish();
}

criterion_group!(benches, multi, run_stage);
criterion_main!(benches);
