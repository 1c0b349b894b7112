//! The extrinsics target on the Pose2Sim demo (../shared/datasets; skips, saying so, when
//! absent): the eight `object_coords_3d` of the demo's Config.toml are projected through the
//! Qualisys calibration with 1 px Gaussian noise, written as the scene-point CSV, solved, and every
//! camera must come back within 0.5 degrees and 3 cm.

mod common;

use std::path::Path;

use calibration::scene_points::{parse_csv, place_cameras};
use calibration::{Camera, Rig, SolveError};
use nalgebra::Point3;

fn object_points(config: &Path) -> Vec<Point3<f64>> {
    let t: toml::Table = toml::from_str(&std::fs::read_to_string(config).unwrap()).unwrap();
    let pts = t["calibration"]["calculate"]["extrinsics"]["scene"]["object_coords_3d"].as_array().unwrap();
    pts.iter()
        .map(|p| {
            let v: Vec<f64> = p
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_float().or(x.as_integer().map(|i| i as f64)).unwrap())
                .collect();
            Point3::new(v[0], v[1], v[2])
        })
        .collect()
}

/// xorshift64* and Box–Muller: reproducible noise without a dependency.
struct Noise(u64);
impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545F4914F6CDD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        (-2.0 * self.uniform().ln()).sqrt() * (2.0 * std::f64::consts::PI * self.uniform()).cos()
    }
}

fn csv(rig: &Rig, pts: &[Point3<f64>], noise_px: f64, seed: u64) -> String {
    let mut n = Noise(seed.wrapping_mul(0x9E3779B97F4A7C15) | 1);
    let mut s = String::from("point,x_m,y_m,z_m");
    for c in &rig.cameras {
        s += &format!(",{0}_u,{0}_v", c.name);
    }
    s.push('\n');
    for (i, p) in pts.iter().enumerate() {
        s += &format!("p{i},{},{},{}", p.x, p.y, p.z);
        for c in &rig.cameras {
            let q = c.project(p).unwrap();
            assert!(c.in_image(&q), "{}: point {i} projects outside the image", c.name);
            s += &format!(",{},{}", q.x + noise_px * n.gauss(), q.y + noise_px * n.gauss());
        }
        s.push('\n');
    }
    s
}

fn errors(truth: &Camera, pose: &calibration::pnp::Pose) -> (f64, f64) {
    let rel = truth.rotation().inverse() * pose.rotation;
    let angle_deg = nalgebra::UnitQuaternion::from_rotation_matrix(&rel).angle().to_degrees();
    let centre_m = (truth.centre_world() - pose.centre()).norm();
    (angle_deg, centre_m)
}

#[test]
fn qualisys_cameras_are_recovered_from_noisy_scene_points() {
    let Some(d) = common::dataset("the extrinsics target needs it") else { return };
    let rig = calibration::formats::pose2sim::read(&d.join("calibration/Calib_qualisys.toml")).unwrap();
    let pts = object_points(&d.join("Config.toml"));
    assert_eq!(pts.len(), 8);
    let intr: Vec<_> = rig.cameras.iter().map(|c| (c.intrinsics, c.distortion)).collect();
    // Per camera, the errors over many noise draws: the solver is the maximum-likelihood one
    // (LM on pixel error), so what is left is the noise's effect on eight points; the target is
    // met by the typical draw (median) and by nine draws in ten.
    let draws = 50u64;
    let mut per_cam: Vec<Vec<(f64, f64)>> = vec![Vec::new(); rig.cameras.len()];
    for seed in 1..=draws {
        let text = csv(&rig, &pts, 1.0, seed);
        let scene = parse_csv(Path::new("scene.csv"), &text).unwrap();
        let placed = place_cameras(&scene, &intr).unwrap();
        for (k, (c, p)) in rig.cameras.iter().zip(&placed.cameras).enumerate() {
            per_cam[k].push(errors(c, &p.pose));
            assert!(p.rms_px < 2.0, "{}: {}", c.name, p.rms_px);
        }
    }
    let pct = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize]
    };
    for (c, e) in rig.cameras.iter().zip(&per_cam) {
        let mut deg: Vec<f64> = e.iter().map(|x| x.0).collect();
        let mut m: Vec<f64> = e.iter().map(|x| x.1).collect();
        let within = e.iter().filter(|(d, m)| *d < 0.5 && *m < 0.03).count();
        let (d50, d90, dmax) = (pct(&mut deg, 0.5), pct(&mut deg, 0.9), pct(&mut deg, 1.0));
        let (m50, m90, mmax) = (pct(&mut m, 0.5), pct(&mut m, 0.9), pct(&mut m, 1.0));
        eprintln!(
            "{}: rotation median {d50:.3} / p90 {d90:.3} / max {dmax:.3} deg; centre median {:.1} / p90 {:.1} / max {:.1} mm; {within}/{draws} draws within 0.5 deg and 3 cm",
            c.name,
            m50 * 1e3,
            m90 * 1e3,
            mmax * 1e3
        );
        assert!(d50 < 0.5 && m50 < 0.03, "{}: median {d50:.3} deg, {:.1} mm", c.name, m50 * 1e3);
        assert!(within * 10 >= draws as usize * 9, "{}: only {within}/{draws} draws within target", c.name);
    }
    // Without noise the solution is exact: the target above is about noise, not a biased solver.
    let scene = parse_csv(Path::new("scene.csv"), &csv(&rig, &pts, 0.0, 1)).unwrap();
    for (c, p) in rig.cameras.iter().zip(&place_cameras(&scene, &intr).unwrap().cameras) {
        let (deg, m) = errors(c, &p.pose);
        assert!(deg < 1e-6 && m < 1e-6, "{}: {deg} deg {m} m", c.name);
    }
}

#[test]
fn too_few_points_for_a_camera_is_named() {
    let Some(d) = common::dataset("the extrinsics target needs it") else { return };
    let rig = calibration::formats::pose2sim::read(&d.join("calibration/Calib_qualisys.toml")).unwrap();
    let pts = object_points(&d.join("Config.toml"));
    let intr: Vec<_> = rig.cameras.iter().map(|c| (c.intrinsics, c.distortion)).collect();
    let scene = parse_csv(Path::new("scene.csv"), &csv(&rig, &pts[..3], 1.0, 1)).unwrap();
    let e = place_cameras(&scene, &intr).unwrap_err();
    assert!(matches!(&e, SolveError::TooFew { have: 3, need: 4, .. }), "{e}");
    assert!(e.to_string().contains("cam_01"), "{e}");
}
