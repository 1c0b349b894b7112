//! Intrinsic calibration from views of a planar board: homography per view, Zhang's closed form
//! for K, a pose per view from its homography, then Levenberg–Marquardt over K, the five
//! Brown–Conrady coefficients and every view's pose together (what OpenCV's `calibrateCamera`
//! does with its default flags), minimising the pixel reprojection error.

use nalgebra::{DVector, Point2, Point3, Rotation3, Vector3};

use crate::camera::project_point;
use crate::error::SolveError;
use crate::homography::{find_homography, pose_from_homography};
use crate::lm::{LeastSquares, LmOptions, minimize};
use crate::zhang::{principal_point_at_centre, zhang};
use crate::{Distortion, Intrinsics};

/// Views needed: Zhang's method needs three homographies for a unique K (two with the zero-skew
/// constraint, but then the five distortion terms are barely constrained).
pub const MIN_VIEWS: usize = 3;

/// One view's pose of the board and how well the model fits it.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewFit {
    /// Board->camera rotation (Rodrigues).
    pub rodrigues: Vector3<f64>,
    /// Board->camera translation, metres.
    pub translation_m: Vector3<f64>,
    /// RMS reprojection error of this view's corners, px.
    pub rms_px: f64,
    /// Reprojected corners, px, in the detection order.
    pub reprojected: Vec<Point2<f64>>,
}

/// The result of an intrinsic calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct IntrinsicCalibration {
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Distortion.
    pub distortion: Distortion,
    /// RMS reprojection error over all corners, px: `sqrt(sum |e|^2 / corners)`, as OpenCV reports.
    pub rms_px: f64,
    /// Per view, in input order.
    pub views: Vec<ViewFit>,
}

struct Problem<'a> {
    object: &'a [Point3<f64>],
    views: &'a [Vec<Point2<f64>>],
}

const N_INTR: usize = 9;

fn unpack(p: &DVector<f64>) -> (Intrinsics, Distortion) {
    (
        Intrinsics { fx: p[0], fy: p[1], cx: p[2], cy: p[3] },
        Distortion { k1: p[4], k2: p[5], p1: p[6], p2: p[7], k3: p[8] },
    )
}

fn view_pose(p: &DVector<f64>, v: usize) -> (Rotation3<f64>, Vector3<f64>) {
    let o = N_INTR + 6 * v;
    (Rotation3::from_scaled_axis(Vector3::new(p[o], p[o + 1], p[o + 2])), Vector3::new(p[o + 3], p[o + 4], p[o + 5]))
}

/// A residual for a point the model puts behind the camera: large, so LM backs off.
const BEHIND_PX: f64 = 1e4;

impl LeastSquares for Problem<'_> {
    fn residual_count(&self) -> usize {
        2 * self.object.len() * self.views.len()
    }

    fn residuals(&self, p: &DVector<f64>) -> DVector<f64> {
        let (k, d) = unpack(p);
        let mut r = DVector::zeros(self.residual_count());
        let mut i = 0;
        for (v, obs) in self.views.iter().enumerate() {
            let (rot, t) = view_pose(p, v);
            for (x, o) in self.object.iter().zip(obs) {
                let e =
                    project_point(&k, &d, &rot, &t, x).map(|q| q - o).unwrap_or(nalgebra::Vector2::repeat(BEHIND_PX));
                r[i] = e.x;
                r[i + 1] = e.y;
                i += 2;
            }
        }
        r
    }

    /// Block-sparse central differences: a view's pose moves only that view's residuals, so each
    /// pose column costs one view's projections rather than all of them.
    fn jacobian(&self, p: &DVector<f64>) -> nalgebra::DMatrix<f64> {
        let n_pts = self.object.len();
        let mut j = nalgebra::DMatrix::zeros(self.residual_count(), p.len());
        let mut q = p.clone();
        for c in 0..N_INTR {
            let h = 1e-6 * p[c].abs().max(1e-3);
            q[c] = p[c] + h;
            let rp = self.residuals(&q);
            q[c] = p[c] - h;
            let rm = self.residuals(&q);
            q[c] = p[c];
            j.set_column(c, &((rp - rm) / (2.0 * h)));
        }
        let (k, d) = unpack(p);
        for (v, obs) in self.views.iter().enumerate() {
            let o = N_INTR + 6 * v;
            for c in o..o + 6 {
                let h = 1e-7 * p[c].abs().max(1e-3);
                let mut eval = |val: f64| {
                    q[c] = val;
                    let (rot, t) = view_pose(&q, v);
                    let out: Vec<nalgebra::Vector2<f64>> = self
                        .object
                        .iter()
                        .zip(obs)
                        .map(|(x, ob)| {
                            project_point(&k, &d, &rot, &t, x)
                                .map(|pp| pp - ob)
                                .unwrap_or(nalgebra::Vector2::repeat(BEHIND_PX))
                        })
                        .collect();
                    q[c] = p[c];
                    out
                };
                let plus = eval(p[c] + h);
                let minus = eval(p[c] - h);
                for k2 in 0..n_pts {
                    let dv = (plus[k2] - minus[k2]) / (2.0 * h);
                    let row = 2 * (v * n_pts + k2);
                    j[(row, c)] = dv.x;
                    j[(row + 1, c)] = dv.y;
                }
            }
        }
        j
    }
}

/// Calibrates a camera from board views: `object` are the board's corners (z = 0), `views` the
/// detected corners of each view in the same order, `size_px` the image size.
pub fn calibrate(
    object: &[Point3<f64>],
    views: &[Vec<Point2<f64>>],
    size_px: (u32, u32),
) -> Result<IntrinsicCalibration, SolveError> {
    if views.len() < MIN_VIEWS {
        return Err(SolveError::TooFew {
            what: "board views".into(),
            have: views.len(),
            need: MIN_VIEWS,
            advice: "take more photos of the board, tilted in different directions and covering the image".into(),
        });
    }
    if object.iter().any(|p| p.z != 0.0) {
        return Err(SolveError::Inconsistent("board points must lie in the plane z = 0".into()));
    }
    let plane: Vec<Point2<f64>> = object.iter().map(|p| Point2::new(p.x, p.y)).collect();
    let mut hs = Vec::with_capacity(views.len());
    for (i, v) in views.iter().enumerate() {
        if v.len() != object.len() {
            return Err(SolveError::Inconsistent(format!(
                "view {i} has {} corners, the board {}",
                v.len(),
                object.len()
            )));
        }
        hs.push(find_homography(&plane, v).ok_or_else(|| {
            SolveError::Degenerate(format!("view {i}: the corners do not determine a plane's image (collinear?)"))
        })?);
    }
    let k0 = zhang(&hs, size_px).or_else(|| principal_point_at_centre(&hs, size_px)).ok_or_else(|| {
        SolveError::Degenerate(
            "the board views do not determine the focal length: tilt the board (about 20-45 degrees) in \
             different directions between photos, not only move it"
                .into(),
        )
    })?;
    let km = nalgebra::Matrix3::new(k0.fx, 0.0, k0.cx, 0.0, k0.fy, k0.cy, 0.0, 0.0, 1.0);
    let mut p0 = vec![k0.fx, k0.fy, k0.cx, k0.cy, 0.0, 0.0, 0.0, 0.0, 0.0];
    for h in &hs {
        let (r, t) = pose_from_homography(&km, h)
            .ok_or_else(|| SolveError::Degenerate("a board view's pose could not be recovered".into()))?;
        let rv = r.scaled_axis();
        p0.extend_from_slice(&[rv.x, rv.y, rv.z, t.x, t.y, t.z]);
    }
    let problem = Problem { object, views };
    let opts = LmOptions { max_iterations: 300, ..LmOptions::default() };
    let res = minimize(&problem, DVector::from_vec(p0), &opts);
    let (intrinsics, distortion) = unpack(&res.params);
    let n_corners = (object.len() * views.len()) as f64;
    let rms_px = (res.cost / n_corners).sqrt();
    if !(intrinsics.fx > 0.0 && intrinsics.fy > 0.0 && rms_px.is_finite()) {
        return Err(SolveError::Degenerate(
            "the refinement diverged: check that every image shows the same board".into(),
        ));
    }
    let views = views
        .iter()
        .enumerate()
        .map(|(v, obs)| {
            let (rot, t) = view_pose(&res.params, v);
            let reprojected: Vec<Point2<f64>> = object
                .iter()
                .map(|x| {
                    project_point(&intrinsics, &distortion, &rot, &t, x).unwrap_or(Point2::new(f64::NAN, f64::NAN))
                })
                .collect();
            let se: f64 = reprojected.iter().zip(obs).map(|(a, b)| (a - b).norm_squared()).sum();
            ViewFit {
                rodrigues: rot.scaled_axis(),
                translation_m: t,
                rms_px: (se / obs.len() as f64).sqrt(),
                reprojected,
            }
        })
        .collect();
    Ok(IntrinsicCalibration { intrinsics, distortion, rms_px, views })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Synthetic views through a known camera with distortion: calibration must recover it.
    #[test]
    fn recovers_a_distorted_camera() {
        let k = Intrinsics { fx: 1670.0, fy: 1668.0, cx: 560.0, cy: 935.0 };
        let d = Distortion { k1: 0.05, k2: -0.2, p1: 0.001, p2: -0.0005, k3: 0.1 };
        let object: Vec<Point3<f64>> =
            (0..28).map(|i| Point3::new((i % 4) as f64 * 0.06, (i / 4) as f64 * 0.06, 0.0)).collect();
        let poses = [
            (Vector3::new(0.4, 0.1, 0.0), Vector3::new(-0.1, -0.2, 1.2)),
            (Vector3::new(-0.3, 0.35, 0.2), Vector3::new(-0.05, -0.15, 1.0)),
            (Vector3::new(0.1, -0.45, -0.1), Vector3::new(-0.1, -0.1, 1.4)),
            (Vector3::new(-0.2, -0.2, 0.5), Vector3::new(0.0, -0.2, 1.1)),
            (Vector3::new(0.5, 0.3, 1.4), Vector3::new(0.1, -0.3, 1.3)),
        ];
        let views: Vec<Vec<Point2<f64>>> = poses
            .iter()
            .map(|(r, t)| {
                let r = Rotation3::from_scaled_axis(*r);
                object.iter().map(|x| project_point(&k, &d, &r, t, x).unwrap()).collect()
            })
            .collect();
        let c = calibrate(&object, &views, (1088, 1920)).unwrap();
        assert!(c.rms_px < 1e-4, "{}", c.rms_px);
        assert!((c.intrinsics.fx - k.fx).abs() < 0.1 && (c.intrinsics.cy - k.cy).abs() < 0.1, "{:?}", c.intrinsics);
        let err = calibrate(&object, &views[..2], (1088, 1920)).unwrap_err();
        assert!(matches!(err, SolveError::TooFew { have: 2, need: 3, .. }), "{err}");
    }
}
