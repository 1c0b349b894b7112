//! Joint bundle adjustment of camera poses and scene points over every observation of every
//! camera: Levenberg–Marquardt on the summed squared pixel errors, intrinsics held fixed.
//!
//! Surveyed points are held at their surveyed coordinates, so they fix the world frame (origin,
//! axes, scale: the integrator's, usually the robot base). Tie points (seen by two or more cameras,
//! coordinates unknown) are triangulated first and then refined with the cameras; they add
//! constraints between cameras that the per-camera PnP cannot use.

use nalgebra::{DMatrix, DVector, Matrix4, Point2, Point3, Rotation3, Vector2, Vector3};

use crate::camera::project_point;
use crate::lm::{LeastSquares, LmOptions, minimize};
use crate::pnp::Pose;
use crate::{Distortion, Intrinsics};

/// One pixel observation of a scene point by a camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Index of the camera.
    pub camera: usize,
    /// Index of the point.
    pub point: usize,
    /// Where it was seen, px (distorted, as clicked or detected).
    pub px: Point2<f64>,
}

/// A scene point: its coordinates and whether they are surveyed (held fixed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenePoint {
    /// World coordinates, metres (a start for a tie point).
    pub world_m: Point3<f64>,
    /// Surveyed points are fixed; tie points are adjusted.
    pub fixed: bool,
}

/// The adjusted scene and how well it fits.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleResult {
    /// Camera poses, in input order.
    pub poses: Vec<Pose>,
    /// Scene points, in input order (surveyed ones unchanged).
    pub points: Vec<Point3<f64>>,
    /// RMS pixel error per camera (`NaN` for a camera with no observation).
    pub rms_px: Vec<f64>,
    /// Per observation, the pixel error after adjustment.
    pub residual_px: Vec<f64>,
}

struct Problem<'a> {
    cams: &'a [(Intrinsics, Distortion)],
    points: &'a [ScenePoint],
    /// Parameter offset of each free point, `None` for a fixed one.
    point_offset: Vec<Option<usize>>,
    obs: &'a [Observation],
}

impl Problem<'_> {
    fn pose(&self, p: &DVector<f64>, c: usize) -> (Rotation3<f64>, Vector3<f64>) {
        let pose = Pose::from_params(&p.as_slice()[6 * c..6 * c + 6]);
        (pose.rotation, pose.translation_m)
    }

    fn point(&self, p: &DVector<f64>, i: usize) -> Point3<f64> {
        match self.point_offset[i] {
            Some(o) => Point3::new(p[o], p[o + 1], p[o + 2]),
            None => self.points[i].world_m,
        }
    }

    fn residual(&self, p: &DVector<f64>, o: &Observation) -> Vector2<f64> {
        let (r, t) = self.pose(p, o.camera);
        let (k, d) = &self.cams[o.camera];
        project_point(k, d, &r, &t, &self.point(p, o.point)).map(|q| q - o.px).unwrap_or(Vector2::repeat(1e4))
    }
}

impl LeastSquares for Problem<'_> {
    fn residual_count(&self) -> usize {
        2 * self.obs.len()
    }

    fn residuals(&self, p: &DVector<f64>) -> DVector<f64> {
        let mut r = DVector::zeros(self.residual_count());
        for (i, o) in self.obs.iter().enumerate() {
            let e = self.residual(p, o);
            r[2 * i] = e.x;
            r[2 * i + 1] = e.y;
        }
        r
    }

    /// Each observation depends only on its camera's six and its point's three parameters.
    fn jacobian(&self, p: &DVector<f64>) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(self.residual_count(), p.len());
        let mut q = p.clone();
        for (i, o) in self.obs.iter().enumerate() {
            let cols: Vec<usize> = (6 * o.camera..6 * o.camera + 6)
                .chain(self.point_offset[o.point].into_iter().flat_map(|s| s..s + 3))
                .collect();
            for c in cols {
                let h = 1e-7 * p[c].abs().max(1e-3);
                q[c] = p[c] + h;
                let a = self.residual(&q, o);
                q[c] = p[c] - h;
                let b = self.residual(&q, o);
                q[c] = p[c];
                let dv = (a - b) / (2.0 * h);
                j[(2 * i, c)] = dv.x;
                j[(2 * i + 1, c)] = dv.y;
            }
        }
        j
    }
}

/// Adjusts poses and tie points jointly from their starting values.
pub fn adjust(
    cams: &[(Intrinsics, Distortion)],
    poses: &[Pose],
    points: &[ScenePoint],
    obs: &[Observation],
) -> BundleResult {
    let mut p0: Vec<f64> = Vec::with_capacity(6 * poses.len() + 3 * points.len());
    for pose in poses {
        p0.extend_from_slice(&pose.params());
    }
    let mut point_offset = Vec::with_capacity(points.len());
    for sp in points {
        if sp.fixed {
            point_offset.push(None);
        } else {
            point_offset.push(Some(p0.len()));
            p0.extend_from_slice(&[sp.world_m.x, sp.world_m.y, sp.world_m.z]);
        }
    }
    let prob = Problem { cams, points, point_offset, obs };
    let res = minimize(&prob, DVector::from_vec(p0), &LmOptions::default());
    let out_poses: Vec<Pose> = (0..poses.len())
        .map(|c| {
            let (rotation, translation_m) = prob.pose(&res.params, c);
            Pose { rotation, translation_m }
        })
        .collect();
    let out_points: Vec<Point3<f64>> = (0..points.len()).map(|i| prob.point(&res.params, i)).collect();
    let residual_px: Vec<f64> = obs.iter().map(|o| prob.residual(&res.params, o).norm()).collect();
    let rms_px = (0..poses.len())
        .map(|c| {
            let e: Vec<f64> = obs.iter().zip(&residual_px).filter(|(o, _)| o.camera == c).map(|(_, e)| e * e).collect();
            if e.is_empty() { f64::NAN } else { (e.iter().sum::<f64>() / e.len() as f64).sqrt() }
        })
        .collect();
    BundleResult { poses: out_poses, points: out_points, rms_px, residual_px }
}

/// Linear (DLT) triangulation of one point from two or more cameras; `None` when the rays are
/// (nearly) parallel or a pixel cannot be undistorted.
pub fn triangulate(
    cams: &[(Intrinsics, Distortion)],
    poses: &[Pose],
    views: &[(usize, Point2<f64>)],
) -> Option<Point3<f64>> {
    if views.len() < 2 {
        return None;
    }
    let mut a = Matrix4::zeros();
    for &(c, px) in views {
        let (k, d) = &cams[c];
        let n = d.remove((px.x - k.cx) / k.fx, (px.y - k.cy) / k.fy)?;
        let pose = &poses[c];
        let mut rt = nalgebra::Matrix3x4::zeros();
        rt.fixed_view_mut::<3, 3>(0, 0).copy_from(pose.rotation.matrix());
        rt.fixed_view_mut::<3, 1>(0, 3).copy_from(&pose.translation_m);
        let r0 = rt.row(0) - rt.row(2) * n.x;
        let r1 = rt.row(1) - rt.row(2) * n.y;
        a += r0.transpose() * r0 + r1.transpose() * r1;
    }
    let eig = a.symmetric_eigen();
    let (i, _) = eig.eigenvalues.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1))?;
    let v = eig.eigenvectors.column(i);
    (v[3].abs() > 1e-12).then(|| Point3::new(v[0] / v[3], v[1] / v[3], v[2] / v[3]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tie_points_and_poses_are_refined_together() {
        let k = Intrinsics { fx: 1500.0, fy: 1500.0, cx: 960.0, cy: 540.0 };
        let d = Distortion::default();
        let cams = vec![(k, d); 2];
        let look = |centre: Vector3<f64>| {
            // Camera looking at the origin from `centre`, z forward, y down (world Z up).
            let z = (-centre).normalize();
            let x = z.cross(&Vector3::z()).normalize();
            let y = z.cross(&x);
            let r = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_rows(&[
                x.transpose(),
                y.transpose(),
                z.transpose(),
            ]));
            Pose { rotation: r, translation_m: -(r * centre) }
        };
        let truth = [look(Vector3::new(4.0, -3.0, 2.0)), look(Vector3::new(-3.0, -4.0, 2.5))];
        let mut points: Vec<ScenePoint> =
            [(-1.0, -1.0, 0.0), (1.0, -1.0, 0.0), (1.0, 1.0, 0.0), (-1.0, 1.0, 0.0), (0.0, 0.0, 0.8)]
                .iter()
                .map(|&(x, y, z)| ScenePoint { world_m: Point3::new(x, y, z), fixed: true })
                .collect();
        let tie = Point3::new(0.3, -0.4, 1.2);
        points.push(ScenePoint { world_m: tie, fixed: false });
        let mut obs = Vec::new();
        for (c, pose) in truth.iter().enumerate() {
            for (i, sp) in points.iter().enumerate() {
                let px = project_point(&k, &d, &pose.rotation, &pose.translation_m, &sp.world_m).unwrap();
                obs.push(Observation { camera: c, point: i, px });
            }
        }
        let tri = triangulate(&cams, &truth, &[(0, obs[5].px), (1, obs[11].px)]).unwrap();
        assert!((tri - tie).norm() < 1e-9);
        // Perturbed start: both cameras and the tie point move back to the truth.
        let start: Vec<Pose> = truth
            .iter()
            .map(|p| Pose {
                rotation: Rotation3::from_scaled_axis(Vector3::new(0.01, -0.02, 0.01)) * p.rotation,
                translation_m: p.translation_m + Vector3::new(0.05, -0.03, 0.04),
            })
            .collect();
        points[5].world_m = tie + Vector3::new(0.1, 0.1, -0.1);
        let r = adjust(&cams, &start, &points, &obs);
        for (a, b) in r.poses.iter().zip(&truth) {
            assert!((a.centre() - b.centre()).norm() < 1e-6, "{} vs {}", a.centre(), b.centre());
        }
        assert!((r.points[5] - tie).norm() < 1e-6);
        assert_eq!(r.points[0], points[0].world_m);
        assert!(r.rms_px.iter().all(|&e| e < 1e-6));
    }
}
