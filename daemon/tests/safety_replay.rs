//! Replay through scenario files: a synthetic walker against its shipped scenario, a scenario that
//! expects the wrong thing is reported, and the bundled Pose2Sim demo recording against
//! data/scenarios/pose2sim_balancing.toml: once with Pose2Sim's own triangulation, once with
//! hrc-guard's particle-filter fusion of the same detections.

mod safety_common;

use std::path::{Path, PathBuf};

use calibration::RigSource;
use hrc_guard::eval::real::Recording;
use hrc_guard::fusion::{Fusion, FusionConfig, ParticleFilter};
use hrc_guard::io::openpose;
use hrc_guard::io::trc::{self, TrcAxes};
use hrc_guard::safety::{ActivityEstimate, ConfigError, ReplayFrame, RobotState, Scenario, StageHealth, replay};
use hrc_guard::skeleton::{Joint3D, NUM_JOINTS, Pose3D};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

/// The walker of `synthetic_walk.toml`, facing -y, feet at (0, y).
fn walker_frames() -> Vec<ReplayFrame> {
    let base = safety_common::person_at(0, 0.0, 0.02);
    let (t0, frame) = (1_000_000_000u64, safety_common::FRAME_NS);
    let y_at = |t_s: f64| -> Option<f64> {
        match t_s {
            t if t < 3.0 => None,
            t if t < 3.0 + 4.0 / 1.2 => Some(7.0 - 1.2 * (t - 3.0)),
            t if t < 7.5 => Some(3.0),
            t if t < 7.5 + 7.0 / 1.2 => Some(3.0 + 1.2 * (t - 7.5)),
            _ => None,
        }
    };
    (0..16 * 30)
        .map(|k| {
            let t = t0 + k * frame;
            let mut pose = Pose3D::empty(t);
            if let Some(y) = y_at((k * frame) as f64 * 1e-9) {
                for (dst, src) in pose.joints.iter_mut().zip(base.joints) {
                    let j = src.unwrap();
                    // person_at builds the body along -x; turn it to face -y.
                    *dst = Some(Joint3D { position_m: [j.position_m[1], y + j.position_m[0], j.position_m[2]], ..j });
                }
            }
            (pose, ActivityEstimate::UNKNOWN, StageHealth::healthy(4, t, 60.0), RobotState::default())
        })
        .collect()
}

#[test]
fn synthetic_walk_gives_the_expected_transitions() {
    let scenario = Scenario::load(&repo("daemon/tests/fixtures/safety/synthetic_walk.toml")).unwrap();
    let transitions = replay(scenario.config.clone(), walker_frames());
    scenario.check(&transitions, 1_000_000_000).unwrap();
}

#[test]
fn a_wrong_expectation_is_reported() {
    let mut scenario = Scenario::load(&repo("daemon/tests/fixtures/safety/synthetic_walk.toml")).unwrap();
    let transitions = replay(scenario.config.clone(), walker_frames());
    // The separation stop attributed to the wrong zone, then a transition too few.
    scenario.expect[2].zone = Some("pallet".into());
    let err = scenario.check(&transitions, 1_000_000_000).unwrap_err();
    assert!(err.contains("transition 2") && err.contains("robot_reach"), "{err}");
    scenario.expect[2].zone = None;
    scenario.expect.pop();
    assert!(scenario.check(&transitions, 1_000_000_000).unwrap_err().contains("expected 5 transitions, got 6"));
}

#[test]
fn scenario_errors_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.toml");
    let cases = [
        ("config_file = \"x.toml\"\n[[expect]]\nto = \"run\"\nafter_s = 0\nbefore_s = 1", "description"),
        ("description = \"d\"\n[[expect]]\nto = \"run\"\nafter_s = 0\nbefore_s = 1", "config_file"),
        ("description = \"d\"\nconfig_file = \"x.toml\"", "expect"),
        (
            "description = \"d\"\nconfig_file = \"x.toml\"\n[[expect]]\nto = \"go\"\nafter_s = 0\nbefore_s = 1",
            "expect[0].to",
        ),
    ];
    for (text, key) in cases {
        std::fs::write(&path, text).unwrap();
        match Scenario::load(&path) {
            Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key),
            other => panic!("{key}: {other:?}"),
        }
    }
}

/// Pose2Sim's own triangulation of the bundled recording, read by the product's TRC importer,
/// with a 2 cm standard deviation per axis (the TRC carries none), timestamps from 1 s.
fn trc_poses() -> Vec<Pose3D> {
    let seq = trc::read(&repo("data/pose2sim-demo/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc"), TrcAxes::Pose2SimYUp)
        .unwrap();
    let cov = [[4e-4, 0.0, 0.0], [0.0, 4e-4, 0.0], [0.0, 0.0, 4e-4]];
    seq.frames
        .iter()
        .enumerate()
        .map(|(k, (_, _, joints))| {
            let mut pose = Pose3D::empty(1_000_000_000 + (k as f64 / seq.rate_hz * 1e9) as u64);
            for (slot, j) in pose.joints.iter_mut().zip(joints) {
                *slot = j.map(|p| Joint3D { position_m: p, covariance_m2: cov, confidence: 0.9 });
            }
            pose
        })
        .collect()
}

/// hrc-guard's own particle-filter fusion of the bundled recording's detections, timestamps from 1 s.
fn fused_poses() -> Vec<Pose3D> {
    let data = repo("data/pose2sim-demo");
    let rig = RigSource::Pose2Sim(data.join("calibration/Calib_qualisys.toml")).load().unwrap();
    let cams = openpose::read_cameras(&data.join("pose-associated"), None).unwrap();
    let rec = Recording::align(&rig, &cams, &data).unwrap();
    let mut pf = ParticleFilter::new(&rig, FusionConfig::default());
    rec.poses
        .iter()
        .enumerate()
        .map(|(k, views)| {
            let t = 1_000_000_000 + (k as f64 / 60.0 * 1e9) as u64;
            for ((cam, _), pose) in rec.cameras.iter().zip(views) {
                pf.update(*cam, t, pose);
            }
            pf.estimate()
        })
        .collect()
}

fn check_demo_scenario(poses: &[Pose3D]) {
    let scenario = Scenario::load(&repo("data/scenarios/pose2sim_balancing.toml")).unwrap();
    let frames = poses
        .iter()
        .map(|p| (*p, ActivityEstimate::UNKNOWN, StageHealth::healthy(4, p.timestamp_ns, 60.0), RobotState::default()));
    let transitions = replay(scenario.config.clone(), frames);
    scenario.check(&transitions, 1_000_000_000).unwrap();
}

#[test]
fn pose2sim_demo_balancing_trial_from_the_reference() {
    let poses = trc_poses();
    assert_eq!((poses.len(), poses[0].joints.iter().flatten().count()), (100, NUM_JOINTS));
    check_demo_scenario(&poses);
}

#[test]
fn pose2sim_demo_balancing_trial_from_our_fusion() {
    let poses = fused_poses();
    assert_eq!(poses.len(), 100);
    assert!(poses[10..].iter().all(|p| p.joints.iter().flatten().count() >= 13), "the fusion tracks the participant");
    check_demo_scenario(&poses);
}
