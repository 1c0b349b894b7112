//! Replay through scenario files: a synthetic walker against its shipped scenario, a scenario that
//! expects the wrong thing is reported, and (when ../shared/datasets is present) the Pose2Sim demo
//! recording's triangulated poses against data/scenarios/pose2sim_balancing.toml.

mod safety_common;

use std::path::{Path, PathBuf};

use hrc_guard::safety::{ActivityEstimate, ConfigError, ReplayFrame, RobotState, Scenario, StageHealth, replay};
use hrc_guard::skeleton::{Joint, Joint3D, NUM_JOINTS, Pose3D};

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

/// Minimal reader of Pose2Sim's TRC (tab-separated, Y-up, metres) onto the 15 joints; the lead's
/// importer is the product's reader, this one only feeds the scenario test.
fn read_trc(path: &Path) -> Vec<Pose3D> {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let names: Vec<&str> = lines[3].split('\t').skip(2).filter(|s| !s.is_empty()).collect();
    let rate_hz: f64 = lines[2].split('\t').next().unwrap().parse().unwrap();
    let source = |j: Joint| match j {
        Joint::Nose => "Nose",
        Joint::LShoulder => "LShoulder",
        Joint::RShoulder => "RShoulder",
        Joint::LElbow => "LElbow",
        Joint::RElbow => "RElbow",
        Joint::LWrist => "LWrist",
        Joint::RWrist => "RWrist",
        Joint::LHip => "LHip",
        Joint::RHip => "RHip",
        Joint::LKnee => "LKnee",
        Joint::RKnee => "RKnee",
        Joint::LAnkle => "LAnkle",
        Joint::RAnkle => "RAnkle",
        Joint::LFoot => "LBigToe",
        Joint::RFoot => "RBigToe",
    };
    lines[5..]
        .iter()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(k, l)| {
            let v: Vec<f64> = l.split('\t').skip(2).map(|x| x.parse().unwrap_or(f64::NAN)).collect();
            let mut pose = Pose3D::empty(1_000_000_000 + (k as f64 / rate_hz * 1e9) as u64);
            for (j, slot) in Joint::ALL.iter().zip(pose.joints.iter_mut()) {
                let i = names.iter().position(|n| *n == source(*j)).unwrap();
                let (x, y, z) = (v[3 * i], v[3 * i + 1], v[3 * i + 2]);
                if x.is_finite() && y.is_finite() && z.is_finite() {
                    // TRC (X, Y, Z) Y-up is the calibration's world (Z, X, Y), Z up.
                    let cov = [[4e-4, 0.0, 0.0], [0.0, 4e-4, 0.0], [0.0, 0.0, 4e-4]];
                    *slot = Some(Joint3D { position_m: [z, x, y], covariance_m2: cov, confidence: 0.9 });
                }
            }
            pose
        })
        .collect()
}

#[test]
fn pose2sim_demo_balancing_trial() {
    let trc = repo("../shared/datasets/pose2sim-demo/balancing-trial/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc");
    if !trc.exists() {
        eprintln!("SKIPPED: {} is absent (../shared/datasets not present)", trc.display());
        return;
    }
    let scenario = Scenario::load(&repo("data/scenarios/pose2sim_balancing.toml")).unwrap();
    let poses = read_trc(&trc);
    assert_eq!((poses.len(), poses[0].joints.iter().flatten().count()), (100, NUM_JOINTS));
    let frames = poses
        .iter()
        .map(|p| (*p, ActivityEstimate::UNKNOWN, StageHealth::healthy(4, p.timestamp_ns, 60.0), RobotState::default()));
    let transitions = replay(scenario.config.clone(), frames);
    scenario.check(&transitions, 1_000_000_000).unwrap();
}
