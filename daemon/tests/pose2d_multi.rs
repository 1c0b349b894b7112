//! The multi-person 2D stage on the bundled Pose2Sim demo videos with the real BlazePose models:
//! cam01 shows the participant and a bystander at the back of the room; OpenPose's raw detections
//! of the same frames (`data/pose2sim-demo/pose/`) are the reference for where each of them is.
//! Also: persons over `max_persons` are counted as dropped, reach the tracker as an overflow and
//! stop the robot; `detect --max-persons --openpose-out` writes files that `eval fusion` tracks.

mod safety_common;

use std::path::{Path, PathBuf};

use calibration::RigSource;
use hal::video::VideoSource;
use hrc_guard::fusion::FusionConfig;
use hrc_guard::io::openpose;
use hrc_guard::pose2d::{MultiPoseEstimator, Person, Pose2dConfig};
use hrc_guard::safety::{DecisionInput, Fault, State};
use hrc_guard::tracking::{CameraPersons, DoubtKind, Tracker, TrackerConfig, doubt_fault};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pose2sim-demo");

fn video(cam: &str) -> PathBuf {
    Path::new(DATA).join("videos").join(format!("{cam}.mp4"))
}

fn estimator(max_persons: usize) -> MultiPoseEstimator {
    let cfg = Pose2dConfig { max_persons, ..Pose2dConfig::default() };
    MultiPoseEstimator::new(&cfg).expect("models and libonnxruntime (run scripts/provision-models)")
}

/// Median pixel distance over the joints both report (BlazePose confidence >= 0.3).
fn median_px(p: &Person, q: &hrc_guard::skeleton::Pose2D) -> Option<f64> {
    let mut d: Vec<f64> = p
        .joints
        .iter()
        .zip(q)
        .filter_map(|(a, b)| {
            let b = b.as_ref()?;
            (a.confidence >= 0.3).then(|| (a.x_px - b.x_px).hypot(a.y_px - b.y_px))
        })
        .collect();
    if d.len() < 8 {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(d[d.len() / 2])
}

#[test]
fn cam01_reports_participant_and_bystander_apart_where_openpose_sees_them() {
    let op = openpose::read_camera(&Path::new(DATA).join("pose/cam01_json"), None).unwrap();
    let mut src = VideoSource::open(&video("cam01")).unwrap();
    let mut frame = src.new_frame();
    let mut est = estimator(4);
    for i in 0..12 {
        assert!(src.read_into(&mut frame).unwrap());
        let persons = est.estimate(&frame).unwrap();
        assert!(persons.len() >= 2, "frame {i}: {} persons", persons.len());
        let reference = &op.frames[i].people;
        assert_eq!(reference.len(), 2, "OpenPose sees the participant and the bystander");
        // Each OpenPose person has its own BlazePose person within 30 px (median over joints).
        let mut matched = Vec::new();
        for q in reference {
            let best = persons
                .iter()
                .enumerate()
                .filter_map(|(k, p)| median_px(p, q).map(|d| (k, d)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("a person to compare");
            assert!(best.1 < 30.0, "frame {i}: OpenPose person {q:?} is {:.1} px from the nearest", best.1);
            matched.push(best.0);
        }
        assert_ne!(matched[0], matched[1], "frame {i}: the bystander was merged into the participant");
    }
    let c = est.counters();
    // Detector on the first frame and the periodic one (frame 10): the rest is ROI tracking.
    assert_eq!(c.frames, 12);
    assert!(c.landmark_runs < 12 * 4, "{c:?}");
}

#[test]
fn persons_over_the_maximum_are_dropped_counted_and_stop_the_robot() {
    let mut src = VideoSource::open(&video("cam01")).unwrap();
    let mut frame = src.new_frame();
    assert!(src.read_into(&mut frame).unwrap());
    let mut est = estimator(1);
    assert_eq!(est.estimate(&frame).unwrap().len(), 1);
    assert!(est.dropped() >= 1, "the bystander is over the maximum of 1: counted");
    assert_eq!(est.counters().dropped, est.dropped() as u64);

    let rig = RigSource::parse(&format!("pose2sim:{DATA}/calibration/Calib_qualisys.toml")).unwrap().load().unwrap();
    let cam = rig.index_of_loose("cam01").unwrap();
    let mut frames: Vec<CameraPersons> = (0..rig.cameras.len()).map(|_| CameraPersons::empty(0)).collect();
    est.write_into(1, &mut frames[cam]);
    assert_eq!(frames[cam].persons.len(), 1);
    assert!(frames[cam].dropped >= 1);
    let mut tracker = Tracker::new(&rig, TrackerConfig::default(), FusionConfig::default(), || ()).unwrap();
    let report = tracker.update(&frames).clone();
    assert!(report.doubts.iter().any(|d| d.kind == DoubtKind::Overflow { camera: cam as u8 }), "{report:?}");

    let mut rig = safety_common::Rig::start(safety_common::config(""));
    let fault = doubt_fault(rig.engine.config(), &report);
    assert_eq!(fault, Some(Fault::TooManyPersons));
    rig.t_ns += safety_common::FRAME_NS;
    for c in rig.health.cameras.iter_mut().take(4) {
        c.last_frame_ns = rig.t_ns;
    }
    let input = DecisionInput {
        timestamp_ns: rig.t_ns,
        persons: &[],
        health: &rig.health,
        robot: rig.robot,
        manual_reset: false,
    };
    assert_eq!(rig.engine.decide_with(&input, fault).state, State::Stop);

    // Nobody over the maximum: nothing dropped.
    let mut est = estimator(4);
    est.estimate(&frame).unwrap();
    assert_eq!(est.dropped(), 0);
}

fn hrc(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_hrc-guard")).args(args).output().unwrap()
}

#[test]
fn bad_max_persons_is_an_error_naming_it() {
    for n in ["0", "9"] {
        let out = hrc(&["detect", "--video", video("cam01").to_str().unwrap(), "--max-persons", n, "--json"]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("max_persons") && err.contains("1..=8"), "{err}");
    }
}

#[test]
fn detect_writes_openpose_files_that_eval_fusion_tracks() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("pose");
    for cam in ["cam01", "cam02", "cam03", "cam04"] {
        let out = hrc(&[
            "detect",
            "--video",
            video(cam).to_str().unwrap(),
            "--max-persons",
            "4",
            "--max-frames",
            "30",
            "--openpose-out",
            out_dir.to_str().unwrap(),
            "--json",
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(doc["frames"].as_array().unwrap().len(), 30);
        let by_count: Vec<u64> =
            doc["frames_by_person_count"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
        let with_two_or_more: u64 = by_count.iter().skip(2).sum();
        // cam01 and cam02 see the bystander; cam03 and cam04 see the participant alone.
        if cam == "cam01" || cam == "cam02" {
            assert!(with_two_or_more >= 28, "{cam}: {by_count:?}");
        } else {
            assert!(by_count[1] >= 28, "{cam}: {by_count:?}");
        }
    }
    let cam01 = openpose::read_camera(&out_dir.join("cam01_json"), None).unwrap();
    assert_eq!(cam01.skeleton, openpose::OpenPoseSkeleton::Body25B);
    assert_eq!(cam01.frames.len(), 30);
    assert!(cam01.frames.iter().all(|f| f.people.len() >= 2));

    let out = hrc(&[
        "eval",
        "fusion",
        "--rig",
        &format!("pose2sim:{DATA}/calibration/Calib_qualisys.toml"),
        "--detections",
        &format!("openpose:{}", out_dir.display()),
        "--reference",
        &format!("trc:{DATA}/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc"),
        "--hide-identities",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let m = &doc["multi_person"];
    // The participant: one track from the second frame set on, within 80 mm of Pose2Sim's
    // reconstruction (BlazePose's joints are not OpenPose's: the single-person demo is ~43 mm off).
    let tracks = m["tracks"].as_array().unwrap();
    let part: Vec<_> = tracks.iter().filter(|t| t["ref_distance_median_mm"].as_f64().unwrap() < 80.0).collect();
    assert_eq!(part.len(), 1, "{m}");
    assert!(part[0]["frames"].as_u64().unwrap() >= 29, "{m}");
    // The bystander, seen by cam01 and cam02, is at most one more track, metres away.
    assert!(tracks.len() <= 2, "{m}");
    assert!(tracks.iter().all(|t| t["id"] == part[0]["id"] || t["ref_distance_median_mm"].as_f64().unwrap() > 1000.0));
}
