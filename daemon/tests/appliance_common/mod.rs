//! The appliance pipeline fed as the capture threads feed it, from the four bundled demo videos
//! (Pose2Sim balancing trial, real pixels, every third pixel kept), with the trial's recorded 2D
//! detections, the particle filter and the safety engine as in `hrc-guard run`, and incident
//! records on. Shared by the appliance integration tests; not a test target itself.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::{SyncSender, sync_channel};
use std::time::{Duration, Instant};

use calibration::RigSource;
use hal::can::WireState;
use hal::clock::kernel_monotonic_ns;
use hal::frame::Frame;
use hal::video::VideoSource;
use hrc_guard::appliance::capture::FrameEvent;
use hrc_guard::appliance::frameset::Member;
use hrc_guard::appliance::incident::{IncidentRecorder, IncidentSettings};
use hrc_guard::appliance::person::PersonState;
use hrc_guard::appliance::pipeline::{Pipeline, Running};
use hrc_guard::appliance::recording::{CameraInfo, Manifest};
use hrc_guard::appliance::shared::Shared;
use hrc_guard::appliance::stage::{Pose2dStage, Recorded};
use hrc_guard::fusion::FusionConfig;
use hrc_guard::safety::{Engine, MAX_CAMERAS, SafetyConfig};
use hrc_guard::tracking::{Tracker, TrackerConfig};

pub const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
pub const NAMES: [&str; 4] = ["cam01", "cam02", "cam03", "cam04"];
pub const FPS: u32 = 15;
pub const STEP: usize = 3;
pub const W: u32 = 1080 / STEP as u32;
pub const H: u32 = 1920 / STEP as u32;

/// Every STEP-th pixel of the top-left 1080x1920 of `src`.
pub fn shrink(src: &Frame, out: &mut Frame) {
    for y in 0..H as usize {
        for x in 0..W as usize {
            let s = ((y * STEP) * src.width as usize + x * STEP) * 3;
            let d = (y * W as usize + x) * 3;
            out.rgb[d..d + 3].copy_from_slice(&src.rgb[s..s + 3]);
        }
    }
}

pub struct Rig {
    pub shared: Arc<Shared>,
    pub tx: SyncSender<FrameEvent>,
    pub run: Running,
    pub videos: Vec<VideoSource>,
    pub raw: Vec<Frame>,
    pub seq: u64,
    /// (camera, sequence) -> the pixels fed.
    pub fed: HashMap<(usize, u64), Vec<u8>>,
}

/// One real-time rig at a time per test binary: each ticks four video decoders and a pipeline at
/// the frame rate, and two at once on a 2-core machine miss frame periods (a frame_gap STOP)
/// that the test did not cause. Hold the guard for the whole test.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

pub fn rig(incident_dir: PathBuf) -> Rig {
    rig_with(incident_dir, "pose-associated", guest_safety(), TrackerConfig::default().max_tracks)
}

/// The VM guest's safety config (the robot far from the recording's people).
pub fn guest_safety() -> SafetyConfig {
    SafetyConfig::load(&Path::new(ROOT).join("tests/vm/guest/safety.toml")).unwrap()
}

/// As [`rig`], replaying the recorded 2D detections of `data/pose2sim-demo/<detections>`
/// (`pose-associated`: the participant only; `pose`: OpenPose's raw output, bystanders too),
/// deciding with `safety`, tracking at most `max_tracks` persons.
pub fn rig_with(incident_dir: PathBuf, detections: &str, safety: SafetyConfig, max_tracks: usize) -> Rig {
    rig_with_stage(incident_dir, detections, safety, max_tracks, |s| Box::new(s))
}

/// As [`rig_with`], the replaying stage wrapped by `wrap` (to watch what the pipeline tells it).
pub fn rig_with_stage(
    incident_dir: PathBuf,
    detections: &str,
    safety: SafetyConfig,
    max_tracks: usize,
    wrap: impl FnOnce(Recorded) -> Box<dyn Pose2dStage>,
) -> Rig {
    let cams: Vec<(String, String)> = NAMES.iter().map(|n| (n.to_string(), format!("{n}.mp4"))).collect();
    let shared = Arc::new(Shared::new(&cams, W, H));
    let demo = Path::new(ROOT).join("data/pose2sim-demo");
    let rig = RigSource::Pose2Sim(demo.join("calibration/Calib_qualisys.toml")).load().unwrap();
    let names: Vec<String> = NAMES.iter().map(|s| s.to_string()).collect();
    let stage = Recorded::load(&demo.join(detections), &rig, &names).unwrap();
    let mut idx = [0usize; MAX_CAMERAS];
    for (i, n) in names.iter().enumerate() {
        idx[i] = rig.index_of_loose(n).unwrap();
    }
    let fc = FusionConfig { particles_per_joint: 64, observation_window_ms: 110.0, ..FusionConfig::default() };
    let tc = TrackerConfig { max_tracks, ..TrackerConfig::default() };
    let tracker = Tracker::new(&rig, tc, fc, PersonState::without_activity).unwrap();
    let infos: Vec<CameraInfo> =
        cams.iter().map(|(n, d)| CameraInfo { name: n.clone(), device: d.clone(), width: W, height: H }).collect();
    let settings = IncidentSettings { dir: incident_dir, seconds: 1.0, frames: true };
    let incident = IncidentRecorder::start(
        &settings,
        Manifest::new("incident", FPS, true, "recorded", infos),
        Arc::clone(&shared),
    )
    .unwrap();
    let (tx, rx) = sync_channel(64);
    let pipeline = Pipeline {
        shared: Arc::clone(&shared),
        rx,
        stage: wrap(stage),
        tracker: Some((Box::new(tracker), idx)),
        engine: Engine::new(safety),
        fps: FPS,
        tolerance_ns: 40_000_000,
        frozen_after_frames: 5,
        pose2d_budget_us: 80_000,
        fusion_budget_us: 200_000,
        incident: Some(incident),
    };
    let videos: Vec<VideoSource> =
        NAMES.iter().map(|n| VideoSource::open(&demo.join(format!("videos/{n}.mp4"))).unwrap()).collect();
    let raw = videos.iter().map(VideoSource::new_frame).collect();
    Rig { shared, tx, run: pipeline.start(), videos, raw, seq: 0, fed: HashMap::new() }
}

impl Rig {
    /// One frame period: each connected camera delivers its next video frame, then one pipeline
    /// cycle runs.
    pub fn tick(&mut self, unplugged: Option<usize>) {
        self.tick_with(unplugged, |r| assert!(r.step()));
    }

    /// As [`Rig::tick`], the pipeline cycle run by `cycle`.
    pub fn tick_with(&mut self, unplugged: Option<usize>, cycle: impl FnOnce(&mut Running)) {
        let t_next = Instant::now() + Duration::from_nanos(1_000_000_000 / u64::from(FPS));
        for (c, name) in NAMES.iter().enumerate() {
            let cam = &self.shared.cameras[c];
            if unplugged == Some(c) {
                cam.connected.store(false, Relaxed);
                continue;
            }
            assert!(self.videos[c].read_into(&mut self.raw[c]).unwrap(), "{name}: video too short");
            let mut f = Frame::new(W, H);
            shrink(&self.raw[c], &mut f);
            f.timestamp_ns = kernel_monotonic_ns();
            f.sequence = self.seq;
            self.fed.insert((c, self.seq), f.rgb.clone());
            let ts = f.timestamp_ns;
            *cam.latest.lock().unwrap() = f;
            cam.last_frame_ns.store(ts, Relaxed);
            cam.connected.store(true, Relaxed);
            cam.heartbeat_ns.store(ts, Relaxed);
            self.tx.send((c, Member { timestamp_ns: ts, slot: self.seq as u32 })).unwrap();
        }
        self.seq += 1;
        cycle(&mut self.run);
        // The outputs follow the engine here (no supervisor fault in this test).
        self.shared.output.store(&self.shared.decision.load());
        std::thread::sleep(t_next.saturating_duration_since(Instant::now()));
    }

    /// Runs until the engine says RUN (at most 60 frames).
    pub fn reach_run(&mut self) {
        for _ in 0..60 {
            self.tick(None);
            if self.shared.decision.load().state == WireState::Run {
                return;
            }
        }
        panic!("no RUN within 60 frames: {:?}", self.shared.decision.load());
    }
}
