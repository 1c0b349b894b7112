//! `hrc-guard eval fusion`: the fusion methods on Panoptic ground truth through the simulator
//! (`--gt`), or on a real recording's detections against a reference (`--detections`).

use anyhow::{Context, Result, bail};
use calibration::RigSource;
use clap::{Args, Subcommand};

use crate::eval::{multi_person, progress, real, simulated};
use crate::fusion::{FusionConfig, Motion};
use crate::io::{openpose, panoptic_gt, trc};
use crate::sim::SimConfig;

/// `eval` subcommands.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Fusion accuracy and time per frame of the particle filter, plain DLT and the Pose2Sim strategy.
    Fusion(FusionArgs),
    /// Activity recognition: accuracy, per-class P/R/F1, confusion matrix (PNG), PR curves.
    Activity(super::activity::EvalActivityArgs),
}

/// Options of `eval fusion`.
#[derive(Debug, Args)]
pub struct FusionArgs {
    /// The rig: pose2sim:<Calib.toml>, panoptic:<calibration.json> or a native rig file.
    #[arg(long)]
    pub rig: String,
    /// Ground truth for simulated mode: panoptic:<hdPose3d_stage1_coco19 dir>.
    #[arg(long, conflicts_with = "detections")]
    pub gt: Option<String>,
    /// Real detections: openpose:<dir of camNN_json folders> (or openpose-body25:/openpose-body25b:).
    #[arg(long)]
    pub detections: Option<String>,
    /// A peer's 3D reconstruction to compare with (real mode): trc:<file> (Pose2Sim, Y up) or trc-zup:<file>.
    #[arg(long, requires = "detections")]
    pub reference: Option<String>,
    /// Comma-separated camera names to use (default: all cameras of the rig in simulated mode).
    #[arg(long, value_delimiter = ',')]
    pub cameras: Vec<String>,
    /// Simulated detections: Gaussian noise, sigma per image coordinate, px.
    #[arg(long, default_value_t = 3.0)]
    pub noise_px: f64,
    /// Simulated detections: probability that a joint in view is missing.
    #[arg(long, default_value_t = 0.0)]
    pub dropout: f64,
    /// Simulated detections: probability that a joint in view is a uniformly random pixel.
    #[arg(long, default_value_t = 0.0)]
    pub outliers: f64,
    /// Seed of the simulator and the filter.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frame rate of a real recording, Hz (default: the reference's rate, else 30).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Particles per joint.
    #[arg(long)]
    pub particles: Option<usize>,
    /// The filter's pixel noise, px.
    #[arg(long)]
    pub sigma_px: Option<f64>,
    /// The filter's random-walk diffusion, m per sqrt(s).
    #[arg(long)]
    pub diffusion: Option<f64>,
    /// Motion model: random-walk, or drift:<smoothing> (random walk around the estimated velocity).
    #[arg(long)]
    pub motion: Option<String>,
    /// Multi-person mode: every person's detections in a camera go to the tracker together,
    /// unlabelled (shuffled, in simulated mode); the report gains `multi_person`.
    #[arg(long)]
    pub hide_identities: bool,
    /// Multi-person mode: tracks in the pool (the most people tracked at once).
    #[arg(long, default_value_t = 4)]
    pub max_people: usize,
    /// Print one JSON document instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Runs an `eval` subcommand.
pub fn run(cmd: EvalCommand) -> Result<()> {
    match cmd {
        EvalCommand::Fusion(a) => fusion(a),
        EvalCommand::Activity(a) => super::activity::run_eval(a),
    }
}

fn check_probability(name: &str, p: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&p) {
        bail!("--{name} must be a probability in [0, 1], got {p}");
    }
    Ok(())
}

/// The fusion settings from the defaults and the command line's overrides.
pub fn fusion_config(a: &FusionArgs) -> Result<FusionConfig> {
    let mut cfg = FusionConfig { seed: a.seed, ..FusionConfig::default() };
    if let Some(n) = a.particles {
        if !(8..=100_000).contains(&n) {
            bail!("--particles must be between 8 and 100000, got {n}");
        }
        cfg.particles_per_joint = n;
    }
    if let Some(s) = a.sigma_px {
        if !(s > 0.0 && s.is_finite()) {
            bail!("--sigma-px must be positive, got {s}");
        }
        cfg.sigma_px = s;
    }
    if let Some(d) = a.diffusion {
        if !(d >= 0.0 && d.is_finite()) {
            bail!("--diffusion must be >= 0, got {d}");
        }
        cfg.diffusion_m_per_sqrt_s = d;
    }
    if let Some(m) = &a.motion {
        cfg.motion = match m.split_once(':') {
            None if m == "random-walk" => Motion::RandomWalk,
            Some(("drift", s)) => {
                let smoothing: f64 =
                    s.parse().with_context(|| format!("--motion drift:<smoothing>: '{s}' is not a number"))?;
                check_probability("motion drift smoothing", smoothing)?;
                Motion::ConstantVelocityDrift { smoothing }
            }
            _ => bail!("--motion must be random-walk or drift:<smoothing in [0,1)>, got '{m}'"),
        };
    }
    Ok(cfg)
}

/// The tracker settings from the defaults and the command line.
fn tracker_config(a: &FusionArgs) -> crate::tracking::TrackerConfig {
    crate::tracking::TrackerConfig { max_tracks: a.max_people, ..Default::default() }
}

fn fusion(a: FusionArgs) -> Result<()> {
    let source = RigSource::parse(&a.rig).map_err(anyhow::Error::msg)?;
    let mut rig = source.load()?;
    let cfg = fusion_config(&a)?;
    if !a.cameras.is_empty() {
        let names: Vec<&str> = a.cameras.iter().map(String::as_str).collect();
        rig = rig
            .select(&names)
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("--cameras for rig {}", source.path().display()))?;
    }
    let doc = match (&a.gt, &a.detections) {
        (Some(gt), None) => {
            for (n, p) in [("dropout", a.dropout), ("outliers", a.outliers)] {
                check_probability(n, p)?;
            }
            if !(a.noise_px >= 0.0 && a.noise_px.is_finite()) {
                bail!("--noise-px must be >= 0, got {}", a.noise_px);
            }
            let Some(("panoptic", dir)) = gt.split_once(':') else {
                bail!("--gt must be panoptic:<hdPose3d dir>, got '{gt}'")
            };
            let frames = panoptic_gt::read_dir(dir.as_ref())?;
            let sim = SimConfig { noise_px: a.noise_px, dropout: a.dropout, outliers: a.outliers, seed: a.seed };
            let doubts = crate::eval::gt_check::implausible_joints(&frames);
            if !doubts.is_empty() {
                tracing::info!(
                    joints = doubts.len(),
                    "ground-truth check: joint-frames with implausible bone lengths are not scored (listed in the JSON)"
                );
            }
            let bar = progress(frames.len() as u64, "fusing");
            let results = simulated::run(&rig, &frames, sim, &cfg, &doubts, &bar);
            bar.finish_and_clear();
            let multi = if a.hide_identities {
                let bar = progress(frames.len() as u64, "tracking");
                let m = multi_person::run_simulated(&rig, &frames, sim, &cfg, &tracker_config(&a), &doubts, &bar)?;
                bar.finish_and_clear();
                Some(m)
            } else {
                None
            };
            let bodies = frames
                .iter()
                .flat_map(|f| f.bodies.iter().map(|b| b.0))
                .collect::<std::collections::BTreeSet<_>>()
                .len();
            let cams: Vec<String> = rig.cameras.iter().map(|c| c.name.clone()).collect();
            let mut doc = simulated::report(&results, &cams, &sim, frames.len(), bodies, &cfg, &doubts);
            if let Some(m) = multi {
                doc["multi_person"] = m.to_json();
            }
            doc
        }
        (None, Some(det)) => {
            let (dir, skeleton) = openpose::parse_spec(det).map_err(anyhow::Error::msg)?;
            let mut cams = openpose::read_cameras(&dir, skeleton)?;
            if !a.cameras.is_empty() {
                cams.retain(|c| rig.index_of_loose(&c.name).is_some());
            }
            let rec = real::Recording::align(&rig, &cams, &dir)?;
            if rec.crowded_frames > 0 {
                tracing::warn!(
                    frames = rec.crowded_frames,
                    "some images hold several people; the first listed was fused"
                );
            }
            let reference = match &a.reference {
                Some(r) => {
                    let (path, axes) = trc::parse_spec(r).map_err(anyhow::Error::msg)?;
                    Some(trc::read(&path, axes)?)
                }
                None => None,
            };
            let fps = a.fps.or(reference.as_ref().map(|r| r.rate_hz)).unwrap_or(30.0);
            if let Some(r) = &reference
                && r.frames.len() != rec.frame_numbers.len()
            {
                tracing::warn!(
                    reference = r.frames.len(),
                    detections = rec.frame_numbers.len(),
                    "reference and detections differ in length; compared frame by frame from the first"
                );
            }
            let runs = real::run(&rig, &rec, fps, &cfg);
            let ref_track: Option<real::Track> = reference.map(|r| r.frames.into_iter().map(|f| f.2).collect());
            let mut doc = real::report(&rig, &rec, &runs, ref_track.as_ref());
            if a.hide_identities {
                let aligned: Vec<(usize, &openpose::OpenPoseCamera)> =
                    rec.cameras.iter().map(|(i, _)| *i).zip(cams.iter()).collect();
                let m = multi_person::run_real(&rig, &aligned, fps, &cfg, &tracker_config(&a))?;
                doc["multi_person"] = m.to_json(ref_track.as_deref());
            }
            doc
        }
        _ => bail!("give either --gt (simulated mode) or --detections (real mode)"),
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print_table(&doc);
    }
    Ok(())
}

fn print_table(doc: &serde_json::Value) {
    let f = |v: &serde_json::Value| v.as_f64().map(|x| format!("{x:.1}")).unwrap_or_else(|| "-".into());
    if let Some(methods) = doc["methods"].as_object() {
        for (name, m) in methods {
            if m.get("mpjpe_mean_mm").is_some() {
                println!(
                    "{name:16} MPJPE mean {} mm, median {} mm, {} joints scored, {} missed, {} us/frame",
                    f(&m["mpjpe_mean_mm"]),
                    f(&m["mpjpe_median_mm"]),
                    m["joints_scored"],
                    m["joints_missed"],
                    f(&m["us_per_frame"])
                );
            } else {
                println!(
                    "{name:16} reprojection median {} px, distance to reference median {} mm, {} us/frame",
                    f(&m["reproj_median_px"]),
                    f(&m["ref_distance_median_mm"]),
                    f(&m["us_per_frame"])
                );
            }
        }
    }
    if let Some(m) = doc.get("multi_person") {
        if m.get("identity_switches").is_some() {
            println!(
                "multi_person     MPJPE mean {} mm, {} identity switches, {} missed track-frames ({} after the first two frames), {} false tracks, {} us/frame set",
                f(&m["mpjpe_mean_mm"]),
                m["identity_switches"],
                m["missed_track_frames"],
                m["missed_track_frames_after_warm_up"],
                m["false_tracks"],
                f(&m["us_per_frame_set"])
            );
        } else {
            println!(
                "multi_person     {} tracks; participant track {} frames of {}, {} mm from the reference",
                m["tracks_created"],
                m["participant_track_frames"],
                m["frames"],
                f(&m["participant_ref_distance_median_mm"])
            );
        }
    }
    if let Some(r) = doc.get("reference") {
        println!("{:16} reprojection median {} px", "reference", f(&r["reproj_median_px"]));
    }
}
