//! `hrc-guard calibrate` end to end through `cli::calibrate::run`: refusals leave the rig file
//! byte for byte as it was, successes update only what they own, formats round-trip. Tests that
//! need ../shared/datasets skip, saying so, when it is absent.

use std::path::{Path, PathBuf};

use calibration::{Camera, Distortion, Intrinsics, Rig, formats};
use hrc_guard::cli::calibrate::{CalibrateArgs, CalibrateCommand, run};
use nalgebra::Vector3;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../calibration/tests/fixtures")
}

fn dataset() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/datasets/pose2sim-demo");
    if d.exists() {
        Some(d)
    } else {
        eprintln!("SKIPPED: ../shared/datasets/pose2sim-demo is absent");
        None
    }
}

/// `truth` with every camera at the origin (intrinsics only), written as `rig.toml` in `dir`.
fn unplaced_rig(truth: &Rig, dir: &Path) -> PathBuf {
    let mut start = truth.clone();
    for c in &mut start.cameras {
        c.set_rotation(nalgebra::Rotation3::identity());
        c.translation_m = Vector3::zeros();
    }
    let rig = dir.join("rig.toml");
    formats::native::write(&rig, &start).unwrap();
    rig
}

fn intrinsics(images: &Path, camera: &str, rig: &Path) -> anyhow::Result<()> {
    run(CalibrateArgs {
        command: CalibrateCommand::Intrinsics {
            images: Some(images.to_owned()),
            video: None,
            every: 1.0,
            board: "checkerboard:4x7:60mm".into(),
            camera: camera.into(),
            rig: rig.to_owned(),
            json: true,
        },
    })
}

fn other_camera() -> Camera {
    Camera::new(
        "other",
        (1920, 1080),
        Intrinsics { fx: 1400.0, fy: 1400.0, cx: 960.0, cy: 540.0 },
        Distortion::default(),
        Vector3::new(0.1, 0.2, 0.3),
        Vector3::new(1.0, 2.0, 3.0),
    )
}

#[test]
fn too_few_views_leave_the_rig_untouched_and_name_each_image() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("rig.toml");
    formats::native::write(&rig, &Rig { cameras: vec![other_camera()] }).unwrap();
    let before = std::fs::read(&rig).unwrap();
    let e = intrinsics(&fixtures(), "cam01", &rig).unwrap_err().to_string();
    assert!(e.contains("only 2 of 3 images") && e.contains("not changed"), "{e}");
    assert!(e.contains("cam02_06_int.jpg: not used: found only"), "{e}");
    assert_eq!(std::fs::read(&rig).unwrap(), before);
    // No temporary file is left beside it either.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn a_wrong_board_size_gets_the_corrected_flag() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("rig.toml");
    let e = run(CalibrateArgs {
        command: CalibrateCommand::Intrinsics {
            images: Some(fixtures()),
            video: None,
            every: 1.0,
            board: "checkerboard:4x6:60mm".into(),
            camera: "cam01".into(),
            rig: rig.clone(),
            json: false,
        },
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("show a 4x7 board") && e.contains("--board checkerboard:4x7:"), "{e}");
    assert!(!rig.exists(), "no rig file is created by a refused run");
}

#[test]
fn a_rig_that_does_not_parse_is_reported_not_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, "format = \"hrc-guard-rig\"\nversion = 1\n[[camera]]\nname = 3\n").unwrap();
    let e = format!("{:#}", intrinsics(&fixtures(), "cam01", &rig).unwrap_err());
    assert!(e.contains("not updated") && e.contains("name"), "{e}");
    assert!(std::fs::read_to_string(&rig).unwrap().contains("name = 3"));
}

#[test]
fn intrinsics_update_one_camera_and_keep_the_rest() {
    let Some(d) = dataset() else { return };
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("rig.toml");
    let mut placed = other_camera();
    placed.name = "cam01".into();
    formats::native::write(&rig, &Rig { cameras: vec![other_camera(), placed.clone()] }).unwrap();
    intrinsics(&d.join("calibration/intrinsics/cam01"), "cam01", &rig).unwrap();
    let r = formats::native::read(&rig).unwrap();
    let (kept, want) = (&r.cameras[0], other_camera());
    assert_eq!((&kept.name, kept.intrinsics, kept.translation_m), (&want.name, want.intrinsics, want.translation_m));
    assert!((kept.rotation().matrix() - want.rotation().matrix()).norm() < 1e-12);
    let c = r.camera("cam01").unwrap();
    assert_eq!((c.width_px, c.height_px), (1088, 1920));
    assert!((c.intrinsics.fx - 1400.0).abs() > 100.0, "intrinsics replaced: {:?}", c.intrinsics);
    assert_eq!(c.translation_m, placed.translation_m, "the pose is kept");
}

#[test]
fn extrinsics_place_cameras_from_a_csv() {
    let Some(d) = dataset() else { return };
    let dir = tempfile::tempdir().unwrap();
    let truth = formats::pose2sim::read(&d.join("calibration/Calib_qualisys.toml")).unwrap();
    let pts = [
        (-2.0, 0.3, 0.0),
        (-2.0, 0.0, 0.0),
        (-2.0, 0.0, 0.05),
        (-2.0, -0.3, 0.0),
        (0.0, 0.3, 0.0),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.05),
        (0.0, -0.3, 0.0),
    ];
    let mut csv = String::from("point,x_m,y_m,z_m");
    for c in &truth.cameras {
        csv += &format!(",{0}_u,{0}_v", c.name);
    }
    csv.push('\n');
    for (i, &(x, y, z)) in pts.iter().enumerate() {
        csv += &format!("p{i},{x},{y},{z}");
        for c in &truth.cameras {
            let q = c.project(&nalgebra::Point3::new(x, y, z)).unwrap();
            csv += &format!(",{:.2},{:.2}", q.x, q.y);
        }
        csv.push('\n');
    }
    let points = dir.path().join("scene.csv");
    std::fs::write(&points, csv).unwrap();
    let rig = unplaced_rig(&truth, dir.path());
    run(CalibrateArgs {
        command: CalibrateCommand::Extrinsics {
            points: Some(points.clone()),
            board_images: None,
            board: None,
            rig: rig.clone(),
            json: true,
        },
    })
    .unwrap();
    let got = formats::native::read(&rig).unwrap();
    for (a, b) in got.cameras.iter().zip(&truth.cameras) {
        let m = (a.centre_world() - b.centre_world()).norm();
        assert!(m < 0.01, "{}: centre off by {m} m", a.name);
    }
    // A CSV naming a camera the rig lacks is refused, the rig unchanged.
    let before = std::fs::read(&rig).unwrap();
    let text = std::fs::read_to_string(&points).unwrap().replacen("cam_01_u,cam_01_v", "cam_09_u,cam_09_v", 1);
    std::fs::write(&points, text).unwrap();
    let e = run(CalibrateArgs {
        command: CalibrateCommand::Extrinsics {
            points: Some(points),
            board_images: None,
            board: None,
            rig: rig.clone(),
            json: true,
        },
    })
    .unwrap_err();
    assert!(e.to_string().contains("cam_09") && e.to_string().contains("calibrate intrinsics"), "{e}");
    assert_eq!(std::fs::read(&rig).unwrap(), before);
}

#[test]
fn export_and_import_round_trip_through_opencv_and_pose2sim() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("rig.toml");
    let original = Rig { cameras: vec![other_camera()] };
    formats::native::write(&rig, &original).unwrap();
    for (kind, file) in [("opencv", "rig.yml"), ("opencv", "rig.json"), ("pose2sim", "Calib.toml")] {
        let to = format!("{kind}:{}", dir.path().join(file).display());
        run(CalibrateArgs { command: CalibrateCommand::Export { rig: rig.display().to_string(), to: to.clone() } })
            .unwrap();
        let back = dir.path().join("back.toml");
        run(CalibrateArgs { command: CalibrateCommand::Import { from: to.clone(), rig: back.clone() } }).unwrap();
        let r = formats::native::read(&back).unwrap();
        let (a, b) = (&r.cameras[0], &original.cameras[0]);
        assert_eq!(a.intrinsics, b.intrinsics, "{to}");
        assert!((a.rotation().matrix() - b.rotation().matrix()).norm() < 1e-12, "{to}");
        assert_eq!(a.translation_m, b.translation_m, "{to}");
    }
    let e = run(CalibrateArgs {
        command: CalibrateCommand::Export { rig: rig.display().to_string(), to: "panoptic:x.json".into() },
    })
    .unwrap_err();
    assert!(e.to_string().contains("import-only"), "{e}");
}

/// `extrinsics --board-images`: board photos ray-traced through the four Qualisys cameras, one
/// folder per camera, written to disk and solved through the command; the rig's poses come back
/// (in the reference board's frame) and a folder the rig lacks is named.
#[test]
fn extrinsics_from_a_board_seen_by_several_cameras() {
    use calibration::checkerboard::BoardSpec;
    use calibration::synth::{board_tour, render_board};
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/pose2sim-demo/calibration/Calib_qualisys.toml");
    let truth = formats::pose2sim::read(&demo).unwrap();
    let spec = BoardSpec::parse("checkerboard:4x7:100mm").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let photos = dir.path().join("board");
    for (k, pose) in board_tour(&truth.cameras, Vector3::new(-0.4, 0.3, 1.0), &spec).iter().enumerate() {
        for cam in &truth.cameras {
            let folder = photos.join(cam.name.replace('_', ""));
            std::fs::create_dir_all(&folder).unwrap();
            if let Some(img) = render_board(cam, pose, &spec, 2) {
                img.save_png(&folder.join(format!("moment{k:02}.png"))).unwrap();
            }
        }
    }
    let rig = unplaced_rig(&truth, dir.path());
    let args = |board_images: PathBuf| CalibrateArgs {
        command: CalibrateCommand::Extrinsics {
            points: None,
            board_images: Some(board_images),
            board: Some("checkerboard:4x7:100mm".into()),
            rig: rig.clone(),
            json: true,
        },
    };
    run(args(photos.clone())).unwrap();
    let solved = formats::native::read(&rig).unwrap();
    // Relative poses do not depend on the world frame: camera k seen from camera 0.
    let rel = |r: &Rig, k: usize| {
        let (a, b) = (&r.cameras[0], &r.cameras[k]);
        (b.rotation() * a.rotation().inverse(), (b.centre_world() - a.centre_world()).norm())
    };
    for k in 1..4 {
        let (rs, ds) = rel(&solved, k);
        let (rt, dt) = rel(&truth, k);
        let angle = (rs * rt.inverse()).angle().to_degrees();
        assert!(angle < 0.5, "{}: {angle} deg", truth.cameras[k].name);
        assert!((ds - dt).abs() < 0.03, "{}: baseline {ds} vs {dt} m", truth.cameras[k].name);
    }
    // The world's z points from the reference board towards the first camera (up, for a board laid
    // on the floor; this tour's boards stand upright, so only camera 0's side is known).
    assert!(solved.cameras[0].centre_world().z > 0.5, "{}", solved.cameras[0].centre_world());
    std::fs::create_dir_all(photos.join("cam09")).unwrap();
    let before = std::fs::read(&rig).unwrap();
    let e = format!("{:#}", run(args(photos)).unwrap_err());
    assert!(e.contains("folder 'cam09' matches no camera"), "{e}");
    assert_eq!(std::fs::read(&rig).unwrap(), before, "a refused run leaves the rig as it was");
    // A board that looks the same turned half round is refused before any photo is read (the
    // folder does not even exist).
    let e = format!(
        "{:#}",
        run(CalibrateArgs {
            command: CalibrateCommand::Extrinsics {
                points: None,
                board_images: Some(dir.path().join("no-such-folder")),
                board: Some("checkerboard:6x8:30mm".into()),
                rig: rig.clone(),
                json: true,
            },
        })
        .unwrap_err()
    );
    assert!(e.contains("6x8") && e.contains("one odd and one even") && !e.contains("no-such-folder"), "{e}");
}

/// `intrinsics --video`: the seven cam01 board photos of the Pose2Sim demo made into an H.264 video
/// at one photo a second; sampled every second, the video gives the same camera as the photos.
/// A file that is not a video is named. Needs ffmpeg (installed by .ci/run).
#[test]
fn intrinsics_from_a_video_of_the_board() {
    let Some(d) = dataset() else { return };
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("board.mp4");
    let st = std::process::Command::new("ffmpeg")
        .args(["-nostdin", "-v", "error", "-framerate", "1", "-pattern_type", "glob", "-i"])
        .arg(d.join("calibration/intrinsics/cam01/*.jpg"))
        .args(["-c:v", "libx264", "-crf", "12", "-pix_fmt", "yuv420p", "-r", "1"])
        .arg(&video)
        .status()
        .expect("ffmpeg is installed (apt-get install ffmpeg)");
    assert!(st.success());
    let rig = dir.path().join("rig.toml");
    let args = |video: PathBuf| CalibrateArgs {
        command: CalibrateCommand::Intrinsics {
            images: None,
            video: Some(video),
            every: 1.0,
            board: "checkerboard:4x7:60mm".into(),
            camera: "cam01".into(),
            rig: rig.clone(),
            json: true,
        },
    };
    run(args(video)).unwrap();
    let cam = formats::native::read(&rig).unwrap().camera("cam01").unwrap().clone();
    // OpenCV 5.1 on the photos: fx 1671.4; the video's compression costs little.
    assert!((cam.intrinsics.fx / 1671.4 - 1.0).abs() < 0.005, "fx {}", cam.intrinsics.fx);
    let bad = dir.path().join("notes.mp4");
    std::fs::write(&bad, b"not a video").unwrap();
    let e = format!("{:#}", run(args(bad)).unwrap_err());
    assert!(e.contains("notes.mp4") && e.contains("ffmpeg could not read it"), "{e}");
}
