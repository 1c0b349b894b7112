//! `hrc-guard record <appliance.toml> --out DIR`: writes synchronized frame sets to disk for later
//! replay and training, in the recording format of `appliance::recording` (frames as RGB24, and
//! the 2D stage's detections when the configured stage produces them). Sources: the configured
//! V4L2 cameras (capture threads and frame-set assembler exactly as in `run`; the outputs are not
//! driven: stop the daemon first, a camera streams to one process) or, with `--videos DIR`, one
//! video file per camera named like it (`DIR/cam01.mp4`, ...), read in lock-step.
//!
//! Each segment (one second of sets by default) is fsynced and renamed when it closes, so a crash
//! or power loss keeps every closed segment. A full disk or an unwritable folder ends the command
//! with an error naming the file; what was closed before stays readable.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering, Ordering::Relaxed};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use hal::frame::Frame;

use crate::appliance::capture;
use crate::appliance::frameset::{Assembler, FrameSet, Member};
use crate::appliance::recording::{
    CameraInfo, FrameStamp, Manifest, MemberRecord, RecordingWriter, SetHeader, persons_record,
};
use crate::appliance::shared::Shared;
use crate::appliance::stage::Pose2dStage;
use crate::safety::MAX_CAMERAS;
use crate::tracking::CameraPersons;

/// Options of `record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The appliance config (capture settings and 2D stage; it names the safety config's cameras).
    #[arg(default_value = "/etc/hrc-guard/appliance.toml")]
    pub config: PathBuf,
    /// The recording's folder (created; an existing non-empty folder is refused).
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM or the videos end).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Stop after this many frame sets.
    #[arg(long)]
    pub max_sets: Option<u64>,
    /// Replay source: one video per camera, `DIR/<camera name>.<ext>`, instead of the V4L2 devices.
    #[arg(long)]
    pub videos: Option<PathBuf>,
    /// Keep the 2D detections and set timing only, no pixels.
    #[arg(long)]
    pub no_frames: bool,
    /// Sets per segment (a segment is made durable when it closes); default one second of sets.
    #[arg(long)]
    pub segment_sets: Option<u64>,
    /// Print one JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    TERMINATE.store(true, Ordering::Relaxed);
}

/// Where the frames come from.
enum Source {
    /// Capture threads into `Shared`, events on the channel.
    Live(std::sync::mpsc::Receiver<capture::FrameEvent>),
    /// Video files, lock-step.
    Videos(Vec<hal::video::VideoSource>),
}

fn find_video(dir: &Path, name: &str) -> Result<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: video folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_stem().and_then(|s| s.to_str()) == Some(name) && p.is_file())
        .collect();
    found.sort();
    found.into_iter().next().with_context(|| format!("{}: no video named {name}.* for camera {name}", dir.display()))
}

/// Runs `record`.
pub fn run(a: RecordArgs) -> Result<()> {
    let (cfg, safety, cams) = super::run::load_configs(&a.config)?;
    if let Some(d) = a.duration_s
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--duration-s {d}: must be > 0");
    }
    let names: Vec<String> = cams.iter().map(|c| c.0.clone()).collect();
    let rig = super::run::load_rig(&cfg)?;
    let mut stage: Box<dyn Pose2dStage> = super::run::load_stage(&cfg, rig.as_ref(), &names)?;
    let frames = !a.no_frames;

    let (infos, fps, shared, mut source) = match &a.videos {
        Some(dir) => {
            let mut videos = Vec::new();
            let mut infos = Vec::new();
            for (name, _) in &cams {
                let path = find_video(dir, name)?;
                let v = hal::video::VideoSource::open(&path)?;
                infos.push(CameraInfo {
                    name: name.clone(),
                    device: path.display().to_string(),
                    width: v.info().width,
                    height: v.info().height,
                });
                videos.push(v);
            }
            let fps = videos[0].info().fps.round().max(1.0) as u32;
            let shared = Arc::new(Shared::new(&cams, infos[0].width, infos[0].height));
            for (cam, info) in shared.cameras.iter().zip(&infos) {
                // Each camera's buffer at its own video's size (frames are swapped, not copied).
                if let Ok(mut latest) = cam.latest.lock() {
                    *latest = Frame::new(info.width, info.height);
                }
            }
            (infos, fps, shared, Source::Videos(videos))
        }
        None => {
            let infos = super::run::camera_infos(&cams, &cfg);
            let shared = Arc::new(Shared::new(&cams, cfg.capture.width, cfg.capture.height));
            let rx = super::run::spawn_capture(&cams, &cfg, &safety, &shared)?;
            (infos, cfg.capture.fps, shared, Source::Live(rx))
        }
    };
    let detections = stage.present();
    let manifest = Manifest::new("record", fps, frames, if detections { stage.name() } else { "absent" }, infos);
    let mut writer = RecordingWriter::create(&a.out, manifest, a.segment_sets.unwrap_or(u64::from(fps)))?;
    for sig in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: the handler only stores to a static atomic, which is async-signal-safe.
        unsafe { libc::signal(sig, on_signal as *const () as libc::sighandler_t) };
    }

    let n = cams.len();
    let tolerance_ns = (cfg.capture.frame_set_tolerance_ms * 1e6) as u64;
    let mut assembler = Assembler::new(n, tolerance_ns);
    let mut poses: [CameraPersons; MAX_CAMERAS] = std::array::from_fn(|_| CameraPersons::empty(0));
    let mut copies: Vec<Frame> = writer.manifest().cameras.iter().map(|c| Frame::new(c.width, c.height)).collect();
    let mut decoded: Vec<Frame> = writer.manifest().cameras.iter().map(|c| Frame::new(c.width, c.height)).collect();
    let bar = match (a.max_sets, a.duration_s) {
        (Some(m), _) => indicatif::ProgressBar::new(m),
        (None, Some(d)) => indicatif::ProgressBar::new((d * f64::from(fps)).ceil() as u64),
        _ => indicatif::ProgressBar::new_spinner(),
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("recording [{bar:30}] {pos} sets {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let t0 = Instant::now();
    let deadline = a.duration_s.map(|d| t0 + Duration::from_secs_f64(d));
    let ended = loop {
        if TERMINATE.load(Relaxed) {
            break Ok("signal");
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            break Ok("duration");
        }
        if a.max_sets.is_some_and(|m| writer.sets() >= m) {
            break Ok("max_sets");
        }
        let set: Option<FrameSet> = match &mut source {
            Source::Live(rx) => {
                match rx.recv_timeout(Duration::from_millis(200)) {
                    Ok((c, m)) => assembler.push(c, m),
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                    Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                        break Err(anyhow::anyhow!("every capture thread ended"));
                    }
                }
                while let Ok((c, m)) = rx.try_recv() {
                    assembler.push(c, m);
                }
                for (c, cam) in shared.cameras.iter().enumerate() {
                    if !cam.connected.load(Relaxed) {
                        assembler.clear(c);
                    }
                }
                assembler.assemble(1)
            }
            Source::Videos(videos) => {
                let mut all = Ok(true);
                for (c, v) in videos.iter_mut().enumerate() {
                    match v.read_into(&mut decoded[c]) {
                        Ok(true) => {}
                        other => {
                            all = other;
                            break;
                        }
                    }
                }
                match all {
                    Ok(true) => {}
                    Ok(false) => break Ok("videos_ended"),
                    // What was read so far is kept: the writer is finished below.
                    Err(e) => break Err(e.into()),
                }
                for (c, f) in decoded.iter_mut().enumerate() {
                    let ts = f.timestamp_ns;
                    let seq = f.sequence;
                    if let Ok(mut latest) = shared.cameras[c].latest.lock() {
                        std::mem::swap(&mut *latest, f);
                    }
                    assembler.push(c, Member { timestamp_ns: ts, slot: seq as u32 });
                }
                assembler.assemble(1)
            }
        };
        let Some(set) = set else { continue };
        if detections {
            stage.detect(&set, &shared, &mut poses);
        }
        // Copy out under each camera's lock, then write with no lock held.
        let mut have = [false; MAX_CAMERAS];
        for c in 0..n {
            if set.members[c].is_none() || !frames {
                continue;
            }
            let Ok(latest) = shared.cameras[c].latest.lock() else { continue };
            have[c] = copies[c].copy_from(&latest);
        }
        let members = (0..n)
            .map(|c| {
                set.members[c].map(|m| MemberRecord {
                    timestamp_ns: m.timestamp_ns,
                    sequence: u64::from(m.slot),
                    frame: have[c]
                        .then_some(FrameStamp { timestamp_ns: copies[c].timestamp_ns, sequence: copies[c].sequence }),
                    persons: detections.then(|| persons_record(&poses[c])),
                    dropped: if detections { poses[c].dropped } else { 0 },
                })
            })
            .collect();
        let header =
            SetHeader { reference_ns: set.reference_ns, skew_ns: set.skew_ns, state: None, reason: None, members };
        let frame_refs: Vec<Option<&[u8]>> = (0..n).map(|c| have[c].then(|| copies[c].rgb.as_slice())).collect();
        if let Err(e) = writer.write_set(&header, &frame_refs) {
            break Err(anyhow::Error::new(e).context(format!("{}: recording", a.out.display())));
        }
        bar.set_position(writer.sets());
        bar.set_message(format!("{:.1} MiB", writer.bytes() as f64 / (1 << 20) as f64));
    };
    shared.shutdown.store(true, Relaxed);
    let bytes = writer.bytes();
    let sets = writer.sets();
    let finished = writer.finish().with_context(|| format!("{}: recording", a.out.display()));
    bar.finish_and_clear();
    let ended = ended.with_context(|| format!("recording stopped after {sets} sets (the closed segments are kept)"))?;
    let m = finished?;
    let secs = t0.elapsed().as_secs_f64();
    tracing::info!(sets = m.sets.unwrap_or(0), bytes, ended, "recorded {} in {secs:.1} s", a.out.display());
    if a.json {
        let doc = serde_json::json!({
            "out": a.out,
            "sets": m.sets,
            "cameras": m.cameras.len(),
            "frames": frames,
            "detections": detections,
            "stage": m.stage,
            "fps": m.fps,
            "bytes": bytes,
            "seconds": secs,
            "ended": ended,
        });
        println!("{doc}");
    }
    Ok(())
}
