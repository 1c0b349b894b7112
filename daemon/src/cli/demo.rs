//! `hrc-guard demo`: the main job on the bundled real 4-camera recording (the Pose2Sim demo's
//! balancing trial): its OpenPose detections are fused into 3D by the particle filter (and the two
//! baselines), compared with Pose2Sim's own reconstruction, summarised on stdout and drawn in an
//! HTML report. It grows with each stage that lands (2D pose from the videos, activity, safety).

use std::path::PathBuf;

use anyhow::{Context, Result};
use calibration::RigSource;
use clap::Args;

use crate::eval::{mean, median, real};
use crate::fusion::FusionConfig;
use crate::io::{openpose, trc};
use crate::report;
use crate::safety::{ActivityEstimate, RobotState, Scenario, StageHealth, replay};

/// Where the bundled recording lives in the source tree.
pub const BUNDLED_DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pose2sim-demo");
/// The safety scenario placed on the bundled recording (a keep-out box beside the participant).
pub const BUNDLED_SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/scenarios/pose2sim_balancing.toml");

/// Options of `demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// The recording: a folder with calibration/Calib_qualisys.toml, pose-associated/ and pose-3d/*.trc.
    #[arg(long, default_value = BUNDLED_DATA)]
    pub data: PathBuf,
    /// Where to write the report (report.html).
    #[arg(long, default_value = "demo-report")]
    pub out: PathBuf,
    /// Safety scenario (zones, robot, expected transitions) replayed on the fused poses.
    #[arg(long, default_value = BUNDLED_SCENARIO)]
    pub scenario: PathBuf,
    /// Frame rate of the recording, Hz.
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// Print the summary as one JSON document.
    #[arg(long)]
    pub json: bool,
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    let rig =
        RigSource::Pose2Sim(a.data.join("calibration/Calib_qualisys.toml")).load().context("the demo's calibration")?;
    let det_dir = a.data.join("pose-associated");
    let cams = openpose::read_cameras(&det_dir, None).context("the demo's detections")?;
    let rec = real::Recording::align(&rig, &cams, &det_dir)?;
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

    // Safety: the fused poses through the engine, with the scenario's zones; activity is
    // "unknown" until the activity stage lands.
    let scenario =
        Scenario::load(&a.scenario).with_context(|| format!("{}: the demo's safety scenario", a.scenario.display()))?;
    let frames = pf.poses.iter().map(|p| {
        (
            *p,
            ActivityEstimate::UNKNOWN,
            StageHealth::healthy(rec.cameras.len(), p.timestamp_ns, 1000.0 / a.fps),
            RobotState::default(),
        )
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
        ("activity".into(), "not yet (activity issue)".into()),
        (
            "safety transitions".into(),
            format!("{} ({expected}); scenario: {}", safety_lines.join("; "), scenario.description),
        ),
    ];
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create the report folder", a.out.display()))?;
    let mid = rec.frame_numbers.len() / 2;
    let cam_svgs: Vec<String> =
        (0..rec.cameras.len()).map(|k| report::camera_svg(&rig, &rec, k, mid, &track)).collect();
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
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!("hrc-guard demo: real 4-camera recording fused into 3D");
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
