//! `hrc-guard detect`: 2D pose on a video file or an image folder, printed per frame (15 joints in
//! DESIGN.md order as [x_px, y_px, confidence], or null for no person), for comparison with other
//! tools. `--static` runs the detector on every frame (MediaPipe's static_image_mode).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use hal::frame::{Frame, Image, Yuv420Frame};

use crate::pose2d::{Mode, Person, Pose2dConfig, PoseEstimator};

/// Options of `detect`.
#[derive(Debug, Args)]
pub struct DetectArgs {
    /// A video file (decoded by the system ffmpeg).
    #[arg(long, conflicts_with = "images", required_unless_present = "images")]
    pub video: Option<PathBuf>,
    /// A folder of PNG/JPEG images, in name order.
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// The detector on every frame, no tracking.
    #[arg(long = "static")]
    pub static_mode: bool,
    /// Config file whose [pose2d] table says where ONNX Runtime and the models are.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Stop after this many frames.
    #[arg(long)]
    pub max_frames: Option<u64>,
    /// Several people per frame: run the landmark model on up to this many persons (1..=8; more
    /// found are counted as dropped). Without it, one person (the best detection).
    #[arg(long, conflicts_with = "static_mode")]
    pub max_persons: Option<usize>,
    /// With --max-persons: the detector looks for newcomers every this many frames, one square
    /// (whole frame or tile) at a time (0 = only when a person is lost); default from the config (5).
    #[arg(long, requires = "max_persons")]
    pub detect_every: Option<u32>,
    /// With --max-persons: at most this many tracked persons get a landmark run per frame (0 = no
    /// cap); over it they take turns and a person not run on a frame is not in that frame's output
    /// (default from the config: 2).
    #[arg(long, requires = "max_persons")]
    pub max_landmark_runs: Option<usize>,
    /// With --max-persons: this video's camera index in the rig (0 = first), which staggers the
    /// capped schedule as `run` does for its cameras (each starts its round-robin at another
    /// person); give each camera of a rig its own to reproduce `run`.
    #[arg(long, requires = "max_persons", default_value_t = 0)]
    pub camera_index: usize,
    /// Also write OpenPose JSON (BODY_25B layout, every person found) to <dir>/<video stem>_json/,
    /// one file per frame, readable by `eval fusion --detections openpose:<dir>`.
    #[arg(long, requires = "max_persons")]
    pub openpose_out: Option<PathBuf>,
    /// Print one JSON document (otherwise a one-line summary per frame).
    #[arg(long)]
    pub json: bool,
}

/// A frame of either source: a video's decoder output as YUV 4:2:0 (the 2D pose stage converts only
/// the pixels it samples), an image folder's RGB.
pub enum SourceFrame {
    /// From an image folder.
    Rgb(Frame),
    /// From a video.
    Yuv420(Yuv420Frame),
}

impl SourceFrame {
    /// The frame as the 2D pose stage reads it.
    pub fn image(&self) -> Image<'_> {
        match self {
            SourceFrame::Rgb(f) => Image::Rgb(f),
            SourceFrame::Yuv420(f) => Image::Yuv420(f),
        }
    }
}

impl<'a> From<&'a SourceFrame> for Image<'a> {
    fn from(f: &'a SourceFrame) -> Image<'a> {
        f.image()
    }
}

/// A frame source of either kind.
pub enum Source {
    /// A video file.
    Video(hal::video::VideoSource),
    /// An image folder.
    Images(hal::image_folder::ImageFolder),
}

impl Source {
    /// Opens the video or the folder.
    pub fn open(video: Option<&PathBuf>, images: Option<&PathBuf>) -> Result<Source> {
        match (video, images) {
            (Some(v), _) => Ok(Source::Video(hal::video::VideoSource::open_as(
                v,
                hal::video::VideoOptions::default(),
                hal::video::Pixels::Yuv420,
            )?)),
            (None, Some(d)) => Ok(Source::Images(hal::image_folder::ImageFolder::open(d, 1.0)?)),
            (None, None) => anyhow::bail!("give --video or --images"),
        }
    }

    /// A buffer of the source's frame size and pixel layout.
    pub fn new_frame(&self) -> SourceFrame {
        match self {
            Source::Video(v) if v.pixels() == hal::video::Pixels::Rgb24 => SourceFrame::Rgb(v.new_frame()),
            Source::Video(v) => SourceFrame::Yuv420(v.new_yuv420_frame()),
            Source::Images(i) => SourceFrame::Rgb(i.new_frame()),
        }
    }

    /// The next frame; `false` at the end.
    pub fn read_into(&mut self, f: &mut SourceFrame) -> Result<bool> {
        Ok(match (self, f) {
            (Source::Video(v), SourceFrame::Yuv420(f)) => v.read_yuv420_into(f)?,
            (Source::Images(i), SourceFrame::Rgb(f)) => i.read_into(f)?,
            (Source::Video(v), SourceFrame::Rgb(f)) => v.read_into(f)?,
            _ => anyhow::bail!("internal: a frame buffer of the other source kind"),
        })
    }

    /// Frames the source says it has, if known.
    pub fn len_hint(&self) -> Option<u64> {
        match self {
            Source::Video(v) => v.info().frames,
            Source::Images(i) => Some(i.len() as u64),
        }
    }
}

/// The pose2d config: from `--config`'s [pose2d] table, or the defaults (the provisioning cache).
pub fn load_config(path: Option<&PathBuf>) -> Result<Pose2dConfig> {
    Ok(match path {
        Some(p) => Pose2dConfig::from_file(p)?,
        None => Pose2dConfig::default(),
    })
}

/// One frame's joints as JSON: 15 [x, y, confidence] or null.
pub fn joints_json(p: Option<&Person>) -> serde_json::Value {
    match p {
        None => serde_json::Value::Null,
        Some(p) => serde_json::Value::Array(
            p.joints
                .iter()
                .map(|k| {
                    let r = |v: f64, s: f64| serde_json::json!((v * s).round() / s);
                    serde_json::Value::Array(vec![r(k.x_px, 1000.0), r(k.y_px, 1000.0), r(k.confidence, 10000.0)])
                })
                .collect(),
        ),
    }
}

/// Runs `detect`.
pub fn run(a: DetectArgs) -> Result<()> {
    if a.max_persons.is_some() {
        return crate::cli::detect_multi::run(a);
    }
    let cfg = load_config(a.config.as_ref())?;
    let mut source = Source::open(a.video.as_ref(), a.images.as_ref())?;
    let mut est = PoseEstimator::new(&cfg).context("starting the 2D pose stage")?;
    let mode = if a.static_mode { Mode::Static } else { Mode::Tracking };
    let mut frame = source.new_frame();
    let bar = crate::eval::progress(source.len_hint().unwrap_or(0), "2D pose");
    let mut frames = Vec::new();
    let mut ms = Vec::new();
    let mut cpu_ms = Vec::new();
    while a.max_frames.is_none_or(|m| (frames.len() as u64) < m) && source.read_into(&mut frame)? {
        let t = Instant::now();
        let c0 = thread_cpu_ns();
        let image = frame.image();
        let person = est.estimate(image, mode).with_context(|| format!("frame {}", image.sequence()))?;
        ms.push(t.elapsed().as_secs_f64() * 1000.0);
        if let (Some(a), Some(b)) = (c0, thread_cpu_ns()) {
            cpu_ms.push((b.saturating_sub(a)) as f64 * 1e-6);
        }
        bar.inc(1);
        if !a.json {
            match &person {
                Some(p) => println!(
                    "frame {:4}: person, presence {:.2}, nose ({:.1}, {:.1}) px{}",
                    frame.image().sequence(),
                    p.presence,
                    p.joints[0].x_px,
                    p.joints[0].y_px,
                    if p.detection_score.is_some() { ", detector" } else { "" }
                ),
                None => println!("frame {:4}: no person", frame.image().sequence()),
            }
        }
        frames.push(serde_json::json!({"index": frame.image().sequence(), "joints": joints_json(person.as_ref())}));
    }
    bar.finish_and_clear();
    let c = est.counters();
    tracing::info!(
        "{} frames, {} detector runs, {} landmark runs, {} without a person; pose2d {:.1} ms per frame (mean, decode excluded)",
        c.frames,
        c.detector_runs,
        c.landmark_runs,
        c.no_person,
        crate::eval::mean(&ms)
    );
    if a.json {
        let doc = serde_json::json!({
            "source": a.video.as_ref().or(a.images.as_ref()).map(|p| p.display().to_string()),
            "mode": if a.static_mode { "static" } else { "tracking" },
            "width": frame.image().width(),
            "height": frame.image().height(),
            "joint_names": crate::skeleton::Joint::ALL.iter().map(|j| j.name()).collect::<Vec<_>>(),
            "detector_runs": c.detector_runs,
            "pose2d_ms_mean": crate::eval::num(crate::eval::mean(&ms)),
            "pose2d_ms_median": crate::eval::num(crate::eval::median(&ms)),
            "pose2d_thread_cpu_ms_median": crate::eval::num(crate::eval::median(&cpu_ms)),
            "frames": frames,
        });
        println!("{}", serde_json::to_string(&doc)?);
    }
    Ok(())
}

/// CPU time this thread has run, ns (Linux `/proc/thread-self/schedstat`): with one intra-op thread
/// per session, inference runs on the calling thread, so this is the pose2d cost without the time
/// other processes on a shared machine take from it. `None` where the file does not exist.
pub(crate) fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat").ok()?.split_whitespace().next()?.parse().ok()
}
