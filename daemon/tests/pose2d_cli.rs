//! The 2D pose stage end to end through the binary, with the real BlazePose models on the bundled
//! real videos: `detect --json`'s shape, parity with MediaPipe 0.10.14's own pipeline
//! (`--static`, median <= 2 px per camera), `demo` on the videos, and the bad inputs (corrupt or
//! truncated video, frames of another size than the calibration, missing models, missing or
//! broken libonnxruntime), each a clear error on stderr with nothing on stdout.
//!
//! Needs the models and libonnxruntime from `scripts/provision-models` (CI runs it first).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data").join(rel)
}

fn video(cam: &str) -> String {
    data(&format!("pose2sim-demo/videos/{cam}.mp4")).display().to_string()
}

fn hrc_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hrc-guard"));
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run hrc-guard")
}

fn json(args: &[&str]) -> Value {
    let out = hrc_env(args, &[]);
    assert!(
        out.status.success(),
        "hrc-guard {args:?} failed (models missing? run scripts/provision-models): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON document on stdout")
}

/// Asserts a clean failure: exit 1, nothing on stdout, and every `needle` in stderr.
fn fails_with(out: &Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "expected a failure: {err}");
    assert!(out.stdout.is_empty(), "stdout must stay empty on error: {}", String::from_utf8_lossy(&out.stdout));
    for n in needles {
        assert!(err.contains(n), "stderr lacks '{n}': {err}");
    }
    err
}

#[test]
fn detect_json_has_the_issue_shape() {
    let j = json(&["detect", "--video", &video("cam02"), "--max-frames", "12", "--json"]);
    assert_eq!((j["width"].as_u64(), j["height"].as_u64()), (Some(1080), Some(1920)));
    let frames = j["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 12);
    let mut seen = 0;
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f["index"].as_u64(), Some(i as u64));
        let Some(joints) = f["joints"].as_array() else { continue };
        seen += 1;
        assert_eq!(joints.len(), 15);
        for p in joints {
            let v: Vec<f64> = p.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            assert_eq!(v.len(), 3);
            assert!((-200.0..1280.0).contains(&v[0]) && (-200.0..2120.0).contains(&v[1]), "{v:?}");
            assert!((0.0..=1.0).contains(&v[2]));
        }
    }
    assert_eq!(seen, 12, "the participant is in every frame");
    // Tracking: the detector ran once, on the first frame.
    assert_eq!(j["detector_runs"], 1, "{}", j["detector_runs"]);
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn static_mode_matches_mediapipe_within_two_pixels() {
    for cam in ["cam01", "cam02", "cam03", "cam04"] {
        let ours = json(&["detect", "--video", &video(cam), "--static", "--json"]);
        let reference: Value = serde_json::from_str(
            &std::fs::read_to_string(data(&format!("pose2sim-demo/mediapipe-0.10.14/{cam}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(ours["detector_runs"], 100);
        let mut d = Vec::new();
        for (a, b) in reference["frames"].as_array().unwrap().iter().zip(ours["frames"].as_array().unwrap()) {
            let (Some(a), Some(b)) = (a["joints"].as_array(), b["joints"].as_array()) else {
                panic!("{cam} frame {}: one side found no person", b["index"]);
            };
            for (p, q) in a.iter().zip(b) {
                let (px, py) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
                let (qx, qy) = (q[0].as_f64().unwrap(), q[1].as_f64().unwrap());
                d.push((px - qx).hypot(py - qy));
            }
        }
        assert_eq!(d.len(), 1500, "{cam}");
        let m = median(d);
        eprintln!("{cam}: median distance to MediaPipe 0.10.14 {m:.2} px");
        assert!(m <= 2.0, "{cam}: median {m:.2} px > 2 px");
    }
}

#[test]
fn demo_runs_blazepose_on_the_videos() {
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().to_str().unwrap();
    let j = json(&["demo", "--out", out, "--json"]);
    assert_eq!(j["frames"], 100);
    let cams = j["pose2d"]["cameras"].as_array().unwrap();
    assert_eq!(cams.len(), 4);
    for c in cams {
        assert!(c["with_person"].as_u64().unwrap() >= 95, "{c}");
        assert!(c["detector_runs"].as_u64().unwrap() <= 5, "tracking should hold: {c}");
    }
    assert_eq!(j["safety_as_expected"], true, "{}", j["safety_transitions"]);
    let fused_reproj = j["methods"]["particle_filter"]["reproj_median_px"].as_f64().unwrap();
    assert!(fused_reproj < 15.0, "the fused pose should reproject onto the BlazePose joints: {fused_reproj}");
    let html = std::fs::read_to_string(out_dir.path().join("report.html")).unwrap();
    for cam in ["cam01", "cam02", "cam03", "cam04"] {
        assert!(html.contains(&format!("src=\"{cam}.png\"")), "{cam} picture not in the report");
        let png = image::open(out_dir.path().join(format!("{cam}.png"))).expect("a readable PNG").into_rgb8();
        // Half size: cam01/02 decode to 1080x1920, cam03/04 to 1088x1920.
        assert!(matches!(png.dimensions(), (540, 960) | (544, 960)), "{cam}: {:?}", png.dimensions());
        // The skeleton is drawn: amber pixels exist.
        assert!(png.pixels().filter(|p| p.0 == [255, 179, 0]).count() > 200, "{cam}: no skeleton drawn");
    }
}

#[test]
fn a_corrupt_or_truncated_video_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(video("cam03")).unwrap();
    let cut = dir.path().join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    fails_with(&hrc_env(&["detect", "--video", cut.to_str().unwrap(), "--json"], &[]), &["cut.mp4", "video"]);
    let mut bad = bytes.clone();
    let mid = bad.len() / 2;
    bad[mid..mid + 30_000].iter_mut().enumerate().for_each(|(i, b)| *b = (i * 31 % 256) as u8);
    let badp = dir.path().join("bad.mp4");
    std::fs::write(&badp, &bad).unwrap();
    fails_with(&hrc_env(&["detect", "--video", badp.to_str().unwrap(), "--json"], &[]), &["bad.mp4", "corrupt"]);
}

#[test]
fn missing_models_name_the_file_and_the_remedy() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let out = hrc_env(&["detect", "--video", &video("cam01"), "--json"], &[("HRC_GUARD_MODELS_DIR", d)]);
    fails_with(&out, &["pose_detection.onnx", "not found", "HRC_GUARD_MODELS_DIR", "scripts/provision-models"]);
    // Only the landmark model missing: that one is named.
    std::fs::write(dir.path().join("pose_detection.onnx"), b"").unwrap();
    let out = hrc_env(&["detect", "--video", &video("cam01"), "--json"], &[("HRC_GUARD_MODELS_DIR", d)]);
    fails_with(&out, &["pose_landmark_full.onnx"]);
    // A file that is not the model: a load error naming it. Via the config file this time.
    std::fs::write(dir.path().join("pose_landmark_full.onnx"), b"garbage").unwrap();
    let cfg = dir.path().join("hrc-guard.toml");
    std::fs::write(&cfg, format!("[pose2d]\nmodels_dir = \"{d}\"\n")).unwrap();
    let out = hrc_env(&["detect", "--video", &video("cam01"), "--config", cfg.to_str().unwrap(), "--json"], &[]);
    fails_with(&out, &["pose_detection.onnx", "not a usable BlazePose model"]);
    // The demo says the same, and how to run without the models.
    let out = hrc_env(&["demo", "--out", d], &[("HRC_GUARD_MODELS_DIR", "/nonexistent/models")]);
    fails_with(&out, &["/nonexistent/models/pose_detection.onnx", "--detections"]);
}

#[test]
fn missing_or_broken_onnxruntime_is_a_clear_error() {
    let out = hrc_env(
        &["detect", "--video", &video("cam01"), "--json"],
        &[("HRC_GUARD_ONNXRUNTIME", "/nonexistent/libonnxruntime.so")],
    );
    fails_with(
        &out,
        &["libonnxruntime not found at /nonexistent/libonnxruntime.so", "HRC_GUARD_ONNXRUNTIME", "provision-models"],
    );
    let dir = tempfile::tempdir().unwrap();
    let fake = dir.path().join("libonnxruntime.so");
    std::fs::write(&fake, b"not a shared object").unwrap();
    let out = hrc_env(
        &["detect", "--video", &video("cam01"), "--json"],
        &[("HRC_GUARD_ONNXRUNTIME", fake.to_str().unwrap())],
    );
    fails_with(&out, &["libonnxruntime.so", "cannot load ONNX Runtime"]);
}

#[test]
fn frames_of_another_size_than_the_calibration_are_refused() {
    // A copy of the demo recording whose cam03 video is scaled to 540x960.
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    for sub in ["calibration", "pose-3d", "videos"] {
        std::fs::create_dir(root.join(sub)).unwrap();
    }
    std::fs::copy(data("pose2sim-demo/calibration/Calib_qualisys.toml"), root.join("calibration/Calib_qualisys.toml"))
        .unwrap();
    for cam in ["cam01", "cam02", "cam04"] {
        std::fs::copy(video(cam), root.join(format!("videos/{cam}.mp4"))).unwrap();
    }
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-i", &video("cam03"), "-vf", "scale=540:960", "-frames:v", "10", "-c:v", "libx264"])
        .arg(root.join("videos/cam03.mp4"))
        .status()
        .expect("ffmpeg (Debian: apt-get install ffmpeg)");
    assert!(status.success());
    let out = hrc_env(&["demo", "--data", root.to_str().unwrap(), "--out", root.join("r").to_str().unwrap()], &[]);
    fails_with(&out, &["cam03", "540x960", "calibration is for 1088x1920"]);
}

#[test]
fn an_image_folder_is_a_source_too() {
    let dir = tempfile::tempdir().unwrap();
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-i", &video("cam04"), "-frames:v", "3"])
        .arg(dir.path().join("f%03d.png"))
        .status()
        .expect("ffmpeg");
    assert!(status.success());
    let j = json(&["detect", "--images", dir.path().to_str().unwrap(), "--json"]);
    assert_eq!((j["width"].as_u64(), j["height"].as_u64()), (Some(1088), Some(1920)));
    let frames = j["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 3);
    assert!(frames.iter().all(|f| f["joints"].as_array().is_some_and(|a| a.len() == 15)), "{j}");
}
