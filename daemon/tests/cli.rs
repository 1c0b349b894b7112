//! The `hrc-guard` binary end to end on the bundled real data: `eval fusion` in both modes meets
//! the foundation issue's targets, `demo` runs and writes its report, and bad input files end in a
//! clear error that names the file and what is wrong (exit code 1, nothing on stdout).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use hrc_guard::activity::CLASSES;
use serde_json::Value;

fn data(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data").join(rel).display().to_string()
}

fn hrc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hrc-guard")).args(args).output().expect("run hrc-guard")
}

fn json(args: &[&str]) -> Value {
    let out = hrc(args);
    assert!(out.status.success(), "hrc-guard {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON document on stdout")
}

fn panoptic(cameras: &str, outliers: &str) -> Value {
    panoptic_doc(cameras, outliers)["methods"].clone()
}

fn panoptic_doc(cameras: &str, outliers: &str) -> Value {
    let rig = format!("panoptic:{}", data("panoptic-band1/calibration_160906_band1_hd.json"));
    let gt = format!("panoptic:{}", data("panoptic-band1/hdPose3d_stage1_coco19"));
    json(&[
        "eval",
        "fusion",
        "--rig",
        &rig,
        "--gt",
        &gt,
        "--cameras",
        cameras,
        "--noise-px",
        "3",
        "--dropout",
        "0.2",
        "--outliers",
        outliers,
        "--seed",
        "1",
        "--json",
    ])
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn simulated_panoptic_four_cameras_with_outliers() {
    let m = panoptic("00_03,00_06,00_12,00_23", "0.1");
    for method in ["particle_filter", "dlt", "dlt_robust"] {
        for key in ["mpjpe_mean_mm", "mpjpe_median_mm", "joints_scored", "us_per_frame"] {
            assert!(m[method][key].is_number(), "{method}.{key} missing: {m}");
        }
    }
    let pf = f(&m["particle_filter"]["mpjpe_mean_mm"]);
    assert!(pf <= 15.0, "particle filter {pf} mm (target <= 15)");
    assert!(f(&m["dlt"]["mpjpe_mean_mm"]) > 100.0, "plain DLT is expected to break on outliers: {m}");
    assert!(pf < f(&m["dlt_robust"]["mpjpe_mean_mm"]), "the filter beats the Pose2Sim strategy: {m}");
    // It also estimates more joints: those seen by a single camera.
    assert!(f(&m["particle_filter"]["joints_scored"]) > f(&m["dlt_robust"]["joints_scored"]));
}

#[test]
fn simulated_panoptic_four_cameras_no_outliers() {
    let doc = panoptic_doc("00_03,00_06,00_12,00_23", "0");
    let m = &doc["methods"];
    let pf = &m["particle_filter"];
    // The issue's target, over the ground-truth joints whose bones are plausible.
    assert!(f(&pf["mpjpe_mean_mm"]) <= 8.0, "{m}");
    // Over every visible ground-truth joint, the few the check sets aside included (README).
    assert!(f(&pf["mpjpe_mean_mm_all_gt"]) <= 9.0, "{m}");
    // The check sets aside a handful of band1's ~735 joint-frames, among them the two known
    // failures of Panoptic's reconstruction: body 0's right ankle in frame 4 (a 67 cm shin where
    // that person's is 42 cm) and body 1's right leg in frame 19 (hip, knee, ankle within 6 cm of
    // the world origin).
    let aside = doc["ground_truth_check"]["set_aside"].as_array().expect("the set-aside list");
    assert!((2..=8).contains(&aside.len()), "{doc}");
    let has = |frame: u64, body: i64, joint: &str| {
        aside.iter().any(|a| a["frame_index"] == frame && a["body"] == body && a["joint"] == joint)
    };
    assert!(has(4, 0, "right_ankle") && has(19, 1, "right_knee"), "{doc}");
    // Over the joints a triangulation can estimate at all (two views or more), it beats DLT.
    assert!(f(&pf["mpjpe_mean_mm_2plus_views"]) < f(&m["dlt"]["mpjpe_mean_mm_2plus_views"]), "{m}");
}

#[test]
fn simulated_panoptic_two_cameras_with_outliers() {
    let m = panoptic("00_03,00_12", "0.1");
    let pf = f(&m["particle_filter"]["mpjpe_mean_mm"]);
    assert!(pf <= 40.0, "particle filter {pf} mm with two cameras (target <= 40)");
}

#[test]
fn real_demo_recording_against_pose2sim() {
    let rig = format!("pose2sim:{}", data("pose2sim-demo/calibration/Calib_qualisys.toml"));
    let det = format!("openpose:{}", data("pose2sim-demo/pose-associated"));
    let trc = format!("trc:{}", data("pose2sim-demo/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc"));
    let j = json(&["eval", "fusion", "--rig", &rig, "--detections", &det, "--reference", &trc, "--json"]);
    let pf = &j["methods"]["particle_filter"];
    let reference = f(&j["reference"]["reproj_median_px"]);
    assert!(f(&pf["reproj_median_px"]) <= 1.2 * reference, "{j}");
    assert!(f(&pf["ref_distance_median_mm"]) <= 30.0, "{j}");
    for cam in ["cam01", "cam02", "cam03", "cam04"] {
        assert!(pf["reproj_median_px_per_camera"][cam].is_number(), "{cam} missing: {j}");
    }
    // Our implementation of the Pose2Sim strategy reproduces Pose2Sim's own triangulation.
    assert!(f(&j["methods"]["dlt_robust"]["ref_distance_median_mm"]) < 1.0, "{j}");
}

#[test]
fn demo_runs_and_writes_its_report() {
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().to_str().unwrap();
    // --detections: the bundled OpenPose detections, so these figures stay comparable with the
    // fusion issue's; the BlazePose path is tested in pose2d_cli.rs.
    let j = json(&["demo", "--detections", "--out", out, "--json"]);
    assert_eq!(j["frames"], 100);
    assert_eq!(j["safety_as_expected"], true, "{j}");
    let html = std::fs::read_to_string(PathBuf::from(out).join("report.html")).unwrap();
    assert!(html.contains("<svg") && html.contains("not a certified safety device"));
    let text = hrc(&["demo", "--detections", "--out", out]);
    assert!(text.status.success());
    assert!(String::from_utf8_lossy(&text.stdout).contains("distance to Pose2Sim"));
    // 100 frames at 60 fps are 50 poses at the classifier's 30 Hz: no full window, so unknown.
    assert_eq!(j["activity"]["windows_classified"], 0, "{j}");
    assert!(j["activity"]["summary"].as_str().unwrap().starts_with("unknown"), "{j}");
    // Several people: on OpenPose's raw detections the tracker follows the participant and the
    // bystander cam01 and cam02 both see, and nobody else.
    let mp = &j["multi_person"];
    assert_eq!(mp["tracks_created"], 2, "{mp}");
    assert!(mp["participant_track_frames"].as_u64().unwrap() >= 95, "{mp}");
    assert!(mp["participant_ref_distance_median_mm"].as_f64().unwrap() < 30.0, "{mp}");
    assert!(String::from_utf8_lossy(&text.stdout).contains("several people (tracker)"));
}

#[test]
fn demo_classifies_the_activity_once_a_window_is_full() {
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().to_str().unwrap();
    // Read as 30 fps (slowed down twice), the recording fills exactly one 100-frame window: this
    // checks the wiring from the fused poses to the safety replay, not the class.
    let j = json(&["demo", "--detections", "--fps", "30", "--out", out, "--json"]);
    assert_eq!(j["activity"]["windows_classified"], 1, "{j}");
    let class = j["activity"]["last"]["class"].as_str().unwrap();
    assert!(CLASSES.iter().any(|c| c.name() == class), "{class}");
    let p = j["activity"]["last"]["probability"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&p), "{p}");
}

#[test]
fn demo_with_a_missing_activity_model_names_it() {
    let out_dir = tempfile::tempdir().unwrap();
    let out = hrc(&[
        "demo",
        "--detections",
        "--activity-model",
        "/nonexistent/act.postcard",
        "--out",
        out_dir.path().to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/act.postcard") && err.contains("activity model"), "{err}");
}

/// Copies the bundled detections to a scratch folder, lets `spoil` break one file, runs real mode.
fn with_broken_detections(spoil: impl FnOnce(&Path)) -> Output {
    let dir = tempfile::tempdir().unwrap();
    let src = PathBuf::from(data("pose2sim-demo/pose-associated"));
    for cam in std::fs::read_dir(&src).unwrap() {
        let cam = cam.unwrap().path();
        let dst = dir.path().join(cam.file_name().unwrap());
        std::fs::create_dir(&dst).unwrap();
        let mut files: Vec<PathBuf> = std::fs::read_dir(&cam).unwrap().map(|f| f.unwrap().path()).collect();
        files.sort();
        for f in files.iter().take(5) {
            std::fs::copy(f, dst.join(f.file_name().unwrap())).unwrap();
        }
    }
    spoil(dir.path());
    let rig = format!("pose2sim:{}", data("pose2sim-demo/calibration/Calib_qualisys.toml"));
    let det = format!("openpose:{}", dir.path().display());
    hrc(&["eval", "fusion", "--rig", &rig, "--detections", &det, "--json"])
}

fn assert_clear_error(out: &Output, wants: &[&str]) {
    assert_eq!(out.status.code(), Some(1), "must fail cleanly");
    assert!(out.stdout.is_empty(), "no half document on stdout");
    let err = String::from_utf8_lossy(&out.stderr);
    for w in wants {
        assert!(err.contains(w), "expected '{w}' in: {err}");
    }
}

#[test]
fn bad_detection_files_get_clear_errors() {
    let first = |d: &Path| d.join("cam02_json/cam02.0001.json");
    let truncated = with_broken_detections(|d| {
        let t = std::fs::read_to_string(first(d)).unwrap();
        std::fs::write(first(d), &t[..t.len() / 2]).unwrap();
    });
    assert_clear_error(&truncated, &["cam02.0001.json", "JSON"]);
    let nan = with_broken_detections(|d| {
        let t = std::fs::read_to_string(first(d)).unwrap();
        std::fs::write(first(d), t.replacen("\"pose_keypoints_2d\": [", "\"pose_keypoints_2d\": [NaN, ", 1)).unwrap();
    });
    assert_clear_error(&nan, &["cam02.0001.json"]);
    let short = with_broken_detections(|d| {
        std::fs::write(first(d), r#"{"version":1.3,"people":[{"pose_keypoints_2d":[1,2,0.5]}]}"#).unwrap();
    });
    assert_clear_error(&short, &["cam02.0001.json", "people[0].pose_keypoints_2d", "expected 75 numbers", "found 3"]);
    let unknown_camera =
        with_broken_detections(|d| std::fs::rename(d.join("cam04_json"), d.join("cam09_json")).unwrap());
    assert_clear_error(&unknown_camera, &["cam09", "no camera of that name in the rig", "cam_04"]);
}

#[test]
fn bad_rigs_and_arguments_get_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("Calib.toml");
    let good = std::fs::read_to_string(data("pose2sim-demo/calibration/Calib_qualisys.toml")).unwrap();
    std::fs::write(
        &rig,
        good.replacen("rotation = [ 1.34975875, 1.5963809099999993, -1.1983285799999999]", "rotation = [ 1.3, 1.5]", 1),
    )
    .unwrap();
    let det = format!("openpose:{}", data("pose2sim-demo/pose-associated"));
    let out = hrc(&["eval", "fusion", "--rig", &format!("pose2sim:{}", rig.display()), "--detections", &det, "--json"]);
    assert_clear_error(&out, &["Calib.toml", "camera 'cam_02'", "field 'rotation'", "expected 3 numbers, found 2"]);

    let rig = format!("panoptic:{}", data("panoptic-band1/calibration_160906_band1_hd.json"));
    let gt = format!("panoptic:{}", data("panoptic-band1/hdPose3d_stage1_coco19"));
    let out = hrc(&["eval", "fusion", "--rig", &rig, "--gt", &gt, "--cameras", "00_03,00_99", "--json"]);
    assert_clear_error(&out, &["camera '00_99' is not in the rig"]);
    let out = hrc(&["eval", "fusion", "--rig", &rig, "--gt", &gt, "--dropout", "1.5", "--json"]);
    assert_clear_error(&out, &["--dropout must be a probability"]);

    let gt_dir = dir.path().join("gt");
    std::fs::create_dir(&gt_dir).unwrap();
    std::fs::write(gt_dir.join("body3DScene_00000001.json"), r#"{"bodies":[{"id":0,"joints19":[1,2,3,0.5]}]}"#)
        .unwrap();
    let out = hrc(&["eval", "fusion", "--rig", &rig, "--gt", &format!("panoptic:{}", gt_dir.display()), "--json"]);
    assert_clear_error(&out, &["body3DScene_00000001.json", "bodies[0].joints19", "expected 76 numbers"]);
}

#[test]
fn config_check_accepts_the_default_and_names_the_key_of_a_bad_one() {
    let default = Path::new(env!("CARGO_MANIFEST_DIR")).join("../systemd/hrc-guard.toml");
    let ok = hrc(&["config", "check", default.to_str().unwrap()]);
    assert!(ok.status.success() && String::from_utf8_lossy(&ok.stdout).contains("OK"));
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    let text = std::fs::read_to_string(&default).unwrap();
    std::fs::write(&bad, format!("{text}\nunknown_key = 1\n")).unwrap();
    let out = hrc(&["config", "check", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown_key"), "{}", String::from_utf8_lossy(&out.stderr));
}
