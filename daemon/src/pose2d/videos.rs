//! 2D pose on several cameras' videos at once, the way the box schedules its four cameras: one
//! thread per camera, each with its own [`PoseEstimator`] (its own two ONNX Runtime sessions,
//! `intra_threads` each, by default the cores shared among the cameras) so that no camera waits
//! for another's inference and the cameras share the cores; the detector runs only when a camera
//! loses its person. Frames are read as the decoder's YUV 4:2:0 (see [`super::warp`]).

use std::path::PathBuf;
use std::time::Instant;

use hal::frame::Frame;
use hal::video::{Pixels, VideoError, VideoOptions, VideoSource};

use super::{Counters, Mode, Person, Pose2dConfig, Pose2dError, PoseEstimator};

/// What went wrong on which camera.
#[derive(Debug, thiserror::Error)]
pub enum CameraRunError {
    /// The video.
    #[error("camera {camera}: {source}")]
    Video {
        /// Camera name.
        camera: String,
        /// The fault.
        #[source]
        source: VideoError,
    },
    /// The 2D pose stage.
    #[error("camera {camera}: {source}")]
    Pose {
        /// Camera name.
        camera: String,
        /// The fault.
        #[source]
        source: Pose2dError,
    },
}

/// One camera's 2D poses over its video.
#[derive(Debug)]
pub struct CameraRun {
    /// Camera name.
    pub name: String,
    /// Frame size, px.
    pub size_px: (u32, u32),
    /// Per frame, the person or none.
    pub people: Vec<Option<Person>>,
    /// The frame at the requested snapshot index (for the report's picture).
    pub snapshot: Option<Frame>,
    /// Time per frame from the decoded frame to joints, ms.
    pub pose_ms: Vec<f64>,
    /// Time per frame of decoding (waiting on ffmpeg's pipe), ms.
    pub decode_ms: Vec<f64>,
    /// What the estimator did.
    pub counters: Counters,
}

/// Runs every camera's video in its own thread. `on_frame` is called after each frame (progress).
pub fn run_videos(
    cameras: &[(String, PathBuf)],
    cfg: &Pose2dConfig,
    mode: Mode,
    snapshot_index: u64,
    max_frames: Option<u64>,
    on_frame: &(dyn Fn() + Sync),
) -> Result<Vec<CameraRun>, CameraRunError> {
    let cfg = &cfg.for_cameras(cameras.len());
    std::thread::scope(|s| {
        let handles: Vec<_> = cameras
            .iter()
            .map(|(name, path)| s.spawn(move || run_one(name, path, cfg, mode, snapshot_index, max_frames, on_frame)))
            .collect();
        handles.into_iter().map(|h| h.join().expect("a camera thread panicked")).collect()
    })
}

fn run_one(
    name: &str,
    path: &std::path::Path,
    cfg: &Pose2dConfig,
    mode: Mode,
    snapshot_index: u64,
    max_frames: Option<u64>,
    on_frame: &(dyn Fn() + Sync),
) -> Result<CameraRun, CameraRunError> {
    let video_err = |source| CameraRunError::Video { camera: name.to_owned(), source };
    // The decoder's YUV: the estimator converts only the pixels it samples (the same bytes as
    // ffmpeg's RGB would be); the snapshot is converted whole, once.
    let mut source = VideoSource::open_as(path, VideoOptions::default(), Pixels::Yuv420).map_err(video_err)?;
    let mut est = PoseEstimator::new(cfg).map_err(|source| CameraRunError::Pose { camera: name.to_owned(), source })?;
    let mut frame = source.new_yuv420_frame();
    let capacity = source.info().frames.unwrap_or(0) as usize;
    let mut run = CameraRun {
        name: name.to_owned(),
        size_px: (frame.width, frame.height),
        people: Vec::with_capacity(capacity),
        snapshot: None,
        pose_ms: Vec::with_capacity(capacity),
        decode_ms: Vec::with_capacity(capacity),
        counters: Counters::default(),
    };
    loop {
        if max_frames.is_some_and(|m| run.people.len() as u64 >= m) {
            break;
        }
        let t0 = Instant::now();
        if !source.read_yuv420_into(&mut frame).map_err(video_err)? {
            break;
        }
        let t1 = Instant::now();
        let person =
            est.estimate(&frame, mode).map_err(|source| CameraRunError::Pose { camera: name.to_owned(), source })?;
        run.decode_ms.push((t1 - t0).as_secs_f64() * 1e3);
        run.pose_ms.push(t1.elapsed().as_secs_f64() * 1e3);
        if frame.sequence == snapshot_index {
            run.snapshot = Some(frame.to_rgb());
        }
        run.people.push(person);
        on_frame();
    }
    run.counters = est.counters();
    Ok(run)
}
