//! One calibrated camera: pinhole intrinsics, Brown–Conrady distortion (k1, k2, p1, p2, k3) and the
//! world->camera pose, all in OpenCV's conventions (x right, y down, z forward; `X_cam = R X_world + t`).
//!
//! Projection comes with its Jacobian with respect to the world point, because the fusion engine and
//! the solvers linearise around it. Undistortion inverts the distortion by Newton's method.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Point2, Point3, Rotation3, Vector2, Vector3};

/// Pinhole intrinsics in pixels (no skew, as OpenCV's default calibration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
}

/// Brown–Conrady distortion in OpenCV's order `[k1, k2, p1, p2, k3]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial r^2 coefficient.
    pub k1: f64,
    /// Radial r^4 coefficient.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Radial r^6 coefficient.
    pub k3: f64,
}

impl Distortion {
    /// From OpenCV's array order; a shorter slice leaves the rest zero (Pose2Sim stores four).
    pub fn from_slice(d: &[f64]) -> Self {
        let g = |i: usize| d.get(i).copied().unwrap_or(0.0);
        Distortion { k1: g(0), k2: g(1), p1: g(2), p2: g(3), k3: g(4) }
    }

    /// OpenCV's array order.
    pub fn to_array(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Distorts normalised coordinates and returns the 2x2 Jacobian d(distorted)/d(undistorted).
    pub fn apply(&self, x: f64, y: f64) -> (Vector2<f64>, Matrix2<f64>) {
        let Distortion { k1, k2, p1, p2, k3 } = *self;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // d(radial)/d(r2)
        let dr = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let j = Matrix2::new(
            radial + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x,
            2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y,
            2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y,
            radial + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x,
        );
        (Vector2::new(xd, yd), j)
    }

    /// Inverts [`Distortion::apply`] by Newton's method, starting from the distorted point.
    /// Returns `None` when it does not converge (a point far outside the calibrated field of view).
    pub fn remove(&self, xd: f64, yd: f64) -> Option<Vector2<f64>> {
        let target = Vector2::new(xd, yd);
        let mut p = target;
        for _ in 0..20 {
            let (f, j) = self.apply(p.x, p.y);
            let r = f - target;
            if r.norm_squared() < 1e-24 {
                return Some(p);
            }
            let step = j.try_inverse()? * r;
            p -= step;
            if !p.x.is_finite() || !p.y.is_finite() {
                return None;
            }
        }
        let (f, _) = self.apply(p.x, p.y);
        ((f - target).norm() < 1e-9).then_some(p)
    }
}

/// A world point projected into a camera: pixel position and d(pixel)/d(world point).
#[derive(Debug, Clone, Copy)]
pub struct Projection {
    /// Pixel position (distorted, as a detector would report it).
    pub px: Point2<f64>,
    /// Jacobian of the pixel position with respect to the world point, px per metre.
    pub jacobian: Matrix2x3<f64>,
    /// Depth of the point in the camera frame, metres.
    pub depth_m: f64,
}

/// One calibrated camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Name, unique within a rig (for example `cam01`).
    pub name: String,
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Lens distortion.
    pub distortion: Distortion,
    rotation: Rotation3<f64>,
    /// World->camera translation, metres.
    pub translation_m: Vector3<f64>,
}

/// Points closer than this in front of the camera are treated as behind it.
const MIN_DEPTH_M: f64 = 1e-3;

impl Camera {
    /// A camera from its parts; the rotation is given as a Rodrigues vector (world->camera).
    pub fn new(
        name: impl Into<String>,
        size_px: (u32, u32),
        intrinsics: Intrinsics,
        distortion: Distortion,
        rodrigues: Vector3<f64>,
        translation_m: Vector3<f64>,
    ) -> Self {
        Camera {
            name: name.into(),
            width_px: size_px.0,
            height_px: size_px.1,
            intrinsics,
            distortion,
            rotation: Rotation3::from_scaled_axis(rodrigues),
            translation_m,
        }
    }

    /// World->camera rotation.
    pub fn rotation(&self) -> &Rotation3<f64> {
        &self.rotation
    }

    /// World->camera rotation as a Rodrigues vector (axis times angle, radians).
    pub fn rodrigues(&self) -> Vector3<f64> {
        self.rotation.scaled_axis()
    }

    /// Replaces the world->camera rotation.
    pub fn set_rotation(&mut self, rotation: Rotation3<f64>) {
        self.rotation = rotation;
    }

    /// The camera matrix K.
    pub fn k_matrix(&self) -> Matrix3<f64> {
        let i = &self.intrinsics;
        Matrix3::new(i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0)
    }

    /// The optical centre in world coordinates, metres.
    pub fn centre_world(&self) -> Point3<f64> {
        Point3::from(-(self.rotation.inverse() * self.translation_m))
    }

    /// A world point in camera coordinates.
    pub fn to_camera(&self, world: &Point3<f64>) -> Vector3<f64> {
        self.rotation * world.coords + self.translation_m
    }

    /// Projects a world point to distorted pixels; `None` behind (or at) the camera.
    pub fn project(&self, world: &Point3<f64>) -> Option<Point2<f64>> {
        let c = self.to_camera(world);
        if c.z < MIN_DEPTH_M {
            return None;
        }
        let (d, _) = self.distortion.apply(c.x / c.z, c.y / c.z);
        let i = &self.intrinsics;
        Some(Point2::new(i.fx * d.x + i.cx, i.fy * d.y + i.cy))
    }

    /// Projects a world point and returns the Jacobian with respect to it; `None` behind the camera.
    pub fn project_with_jacobian(&self, world: &Point3<f64>) -> Option<Projection> {
        let c = self.to_camera(world);
        if c.z < MIN_DEPTH_M {
            return None;
        }
        let iz = 1.0 / c.z;
        let (x, y) = (c.x * iz, c.y * iz);
        let (d, jd) = self.distortion.apply(x, y);
        let i = &self.intrinsics;
        let jn = Matrix2x3::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
        let jf = Matrix2::new(i.fx, 0.0, 0.0, i.fy);
        let jacobian = jf * jd * jn * self.rotation.matrix();
        Some(Projection { px: Point2::new(i.fx * d.x + i.cx, i.fy * d.y + i.cy), jacobian, depth_m: c.z })
    }

    /// Removes the lens distortion from a pixel: normalised image coordinates (x/z, y/z).
    pub fn undistort_normalised(&self, px: &Point2<f64>) -> Option<Vector2<f64>> {
        let i = &self.intrinsics;
        self.distortion.remove((px.x - i.cx) / i.fx, (px.y - i.cy) / i.fy)
    }

    /// Removes the lens distortion from a pixel: the ideal pinhole pixel (OpenCV's `undistortPoints`
    /// with `P = K`).
    pub fn undistort_px(&self, px: &Point2<f64>) -> Option<Point2<f64>> {
        let n = self.undistort_normalised(px)?;
        let i = &self.intrinsics;
        Some(Point2::new(i.fx * n.x + i.cx, i.fy * n.y + i.cy))
    }

    /// The viewing ray of a pixel in world coordinates: (origin, unit direction).
    pub fn unproject(&self, px: &Point2<f64>) -> Option<(Point3<f64>, Vector3<f64>)> {
        let n = self.undistort_normalised(px)?;
        let dir = self.rotation.inverse() * Vector3::new(n.x, n.y, 1.0).normalize();
        Some((self.centre_world(), dir))
    }

    /// The 3x4 pinhole projection matrix `K [R|t]` (no distortion), for linear triangulation on
    /// undistorted pixels.
    pub fn projection_matrix(&self) -> nalgebra::Matrix3x4<f64> {
        let mut rt = nalgebra::Matrix3x4::zeros();
        rt.fixed_view_mut::<3, 3>(0, 0).copy_from(self.rotation.matrix());
        rt.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation_m);
        self.k_matrix() * rt
    }

    /// Whether a pixel lies inside the image.
    pub fn in_image(&self, px: &Point2<f64>) -> bool {
        px.x >= 0.0 && px.y >= 0.0 && px.x < self.width_px as f64 && px.y < self.height_px as f64
    }
}

/// Projects a world point through explicit parameters (the solvers' inner loop,
/// which must not build a [`Camera`] per evaluation). Same model as [`Camera::project`]; `None`
/// behind the camera.
pub fn project_point(
    intrinsics: &Intrinsics,
    distortion: &Distortion,
    rotation: &Rotation3<f64>,
    translation_m: &Vector3<f64>,
    world: &Point3<f64>,
) -> Option<Point2<f64>> {
    let c = rotation * world.coords + translation_m;
    if c.z < MIN_DEPTH_M {
        return None;
    }
    let (d, _) = distortion.apply(c.x / c.z, c.y / c.z);
    let i = intrinsics;
    Some(Point2::new(i.fx * d.x + i.cx, i.fy * d.y + i.cy))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::new(
            "c",
            (1920, 1080),
            Intrinsics { fx: 1400.0, fy: 1390.0, cx: 950.0, cy: 560.0 },
            Distortion { k1: -0.28, k2: 0.17, p1: -2e-4, p2: 2e-5, k3: -0.037 },
            Vector3::new(0.1, -0.4, 0.05),
            Vector3::new(0.2, -0.1, 3.0),
        )
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let c = cam();
        let p = Point3::new(0.3, 0.2, -0.4);
        let pr = c.project_with_jacobian(&p).unwrap();
        let h = 1e-6;
        for k in 0..3 {
            let mut q = p;
            q[k] += h;
            let fd = (c.project(&q).unwrap() - pr.px) / h;
            assert!((fd - pr.jacobian.column(k)).norm() < 1e-2, "column {k}: {fd} vs {}", pr.jacobian.column(k));
        }
    }

    #[test]
    fn undistort_inverts_projection() {
        let c = cam();
        for p in [Point3::new(0.0, 0.0, 0.0), Point3::new(0.8, 0.5, -0.5), Point3::new(-0.9, -0.4, 0.6)] {
            let px = c.project(&p).unwrap();
            let (o, d) = c.unproject(&px).unwrap();
            let v = p - o;
            let off_ray = (v - d * v.dot(&d)).norm();
            assert!(off_ray < 1e-8, "{off_ray}");
        }
    }

    #[test]
    fn behind_the_camera_is_none() {
        let c = cam();
        let behind = c.centre_world() - c.rotation().inverse() * Vector3::new(0.0, 0.0, 1.0);
        assert!(c.project(&behind).is_none());
    }

    #[test]
    fn rodrigues_round_trips() {
        let c = cam();
        assert!((c.rodrigues() - Vector3::new(0.1, -0.4, 0.05)).norm() < 1e-12);
    }

    proptest::proptest! {
        #[test]
        fn distortion_remove_inverts_apply(x in -0.6f64..0.6, y in -0.4f64..0.4) {
            let d = cam().distortion;
            let (v, _) = d.apply(x, y);
            let back = d.remove(v.x, v.y).unwrap();
            proptest::prop_assert!((back - Vector2::new(x, y)).norm() < 1e-9);
        }
    }
}
