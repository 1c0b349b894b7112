//! The network's input, one vector of [`NUM_FEATURES`] per frame, computed the same way in training
//! and in the daemon (streaming, no allocation).
//!
//! Fused 3D (2-4 cameras): each joint relative to the pelvis (mid-hips), turned about Z so that the
//! person's left (hip line, else shoulder line) is +Y (the class must not depend on where the person
//! stands or faces); the joint's height above the floor kept absolute (sitting, kneeling); the
//! pelvis velocity in that body frame, m/s; a 0/1 mask per joint. A missing joint repeats its last
//! body-frame value (0 before it was ever seen) with mask 0.
//!
//! One camera (2D): each joint relative to the pixel pelvis, divided by the torso length in pixels
//! (smoothed), the pelvis's image velocity in torso lengths per second, the torso length's relative
//! rate of change (walking towards or away), a mask per joint; the rest of the vector is zero.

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

/// Streaming 2D featuriser of one person in one camera.
#[derive(Debug, Clone)]
pub struct Features2D {
    fps: f64,
    last_rel: [[f64; 2]; NUM_JOINTS],
    prev_centre: Option<[f64; 2]>,
    torso_px: Option<f64>,
    vel: [f64; 3],
}

impl Features2D {
    /// A featuriser for detections arriving at `fps`.
    pub fn new(fps: f64) -> Self {
        Features2D { fps, last_rel: [[0.0; 2]; NUM_JOINTS], prev_centre: None, torso_px: None, vel: [0.0; 3] }
    }

    /// Forgets the person.
    pub fn reset(&mut self) {
        *self = Features2D::new(self.fps);
    }

    /// Features of one camera's detections.
    pub fn push(&mut self, pose: &Pose2D) -> FeatureVec {
        let p: [Option<[f64; 2]>; NUM_JOINTS] = std::array::from_fn(|i| {
            pose[i].filter(|k| k.x_px.is_finite() && k.y_px.is_finite()).map(|k| [k.x_px, k.y_px])
        });
        let m2 = |a: Option<[f64; 2]>, b: Option<[f64; 2]>| {
            let (a, b) = (a?, b?);
            Some([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])])
        };
        let hips = m2(p[LHIP], p[RHIP]);
        let shoulders = m2(p[LSH], p[RSH]);
        let prev_torso = self.torso_px;
        if let (Some(h), Some(s)) = (hips, shoulders) {
            let t = (h[0] - s[0]).hypot(h[1] - s[1]).max(5.0);
            self.torso_px = Some(self.torso_px.map_or(t, |old| 0.7 * old + 0.3 * t));
        }
        let torso = self.torso_px.unwrap_or(100.0);
        let centre = hips.or_else(|| shoulders.map(|s| [s[0], s[1] + torso])).or(self.prev_centre);
        let mut out = [0.0f32; NUM_FEATURES];
        for i in 0..NUM_JOINTS {
            if let (Some(q), Some(c)) = (p[i], centre) {
                self.last_rel[i] = [(q[0] - c[0]) / torso, (q[1] - c[1]) / torso];
                out[48 + i] = 1.0;
            }
            out[2 * i] = self.last_rel[i][0] as f32;
            out[2 * i + 1] = self.last_rel[i][1] as f32;
        }
        if let (Some(c), Some(q)) = (centre, self.prev_centre) {
            let v = [(c[0] - q[0]) / torso * self.fps, (c[1] - q[1]) / torso * self.fps];
            let grow = prev_torso.map_or(0.0, |old| (torso / old - 1.0) * self.fps);
            for (k, x) in [v[0], v[1], grow].into_iter().enumerate() {
                self.vel[k] = 0.5 * self.vel[k] + 0.5 * x.clamp(-10.0, 10.0);
            }
        }
        for k in 0..3 {
            out[30 + k] = self.vel[k] as f32;
        }
        if centre.is_some() {
            self.prev_centre = centre;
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
}
