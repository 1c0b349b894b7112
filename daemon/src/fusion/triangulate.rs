//! Linear (DLT) triangulation of one joint from several views, its confidence-weighted form, the
//! Pose2Sim strategy (weighted DLT, then drop the worst camera while the mean reprojection error is
//! above a threshold, down to a minimum number of cameras), and the Laplace covariance of a
//! triangulated point. The baselines of the evaluation and the particle filter's initialisation.
//!
//! Nothing here allocates: views come in a caller's slice and subsets are bit masks.

use calibration::Camera;
use nalgebra::{Matrix3, Matrix4, Point2, Point3, Vector4};

/// One view of one joint: the camera and the detected (distorted) pixel.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// The camera.
    pub camera: &'a Camera,
    /// The detected pixel.
    pub px: Point2<f64>,
    /// Detector confidence in [0, 1].
    pub confidence: f64,
}

/// Most views one triangulation takes (subsets are bit masks of a `u32`).
pub const MAX_VIEWS: usize = 32;

/// DLT over the views selected by `mask`, rows weighted by confidence when `weighted`.
/// `None` for fewer than two usable views or a degenerate configuration (point behind a camera).
pub fn dlt(views: &[View<'_>], mask: u32, weighted: bool) -> Option<Point3<f64>> {
    let mut ata = Matrix4::<f64>::zeros();
    let mut used = 0;
    for (i, v) in views.iter().enumerate().take(MAX_VIEWS) {
        if mask & (1 << i) == 0 {
            continue;
        }
        let Some(n) = v.camera.undistort_normalised(&v.px) else { continue };
        let r = v.camera.rotation().matrix();
        let t = v.camera.translation_m;
        let row = |k: usize| Vector4::new(r[(k, 0)], r[(k, 1)], r[(k, 2)], t[k]);
        let w = if weighted { v.confidence } else { 1.0 };
        // x * P3 - P1 = 0 and y * P3 - P2 = 0, in normalised coordinates.
        for a in [row(2) * n.x - row(0), row(2) * n.y - row(1)] {
            let a = a * w;
            ata += a * a.transpose();
        }
        used += 1;
    }
    if used < 2 {
        return None;
    }
    let eig = nalgebra::SymmetricEigen::new(ata);
    let (imin, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = eig.eigenvectors.column(imin);
    if h[3].abs() < 1e-12 {
        return None;
    }
    let p = Point3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
    // In front of every camera used, or the solution is the mirror image.
    let in_front =
        views.iter().enumerate().take(MAX_VIEWS).all(|(i, v)| mask & (1 << i) == 0 || v.camera.to_camera(&p).z > 0.0);
    (in_front && p.coords.iter().all(|x| x.is_finite())).then_some(p)
}

/// Mean reprojection error, px, of `p` in the views of `mask` (infinite if behind a camera).
pub fn mean_reprojection_px(views: &[View<'_>], mask: u32, p: &Point3<f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0);
    for (i, v) in views.iter().enumerate().take(MAX_VIEWS) {
        if mask & (1 << i) != 0 {
            match v.camera.project(p) {
                Some(q) => sum += (q - v.px).norm(),
                None => return f64::INFINITY,
            }
            n += 1;
        }
    }
    if n == 0 { f64::INFINITY } else { sum / n as f64 }
}

/// Settings of the Pose2Sim strategy (Pose2Sim's defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustDltConfig {
    /// Views below this confidence are not used (Pose2Sim: `likelihood_threshold_triangulation`).
    pub min_confidence: f64,
    /// Mean reprojection error to reach, px (Pose2Sim: `reproj_error_threshold_triangulation`).
    pub max_reprojection_px: f64,
    /// Fewest cameras to keep (Pose2Sim: `min_cameras_for_triangulation`).
    pub min_cameras: u32,
}

impl Default for RobustDltConfig {
    fn default() -> Self {
        RobustDltConfig { min_confidence: 0.3, max_reprojection_px: 15.0, min_cameras: 2 }
    }
}

/// A robust triangulation: the point, the views kept, and their mean reprojection error.
#[derive(Debug, Clone, Copy)]
pub struct Triangulated {
    /// The point, world metres.
    pub point: Point3<f64>,
    /// Bit mask of the views kept.
    pub mask: u32,
    /// Mean reprojection error over the kept views, px.
    pub reprojection_px: f64,
}

/// The Pose2Sim strategy: confidence-weighted DLT over the confident views; while the mean
/// reprojection error exceeds the threshold and more than the minimum of cameras remain, drop the
/// camera whose removal lowers the error most. `None` when the threshold is never met.
pub fn dlt_robust(views: &[View<'_>], cfg: &RobustDltConfig) -> Option<Triangulated> {
    let mut mask: u32 = 0;
    for (i, v) in views.iter().enumerate().take(MAX_VIEWS) {
        if v.confidence >= cfg.min_confidence {
            mask |= 1 << i;
        }
    }
    let mut best = solve(views, mask)?;
    while best.reprojection_px > cfg.max_reprojection_px && mask.count_ones() > cfg.min_cameras {
        let candidate = (0..views.len().min(MAX_VIEWS))
            .filter(|i| mask & (1 << i) != 0)
            .filter_map(|i| solve(views, mask & !(1 << i)))
            .min_by(|a, b| a.reprojection_px.total_cmp(&b.reprojection_px))?;
        mask = candidate.mask;
        best = candidate;
    }
    (best.reprojection_px <= cfg.max_reprojection_px).then_some(best)
}

fn solve(views: &[View<'_>], mask: u32) -> Option<Triangulated> {
    let point = dlt(views, mask, true)?;
    Some(Triangulated { point, mask, reprojection_px: mean_reprojection_px(views, mask, &point) })
}

/// The Laplace (Gauss–Newton) covariance of a point seen in the views of `mask` with isotropic
/// pixel noise `sigma_px`: `(sum J^T J / sigma^2)^-1`. `None` when the views do not fix the point.
pub fn covariance(views: &[View<'_>], mask: u32, p: &Point3<f64>, sigma_px: f64) -> Option<Matrix3<f64>> {
    let mut info = Matrix3::zeros();
    for (i, v) in views.iter().enumerate().take(MAX_VIEWS) {
        if mask & (1 << i) != 0 {
            let pr = v.camera.project_with_jacobian(p)?;
            info += pr.jacobian.transpose() * pr.jacobian / (sigma_px * sigma_px);
        }
    }
    info.try_inverse().filter(|c| c.iter().all(|x| x.is_finite()) && c[(0, 0)] > 0.0)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use calibration::{Distortion, Intrinsics};
    use nalgebra::{Rotation3, Vector3};

    pub(crate) fn ring_camera(i: usize, n: usize) -> Camera {
        // Cameras on a 3 m circle at 2 m height, looking at the origin's vertical axis at 1 m.
        let a = i as f64 / n as f64 * std::f64::consts::TAU;
        let centre = Vector3::new(3.0 * a.cos(), 3.0 * a.sin(), 2.0);
        let target = Vector3::new(0.0, 0.0, 1.0);
        let z = (target - centre).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]));
        let t = -(r * centre);
        Camera::new(
            format!("c{i}"),
            (1920, 1080),
            Intrinsics { fx: 1400.0, fy: 1400.0, cx: 960.0, cy: 540.0 },
            Distortion { k1: -0.2, k2: 0.1, ..Default::default() },
            r.scaled_axis(),
            t,
        )
    }

    #[test]
    fn dlt_recovers_an_exact_point_and_robust_drops_an_outlier() {
        let cams: Vec<Camera> = (0..4).map(|i| ring_camera(i, 4)).collect();
        let p = Point3::new(0.2, -0.1, 1.3);
        let mut views: Vec<View> =
            cams.iter().map(|c| View { camera: c, px: c.project(&p).unwrap(), confidence: 0.9 }).collect();
        let q = dlt(&views, 0b1111, false).unwrap();
        assert!((q - p).norm() < 1e-9);
        views[2].px.x += 200.0;
        let plain = dlt(&views, 0b1111, false).unwrap();
        assert!((plain - p).norm() > 0.02, "an outlier moves plain DLT");
        let r = dlt_robust(&views, &RobustDltConfig::default()).unwrap();
        assert_eq!(r.mask, 0b1011);
        assert!((r.point - p).norm() < 1e-9);
        let cov = covariance(&views, r.mask, &r.point, 3.0).unwrap();
        let std = cov.diagonal().map(f64::sqrt);
        assert!(std.iter().all(|s| *s > 1e-3 && *s < 0.02), "{std}");
    }

    #[test]
    fn one_view_is_not_enough() {
        let c = ring_camera(0, 4);
        let v = [View { camera: &c, px: Point2::new(900.0, 500.0), confidence: 1.0 }];
        assert!(dlt(&v, 1, false).is_none());
        assert!(dlt_robust(&v, &RobustDltConfig::default()).is_none());
    }
}
