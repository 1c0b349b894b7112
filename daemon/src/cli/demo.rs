//! `hrc-guard demo`: the main job on the bundled real 4-camera recording (the Pose2Sim demo's
//! balancing trial): BlazePose finds the participant's 2D joints in each camera's video (one thread
//! per camera), the particle filter (and the two baselines) fuses them into 3D, the result is
//! compared with Pose2Sim's own reconstruction, replayed through the safety engine, summarised on
//! stdout and drawn in an HTML report with each camera's frame (PNG, skeleton drawn) and a top-down
//! view. `--detections` fuses the bundled OpenPose detections instead (the figures of the fusion
//! issue). The fused poses also go through the activity classifier (issue 7) at the box's 30 Hz;
//! its answer, `unknown` until a 100-frame window is full, is what the safety engine is given.

use std::path::PathBuf;

use anyhow::{Context, Result};
use calibration::RigSource;
use clap::Args;

use crate::activity::{ActivityClassifier, InputKind, ModelFile, WINDOW};
use crate::eval::{mean, median, real};
use crate::fusion::FusionConfig;
use crate::io::motion::BOX_FPS;
use crate::io::{openpose, trc};
use crate::pose2d::frame_check::check_frame_size;
use crate::pose2d::videos::{CameraRun, run_videos};
use crate::pose2d::{Mode, Pose2dConfig};
use crate::report;
use crate::safety::{ActivityEstimate, RobotState, Scenario, StageHealth, replay};
use crate::skeleton::EMPTY_POSE2D;
use crate::tracking::TrackerConfig;

/// Where the bundled recording lives in the source tree.
pub const BUNDLED_DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pose2sim-demo");
/// The safety scenario placed on the bundled recording (a keep-out box beside the participant).
pub const BUNDLED_SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/scenarios/pose2sim_balancing.toml");

/// The activity model shipped with the project (`hrc-guard train` output, int8).
pub const BUNDLED_ACTIVITY_MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/models/activity-3d.postcard");

/// Options of `demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// The recording: a folder with calibration/Calib_qualisys.toml, videos/camNN.mp4, pose-associated/
    /// and pose-3d/*.trc.
    #[arg(long, default_value = BUNDLED_DATA)]
    pub data: PathBuf,
    /// Where to write the report (report.html).
    #[arg(long, default_value = "demo-report")]
    pub out: PathBuf,
    /// Safety scenario (zones, robot, expected transitions) replayed on the fused poses.
    #[arg(long, default_value = BUNDLED_SCENARIO)]
    pub scenario: PathBuf,
    /// Activity model (`hrc-guard train` output) the fused poses are classified with.
    #[arg(long, default_value = BUNDLED_ACTIVITY_MODEL)]
    pub activity_model: PathBuf,
    /// Frame rate of the recording, Hz.
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// Fuse the bundled OpenPose detections (pose-associated/) instead of running BlazePose on the videos.
    #[arg(long)]
    pub detections: bool,
    /// Config file whose [pose2d] table says where ONNX Runtime and the models are (default: the
    /// provisioning cache, or $HRC_GUARD_ONNXRUNTIME / $HRC_GUARD_MODELS_DIR).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Use only the first N frames of each video.
    #[arg(long)]
    pub max_frames: Option<u64>,
    /// Print the summary as one JSON document.
    #[arg(long)]
    pub json: bool,
}

/// Where the demo's 2D poses came from, for the summary.
struct TwoD {
    source: String,
    runs: Vec<CameraRun>,
}

/// The recording from BlazePose on each rig camera's video (videos/<camera>.mp4).
fn recording_from_videos(a: &DemoArgs, rig: &calibration::Rig) -> Result<(real::Recording, TwoD)> {
    let dir = a.data.join("videos");
    let mut videos: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| {
            format!("{}: the demo's videos (--detections uses the bundled OpenPose detections instead)", dir.display())
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mp4" || e == "webm" || e == "mkv"))
        .collect();
    videos.sort();
    if videos.is_empty() {
        anyhow::bail!("{}: no video (camNN.mp4) in the folder", dir.display());
    }
    let mut cameras = Vec::new();
    for path in videos {
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let idx = rig.index_of_loose(&stem).with_context(|| {
            let names: Vec<&str> = rig.cameras.iter().map(|c| c.name.as_str()).collect();
            format!("{}: no camera named like '{stem}' in the rig (it has {})", path.display(), names.join(", "))
        })?;
        let cam = &rig.cameras[idx];
        let info = hal::video::probe(&path)?;
        if let Some(note) = check_frame_size(&cam.name, (info.width, info.height), (cam.width_px, cam.height_px))
            .with_context(|| format!("{}", path.display()))?
        {
            tracing::warn!("{note}");
        }
        cameras.push((stem, path, idx));
    }
    let rig_index: Vec<usize> = cameras.iter().map(|c| c.2).collect();
    let cameras: Vec<(String, PathBuf)> = cameras.into_iter().map(|(n, p, _)| (n, p)).collect();
    let cfg = match &a.config {
        Some(p) => Pose2dConfig::from_file(p)?,
        None => Pose2dConfig::default(),
    };
    let total: u64 = cameras.iter().map(|(_, p)| hal::video::probe(p).ok().and_then(|i| i.frames).unwrap_or(0)).sum();
    let bar = crate::eval::progress(
        a.max_frames.map(|m| m * cameras.len() as u64).unwrap_or(total),
        "2D pose (BlazePose, 4 cameras)",
    );
    let runs = run_videos(&cameras, &cfg, Mode::Tracking, 50, a.max_frames, &|| bar.inc(1)).context(
        "2D pose on the demo videos (scripts/provision-models installs the models; --detections skips this stage)",
    )?;
    bar.finish_and_clear();
    let n = runs.iter().map(|r| r.people.len()).max().unwrap_or(0);
    let rec = real::Recording {
        cameras: runs.iter().zip(&rig_index).map(|(r, &i)| (i, r.name.clone())).collect(),
        frame_numbers: (0..n as u64).collect(),
        poses: (0..n)
            .map(|f| {
                runs.iter()
                    .map(|r| r.people.get(f).copied().flatten().map(|p| p.pose2d()).unwrap_or(EMPTY_POSE2D))
                    .collect()
            })
            .collect(),
        crowded_frames: 0,
    };
    Ok((rec, TwoD { source: format!("BlazePose on {}", dir.display()), runs }))
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    let rig =
        RigSource::Pose2Sim(a.data.join("calibration/Calib_qualisys.toml")).load().context("the demo's calibration")?;
    let (rec, two_d) = if a.detections {
        let det_dir = a.data.join("pose-associated");
        let cams = openpose::read_cameras(&det_dir, None).context("the demo's detections")?;
        (
            real::Recording::align(&rig, &cams, &det_dir)?,
            TwoD { source: format!("OpenPose detections in {}", det_dir.display()), runs: Vec::new() },
        )
    } else {
        recording_from_videos(&a, &rig)?
    };
    let trc_path = std::fs::read_dir(a.data.join("pose-3d"))
        .with_context(|| format!("{}: the demo's reference folder", a.data.join("pose-3d").display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|e| e == "trc"))
        .with_context(|| format!("{}: no .trc reference", a.data.join("pose-3d").display()))?;
    let reference: real::Track =
        trc::read(&trc_path, trc::TrcAxes::Pose2SimYUp)?.frames.into_iter().map(|f| f.2).collect();

    let bar = crate::eval::progress(3, "fusing");
    let cfg = FusionConfig::default();
    let runs = real::run(&rig, &rec, a.fps, &cfg);
    bar.finish_and_clear();
    let doc = real::report(&rig, &rec, &runs, Some(&reference));
    let pf = runs.iter().find(|r| r.name == "particle_filter").context("no particle filter run")?;
    let track = real::positions(pf);

    // Activity: the classifier runs at the box's rate, so a faster recording is decimated.
    let model = ModelFile::load(&a.activity_model)
        .with_context(|| format!("{}: the demo's activity model", a.activity_model.display()))?;
    let mut classifier = ActivityClassifier::new(&model, BOX_FPS, 1);
    let every = (a.fps / BOX_FPS).round().max(1.0) as usize;
    let mut classified = 0usize;
    let activities: Vec<ActivityEstimate> = pf
        .poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if i % every == 0 {
                let out = match model.input {
                    InputKind::Fused3D => classifier.push(p),
                    InputKind::Camera2D => {
                        rec.poses.get(i).and_then(|v| v.first()).and_then(|d| classifier.push_2d(d, &rig.cameras[0]))
                    }
                };
                classified += usize::from(out.is_some());
            }
            classifier.estimate()
        })
        .collect();
    let fed = pf.poses.len().div_ceil(every);
    let activity_line = match activities.last() {
        Some(e) if classified > 0 => {
            format!("{} (p = {:.2}), {classified} windows classified", e.class.name(), e.probability)
        }
        _ => format!(
            "unknown: the recording gives {fed} poses at {BOX_FPS} Hz, a window needs {WINDOW} ({:.1} s); the safety engine gets unknown (no activity rule applies, the base separation does)",
            WINDOW as f64 / BOX_FPS
        ),
    };

    // Several people: the multi-person tracker over OpenPose's raw detections of the same trial
    // (every person of every file: cam01 and cam02 also see a bystander).
    let (multi_line, multi_json) = multi_person(&rig, &a.data.join("pose"), a.fps, &reference)?;

    // Safety: the fused poses through the engine, with the scenario's zones and the activity.
    let scenario =
        Scenario::load(&a.scenario).with_context(|| format!("{}: the demo's safety scenario", a.scenario.display()))?;
    let frames = pf.poses.iter().zip(&activities).map(|(p, act)| {
        (*p, *act, StageHealth::healthy(rec.cameras.len(), p.timestamp_ns, 1000.0 / a.fps), RobotState::default())
    });
    let transitions = replay(scenario.config.clone(), frames);
    let t0 = pf.poses.first().map(|p| p.timestamp_ns).unwrap_or(0);
    let safety_lines: Vec<String> = transitions
        .iter()
        .map(|t| {
            let why = t.cause.map(|c| c.describe(&scenario.config)).unwrap_or_else(|| "area clear".into());
            format!("{:.2} s {:?} -> {:?} ({why})", (t.timestamp_ns - t0) as f64 * 1e-9, t.from, t.to)
        })
        .collect();
    let expected = match scenario.check(&transitions, t0) {
        Ok(()) => "as the scenario expects".to_owned(),
        Err(e) => format!("NOT as the scenario expects: {e}"),
    };

    let stds: Vec<f64> =
        pf.poses.iter().flat_map(|p| p.joints.iter().flatten().map(|j| j.std_max_m() * 1000.0)).collect();
    let confs: Vec<f64> = pf.poses.iter().flat_map(|p| p.joints.iter().flatten().map(|j| j.confidence)).collect();
    let m = &doc["methods"]["particle_filter"];
    let f1 = |v: &serde_json::Value| v.as_f64().map(|x| format!("{x:.1}")).unwrap_or_else(|| "-".into());
    let figures: report::Figures = vec![
        (
            "recording".into(),
            format!(
                "{} ({} frames at {} fps, {} cameras)",
                std::fs::canonicalize(&a.data).unwrap_or_else(|_| a.data.clone()).display(),
                rec.frame_numbers.len(),
                a.fps,
                rec.cameras.len()
            ),
        ),
        ("2D pose".into(), pose2d_summary(&two_d)),
        ("fusion".into(), format!("particle filter, {} particles per joint x 15 joints", cfg.particles_per_joint)),
        ("joints fused".into(), format!("{} of {}", m["joints_estimated"], rec.frame_numbers.len() * 15)),
        (
            "reprojection error, median".into(),
            format!(
                "{} px (Pose2Sim's own reconstruction: {} px)",
                f1(&m["reproj_median_px"]),
                f1(&doc["reference"]["reproj_median_px"])
            ),
        ),
        ("distance to Pose2Sim's reconstruction, median".into(), format!("{} mm", f1(&m["ref_distance_median_mm"]))),
        ("joint uncertainty (largest std), median".into(), format!("{:.1} mm", median(&stds))),
        ("joint confidence, mean".into(), format!("{:.2}", mean(&confs))),
        ("fusion time per frame, mean".into(), format!("{} us", f1(&m["us_per_frame"]))),
        ("activity".into(), activity_line.clone()),
        ("several people (tracker)".into(), multi_line),
        (
            "safety transitions".into(),
            format!("{} ({expected}); scenario: {}", safety_lines.join("; "), scenario.description),
        ),
    ];
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create the report folder", a.out.display()))?;
    let mid = if two_d.runs.is_empty() {
        rec.frame_numbers.len() / 2
    } else {
        50.min(rec.frame_numbers.len().saturating_sub(1))
    };
    let mut cam_svgs: Vec<String> =
        (0..rec.cameras.len()).map(|k| report::camera_svg(&rig, &rec, k, mid, &track)).collect();
    for (k, r) in two_d.runs.iter().enumerate() {
        let Some(frame) = &r.snapshot else { continue };
        let idx = frame.sequence as usize;
        let png = a.out.join(format!("{}.png", r.name));
        let detected = rec.poses.get(idx).map(|p| p[k]).unwrap_or(EMPTY_POSE2D);
        crate::overlay::write_png(frame, &detected, track.get(idx), &rig.cameras[rec.cameras[k].0], 2, &png)
            .with_context(|| format!("{}: cannot write the camera picture", png.display()))?;
        cam_svgs.push(format!(
            "<figure style=\"display:inline-block;margin:4px\"><img src=\"{n}.png\" alt=\"{n} frame {idx}\" width=\"270\"><figcaption>{n} frame {idx}: BlazePose (amber), fused 3D reprojected (blue)</figcaption></figure>",
            n = r.name
        ));
    }
    let page = report::html(
        "hrc-guard demo: Pose2Sim balancing trial",
        &figures,
        &report::top_down_svg(&rig, &track, 10),
        &cam_svgs,
    );
    let out_file = a.out.join("report.html");
    std::fs::write(&out_file, page).with_context(|| format!("{}: cannot write the report", out_file.display()))?;

    if a.json {
        let mut doc = doc;
        doc["report"] = serde_json::Value::String(out_file.display().to_string());
        doc["particle_filter_std_max_median_mm"] = crate::eval::num(median(&stds));
        doc["safety_transitions"] = serde_json::json!(safety_lines);
        doc["safety_as_expected"] = serde_json::Value::Bool(!expected.starts_with("NOT"));
        doc["pose2d"] = pose2d_json(&two_d);
        doc["multi_person"] = multi_json;
        doc["activity"] = serde_json::json!({
            "model": a.activity_model.display().to_string(),
            "windows_classified": classified,
            "last": activities.last().map(|e| serde_json::json!({"class": e.class.name(), "probability": e.probability})),
            "summary": activity_line,
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!("hrc-guard demo: real 4-camera recording, 2D pose per camera, fused into 3D, safety replayed");
        for (k, v) in &figures {
            println!("  {k:48} {v}");
        }
        for r in ["dlt", "dlt_robust"] {
            let b = &doc["methods"][r];
            println!(
                "  baseline {r:39} reprojection {} px, distance to Pose2Sim {} mm",
                f1(&b["reproj_median_px"]),
                f1(&b["ref_distance_median_mm"])
            );
        }
        println!("  report: {}", out_file.display());
    }
    Ok(())
}

/// The tracker over the raw OpenPose detections in `dir` (every person of every file): a summary
/// line and its JSON. The participant is the track nearest Pose2Sim's reconstruction.
fn multi_person(
    rig: &calibration::rig::Rig,
    dir: &std::path::Path,
    fps: f64,
    reference: &real::Track,
) -> Result<(String, serde_json::Value)> {
    let cams = openpose::read_cameras(dir, None).with_context(|| format!("{}: raw detections", dir.display()))?;
    // The rig mapping (and its error for a camera the rig lacks) as `eval fusion` has it.
    let rec = real::Recording::align(rig, &cams, dir)?;
    let pairs: Vec<(usize, &openpose::OpenPoseCamera)> = rec.cameras.iter().map(|(i, _)| *i).zip(&cams).collect();
    let run =
        crate::eval::multi_person::run_real(rig, &pairs, fps, &FusionConfig::default(), &TrackerConfig::default())
            .context("tracker")?;
    let doc = run.to_json(Some(reference));
    let participant = doc["participant_track"].as_u64().map(|v| v as u32);
    let centre = |id: u32| -> Option<[f64; 3]> {
        let pts: Vec<[f64; 3]> = run.positions_of(id).iter().flatten().flatten().copied().collect();
        (!pts.is_empty()).then(|| std::array::from_fn(|k| pts.iter().map(|p| p[k]).sum::<f64>() / pts.len() as f64))
    };
    let others: Vec<String> = run
        .tracks
        .iter()
        .filter(|t| Some(t.id) != participant)
        .map(|t| {
            let apart = participant
                .and_then(centre)
                .zip(centre(t.id))
                .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt());
            format!(
                "track {} over {} frames, {} m from the participant",
                t.id,
                t.frames,
                apart.map_or("?".into(), |d| format!("{d:.1}"))
            )
        })
        .collect();
    let line = format!(
        "{} tracks on OpenPose's raw detections ({}): participant = track {} over {} of {} frames ({} mm from Pose2Sim); {}",
        run.tracks.len(),
        dir.display(),
        participant.map_or("?".into(), |p| p.to_string()),
        doc["participant_track_frames"],
        run.frames,
        doc["participant_ref_distance_median_mm"].as_f64().map_or("-".into(), |v| format!("{v:.1}")),
        if others.is_empty() { "nobody else".into() } else { others.join("; ") }
    );
    Ok((line, doc))
}

fn pose2d_summary(t: &TwoD) -> String {
    if t.runs.is_empty() {
        return t.source.clone();
    }
    let ms: Vec<f64> = t.runs.iter().flat_map(|r| r.pose_ms.iter().copied()).collect();
    let frames: u64 = t.runs.iter().map(|r| r.counters.frames).sum();
    let found: usize = t.runs.iter().map(|r| r.people.iter().filter(|p| p.is_some()).count()).sum();
    let det: u64 = t.runs.iter().map(|r| r.counters.detector_runs).sum();
    format!(
        "{}: person in {found} of {frames} camera-frames, detector run {det} times (tracking), {:.1} ms per camera-frame (median, 4 cameras in parallel on this machine)",
        t.source,
        median(&ms)
    )
}

fn pose2d_json(t: &TwoD) -> serde_json::Value {
    serde_json::json!({
        "source": t.source,
        "cameras": t.runs.iter().map(|r| serde_json::json!({
            "camera": r.name,
            "size_px": [r.size_px.0, r.size_px.1],
            "frames": r.counters.frames,
            "with_person": r.people.iter().filter(|p| p.is_some()).count(),
            "detector_runs": r.counters.detector_runs,
            "pose_ms_median": crate::eval::num(median(&r.pose_ms)),
            "decode_ms_median": crate::eval::num(median(&r.decode_ms)),
        })).collect::<Vec<_>>(),
    })
}
