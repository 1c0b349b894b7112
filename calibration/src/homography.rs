//! Plane-to-image homographies by the normalised DLT (Hartley's conditioning), and their
//! decomposition into a camera pose when the intrinsics are known.

use nalgebra::{DMatrix, Matrix3, Point2, Rotation3, Vector3};

/// Hartley's conditioning: a similarity that moves the points' centroid to the origin and their
/// mean distance from it to sqrt(2).
fn conditioning(pts: &[Point2<f64>]) -> Matrix3<f64> {
    let n = pts.len() as f64;
    let c = pts.iter().fold(nalgebra::Vector2::zeros(), |a, p| a + p.coords) / n;
    let d = pts.iter().map(|p| (p.coords - c).norm()).sum::<f64>() / n;
    let s = if d > 1e-12 { std::f64::consts::SQRT_2 / d } else { 1.0 };
    Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
}

/// The homography `H` with `image ~ H * [plane.x, plane.y, 1]`, from at least four
/// correspondences; `None` when they are degenerate (three or more collinear in too few points).
pub fn find_homography(plane: &[Point2<f64>], image: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    if plane.len() < 4 || plane.len() != image.len() {
        return None;
    }
    let tp = conditioning(plane);
    let ti = conditioning(image);
    let mut a = DMatrix::zeros(2 * plane.len().max(5), 9);
    for (k, (p, q)) in plane.iter().zip(image).enumerate() {
        let p = tp * Vector3::new(p.x, p.y, 1.0);
        let q = ti * Vector3::new(q.x, q.y, 1.0);
        let (x, y, u, v) = (p.x, p.y, q.x, q.y);
        let r0 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r1 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for c in 0..9 {
            a[(2 * k, c)] = r0[c];
            a[(2 * k + 1, c)] = r1[c];
        }
    }
    let h = smallest_right_singular_vector(&a)?;
    let hn = Matrix3::from_row_slice(h.as_slice());
    let h = ti.try_inverse()? * hn * tp;
    let s = h[(2, 2)];
    if s.abs() < 1e-15 || !h.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(h / s)
}

/// The right singular vector of the smallest singular value (the null space of `a` in the least
/// squares sense). Padded rows of zeros are fine; nalgebra's SVD wants rows >= columns.
pub(crate) fn smallest_right_singular_vector(a: &DMatrix<f64>) -> Option<nalgebra::DVector<f64>> {
    let ata = a.transpose() * a;
    let eig = ata.symmetric_eigen();
    let (k, _) = eig.eigenvalues.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1))?;
    Some(eig.eigenvectors.column(k).into_owned())
}

/// The pose (rotation, translation) of a plane `z = 0` seen through homography `h` by a camera of
/// matrix `k`, the rotation orthonormalised; the plane is put in front of the camera.
pub fn pose_from_homography(k: &Matrix3<f64>, h: &Matrix3<f64>) -> Option<(Rotation3<f64>, Vector3<f64>)> {
    let m = k.try_inverse()? * h;
    let (h1, h2, h3) = (m.column(0).into_owned(), m.column(1).into_owned(), m.column(2).into_owned());
    let mut lambda = 2.0 / (h1.norm() + h2.norm());
    if h3.z * lambda < 0.0 {
        lambda = -lambda;
    }
    let r1 = h1 * lambda;
    let r2 = h2 * lambda;
    let t = h3 * lambda;
    let r3 = r1.cross(&r2);
    let r = Matrix3::from_columns(&[r1, r2, r3]);
    Some((nearest_rotation(&r), t))
}

/// The rotation nearest (Frobenius) to a 3x3 matrix.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Rotation3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Rotation3::from_matrix_unchecked(u * d * vt)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_homography_and_pose() {
        let k = Matrix3::new(800.0, 0.0, 320.0, 0.0, 790.0, 240.0, 0.0, 0.0, 1.0);
        let r = Rotation3::from_scaled_axis(Vector3::new(0.3, -0.2, 0.1));
        let t = Vector3::new(-0.1, 0.05, 1.5);
        let plane: Vec<Point2<f64>> =
            (0..20).map(|i| Point2::new((i % 5) as f64 * 0.05, (i / 5) as f64 * 0.05)).collect();
        let image: Vec<Point2<f64>> = plane
            .iter()
            .map(|p| {
                let c = k * (r * Vector3::new(p.x, p.y, 0.0) + t);
                Point2::new(c.x / c.z, c.y / c.z)
            })
            .collect();
        let h = find_homography(&plane, &image).unwrap();
        let (r2, t2) = pose_from_homography(&k, &h).unwrap();
        assert!((r2.matrix() - r.matrix()).norm() < 1e-9);
        assert!((t2 - t).norm() < 1e-9);
    }
}
