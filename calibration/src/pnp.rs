//! Camera pose from known world points and their pixels (PnP), intrinsics known: a linear start
//! (planar homography when the points are (nearly) coplanar, DLT otherwise), then
//! Levenberg–Marquardt on the six pose parameters with the full distortion model.
//!
//! Coplanar points are not degenerate for PnP with known intrinsics (a floor marked with tape is
//! the usual survey); what is refused, with a message saying why, is fewer than four points,
//! collinear points, and a plane seen edge-on.

use nalgebra::{DMatrix, DVector, Matrix3, Point2, Point3, Rotation3, Vector2, Vector3};

use crate::camera::project_point;
use crate::error::SolveError;
use crate::homography::{find_homography, nearest_rotation, pose_from_homography, smallest_right_singular_vector};
use crate::lm::{LeastSquares, LmOptions, minimize};
use crate::{Distortion, Intrinsics};

/// A world->camera pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// World->camera rotation.
    pub rotation: Rotation3<f64>,
    /// World->camera translation, metres.
    pub translation_m: Vector3<f64>,
}

impl Pose {
    /// From the solvers' six parameters: Rodrigues vector, then translation (metres).
    pub fn from_params(p: &[f64]) -> Pose {
        Pose {
            rotation: Rotation3::from_scaled_axis(Vector3::new(p[0], p[1], p[2])),
            translation_m: Vector3::new(p[3], p[4], p[5]),
        }
    }

    /// The solvers' six parameters: Rodrigues vector, then translation (metres).
    pub fn params(&self) -> [f64; 6] {
        let r = self.rotation.scaled_axis();
        let t = &self.translation_m;
        [r.x, r.y, r.z, t.x, t.y, t.z]
    }

    /// The optical centre in world coordinates.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(-(self.rotation.inverse() * self.translation_m))
    }
}

/// Fewest points PnP accepts.
pub const MIN_POINTS: usize = 4;

/// The shape of a point set, from the singular values of its centred coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// All on (nearly) one line.
    Collinear,
    /// (Nearly) on one plane.
    Planar,
    /// Spread in three dimensions.
    General,
}

/// Classifies a point set; also returns the centroid and the principal axes (columns, the last
/// one the plane's normal for a planar set).
pub fn shape(points: &[Point3<f64>]) -> (Shape, Point3<f64>, Matrix3<f64>) {
    let n = points.len().max(1) as f64;
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p.coords - c;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let s: Vec<f64> = idx.iter().map(|&i| eig.eigenvalues[i].max(0.0).sqrt()).collect();
    let axes = Matrix3::from_columns(&[
        eig.eigenvectors.column(idx[0]).into_owned(),
        eig.eigenvectors.column(idx[1]).into_owned(),
        eig.eigenvectors.column(idx[0]).cross(&eig.eigenvectors.column(idx[1])),
    ]);
    let shape = if s[1] < 1e-3 * s[0] || s[0] < 1e-9 {
        Shape::Collinear
    } else if s[2] < 0.1 * s[1] {
        Shape::Planar
    } else {
        Shape::General
    };
    (shape, Point3::from(c), axes)
}

struct PoseProblem<'a> {
    k: &'a Intrinsics,
    d: &'a Distortion,
    world: &'a [Point3<f64>],
    px: &'a [Point2<f64>],
}

impl LeastSquares for PoseProblem<'_> {
    fn residual_count(&self) -> usize {
        2 * self.world.len()
    }
    fn residuals(&self, p: &DVector<f64>) -> DVector<f64> {
        let Pose { rotation: r, translation_m: t } = Pose::from_params(p.as_slice());
        let mut out = DVector::zeros(self.residual_count());
        for (i, (x, o)) in self.world.iter().zip(self.px).enumerate() {
            let e = project_point(self.k, self.d, &r, &t, x).map(|q| q - o).unwrap_or(Vector2::repeat(1e4));
            out[2 * i] = e.x;
            out[2 * i + 1] = e.y;
        }
        out
    }
}

/// The pose of a camera of known intrinsics from at least four world points and their pixels.
/// `label` names the camera in messages.
pub fn solve_pnp(
    label: &str,
    k: &Intrinsics,
    d: &Distortion,
    world: &[Point3<f64>],
    px: &[Point2<f64>],
) -> Result<Pose, SolveError> {
    if world.len() < MIN_POINTS || world.len() != px.len() {
        return Err(SolveError::TooFew {
            what: format!("surveyed points seen by camera '{label}'"),
            have: world.len().min(px.len()),
            need: MIN_POINTS,
            advice: "survey more points in this camera's view, spread over the area".into(),
        });
    }
    let (shape, centroid, axes) = shape(world);
    let mut norm = Vec::with_capacity(px.len());
    for (i, p) in px.iter().enumerate() {
        let n = d.remove((p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy).ok_or_else(|| {
            SolveError::Inconsistent(format!(
                "camera '{label}': pixel {i} ({:.1}, {:.1}) is outside the calibrated lens model",
                p.x, p.y
            ))
        })?;
        norm.push(Point2::new(n.x, n.y));
    }
    let start = match shape {
        Shape::Collinear => {
            return Err(SolveError::Degenerate(format!(
                "camera '{label}': the surveyed points it sees lie on one line, which leaves the camera free \
                 to turn about it; add points off that line"
            )));
        }
        Shape::Planar => planar_start(world, &norm, centroid, &axes),
        Shape::General if world.len() >= 6 => dlt_start(world, &norm),
        Shape::General => planar_start(world, &norm, centroid, &axes),
    }
    .ok_or_else(|| {
        SolveError::Degenerate(format!("camera '{label}': the points do not determine its pose; add points"))
    })?;
    let p0 = DVector::from_row_slice(&start.params());
    let prob = PoseProblem { k, d, world, px };
    let res = minimize(&prob, p0, &LmOptions::default());
    let Pose { rotation, translation_m } = Pose::from_params(res.params.as_slice());
    let pose = Pose { rotation, translation_m };
    if world.iter().any(|x| (rotation * x.coords + translation_m).z <= 0.0) {
        return Err(SolveError::Degenerate(format!(
            "camera '{label}': no pose puts all its points in front of it; check the pixel columns of this \
             camera and that each row's point is the one surveyed"
        )));
    }
    if shape == Shape::Planar {
        // A plane seen edge-on fixes neither distance nor tilt.
        let normal = rotation * axes.column(2).into_owned();
        let view = (rotation * centroid.coords + translation_m).normalize();
        if normal.dot(&view).abs() < (5f64).to_radians().sin() {
            return Err(SolveError::Degenerate(format!(
                "camera '{label}': its surveyed points are all on one plane that it sees edge-on; add points \
                 off that plane (for example on a wall or a stand)"
            )));
        }
    }
    Ok(pose)
}

/// Start from the homography of the points' plane to the normalised image.
fn planar_start(world: &[Point3<f64>], norm: &[Point2<f64>], c: Point3<f64>, axes: &Matrix3<f64>) -> Option<Pose> {
    let b = axes;
    let plane: Vec<Point2<f64>> = world
        .iter()
        .map(|p| {
            let q = b.transpose() * (p - c);
            Point2::new(q.x, q.y)
        })
        .collect();
    let h = find_homography(&plane, norm)?;
    let (rp, tp) = pose_from_homography(&Matrix3::identity(), &h)?;
    // X_cam = Rp B^T (X - c) + tp.
    let r = rp.matrix() * b.transpose();
    let rotation = nearest_rotation(&r);
    Some(Pose { rotation, translation_m: tp - rotation * c.coords })
}

/// Start from the DLT of the 3x4 matrix [R|t] on normalised coordinates.
fn dlt_start(world: &[Point3<f64>], norm: &[Point2<f64>]) -> Option<Pose> {
    let n = world.len();
    let c = world.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n as f64;
    let s = world.iter().map(|p| (p.coords - c).norm()).sum::<f64>() / n as f64;
    let s = if s > 1e-12 { s } else { 1.0 };
    let mut a = DMatrix::zeros(2 * n.max(6), 12);
    for (i, (p, q)) in world.iter().zip(norm).enumerate() {
        let x = (p.coords - c) / s;
        let row0 = [x.x, x.y, x.z, 1.0, 0.0, 0.0, 0.0, 0.0, -q.x * x.x, -q.x * x.y, -q.x * x.z, -q.x];
        let row1 = [0.0, 0.0, 0.0, 0.0, x.x, x.y, x.z, 1.0, -q.y * x.x, -q.y * x.y, -q.y * x.z, -q.y];
        for k in 0..12 {
            a[(2 * i, k)] = row0[k];
            a[(2 * i + 1, k)] = row1[k];
        }
    }
    let v = smallest_right_singular_vector(&a)?;
    let m = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
    let tn = Vector3::new(v[3], v[7], v[11]);
    let svd = m.svd(false, false);
    let mut scale = svd.singular_values.mean();
    if scale < 1e-15 {
        return None;
    }
    // Sign: the points must be in front (positive depth at the centroid, which maps to tn).
    if tn.z < 0.0 {
        scale = -scale;
    }
    let r = m / scale;
    let rotation = nearest_rotation(&r);
    // Undo the conditioning: x ~ M (X - c) / s + tn, so R = M / scale and t = s tn / scale - R c.
    let t = tn / scale * s - rotation * c;
    let t = if rotation.matrix().determinant() > 0.0 { t } else { return None };
    Some(Pose { rotation, translation_m: t })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> (Intrinsics, Distortion, Pose) {
        let k = Intrinsics { fx: 1600.0, fy: 1600.0, cx: 540.0, cy: 960.0 };
        let d = Distortion { k1: -0.05, k2: 0.02, ..Default::default() };
        let rotation = Rotation3::from_scaled_axis(Vector3::new(1.9, 0.5, -0.3));
        let centre = Vector3::new(-1.0, -3.5, 1.6);
        (k, d, Pose { rotation, translation_m: -(rotation * centre) })
    }

    fn project(k: &Intrinsics, d: &Distortion, p: &Pose, w: &[Point3<f64>]) -> Vec<Point2<f64>> {
        w.iter().map(|x| project_point(k, d, &p.rotation, &p.translation_m, x).unwrap()).collect()
    }

    #[test]
    fn recovers_pose_from_planar_and_general_points() {
        let (k, d, truth) = camera();
        let planar: Vec<Point3<f64>> = [(-1.0, 0.5), (0.0, 0.5), (1.0, 0.4), (-1.0, -0.5), (0.2, -0.4), (1.0, -0.6)]
            .iter()
            .map(|&(x, y)| Point3::new(x, y, 0.0))
            .collect();
        let mut general = planar.clone();
        general.extend([Point3::new(0.0, 0.0, 1.0), Point3::new(0.5, 0.2, 0.6)]);
        for w in [&planar, &general] {
            let px = project(&k, &d, &truth, w);
            let p = solve_pnp("c", &k, &d, w, &px).unwrap();
            assert!((p.rotation.matrix() - truth.rotation.matrix()).norm() < 1e-6);
            assert!((p.centre() - truth.centre()).norm() < 1e-6, "{} vs {}", p.centre(), truth.centre());
        }
    }

    #[test]
    fn degenerate_points_are_refused_with_reason() {
        let (k, d, truth) = camera();
        let line: Vec<Point3<f64>> = (0..6).map(|i| Point3::new(i as f64 * 0.3, 0.0, 0.0)).collect();
        let px = project(&k, &d, &truth, &line);
        let e = solve_pnp("c", &k, &d, &line, &px).unwrap_err();
        assert!(e.to_string().contains("one line"), "{e}");
        let e = solve_pnp("c", &k, &d, &line[..3], &px[..3]).unwrap_err();
        assert!(matches!(e, SolveError::TooFew { have: 3, need: 4, .. }), "{e}");
        // Floor points seen by a camera standing in the floor's plane, looking along it.
        let rotation =
            Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0));
        let edge_on = Pose { rotation, translation_m: -(rotation * Vector3::new(0.0, -4.0, 0.0)) };
        let floor: Vec<Point3<f64>> = [(-1.0, 0.5), (0.0, 0.8), (1.0, 0.4), (-1.0, -0.5), (0.2, -0.4), (1.0, -0.6)]
            .iter()
            .map(|&(x, y)| Point3::new(x, y, 0.0))
            .collect();
        let px = project(&k, &d, &edge_on, &floor);
        let e = solve_pnp("c", &k, &d, &floor, &px).unwrap_err();
        assert!(matches!(e, SolveError::Degenerate(_)), "{e}");
    }
}
