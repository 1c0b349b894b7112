//! Extrinsics from a board seen by several cameras at once, end to end: pictures of a 4x7 board
//! ray-traced through the four Qualisys cameras of the bundled Pose2Sim demo (distortion included)
//! at a dozen poses, detected, oriented by colour, chained and adjusted; every camera must come back
//! within 0.5 degrees and 3 cm of the truth, in the world frame the reference board defines.

use std::path::PathBuf;

use calibration::board_rig::{BoardView, orient_by_colour, place_from_board};
use calibration::checkerboard::{BoardSpec, DetectOptions, detect};
use calibration::pnp::Pose;
use calibration::rig::RigSource;
use calibration::synth::{board_tour, render_board};
use calibration::{Rig, SolveError};
use nalgebra::{Rotation3, Vector3};

fn qualisys() -> Rig {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/pose2sim-demo/calibration/Calib_qualisys.toml");
    RigSource::parse(&format!("pose2sim:{}", p.display())).unwrap().load().unwrap()
}

fn views(rig: &Rig, spec: &BoardSpec, poses: &[Pose]) -> Vec<BoardView> {
    let mut out = Vec::new();
    for (f, pose) in poses.iter().enumerate() {
        for (ci, cam) in rig.cameras.iter().enumerate() {
            let Some(img) = render_board(cam, pose, spec, 2) else { continue };
            let Ok(corners) = detect(&img, spec, &DetectOptions::default()) else { continue };
            let corners = orient_by_colour(&img, spec, &corners).unwrap();
            out.push(BoardView { camera: ci, frame: f, corners });
        }
    }
    out
}

#[test]
fn a_board_seen_by_several_cameras_places_every_camera() {
    let rig = qualisys();
    let spec = BoardSpec::parse("checkerboard:4x7:100mm").unwrap();
    let poses = board_tour(&rig.cameras, Vector3::new(-0.4, 0.3, 1.0), &spec);
    let t0 = std::time::Instant::now();
    let v = views(&rig, &spec, &poses);
    let detect_s = t0.elapsed().as_secs_f64();
    for c in 0..4 {
        let n = v.iter().filter(|x| x.camera == c).count();
        assert!(n >= 3, "camera {c} found the board in {n} pictures");
    }
    let names: Vec<String> = rig.cameras.iter().map(|c| c.name.clone()).collect();
    let cams: Vec<_> = rig.cameras.iter().map(|c| (c.intrinsics, c.distortion)).collect();
    let t1 = std::time::Instant::now();
    let placed = place_from_board(&spec, &names, &cams, &v).unwrap();
    let solve_s = t1.elapsed().as_secs_f64();
    // The solved world is the reference board, turned so that z points to the cameras.
    let ref_pose = &poses[placed.reference_frame];
    let cam0_in_board = ref_pose.rotation.inverse() * (rig.cameras[0].centre_world().coords - ref_pose.translation_m);
    let flip = if cam0_in_board.z < 0.0 {
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    } else {
        Rotation3::identity()
    };
    eprintln!(
        "{} views of {} board poses, detection {detect_s:.1} s, solve {solve_s:.2} s, rms {:.3} px",
        v.len(),
        poses.len(),
        placed.rms_px
    );
    for (ci, cam) in rig.cameras.iter().enumerate() {
        // True world->camera, expressed in the solved world: x_true = ref.R * flip^-1 * x_solved + ref.t.
        let r_true = cam.rotation() * ref_pose.rotation * flip.inverse();
        let t_true = cam.rotation() * ref_pose.translation_m + cam.translation_m;
        let got = &placed.cameras[ci].pose;
        let angle = (got.rotation * r_true.inverse()).angle().to_degrees();
        let c_true = -(r_true.inverse() * t_true);
        let c_got = got.centre().coords;
        let dist = (c_true - c_got).norm();
        eprintln!(
            "  {}: {} views, rms {:.3} px, {angle:.4} deg, {:.1} mm",
            cam.name,
            placed.cameras[ci].views,
            placed.cameras[ci].rms_px,
            dist * 1e3
        );
        assert!(angle < 0.5, "{}: {angle} deg", cam.name);
        assert!(dist < 0.03, "{}: {dist} m", cam.name);
        assert!(placed.cameras[ci].rms_px < 0.5, "{}: {} px", cam.name, placed.cameras[ci].rms_px);
    }
}

#[test]
fn a_camera_that_never_shares_the_board_is_named() {
    let rig = qualisys();
    let spec = BoardSpec::parse("checkerboard:4x7:100mm").unwrap();
    let poses = board_tour(&rig.cameras, Vector3::new(-0.4, 0.3, 1.0), &spec);
    // Keep camera 2 only in moments where no other camera saw the board.
    let v: Vec<BoardView> = views(&rig, &spec, &poses[..3]).into_iter().filter(|x| x.camera != 2).collect();
    let mut v2 = v.clone();
    v2.push(BoardView { camera: 2, frame: 7, corners: v[0].corners.clone() });
    let names: Vec<String> = rig.cameras.iter().map(|c| c.name.clone()).collect();
    let cams: Vec<_> = rig.cameras.iter().map(|c| (c.intrinsics, c.distortion)).collect();
    let e = place_from_board(&spec, &names, &cams, &v2).unwrap_err();
    let SolveError::TooFew { what, advice, .. } = &e else { panic!("{e}") };
    assert!(what.contains("'cam_03'") || what.contains("cam_04"), "{e}");
    assert!(advice.contains("no other camera saw the board") || advice.contains("saw the board in no photo"), "{e}");
}

#[test]
fn a_symmetric_board_is_refused_for_several_cameras() {
    let spec = BoardSpec::parse("checkerboard:6x8:30mm").unwrap();
    let img = calibration::gray::GrayImage::new(10, 10);
    let e = orient_by_colour(&img, &spec, &[]).unwrap_err();
    assert!(e.contains("6x8") && e.contains("one odd and one even"), "{e}");
}
