//! `hrc-guard run <appliance.toml>`: the daemon. Starts every thread of the appliance, then waits
//! for SIGTERM/SIGINT, on which the outputs go to STOP before the process ends.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;

use crate::activity::model::ModelFile;
use crate::appliance::incident::{IncidentRecorder, IncidentSettings};
use crate::appliance::outputs::Outputs;
use crate::appliance::person::{PersonState, check_activity_rate};
use crate::appliance::pipeline::Pipeline;
use crate::appliance::recording::{CameraInfo, Manifest};
use crate::appliance::shared::Shared;
use crate::appliance::stage::{Absent, BlazePose, Pose2dStage, Recorded};
use crate::appliance::{ApplianceConfig, capture, metrics, notify::Notifier};
use crate::fusion::FusionConfig;
use crate::safety::config::GpioMode;
use crate::safety::{Engine, MAX_CAMERAS, SafetyConfig};
use crate::tracking::{Tracker, TrackerConfig};

/// The pipeline thread's stack: its per-cycle state is a few hundred KiB of fixed arrays.
pub const PIPELINE_STACK_BYTES: usize = 16 << 20;

/// Square-wave rate of a toggling stop line when the config gives none, Hz.
pub const DEFAULT_TOGGLE_HZ: f64 = 10.0;

/// Options of `run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The appliance config (capture, 2D stage, outputs, supervisor; it names the safety config).
    #[arg(default_value = "/etc/hrc-guard/appliance.toml")]
    pub config: PathBuf,
}

static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    TERMINATE.store(true, Ordering::Relaxed);
}

fn install_signal_handlers() {
    for sig in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: the handler only stores to a static atomic, which is async-signal-safe.
        unsafe { libc::signal(sig, on_signal as *const () as libc::sighandler_t) };
    }
}

/// The recording's camera list for the configured cameras `(name, device)`.
pub fn camera_infos(cams: &[(String, String)], cfg: &ApplianceConfig) -> Vec<CameraInfo> {
    cams.iter()
        .map(|(name, device)| CameraInfo {
            name: name.clone(),
            device: device.clone(),
            width: cfg.capture.width,
            height: cfg.capture.height,
        })
        .collect()
}

/// The appliance config, the safety config it names, and that config's cameras.
type Configs = (ApplianceConfig, SafetyConfig, Vec<(String, String)>);

/// The appliance config at `path`, the safety config it names, and that config's cameras
/// (name, device path): 1 to [`MAX_CAMERAS`] of them.
pub fn load_configs(path: &std::path::Path) -> Result<Configs> {
    let cfg = ApplianceConfig::load(path)?;
    let safety = SafetyConfig::load(&cfg.safety).with_context(|| format!("{}: safety config", cfg.safety.display()))?;
    let cams: Vec<(String, String)> =
        safety.cameras.camera.iter().map(|c| (c.name.clone(), c.device.clone())).collect();
    if cams.is_empty() || cams.len() > MAX_CAMERAS {
        bail!("{}: {} cameras configured, need 1..={MAX_CAMERAS}", cfg.safety.display(), cams.len());
    }
    Ok((cfg, safety, cams))
}

/// Starts one capture thread per configured camera (opened by its stable path, at the configured
/// size, rate and format; a camera silent for `camera_stale_ms` times out); their frame events
/// arrive on the returned channel, which closes when every capture thread is gone.
pub fn spawn_capture(
    cams: &[(String, String)],
    cfg: &ApplianceConfig,
    safety: &SafetyConfig,
    shared: &Arc<Shared>,
) -> Result<std::sync::mpsc::Receiver<capture::FrameEvent>> {
    let format = hal::v4l2::PixelFormat::from_name(&cfg.capture.format).context("capture.format")?;
    let (tx, rx) = std::sync::mpsc::sync_channel(64);
    for (i, (name, device)) in cams.iter().enumerate() {
        let cc = hal::v4l2::CameraConfig {
            path: device.into(),
            width: cfg.capture.width,
            height: cfg.capture.height,
            fps: cfg.capture.fps,
            format,
            timeout_ms: (safety.faults.camera_stale_ms as u32).max(50),
        };
        let (shared, tx) = (Arc::clone(shared), tx.clone());
        std::thread::Builder::new().name(format!("capture-{name}")).spawn(move || capture::run(i, cc, shared, tx))?;
    }
    Ok(rx)
}

/// The rig calibration the config names, if any.
pub fn load_rig(cfg: &ApplianceConfig) -> Result<Option<calibration::rig::Rig>> {
    Ok(match &cfg.pose2d.calibration {
        Some(p) => Some(
            calibration::RigSource::Pose2Sim(p.clone())
                .load()
                .with_context(|| format!("{}: calibration", p.display()))?,
        ),
        None => None,
    })
}

/// The configured 2D stage for cameras `names`.
pub fn load_stage(
    cfg: &ApplianceConfig,
    rig: Option<&calibration::rig::Rig>,
    names: &[String],
) -> Result<Box<dyn Pose2dStage>> {
    Ok(match cfg.pose2d.stage.as_str() {
        "recorded" => {
            let dir = cfg.pose2d.detections.as_ref().context("pose2d.detections")?;
            tracing::warn!(
                "2D stage: RECORDED detections from {} replayed onto the live frames (not inference on the images: commissioning and tests only)",
                dir.display()
            );
            Box::new(Recorded::load(dir, rig.context("pose2d.calibration")?, names)?)
        }
        "blazepose" => {
            let pcfg = cfg.pose2d.runtime();
            tracing::info!(
                max_persons = pcfg.max_persons,
                max_landmark_runs = pcfg.max_landmark_runs,
                detect_every_frames = pcfg.detect_every_frames,
                detector_tile_px = pcfg.detector_tile_px,
                "2D stage: BlazePose, every person per camera (landmark runs capped per frame; persons within reach of a WARN or STOP, or not yet tracked, on every frame)"
            );
            Box::new(BlazePose::load(&pcfg, names.len(), cfg.capture.width, cfg.capture.height)?)
        }
        _ => {
            tracing::warn!("2D stage: absent (no pose model installed): the engine holds STOP (model_missing)");
            Box::new(Absent)
        }
    })
}

/// The per-person slots' activity model, if configured and usable at the capture rate: the model
/// and every how many poses it is fed.
pub fn load_activity(cfg: &ApplianceConfig) -> Result<Option<(ModelFile, u32)>> {
    let Some(a) = &cfg.activity else {
        tracing::warn!(
            "activity: no [activity] model configured: every person's activity is unknown (base separation)"
        );
        return Ok(None);
    };
    let model = ModelFile::load(&a.model).with_context(|| format!("activity.model = {}", a.model.display()))?;
    let every = check_activity_rate(&model, cfg.capture.fps)
        .map_err(|e| anyhow::anyhow!("activity.model = {}: {e}", a.model.display()))?;
    tracing::info!(model = %a.model.display(), members = model.members.len(), every, "activity: one window per tracked person");
    Ok(Some((model, every)))
}

/// The tracker for `rig` (every person: association, one particle filter and one activity
/// window each, all made here) and each appliance camera's rig index.
pub fn build_tracker(
    cfg: &ApplianceConfig,
    rig: &calibration::rig::Rig,
    names: &[String],
) -> Result<(Box<Tracker<PersonState>>, [usize; MAX_CAMERAS])> {
    let mut idx = [0usize; MAX_CAMERAS];
    for (i, n) in names.iter().enumerate() {
        idx[i] = rig.index_of_loose(n).with_context(|| format!("camera {n}: not in the calibration"))?;
    }
    // Live cameras are not synchronised: a frame up to the set tolerance plus one frame period
    // older than the filter's time is still applied (at the filter's time), not dropped.
    let window_ms = cfg.capture.frame_set_tolerance_ms + 1000.0 / f64::from(cfg.capture.fps);
    let fc = FusionConfig {
        particles_per_joint: cfg.fusion.particles_per_joint,
        observation_window_ms: window_ms.max(FusionConfig::default().observation_window_ms),
        ..FusionConfig::default()
    };
    let tc = TrackerConfig { max_tracks: cfg.fusion.max_tracks, ..TrackerConfig::default() };
    let activity = load_activity(cfg)?;
    let tracker = Tracker::new(rig, tc, fc, || match &activity {
        Some((m, every)) => PersonState::with_model(m, *every),
        None => PersonState::without_activity(),
    })
    .context("tracker")?;
    Ok((Box::new(tracker), idx))
}

/// Runs the daemon.
pub fn run(a: RunArgs) -> Result<()> {
    let (cfg, safety, cams) = load_configs(&a.config)?;
    let names: Vec<String> = cams.iter().map(|c| c.0.clone()).collect();
    let rig = load_rig(&cfg)?;
    let stage = load_stage(&cfg, rig.as_ref(), &names)?;
    let tracker = match &rig {
        Some(rig) => Some(build_tracker(&cfg, rig, &names)?),
        None => None,
    };

    // Outputs first: they start in STOP, before any camera is opened.
    let gpio = match &safety.outputs.gpio {
        Some(g) => {
            let mode = match g.mode {
                GpioMode::Toggle => hal::gpio::StopLineMode::Dynamic { hz: g.toggle_hz.unwrap_or(DEFAULT_TOGGLE_HZ) },
                GpioMode::Level => hal::gpio::StopLineMode::Level,
            };
            Some(hal::gpio::GpioOutput::open(hal::gpio::GpioConfig {
                chip: g.chip.clone().into(),
                stop_line: g.line,
                warn_line: g.warn_line,
                mode,
            })?)
        }
        None => None,
    };
    let can = match &safety.outputs.can {
        Some(c) => {
            if c.extended || c.id >= 0x7FF {
                bail!("outputs.can.id {:#x}: the safety message and its inverted copy (id + 1) use 11-bit ids", c.id);
            }
            Some(hal::can::CanOutput::open(&c.interface, c.id as u16)?)
        }
        None => None,
    };
    let cycle_ns = u64::from(safety.outputs.can.as_ref().map_or(20, |c| c.period_ms)) * 1_000_000;
    let tick_ns = match safety.outputs.gpio.as_ref().filter(|g| g.mode == GpioMode::Toggle) {
        // Four looks per half wave keep the square wave's edges within a quarter period.
        Some(g) => cycle_ns.min((0.125e9 / g.toggle_hz.unwrap_or(DEFAULT_TOGGLE_HZ)) as u64),
        None => cycle_ns,
    };
    let outputs = Outputs {
        gpio,
        can,
        cycle_ns,
        tick_ns,
        pipeline_deadline_ns: (cfg.supervisor.pipeline_deadline_ms * 1e6) as u64,
        capture_deadline_ns: (cfg.supervisor.capture_deadline_ms * 1e6) as u64,
    };

    install_signal_handlers();
    let start_ns = hal::clock::kernel_monotonic_ns();
    let shared = Arc::new(Shared::new(&cams, cfg.capture.width, cfg.capture.height));
    let notifier = Notifier::from_env();
    let out_thread = {
        let shared = Arc::clone(&shared);
        std::thread::Builder::new().name("outputs".into()).spawn(move || outputs.run(shared, notifier))?
    };
    let rx = spawn_capture(&cams, &cfg, &safety, &shared)?;
    let incident = match &cfg.incident {
        Some(i) => {
            let mib = i.memory_mib(cams.len(), cfg.capture.width, cfg.capture.height, cfg.capture.fps);
            if mib > i.max_memory_mib {
                bail!(
                    "{}: incident: {} s of {}x{} frames at {} fps from {} cameras need {mib:.0} MiB (two rings), over \
                     incident.max_memory_mib = {}; shorten incident.seconds or set incident.frames = false",
                    a.config.display(),
                    i.seconds,
                    cfg.capture.width,
                    cfg.capture.height,
                    cfg.capture.fps,
                    cams.len(),
                    i.max_memory_mib
                );
            }
            let settings = IncidentSettings { dir: i.dir.clone(), seconds: i.seconds, frames: i.frames };
            let manifest =
                Manifest::new("incident", cfg.capture.fps, i.frames, stage.name(), camera_infos(&cams, &cfg));
            Some(IncidentRecorder::start(&settings, manifest, Arc::clone(&shared))?)
        }
        None => None,
    };
    // The models and the rings are in memory now: what a SIGKILL leaves the kernel to free.
    crate::appliance::memory::log_start_up();
    let pipeline = Pipeline {
        shared: Arc::clone(&shared),
        rx,
        stage,
        tracker,
        engine: Engine::new(safety),
        fps: cfg.capture.fps,
        tolerance_ns: (cfg.capture.frame_set_tolerance_ms * 1e6) as u64,
        frozen_after_frames: cfg.capture.frozen_after_frames,
        pose2d_budget_us: (cfg.supervisor.pose2d_budget_ms * 1e3) as u64,
        fusion_budget_us: (cfg.supervisor.fusion_budget_ms * 1e3) as u64,
        incident,
    };
    // The per-cycle state lives on the pipeline thread's stack (fixed arrays, no heap per frame).
    std::thread::Builder::new()
        .name("pipeline".into())
        .stack_size(PIPELINE_STACK_BYTES)
        .spawn(move || pipeline.run())?;
    if let Some(addr) = &cfg.metrics_addr {
        let listener = std::net::TcpListener::bind(addr).with_context(|| format!("metrics on {addr}"))?;
        let shared = Arc::clone(&shared);
        std::thread::Builder::new().name("metrics".into()).spawn(move || metrics::serve(listener, shared, start_ns))?;
    }
    tracing::info!(cameras = cams.len(), "hrc-guard running");
    while !TERMINATE.load(Ordering::Relaxed) && !out_thread.is_finished() {
        std::thread::sleep(Duration::from_millis(50));
    }
    shared.shutdown.store(true, Ordering::Relaxed);
    let _ = out_thread.join();
    tracing::info!("stopped: outputs left in STOP");
    Ok(())
}
