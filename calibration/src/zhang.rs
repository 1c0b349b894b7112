//! Closed-form intrinsics from plane homographies (Zhang 2000), no skew, no distortion: the start
//! that Levenberg–Marquardt refines.
//!
//! Each view of a plane gives two linear constraints on the image of the absolute conic
//! `B = K^-T K^-1`; with three or more views (two with the zero-skew constraint) `B`, and so `K`,
//! follows. Pixel coordinates are conditioned first (centred on the image, scaled to ~1), which is
//! what keeps the 6x6 system well posed at 1000+ px focal lengths. When Zhang's solution is not
//! physical (too few or too similar views), [`principal_point_at_centre`] is used instead: the
//! principal point at the image centre and only the two focal lengths solved, as OpenCV does.

use nalgebra::{DMatrix, Matrix3, Vector2};

use crate::Intrinsics;
use crate::homography::smallest_right_singular_vector;

fn v_ij(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let (a, b) = (h.column(i), h.column(j));
    [
        a[0] * b[0],
        a[0] * b[1] + a[1] * b[0],
        a[1] * b[1],
        a[2] * b[0] + a[0] * b[2],
        a[2] * b[1] + a[1] * b[2],
        a[2] * b[2],
    ]
}

fn condition(size_px: (u32, u32)) -> Matrix3<f64> {
    let s = size_px.0.max(size_px.1) as f64;
    let (cx, cy) = (size_px.0 as f64 / 2.0, size_px.1 as f64 / 2.0);
    Matrix3::new(1.0 / s, 0.0, -cx / s, 0.0, 1.0 / s, -cy / s, 0.0, 0.0, 1.0)
}

/// Zhang's closed form with zero skew; `None` when the views do not determine a physical camera.
pub fn zhang(homographies: &[Matrix3<f64>], size_px: (u32, u32)) -> Option<Intrinsics> {
    if homographies.len() < 2 {
        return None;
    }
    let t = condition(size_px);
    let mut a = DMatrix::zeros(2 * homographies.len() + 1, 6);
    for (k, h) in homographies.iter().enumerate() {
        let h = t * h;
        let h = h / h.norm();
        let v12 = v_ij(&h, 0, 1);
        let v11 = v_ij(&h, 0, 0);
        let v22 = v_ij(&h, 1, 1);
        for c in 0..6 {
            a[(2 * k, c)] = v12[c];
            a[(2 * k + 1, c)] = v11[c] - v22[c];
        }
    }
    // Zero skew: B12 = 0, weighted like a view's equation.
    a[(2 * homographies.len(), 1)] = 1.0;
    let b = smallest_right_singular_vector(&a)?;
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    let den = b11 * b22 - b12 * b12;
    if den.abs() < 1e-300 || b11.abs() < 1e-300 {
        return None;
    }
    let v0 = (b12 * b13 - b11 * b23) / den;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    let fx2 = lambda / b11;
    let fy2 = lambda * b11 / den;
    if !(fx2 > 0.0 && fy2 > 0.0) {
        return None;
    }
    let (fx, fy) = (fx2.sqrt(), fy2.sqrt());
    let gamma = -b12 * fx * fx * fy / lambda;
    let u0 = gamma * v0 / fy - b13 * fx * fx / lambda;
    // Back from conditioned to pixel coordinates: K = T^-1 K'.
    let kp = Matrix3::new(fx, 0.0, u0, 0.0, fy, v0, 0.0, 0.0, 1.0);
    let k = t.try_inverse()? * kp;
    let i = Intrinsics { fx: k[(0, 0)], fy: k[(1, 1)], cx: k[(0, 2)], cy: k[(1, 2)] };
    physical(&i, size_px).then_some(i)
}

/// Whether intrinsics are plausible for an image of this size: positive focal lengths of similar
/// size (square-ish pixels) and the principal point inside the image.
fn physical(i: &Intrinsics, size_px: (u32, u32)) -> bool {
    let ratio = i.fx / i.fy;
    i.fx > 0.0
        && i.fy > 0.0
        && (0.7..1.4).contains(&ratio)
        && i.cx > 0.0
        && i.cy > 0.0
        && i.cx < size_px.0 as f64
        && i.cy < size_px.1 as f64
}

/// The two focal lengths with the principal point fixed at the image centre (OpenCV's start):
/// each view gives two equations linear in `1/fx^2` and `1/fy^2`.
pub fn principal_point_at_centre(homographies: &[Matrix3<f64>], size_px: (u32, u32)) -> Option<Intrinsics> {
    let (cx, cy) = ((size_px.0 as f64 - 1.0) / 2.0, (size_px.1 as f64 - 1.0) / 2.0);
    let tc = Matrix3::new(1.0, 0.0, -cx, 0.0, 1.0, -cy, 0.0, 0.0, 1.0);
    let n = homographies.len();
    let mut a = DMatrix::zeros(2 * n, 2);
    let mut b = nalgebra::DVector::zeros(2 * n);
    for (k, h) in homographies.iter().enumerate() {
        let h = tc * h;
        let h = h / h.norm();
        let (h1, h2) = (h.column(0), h.column(1));
        a[(2 * k, 0)] = h1[0] * h2[0];
        a[(2 * k, 1)] = h1[1] * h2[1];
        b[2 * k] = -h1[2] * h2[2];
        a[(2 * k + 1, 0)] = h1[0] * h1[0] - h2[0] * h2[0];
        a[(2 * k + 1, 1)] = h1[1] * h1[1] - h2[1] * h2[1];
        b[2 * k + 1] = -(h1[2] * h1[2] - h2[2] * h2[2]);
    }
    let x = (a.transpose() * &a).try_inverse()? * a.transpose() * b;
    let f = Vector2::new(x[0], x[1]);
    if !(f.x > 0.0 && f.y > 0.0) {
        return None;
    }
    let i = Intrinsics { fx: 1.0 / f.x.sqrt(), fy: 1.0 / f.y.sqrt(), cx, cy };
    physical(&i, size_px).then_some(i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::homography::find_homography;
    use nalgebra::{Point2, Rotation3, Vector3};

    #[test]
    fn recovers_intrinsics_from_exact_views() {
        let k = Matrix3::new(1670.0, 0.0, 560.0, 0.0, 1668.0, 935.0, 0.0, 0.0, 1.0);
        let plane: Vec<Point2<f64>> =
            (0..28).map(|i| Point2::new((i % 4) as f64 * 0.06, (i / 4) as f64 * 0.06)).collect();
        let views = [
            (Vector3::new(0.4, 0.1, 0.0), Vector3::new(-0.1, -0.2, 1.2)),
            (Vector3::new(-0.3, 0.35, 0.2), Vector3::new(-0.05, -0.15, 1.0)),
            (Vector3::new(0.1, -0.45, -0.1), Vector3::new(-0.1, -0.1, 1.4)),
            (Vector3::new(-0.2, -0.2, 0.5), Vector3::new(0.0, -0.2, 1.1)),
        ];
        let hs: Vec<Matrix3<f64>> = views
            .iter()
            .map(|(r, t)| {
                let r = Rotation3::from_scaled_axis(*r);
                let img: Vec<Point2<f64>> = plane
                    .iter()
                    .map(|p| {
                        let c = k * (r * Vector3::new(p.x, p.y, 0.0) + t);
                        Point2::new(c.x / c.z, c.y / c.z)
                    })
                    .collect();
                find_homography(&plane, &img).unwrap()
            })
            .collect();
        let i = zhang(&hs, (1088, 1920)).unwrap();
        assert!((i.fx - 1670.0).abs() < 0.5 && (i.fy - 1668.0).abs() < 0.5, "{i:?}");
        assert!((i.cx - 560.0).abs() < 0.5 && (i.cy - 935.0).abs() < 0.5, "{i:?}");
        let c = principal_point_at_centre(&hs, (1088, 1920)).unwrap();
        assert!((c.fx / 1670.0 - 1.0).abs() < 0.05, "{c:?}");
    }
}
