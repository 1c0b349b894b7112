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

fn intrinsics(images: &Path, camera: &str, rig: &Path) -> anyhow::Result<()> {
    run(CalibrateArgs {
        command: CalibrateCommand::Intrinsics {
            images: images.to_owned(),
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
            images: fixtures(),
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
    // The rig knows the intrinsics only: poses at zero.
    let mut start = truth.clone();
    for c in &mut start.cameras {
        c.set_rotation(nalgebra::Rotation3::identity());
        c.translation_m = Vector3::zeros();
    }
    let rig = dir.path().join("rig.toml");
    formats::native::write(&rig, &start).unwrap();
    run(CalibrateArgs {
        command: CalibrateCommand::Extrinsics { points: points.clone(), rig: rig.clone(), json: true },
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
    let e = run(CalibrateArgs { command: CalibrateCommand::Extrinsics { points, rig: rig.clone(), json: true } })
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
