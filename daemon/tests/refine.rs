//! `hrc-guard calibrate refine` on the bundled real recording (Pose2Sim demo, OpenPose BODY_25B,
//! 4 cameras, 100 frames): from the Qualisys calibration with cameras 2-4 turned by 1 degree and
//! moved by 3 cm (seeded), the refinement must more than halve the reprojection error and end no
//! worse than the Qualisys calibration's own on the same detections. (It ends better: on these
//! keypoints Qualisys' cam_03 reprojects at 19 px median, so the best-fitting rig is not Qualisys'
//! and its poses are not the yardstick here; the solver's accuracy against a known answer is the
//! last test, on keypoints the rig explains exactly.) Bad input (a camera the rig lacks, too few
//! shared keypoints) is refused with the rig untouched.

use std::path::{Path, PathBuf};

use calibration::bundle::Observation;
use calibration::pnp::Pose;
use calibration::refine::{ErrorStats, RefineOptions, refine, reprojection_errors};
use calibration::{Camera, Rig, formats};
use hrc_guard::cli::calibrate::{CalibrateArgs, CalibrateCommand, refine_rig, run};
use hrc_guard::io::trc::{self, TrcAxes};
use nalgebra::{Point2, Point3, Rotation3, UnitQuaternion, Vector3};

fn demo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/pose2sim-demo")
}

fn qualisys() -> Rig {
    formats::pose2sim::read(&demo().join("calibration/Calib_qualisys.toml")).unwrap()
}

fn detections() -> String {
    format!("openpose:{}", demo().join("pose-associated").display())
}

/// xorshift64*: reproducible directions without a dependency.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545F4914F6CDD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn direction(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(self.uniform(), self.uniform(), self.uniform()) * 2.0 - Vector3::repeat(1.0);
            if v.norm() > 0.1 && v.norm() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

/// Cameras 2-4 turned by `deg` about a random axis through their centre and their centre moved by
/// `move_m` in a random direction. Camera 2's move is taken perpendicular to the first two centres'
/// baseline: that distance is the gauge's scale, which the refinement holds and cannot correct.
fn perturbed(rig: &Rig, deg: f64, move_m: f64, seed: u64) -> Rig {
    let mut rng = Rng(seed.wrapping_mul(0x9E3779B97F4A7C15) | 1);
    let mut out = rig.clone();
    let c0 = rig.cameras[0].centre_world();
    for (i, cam) in out.cameras.iter_mut().enumerate().skip(1) {
        let centre = cam.centre_world();
        let turn = Rotation3::from_scaled_axis(rng.direction() * deg.to_radians());
        let mut dir = rng.direction();
        if i == 1 {
            let b = (centre - c0).normalize();
            dir = (dir - b * dir.dot(&b)).normalize();
        }
        let r = turn * cam.rotation();
        cam.set_rotation(r);
        cam.translation_m = -(r * (centre.coords + dir * move_m));
    }
    out
}

/// Rotation (degrees) and centre (metres) difference between two cameras.
fn pose_error(a: &Camera, b: &Camera) -> (f64, f64) {
    let rel = a.rotation().inverse() * b.rotation();
    (UnitQuaternion::from_rotation_matrix(&rel).angle().to_degrees(), (a.centre_world() - b.centre_world()).norm())
}

#[test]
fn refine_brings_a_perturbed_qualisys_rig_back() {
    let truth = qualisys();
    let deg: f64 = std::env::var("PD").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let start = perturbed(&truth, deg, deg * 0.03, 7);
    let t0 = std::time::Instant::now();
    let o = refine_rig(
        &start,
        &detections(),
        0.5,
        &RefineOptions {
            max_iterations: std::env::var("MI").ok().and_then(|s| s.parse().ok()).unwrap_or(100),
            ..RefineOptions::default()
        },
    )
    .unwrap();
    let elapsed = t0.elapsed().as_secs_f64();
    let r = &o.refinement;
    // The Qualisys calibration's own error, measured the same way on the same observations.
    let cams = |rig: &Rig| -> Vec<_> {
        o.cameras.iter().map(|&i| (rig.cameras[i].intrinsics, rig.cameras[i].distortion)).collect()
    };
    let poses = |rig: &Rig| -> Vec<_> {
        o.cameras
            .iter()
            .map(|&i| calibration::pnp::Pose {
                rotation: *rig.cameras[i].rotation(),
                translation_m: rig.cameras[i].translation_m,
            })
            .collect()
    };
    let q_err = reprojection_errors(&cams(&truth), &poses(&truth), &r.observations, RefineOptions::default().huber_px);
    let q_stats = |c: Option<usize>| {
        let e: Vec<f64> = r
            .observations
            .iter()
            .zip(&q_err)
            .filter(|(ob, _)| c.is_none_or(|c| ob.camera == c))
            .filter_map(|(_, e)| *e)
            .collect();
        ErrorStats::of(&e)
    };
    eprintln!(
        "{} points, {} observations of {} keypoints, {} iterations, {elapsed:.1} s",
        r.points,
        r.observations.len(),
        o.keypoints_total,
        r.iterations
    );
    eprintln!("camera: median/mean px perturbed -> refined (Qualisys); rotation deg, centre mm perturbed -> refined");
    for (k, c) in r.cameras.iter().enumerate() {
        let i = o.cameras[k];
        let q = q_stats(Some(k));
        let (rb, cb) = pose_error(&start.cameras[i], &truth.cameras[i]);
        let (ra, ca) = pose_error(&o.rig.cameras[i], &truth.cameras[i]);
        eprintln!(
            "  {}: {:.2}/{:.2} -> {:.2}/{:.2} ({:.2}/{:.2}); {rb:.3} -> {ra:.3} deg, {:.1} -> {:.1} mm",
            truth.cameras[i].name,
            c.before.median_px,
            c.before.mean_px,
            c.after.median_px,
            c.after.mean_px,
            q.median_px,
            q.mean_px,
            cb * 1e3,
            ca * 1e3
        );
        let _ = (ra, ca, rb, cb);
    }
    let q = q_stats(None);
    eprintln!(
        "  all: {:.2}/{:.2} -> {:.2}/{:.2} ({:.2}/{:.2})",
        r.before.median_px, r.before.mean_px, r.after.median_px, r.after.mean_px, q.median_px, q.mean_px
    );
    assert!(r.after.median_px < 0.5 * r.before.median_px, "{:?} -> {:?}", r.before, r.after);
    assert!(r.after.median_px < 1.1 * q.median_px, "refined {:?}, Qualisys {q:?}", r.after);
    assert!(r.points >= 300, "{} points", r.points);
    // The held baseline: the scale does not drift.
    let d = |rig: &Rig| (rig.cameras[0].centre_world() - rig.cameras[1].centre_world()).norm();
    assert!((d(&o.rig) - d(&start)).abs() < 1e-9);
}

#[test]
fn refine_cli_writes_the_out_rig_and_leaves_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let rig_path = dir.path().join("start.toml");
    let out_path = dir.path().join("refined.toml");
    let start = perturbed(&qualisys(), 1.0, 0.03, 11);
    formats::native::write(&rig_path, &start).unwrap();
    let before = std::fs::read(&rig_path).unwrap();
    run(CalibrateArgs {
        command: CalibrateCommand::Refine {
            rig: rig_path.display().to_string(),
            detections: detections(),
            refine_focal: false,
            min_confidence: 0.5,
            max_reproj_px: RefineOptions::default().max_reproj_px,
            out: Some(out_path.clone()),
            json: true,
        },
    })
    .unwrap();
    assert_eq!(std::fs::read(&rig_path).unwrap(), before, "--out leaves --rig as it was");
    let refined = formats::native::read(&out_path).unwrap();
    let truth = qualisys();
    for i in 0..4 {
        // Without --refine-focal the intrinsics are kept; cameras 2-4 move.
        assert_eq!(refined.cameras[i].intrinsics, start.cameras[i].intrinsics, "{}", truth.cameras[i].name);
        if i > 0 {
            assert_ne!(refined.cameras[i], start.cameras[i], "{}: not refined", truth.cameras[i].name);
        }
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2, "no temporary file is left");
}

fn copy_camera(from: &Path, to: &Path, frames: usize) {
    std::fs::create_dir_all(to).unwrap();
    let mut files: Vec<_> = std::fs::read_dir(from).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    for f in files.iter().take(frames) {
        std::fs::copy(f, to.join(f.file_name().unwrap())).unwrap();
    }
}

fn refine_in(dir: &Path, rig_path: &Path) -> String {
    run(CalibrateArgs {
        command: CalibrateCommand::Refine {
            rig: rig_path.display().to_string(),
            detections: format!("openpose:{}", dir.display()),
            refine_focal: false,
            min_confidence: 0.5,
            max_reproj_px: RefineOptions::default().max_reproj_px,
            out: None,
            json: false,
        },
    })
    .map(|_| ())
    .map_err(|e| format!("{e:#}"))
    .unwrap_err()
}

#[test]
fn a_detections_camera_the_rig_lacks_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let src = demo().join("pose-associated");
    let det = dir.path().join("det");
    copy_camera(&src.join("cam01_json"), &det.join("cam01_json"), 100);
    copy_camera(&src.join("cam02_json"), &det.join("cam05_json"), 100);
    let rig_path = dir.path().join("rig.toml");
    formats::native::write(&rig_path, &qualisys()).unwrap();
    let before = std::fs::read(&rig_path).unwrap();
    let e = refine_in(&det, &rig_path);
    assert!(e.contains("camera folder 'cam05'") && e.contains("no camera of that name in the rig"), "{e}");
    assert!(e.contains("cam_01, cam_02, cam_03, cam_04"), "{e}");
    assert_eq!(std::fs::read(&rig_path).unwrap(), before);
}

#[test]
fn too_few_shared_keypoints_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let src = demo().join("pose-associated");
    let rig_path = dir.path().join("rig.toml");
    formats::native::write(&rig_path, &qualisys()).unwrap();
    let before = std::fs::read(&rig_path).unwrap();
    // Two frames: about 30 joint-frames at most, fewer than the 30 needed once filtered.
    let det = dir.path().join("short");
    for c in ["cam01_json", "cam02_json", "cam03_json", "cam04_json"] {
        copy_camera(&src.join(c), &det.join(c), 1);
    }
    let e = refine_in(&det, &rig_path);
    assert!(e.contains("keypoints (joint-frames) seen by 2 or more cameras") && e.contains("at least 30"), "{e}");
    assert!(e.contains("the rig is not changed"), "{e}");
    // A camera that shares only one frame with the others is named.
    let det = dir.path().join("one_camera_short");
    for c in ["cam01_json", "cam02_json", "cam03_json"] {
        copy_camera(&src.join(c), &det.join(c), 100);
    }
    copy_camera(&src.join("cam04_json"), &det.join("cam04_json"), 1);
    let e = refine_in(&det, &rig_path);
    assert!(e.contains("keypoints camera 'cam_04' shares with other cameras") && e.contains("at least 30"), "{e}");
    assert_eq!(std::fs::read(&rig_path).unwrap(), before);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().filter(|e| e.as_ref().unwrap().path().is_file()).count(), 1);
}

/// The solver against a known answer: the joints of Pose2Sim's triangulation of the same walk (real
/// motion), projected through the Qualisys rig with 1 px of noise, so the rig is exact for these
/// keypoints. From the perturbed start the poses must come back within 0.1 degree and 1 cm (2 cm
/// with the focal lengths, started 2 % off, refined too; they must come back within 0.5 %).
#[test]
fn refine_recovers_the_rig_from_keypoints_it_explains() {
    let truth = qualisys();
    let seq = trc::read(&demo().join("pose-3d/S00_P00_T01_BalancingTrial_0-100.trc"), TrcAxes::Pose2SimYUp).unwrap();
    let mut rng = Rng(7);
    let mut gauss = || {
        let (a, b) = (rng.uniform(), rng.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    };
    let mut obs = Vec::new();
    let mut point = 0;
    for (_, _, joints) in &seq.frames {
        for j in joints.iter().flatten() {
            let x = Point3::new(j[0], j[1], j[2]);
            for (c, cam) in truth.cameras.iter().enumerate() {
                if let Some(q) = cam.project(&x).filter(|q| cam.in_image(q)) {
                    obs.push(Observation { camera: c, point, px: Point2::new(q.x + gauss(), q.y + gauss()) });
                }
            }
            point += 1;
        }
    }
    let names: Vec<&str> = truth.cameras.iter().map(|c| c.name.as_str()).collect();
    for refine_focal in [false, true] {
        let mut start = perturbed(&truth, 1.0, 0.03, 5);
        if refine_focal {
            // Focal lengths of cameras 2-4 off by 2 %.
            for c in start.cameras.iter_mut().skip(1) {
                c.intrinsics.fx *= 1.02;
                c.intrinsics.fy *= 1.02;
            }
        }
        let cams: Vec<_> = start.cameras.iter().map(|c| (c.intrinsics, c.distortion)).collect();
        let poses: Vec<Pose> =
            start.cameras.iter().map(|c| Pose { rotation: *c.rotation(), translation_m: c.translation_m }).collect();
        let opts = RefineOptions { refine_focal, ..RefineOptions::default() };
        let r = refine(&names, &cams, &poses, &obs, &opts).unwrap();
        eprintln!(
            "refine_focal {refine_focal}: {} tie points, median {:.2} -> {:.2} px",
            r.points, r.before.median_px, r.after.median_px
        );
        assert!(r.after.median_px < 1.5, "{:?}", r.after);
        for (i, c) in r.cameras.iter().enumerate() {
            let t = &truth.cameras[i];
            let angle = (c.pose.rotation * t.rotation().inverse()).angle().to_degrees();
            let dist = (c.pose.centre() - t.centre_world()).norm();
            let f = c.intrinsics.fx / t.intrinsics.fx - 1.0;
            eprintln!("  {}: {angle:.4} deg, {:.1} mm, fx {:+.2} %", t.name, dist * 1e3, 100.0 * f);
            // A free focal length trades against depth a little: 2 cm instead of 1 cm.
            let max_dist = if refine_focal { 0.02 } else { 0.01 };
            assert!(angle < 0.1 && dist < max_dist, "{}: {angle} deg, {dist} m", t.name);
            assert!(f.abs() < 0.005, "{}: fx off by {:.2} %", t.name, 100.0 * f);
        }
    }
}
