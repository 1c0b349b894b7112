//! 2D pose time per camera-frame on the bundled 1080x1920 demo videos, from the decoded RGB frame
//! to the 15 joints (letterbox/crop warp, ONNX Runtime inference, decoding, refinement,
//! projection): tracking mode (the detector only on loss) and static mode (detector every frame),
//! one stream; four cameras at once the way `demo` schedules them (one thread and one estimator
//! per camera, 1 intra-op thread per session); and the ffmpeg decode of one frame, so that
//! decode + pose per camera-frame can be added up; and decode-to-joints end to end (video file ->
//! 15 joints, ffmpeg and the read-ahead thread included), the speed target. Frames are decoded once up front and replayed
//! forwards then backwards so tracking follows a continuous motion for as long as criterion runs.

use std::hint::black_box;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use hal::frame::{Frame, Image};
use hal::video::{Pixels, VideoFrame, VideoOptions, VideoSource};
use hrc_guard::pose2d::{Mode, Pose2dConfig, PoseEstimator};

const CAMS: [&str; 4] = ["cam01", "cam02", "cam03", "cam04"];
const FRAMES: usize = 40;

fn video(cam: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pose2sim-demo/videos")).join(format!("{cam}.mp4"))
}

fn frames(cam: &str) -> Vec<Frame> {
    let mut src = VideoSource::open(&video(cam)).expect("bundled video (needs ffmpeg)");
    let mut out = Vec::with_capacity(FRAMES * 2);
    let mut f = src.new_frame();
    while out.len() < FRAMES && src.read_into(&mut f).expect("decodes") {
        out.push(f.clone());
    }
    let back: Vec<Frame> = out.iter().rev().cloned().collect();
    out.extend(back);
    out
}

fn estimator(intra_threads: usize) -> PoseEstimator {
    let cfg = Pose2dConfig { intra_threads, ..Pose2dConfig::default() };
    PoseEstimator::new(&cfg).expect("models and libonnxruntime (run scripts/provision-models)")
}

fn single_stream(c: &mut Criterion) {
    let f = frames("cam01");
    let mut g = c.benchmark_group("pose2d_1cam");
    g.sample_size(20).measurement_time(Duration::from_secs(8)).warm_up_time(Duration::from_secs(2));
    for (name, mode, threads) in
        [("tracking", Mode::Tracking, 1), ("tracking_intra2", Mode::Tracking, 2), ("static", Mode::Static, 1)]
    {
        let mut est = estimator(threads);
        let mut i = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                let p = est.estimate(&f[i % f.len()], mode).expect("inference");
                i += 1;
                black_box(p)
            })
        });
        let c = est.counters();
        eprintln!("{name}: {} frames, {} detector runs, {} without a person", c.frames, c.detector_runs, c.no_person);
    }
    g.finish();
}

/// Four workers, one per camera, each with its own estimator; one iteration = one 4-camera frame set.
fn four_cameras(c: &mut Criterion) {
    let mut txs = Vec::new();
    let (done_tx, done_rx) = mpsc::channel::<()>();
    let mut workers = Vec::new();
    for cam in CAMS {
        let (tx, rx) = mpsc::channel::<Option<usize>>();
        let done = done_tx.clone();
        let f = frames(cam);
        workers.push(std::thread::spawn(move || {
            let mut est = estimator(1);
            done.send(()).unwrap();
            while let Ok(Some(i)) = rx.recv() {
                black_box(est.estimate(&f[i % f.len()], Mode::Tracking).expect("inference"));
                done.send(()).unwrap();
            }
        }));
        txs.push(tx);
    }
    for _ in CAMS {
        done_rx.recv().unwrap();
    }
    let mut g = c.benchmark_group("pose2d_4cam");
    g.sample_size(15).measurement_time(Duration::from_secs(10)).warm_up_time(Duration::from_secs(2));
    let mut i = 0;
    g.bench_function("tracking_frame_set", |b| {
        b.iter(|| {
            for tx in &txs {
                tx.send(Some(i)).unwrap();
            }
            for _ in CAMS {
                done_rx.recv().unwrap();
            }
            i += 1;
        })
    });
    g.finish();
    for tx in &txs {
        tx.send(None).unwrap();
    }
    for w in workers {
        w.join().unwrap();
    }
}

fn decode(c: &mut Criterion) {
    let mut g = c.benchmark_group("video_decode");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    for cam in ["cam01", "cam02"] {
        g.bench_function(format!("{cam}_frame"), |b| {
            b.iter_custom(|iters| decode_frames(cam, iters, VideoSource::new_frame))
        });
        g.bench_function(format!("{cam}_frame_yuv"), |b| {
            b.iter_custom(|iters| decode_frames(cam, iters, VideoSource::new_yuv420_frame))
        });
    }
    g.finish();
}

/// Time to read `iters` frames (the file reopened as often as needed, opening not timed).
fn decode_frames<F: VideoFrame>(cam: &str, iters: u64, new_frame: fn(&VideoSource) -> F) -> Duration {
    let mut total = Duration::ZERO;
    let mut left = iters;
    while left > 0 {
        let mut src = VideoSource::open_as(&video(cam), VideoOptions::default(), F::PIXELS).expect("video");
        let mut f = new_frame(&src);
        let t = Instant::now();
        while left > 0 && src.read_any_into(&mut f).expect("decodes") {
            left -= 1;
        }
        total += t.elapsed();
    }
    total
}

/// Decode-to-joints end to end on one camera: the video file through ffmpeg and `hal::video`'s
/// read-ahead thread, then the estimator, tracking mode; one iteration = one camera-frame. The video
/// stays open across criterion's samples (ffmpeg keeps decoding ahead as it would for a camera);
/// when the 100-frame file ends it is opened again and its first frame (ffmpeg's start-up and the
/// detector run that starts tracking) is not timed, so the figure is the steady per-frame cost.
/// `yuv`: the decoder's YUV 4:2:0 as `detect --video` and `demo` read it (only the sampled pixels
/// converted); `rgb`: ffmpeg converts every pixel to RGB24 (image folders' layout, the old path).
fn decode_to_joints(c: &mut Criterion) {
    let mut g = c.benchmark_group("decode_to_joints");
    g.sample_size(20).measurement_time(Duration::from_secs(12)).warm_up_time(Duration::from_secs(3));
    let cases = [
        ("cam01", Pixels::Yuv420, 1),
        ("cam01", Pixels::Rgb24, 1),
        ("cam01", Pixels::Yuv420, 2),
        ("cam01", Pixels::Rgb24, 2),
        ("cam02", Pixels::Yuv420, 2),
    ];
    for (cam, pixels, threads) in cases {
        let mut est = estimator(threads);
        let name = format!("{cam}_{}_intra{threads}", if pixels == Pixels::Yuv420 { "yuv" } else { "rgb" });
        match pixels {
            Pixels::Yuv420 => bench_decode_to_joints(&mut g, &name, cam, &mut est, VideoSource::new_yuv420_frame),
            Pixels::Rgb24 => bench_decode_to_joints(&mut g, &name, cam, &mut est, VideoSource::new_frame),
        }
        let c = est.counters();
        eprintln!("{name}: {} frames, {} detector runs, {} without a person", c.frames, c.detector_runs, c.no_person);
    }
    g.finish();
}

fn bench_decode_to_joints<F>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    cam: &str,
    est: &mut PoseEstimator,
    new_frame: fn(&VideoSource) -> F,
) where
    F: VideoFrame,
    for<'a> &'a F: Into<Image<'a>>,
{
    let pixels = F::PIXELS;
    let mut open: Option<(VideoSource, F)> = None;
    g.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let (src, f) = open.get_or_insert_with(|| {
                    let mut src = VideoSource::open_as(&video(cam), VideoOptions::default(), pixels).expect("video");
                    let mut f = new_frame(&src);
                    assert!(src.read_any_into(&mut f).expect("decodes"), "{cam}: empty video");
                    est.reset();
                    black_box(est.estimate(&f, Mode::Tracking).expect("inference"));
                    (src, f)
                });
                let t = Instant::now();
                let mut more = true;
                while left > 0 {
                    more = src.read_any_into(f).expect("decodes");
                    if !more {
                        break;
                    }
                    black_box(est.estimate(&*f, Mode::Tracking).expect("inference"));
                    left -= 1;
                }
                total += t.elapsed();
                if !more {
                    open = None;
                }
            }
            total
        })
    });
}

/// The crops alone, RGB vs YUV 4:2:0 source (the YUV path converts its four taps per sample).
fn warp(c: &mut Criterion) {
    use hrc_guard::pose2d::warp::{Border, RectPx, warp_rect};
    let mut src = VideoSource::open_as(&video("cam01"), VideoOptions::default(), Pixels::Yuv420).expect("video");
    let mut yuv = src.new_yuv420_frame();
    assert!(src.read_yuv420_into(&mut yuv).expect("decodes"));
    let rgb = yuv.to_rgb();
    let mut g = c.benchmark_group("warp");
    g.sample_size(30).measurement_time(Duration::from_secs(4));
    let mut out = vec![0.0f32; 256 * 256 * 3];
    let crop = RectPx { cx: 540.0, cy: 1000.0, w: 900.0, h: 900.0, rotation: 0.2 };
    g.bench_function("landmark_crop_rgb", |b| {
        b.iter(|| warp_rect(&rgb, crop, &mut out, 256, 256, Border::Replicate, 1.0 / 255.0, 0.0))
    });
    g.bench_function("landmark_crop_yuv", |b| {
        b.iter(|| warp_rect(&yuv, crop, &mut out, 256, 256, Border::Replicate, 1.0 / 255.0, 0.0))
    });
    g.finish();
}

criterion_group!(benches, single_stream, four_cameras, decode, decode_to_joints, warp);
criterion_main!(benches);
