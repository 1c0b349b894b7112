//! The rig simulator: ground-truth 3D joints -> per-camera 2D detections, seeded, with exactly the
//! knobs the evaluation names: Gaussian pixel noise, dropout, uniform outliers. Joints outside the
//! image or behind the camera are missing. Also the basis of later training data.
//!
//! Per joint in view, in this order: dropped with probability `dropout`; else replaced by a
//! uniformly random pixel of the image with probability `outliers`; else the true projection plus
//! N(0, noise_px^2) per coordinate. The confidence is uniform in [0.5, 1] for inliers and outliers
//! alike, because a real detector's wrong answers are often confident.

use calibration::Camera;
use nalgebra::Point3;

use crate::rng::Rng;
use crate::skeleton::{EMPTY_POSE2D, Keypoint2D, NUM_JOINTS, Pose2D};

/// The simulator's knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Gaussian noise, sigma per image coordinate, px.
    pub noise_px: f64,
    /// Probability that a joint in view is missing.
    pub dropout: f64,
    /// Probability that a joint in view is replaced by a uniformly random pixel.
    pub outliers: f64,
    /// Seed.
    pub seed: u64,
}

/// A seeded detection simulator.
#[derive(Debug, Clone)]
pub struct Simulator {
    cfg: SimConfig,
    rng: Rng,
}

impl Simulator {
    /// A simulator; equal configs give equal detections for equal calls.
    pub fn new(cfg: SimConfig) -> Self {
        Simulator { cfg, rng: Rng::new(cfg.seed ^ 0x5EED_0FD3_7EC7) }
    }

    /// What a detector in `camera` reports for a person whose true joints are `truth` (metres).
    pub fn detect(&mut self, camera: &Camera, truth: &[Option<[f64; 3]>; NUM_JOINTS]) -> Pose2D {
        let mut out = EMPTY_POSE2D;
        for (slot, joint) in out.iter_mut().zip(truth) {
            let Some(p) = joint else { continue };
            let Some(px) = camera.project(&Point3::from(*p)) else { continue };
            if !camera.in_image(&px) {
                continue;
            }
            // Draw every number for every joint in view, whatever the outcome, so one knob does
            // not shift the random stream of the others.
            let (drop, outlier) = (self.rng.uniform(), self.rng.uniform());
            let (ux, uy) = (self.rng.uniform(), self.rng.uniform());
            let (nx, ny) = (self.rng.normal(), self.rng.normal());
            let confidence = self.rng.uniform_in(0.5, 1.0);
            if drop < self.cfg.dropout {
                continue;
            }
            let (x, y) = if outlier < self.cfg.outliers {
                (ux * camera.width_px as f64, uy * camera.height_px as f64)
            } else {
                (px.x + self.cfg.noise_px * nx, px.y + self.cfg.noise_px * ny)
            };
            *slot = Some(Keypoint2D { x_px: x, y_px: y, confidence });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use calibration::{Distortion, Intrinsics};
    use nalgebra::Vector3;

    fn cam() -> Camera {
        Camera::new(
            "c",
            (640, 480),
            Intrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0 },
            Distortion::default(),
            Vector3::zeros(),
            Vector3::new(0.0, 0.0, 3.0),
        )
    }

    fn truth() -> [Option<[f64; 3]>; NUM_JOINTS] {
        let mut t = [None; NUM_JOINTS];
        for (i, s) in t.iter_mut().enumerate() {
            *s = Some([0.05 * i as f64 - 0.3, 0.02 * i as f64 - 0.1, 0.0]);
        }
        t[14] = Some([0.0, 0.0, -5.0]); // behind the camera
        t[13] = Some([10.0, 0.0, 0.0]); // outside the image
        t
    }

    #[test]
    fn knobs_do_what_they_say() {
        let c = cam();
        let t = truth();
        let (mut missing, mut far, mut total, mut sq) = (0, 0, 0, 0.0);
        let mut s = Simulator::new(SimConfig { noise_px: 2.0, dropout: 0.2, outliers: 0.1, seed: 3 });
        for _ in 0..2000 {
            let d = s.detect(&c, &t);
            assert!(d[13].is_none() && d[14].is_none());
            for (j, k) in d.iter().take(13).enumerate() {
                total += 1;
                let Some(k) = k else {
                    missing += 1;
                    continue;
                };
                let p = c.project(&Point3::from(t[j].unwrap())).unwrap();
                let e2 = (k.x_px - p.x).powi(2) + (k.y_px - p.y).powi(2);
                if e2 > 20.0 * 20.0 {
                    far += 1
                } else {
                    sq += e2
                }
                assert!((0.5..=1.0).contains(&k.confidence));
            }
        }
        let (m, f) = (missing as f64 / total as f64, far as f64 / (total - missing) as f64);
        assert!((m - 0.2).abs() < 0.02, "dropout {m}");
        assert!((f - 0.1).abs() < 0.02, "outliers {f}");
        let rms = (sq / ((total - missing - far) as f64) / 2.0).sqrt();
        assert!((rms - 2.0).abs() < 0.1, "noise {rms}");
        let mut a = Simulator::new(SimConfig { noise_px: 2.0, dropout: 0.2, outliers: 0.1, seed: 3 });
        let mut b = Simulator::new(SimConfig { noise_px: 2.0, dropout: 0.2, outliers: 0.1, seed: 3 });
        assert_eq!(a.detect(&c, &t), b.detect(&c, &t));
    }
}

/// The paper's lab: a 5.49 x 4.57 x 2.59 m room (floor corner at the origin, X along the long
/// wall, Z up), four 1920x1080 cameras with a 118.2 degree horizontal field of view, 0.15 m in
/// from the walls and 0.2 m below the ceiling in each corner, aimed at the room's centre 1 m above
/// the floor. Pinhole, no distortion (the paper's cameras were calibrated and undistorted).
pub mod lab {
    use calibration::{Camera, Distortion, Intrinsics, Rig};
    use nalgebra::{Matrix3, Rotation3, Vector3};

    /// Room size, m (x, y, z).
    pub const ROOM_M: [f64; 3] = [5.49, 4.57, 2.59];
    /// Image size, px.
    pub const IMAGE_PX: (u32, u32) = (1920, 1080);
    /// Horizontal field of view, degrees.
    pub const HFOV_DEG: f64 = 118.2;

    /// A camera at `centre` looking at `target` (world Z up; image y points down).
    pub fn look_at(name: &str, centre: Vector3<f64>, target: Vector3<f64>) -> Camera {
        let z = (target - centre).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        // Rows of the world->camera rotation are the camera axes in world coordinates.
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]));
        let f = (IMAGE_PX.0 as f64 / 2.0) / (HFOV_DEG.to_radians() / 2.0).tan();
        let intr = Intrinsics { fx: f, fy: f, cx: IMAGE_PX.0 as f64 / 2.0, cy: IMAGE_PX.1 as f64 / 2.0 };
        let t = -(r * centre);
        Camera::new(name, IMAGE_PX, intr, Distortion::default(), r.scaled_axis(), t)
    }

    /// The four-camera rig.
    pub fn rig() -> Rig {
        let [w, d, h] = ROOM_M;
        let target = Vector3::new(w / 2.0, d / 2.0, 1.0);
        let corners = [(0.15, 0.15), (w - 0.15, 0.15), (w - 0.15, d - 0.15), (0.15, d - 0.15)];
        let cameras = corners
            .iter()
            .enumerate()
            .map(|(i, (x, y))| look_at(&format!("lab{}", i + 1), Vector3::new(*x, *y, h - 0.2), target))
            .collect();
        Rig { cameras }
    }
}

/// Which joints the person's own torso hides from `camera`: the torso is a capsule of radius
/// `radius_m` from the mid-hips to the mid-shoulders; a joint is hidden when the line of sight to
/// it passes through the capsule in front of it. Joints of the capsule's own axis are never hidden.
pub fn self_occluded(camera: &Camera, truth: &[Option<[f64; 3]>; NUM_JOINTS], radius_m: f64) -> [bool; NUM_JOINTS] {
    use nalgebra::Vector3;
    let mut out = [false; NUM_JOINTS];
    let v = |p: [f64; 3]| Vector3::new(p[0], p[1], p[2]);
    let mid = |a: Option<[f64; 3]>, b: Option<[f64; 3]>| Some((v(a?) + v(b?)) * 0.5);
    let (Some(hip), Some(sh)) = (mid(truth[7], truth[8]), mid(truth[1], truth[2])) else { return out };
    let c = camera.centre_world().coords;
    for (slot, p) in out.iter_mut().zip(truth) {
        let Some(p) = p else { continue };
        let p = v(*p);
        // Closest points between the sight line c->p and the torso axis hip->sh.
        let (d1, d2, r) = (p - c, sh - hip, c - hip);
        let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
        let (b, cc) = (d1.dot(&d2), d1.dot(&r));
        let denom = a * e - b * b;
        let s = if denom > 1e-12 { ((b * f - cc * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
        let t = ((b * s + f) / e).clamp(0.0, 1.0);
        let s = ((b * t - cc) / a).clamp(0.0, 1.0);
        let gap = (c + d1 * s - (hip + d2 * t)).norm();
        // Hidden if the torso is crossed clearly before the joint (not at the joint itself).
        let behind_m = (1.0 - s) * d1.norm();
        *slot = gap < radius_m && behind_m > radius_m;
    }
    out
}
