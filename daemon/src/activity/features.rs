//! The network's input, one vector of [`NUM_FEATURES`] per frame, computed the same way in training
//! and in the daemon (streaming, no allocation).
//!
//! Fused 3D (2-4 cameras): each joint relative to the pelvis (mid-hips), turned about Z so that the
//! person's left (hip line, else shoulder line) is +Y (the class must not depend on where the person
//! stands or faces); the joint's height above the floor kept absolute (sitting, kneeling); the
//! pelvis velocity in that body frame, m/s; a 0/1 mask per joint. A missing joint repeats its last
//! body-frame value (0 before it was ever seen) with mask 0.
//!
//! One camera (2D): the camera is calibrated, and people stand on the floor, so the 2D joints are
//! lifted onto the person's upright plane: the feet's viewing rays meet the floor at the person's
//! ground point (smoothed; held while the feet are hidden), and each joint's ray meets the
//! vertical plane through that point facing the camera. A joint's features are its sideways
//! offset in that plane and its height above the floor, in metres (what a person's pose looks like
//! from this side, whatever the camera's height, tilt, lens or distance); then the ground point's
//! velocity towards and across the camera and the hips' rise, m/s, and a mask per joint. Depth
//! along the view is what one camera cannot give and is not guessed. Until the feet were seen
//! once, every feature is zero. The rest of the vector is zero.
//!
//! (Before format version 2 the 2D features were pixel offsets in torso lengths; a corner camera's
//! tilt and its 118-degree lens made the same pose look different across the room: 34.6 % on real
//! test windows.)

use crate::skeleton::{Joint, NUM_JOINTS, Pose2D, Pose3D, Positions};

/// Features per frame (both kinds use the same width; 2D leaves its tail zero).
pub const NUM_FEATURES: usize = 64;

/// One frame's features.
pub type FeatureVec = [f32; NUM_FEATURES];

const LHIP: usize = Joint::LHip as usize;
const RHIP: usize = Joint::RHip as usize;
const LSH: usize = Joint::LShoulder as usize;
const RSH: usize = Joint::RShoulder as usize;

fn mid(a: Option<[f64; 3]>, b: Option<[f64; 3]>) -> Option<[f64; 3]> {
    let (a, b) = (a?, b?);
    Some(std::array::from_fn(|k| 0.5 * (a[k] + b[k])))
}

/// Streaming 3D featuriser of one person.
#[derive(Debug, Clone)]
pub struct Features3D {
    fps: f64,
    last_rel: [[f64; 3]; NUM_JOINTS],
    prev_pelvis: Option<[f64; 3]>,
    yaw: Option<f64>,
    vel: [f64; 3],
}

impl Features3D {
    /// A featuriser for poses arriving at `fps`.
    pub fn new(fps: f64) -> Self {
        Features3D { fps, last_rel: [[0.0; 3]; NUM_JOINTS], prev_pelvis: None, yaw: None, vel: [0.0; 3] }
    }

    /// Forgets the person.
    pub fn reset(&mut self) {
        *self = Features3D::new(self.fps);
    }

    /// Features of a fused pose.
    pub fn push_pose(&mut self, pose: &Pose3D) -> FeatureVec {
        let mut p: Positions = [None; NUM_JOINTS];
        for (slot, j) in p.iter_mut().zip(&pose.joints) {
            *slot = j.map(|j| j.position_m).filter(|q| q.iter().all(|v| v.is_finite()));
        }
        self.push(&p)
    }

    /// Features of joint positions (metres, world frame). Non-finite coordinates count as missing.
    pub fn push(&mut self, joints: &Positions) -> FeatureVec {
        let j: Positions = std::array::from_fn(|i| joints[i].filter(|q| q.iter().all(|v| v.is_finite())));
        let side = |l: usize, r: usize| match (j[l], j[r]) {
            (Some(a), Some(b)) if (a[0] - b[0]).hypot(a[1] - b[1]) > 0.05 => Some((a[1] - b[1]).atan2(a[0] - b[0])),
            _ => None,
        };
        if let Some(y) = side(LHIP, RHIP).or_else(|| side(LSH, RSH)) {
            self.yaw = Some(y);
        }
        let pelvis = mid(j[LHIP], j[RHIP])
            .or_else(|| mid(j[LSH], j[RSH]).map(|s| [s[0], s[1], s[2] - 0.5]))
            .or(self.prev_pelvis);
        // Rotate so that the left vector (at angle `yaw`) becomes +Y: by (pi/2 - yaw).
        let a = std::f64::consts::FRAC_PI_2 - self.yaw.unwrap_or(std::f64::consts::FRAC_PI_2);
        let (s, c) = a.sin_cos();
        let rot = |v: [f64; 2]| [c * v[0] - s * v[1], s * v[0] + c * v[1]];
        let mut out = [0.0f32; NUM_FEATURES];
        for i in 0..NUM_JOINTS {
            if let (Some(q), Some(pv)) = (j[i], pelvis) {
                let r = rot([q[0] - pv[0], q[1] - pv[1]]);
                self.last_rel[i] = [r[0], r[1], q[2]];
                out[48 + i] = 1.0;
            }
            for k in 0..3 {
                out[3 * i + k] = self.last_rel[i][k] as f32;
            }
        }
        if let (Some(p), Some(q)) = (pelvis, self.prev_pelvis) {
            let r = rot([p[0] - q[0], p[1] - q[1]]);
            // A little smoothing: the fused pelvis jitters by millimetres, which at 30 Hz is cm/s.
            let v = [r[0] * self.fps, r[1] * self.fps, (p[2] - q[2]) * self.fps];
            for (s, v) in self.vel.iter_mut().zip(v) {
                *s = 0.5 * *s + 0.5 * v.clamp(-5.0, 5.0);
            }
        }
        for k in 0..3 {
            out[45 + k] = self.vel[k] as f32;
        }
        out[63] = pelvis.map_or(0.0, |p| p[2]) as f32;
        if pelvis.is_some() {
            self.prev_pelvis = pelvis;
        }
        out
    }
}

/// Streaming one-camera featuriser of one person: 2D joints lifted onto the person's upright plane
/// with the camera's calibration (see the module doc).
#[derive(Debug, Clone)]
pub struct Features2D {
    fps: f64,
    last_rel: [[f64; 2]; NUM_JOINTS],
    ground: Option<[f64; 2]>,
    prev_ground: Option<[f64; 2]>,
    prev_pelvis_z: Option<f64>,
    vel: [f64; 3],
}

/// Feet (then ankles) whose rays meet the floor give the person's ground point.
const FEET: [(usize, f64); 4] = [(13, 0.0), (14, 0.0), (11, 0.08), (12, 0.08)];
/// Furthest a ground point may be from the camera's foot point, m (a ray nearly parallel to the
/// floor would put it at the horizon).
const MAX_RANGE_M: f64 = 15.0;

impl Features2D {
    /// A featuriser for detections arriving at `fps`.
    pub fn new(fps: f64) -> Self {
        Features2D {
            fps,
            last_rel: [[0.0; 2]; NUM_JOINTS],
            ground: None,
            prev_ground: None,
            prev_pelvis_z: None,
            vel: [0.0; 3],
        }
    }

    /// Forgets the person.
    pub fn reset(&mut self) {
        *self = Features2D::new(self.fps);
    }

    /// Features of one camera's detections; `cam` is that camera's calibration.
    pub fn push(&mut self, pose: &Pose2D, cam: &calibration::Camera) -> FeatureVec {
        let ray = |i: usize| {
            let k = pose[i].filter(|k| k.x_px.is_finite() && k.y_px.is_finite())?;
            let (o, d) = cam.unproject(&nalgebra::Point2::new(k.x_px, k.y_px))?;
            Some(([o.x, o.y, o.z], [d.x, d.y, d.z]))
        };
        let rays: [Option<([f64; 3], [f64; 3])>; NUM_JOINTS] = std::array::from_fn(ray);
        let c = cam.centre_world();
        // The ground point: where the feet's rays meet their height above the floor.
        let (mut gx, mut gy, mut n) = (0.0, 0.0, 0.0);
        for (j, h) in FEET {
            if let Some((o, d)) = rays[j]
                && d[2] < -1e-3
            {
                let t = (h - o[2]) / d[2];
                let (x, y) = (o[0] + t * d[0], o[1] + t * d[1]);
                if (x - c.x).hypot(y - c.y) < MAX_RANGE_M {
                    (gx, gy, n) = (gx + x, gy + y, n + 1.0);
                }
            }
        }
        if n > 0.0 {
            let g = [gx / n, gy / n];
            // Smoothed: the feet's pixels jitter, and at the far side of a room a pixel is centimetres.
            self.ground = Some(self.ground.map_or(g, |o| [0.6 * o[0] + 0.4 * g[0], 0.6 * o[1] + 0.4 * g[1]]));
        }
        let mut out = [0.0f32; NUM_FEATURES];
        let Some(g) = self.ground else { return out };
        // The person's upright plane: through the ground point, facing the camera.
        let (fx, fy) = (g[0] - c.x, g[1] - c.y);
        let r = fx.hypot(fy).max(1e-6);
        let (nx, ny) = (fx / r, fy / r);
        let (lx, ly) = (-ny, nx);
        for i in 0..NUM_JOINTS {
            let Some((o, d)) = rays[i] else { continue };
            let den = d[0] * nx + d[1] * ny;
            if den < 1e-3 {
                continue;
            }
            let t = ((g[0] - o[0]) * nx + (g[1] - o[1]) * ny) / den;
            let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
            let lateral = ((p[0] - g[0]) * lx + (p[1] - g[1]) * ly).clamp(-3.0, 3.0);
            self.last_rel[i] = [lateral, p[2].clamp(-1.0, 4.0)];
            out[48 + i] = 1.0;
        }
        let seen = |i: usize| out[48 + i] == 1.0;
        let pelvis_z = (seen(LHIP) && seen(RHIP)).then(|| 0.5 * (self.last_rel[LHIP][1] + self.last_rel[RHIP][1]));
        for i in 0..NUM_JOINTS {
            out[2 * i] = self.last_rel[i][0] as f32;
            out[2 * i + 1] = self.last_rel[i][1] as f32;
        }
        if let Some(q) = self.prev_ground {
            // Towards/away from the camera and across its view, m/s; the pelvis's rise.
            let (dx, dy) = (g[0] - q[0], g[1] - q[1]);
            let dz = match (pelvis_z, self.prev_pelvis_z) {
                (Some(a), Some(b)) => a - b,
                _ => 0.0,
            };
            let v = [(dx * nx + dy * ny) * self.fps, (dx * lx + dy * ly) * self.fps, dz * self.fps];
            for (s, v) in self.vel.iter_mut().zip(v) {
                *s = 0.5 * *s + 0.5 * v.clamp(-5.0, 5.0);
            }
        }
        for k in 0..3 {
            out[30 + k] = self.vel[k] as f32;
        }
        self.prev_ground = Some(g);
        if pelvis_z.is_some() {
            self.prev_pelvis_z = pelvis_z;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn standing(x: f64, y: f64, yaw: f64) -> Positions {
        // A stick figure facing +X at the origin, then turned by `yaw` and moved to (x, y).
        let body: [[f64; 3]; NUM_JOINTS] = [
            [0.1, 0.0, 1.6],
            [0.0, 0.2, 1.4],
            [0.0, -0.2, 1.4],
            [0.0, 0.25, 1.1],
            [0.0, -0.25, 1.1],
            [0.1, 0.25, 0.85],
            [0.1, -0.25, 0.85],
            [0.0, 0.1, 0.9],
            [0.0, -0.1, 0.9],
            [0.05, 0.1, 0.5],
            [0.05, -0.1, 0.5],
            [0.0, 0.1, 0.08],
            [0.0, -0.1, 0.08],
            [0.2, 0.1, 0.0],
            [0.2, -0.1, 0.0],
        ];
        let (s, c) = yaw.sin_cos();
        std::array::from_fn(|i| {
            let b = body[i];
            Some([x + c * b[0] - s * b[1], y + s * b[0] + c * b[1], b[2]])
        })
    }

    #[test]
    fn invariant_to_position_and_heading() {
        let a = Features3D::new(30.0).push(&standing(0.0, 0.0, 0.0));
        let b = Features3D::new(30.0).push(&standing(2.0, -1.0, 2.0));
        for k in 0..NUM_FEATURES {
            assert!((a[k] - b[k]).abs() < 1e-5, "feature {k}: {} vs {}", a[k], b[k]);
        }
        // Left hip is at +Y in the body frame.
        assert!(a[3 * LHIP + 1] > 0.05);
    }

    #[test]
    fn missing_and_nan_joints_hold_the_last_value_with_mask_zero() {
        let mut f = Features3D::new(30.0);
        let p = standing(1.0, 1.0, 0.5);
        let first = f.push(&p);
        let mut q = p;
        q[5] = Some([f64::NAN, 0.0, 1.0]);
        q[6] = None;
        let second = f.push(&q);
        assert_eq!(second[48 + 5], 0.0);
        assert_eq!(second[48 + 6], 0.0);
        assert_eq!(second[15], first[15]);
        assert!(second.iter().all(|v| v.is_finite()));
        // Nothing at all: finite, all masks zero.
        let none = f.push(&[None; NUM_JOINTS]);
        assert!(none.iter().all(|v| v.is_finite()) && none[48..63].iter().all(|m| *m == 0.0));
    }

    #[test]
    fn walking_shows_as_forward_velocity() {
        let mut f = Features3D::new(30.0);
        let mut last = [0.0; NUM_FEATURES];
        for i in 0..30 {
            // Facing +Y (yaw 90 degrees), walking along +Y at 1.2 m/s.
            last = f.push(&standing(0.0, 1.2 * i as f64 / 30.0, std::f64::consts::FRAC_PI_2));
        }
        assert!((last[45] - 1.2).abs() < 0.05, "forward {}", last[45]);
        assert!(last[46].abs() < 0.05, "sideways {}", last[46]);
    }

    fn seen(cam: &calibration::Camera, p: &Positions) -> Pose2D {
        std::array::from_fn(|i| {
            let q = p[i]?;
            let px = cam.project(&nalgebra::Point3::new(q[0], q[1], q[2]))?;
            Some(crate::skeleton::Keypoint2D { x_px: px.x, y_px: px.y, confidence: 0.9 })
        })
    }

    #[test]
    fn one_camera_features_are_heights_and_offsets_whatever_the_camera() {
        let rig = crate::sim::lab::rig();
        let body = standing(2.7, 2.3, 0.4);
        let mut outs = Vec::new();
        for cam in &rig.cameras {
            let f = Features2D::new(30.0).push(&seen(cam, &body), cam);
            // Heights above the floor, in metres: the nose near 1.6, the knees near 0.5.
            assert!((f[1] - 1.6).abs() < 0.12, "{}: nose at {} m", cam.name, f[1]);
            assert!((f[2 * 9 + 1] - 0.5).abs() < 0.08, "{}: knee at {} m", cam.name, f[2 * 9 + 1]);
            assert!(f[48..63].iter().all(|m| *m == 1.0));
            outs.push(f);
        }
        // The same pose from four corners: heights agree to a couple of decimetres. A joint off the
        // upright plane (an elbow 25 cm to the side, seen obliquely from 2.6 m up) is placed higher
        // or lower by its depth times the view's slope: what one camera cannot resolve.
        for i in 0..NUM_JOINTS {
            let hs: Vec<f32> = outs.iter().map(|f| f[2 * i + 1]).collect();
            let spread = hs.iter().cloned().fold(f32::MIN, f32::max) - hs.iter().cloned().fold(f32::MAX, f32::min);
            assert!(spread < 0.25, "joint {i}: heights {hs:?}");
        }
    }

    #[test]
    fn one_camera_sees_a_lower_pelvis_and_motion_towards_it() {
        let rig = crate::sim::lab::rig();
        let cam = &rig.cameras[0];
        let mut low = standing(2.7, 2.3, 0.0);
        for q in low.iter_mut().take(11).flatten() {
            q[2] -= 0.4;
        }
        let up = Features2D::new(30.0).push(&seen(cam, &standing(2.7, 2.3, 0.0)), cam);
        let down = Features2D::new(30.0).push(&seen(cam, &low), cam);
        assert!(up[2 * LHIP + 1] - down[2 * LHIP + 1] > 0.3, "hips {} vs {}", up[2 * LHIP + 1], down[2 * LHIP + 1]);
        // Walking straight at the camera at 1 m/s: the first velocity feature goes negative.
        let c = cam.centre_world();
        let (dx, dy) = (c.x - 2.7, c.y - 2.3);
        let r = dx.hypot(dy);
        let mut f = Features2D::new(30.0);
        let mut last = [0.0; NUM_FEATURES];
        for i in 0..30 {
            let t = i as f64 / 30.0;
            last = f.push(&seen(cam, &standing(2.7 + dx / r * t, 2.3 + dy / r * t, 0.0)), cam);
        }
        assert!((last[30] + 1.0).abs() < 0.2, "towards {}", last[30]);
        assert!(last[31].abs() < 0.2, "across {}", last[31]);
    }

    #[test]
    fn one_camera_without_feet_waits_then_holds_the_ground_point() {
        let rig = crate::sim::lab::rig();
        let cam = &rig.cameras[1];
        let body = standing(2.0, 2.0, 1.0);
        let mut no_feet = seen(cam, &body);
        for j in &mut no_feet[11..15] {
            *j = None;
        }
        let mut f = Features2D::new(30.0);
        assert!(f.push(&no_feet, cam).iter().all(|v| *v == 0.0), "no ground point yet: all zero");
        let with = f.push(&seen(cam, &body), cam);
        let held = f.push(&no_feet, cam);
        assert!((held[1] - with[1]).abs() < 1e-3, "nose height held: {} vs {}", held[1], with[1]);
        assert_eq!(held[48 + 13], 0.0);
        let mut nan = seen(cam, &body);
        nan[0] = Some(crate::skeleton::Keypoint2D { x_px: f64::NAN, y_px: 1.0, confidence: 1.0 });
        assert!(f.push(&nan, cam).iter().all(|v| v.is_finite()));
    }
}
