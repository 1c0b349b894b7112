//! Labelled motion clips: what the skeleton-sequence importers (UTKinect, MSR Action3D, BVH) hand to
//! the activity training, and the shared helpers they need: axis conversion to the world frame (Z up,
//! metres), grounding (the lowest foot on the floor), levelling a depth sensor's tilted floor, and
//! resampling to the box's frame rate.

use nalgebra::{Rotation3, Vector3};

use crate::skeleton::{NUM_JOINTS, Positions};

/// The box's frame rate, Hz: every clip is resampled to it before windows are cut.
pub const BOX_FPS: f64 = 30.0;

/// One labelled recording of one person doing one thing, in the world frame (Z up, metres),
/// uniformly sampled at `fps`.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionClip {
    /// Where it came from, e.g. `utkinect:s01_e01:walk@252`.
    pub source: String,
    /// The person, unique across datasets, e.g. `utkinect:s01` (the key of the subject-wise split).
    pub subject: String,
    /// The source's own label (`walk`, `sitDown`, `hammer`, ...).
    pub label: String,
    /// Frame rate of `frames`, Hz.
    pub fps: f64,
    /// The joints per frame.
    pub frames: Vec<Positions>,
}

/// Kinect v1 camera space (x to the sensor's left, y up, z away from the sensor; right-handed) to
/// the world: X = -x, Y = z, Z = y (a proper rotation, no mirror).
pub fn kinect_to_world(p: [f64; 3]) -> [f64; 3] {
    [-p[0], p[2], p[1]]
}

/// BVH's Y-up right-handed frame to the world: X = x, Y = -z, Z = y.
pub fn y_up_to_world(p: [f64; 3]) -> [f64; 3] {
    [p[0], -p[2], p[1]]
}

/// Shifts a clip vertically so that its lowest ankle/foot (5th percentile over frames) is on the floor
/// (Z = 0). For motion capture (BVH), whose floor is level and whose feet do not glitch; a depth
/// sensor's skeletons go through [`Floor`] instead.
pub fn ground(frames: &mut [Positions]) {
    let mut lows: Vec<f64> = frames.iter().filter_map(|f| lowest_foot(f).map(|p| p[2])).collect();
    if lows.is_empty() {
        return;
    }
    lows.sort_by(f64::total_cmp);
    let floor = lows[lows.len() / 20];
    for f in frames.iter_mut() {
        for p in f.iter_mut().flatten() {
            p[2] -= floor;
        }
    }
}

/// The lowest ankle or foot of a frame.
pub fn lowest_foot(f: &Positions) -> Option<[f64; 3]> {
    f[11..15].iter().flatten().copied().min_by(|a, b| a[2].total_cmp(&b[2]))
}

/// A joint further than this below the fitted floor is a tracking error, not a pose: dropped.
pub const BELOW_FLOOR_M: f64 = 0.15;

/// The steepest floor [`Floor::fit`] accepts, as a slope (tan 15 degrees): a Kinect on a tripod is
/// tilted by a few degrees; a steeper fit is the feet's noise, not the sensor.
const MAX_SLOPE: f64 = 0.268;

/// The floor under a depth sensor's skeletons: the plane Z = a + bX + cY in the sensor's
/// (axis-converted) frame. A Kinect is tilted, so its floor is not Z = const: a person walking
/// towards it sinks or rises by up to 0.2 m (UTKinect), and a fixed shift cannot put both ends
/// of a walk on the floor. Its feet also glitch: a foot the body hides is often placed under
/// the floor (UTKinect s03_e01's pick-up: the left foot 0.45 m under it for a second), which
/// pulled a 5th-percentile grounding up by that much and lifted the whole clip off the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    /// Height at X = Y = 0, metres.
    pub a: f64,
    /// dZ/dX.
    pub b: f64,
    /// dZ/dY.
    pub c: f64,
}

impl Floor {
    /// Fits the floor to the lowest ankle/foot of every frame: a plane through the median height
    /// first, then least squares on the frames within 0.2, 0.1, 0.06 and 0.06 m of the last plane
    /// (a foot under the floor or a person sitting on a table drops out). The slopes are pulled
    /// towards level by a ridge of (0.2 m)^2 per frame, so a person standing in one spot (an MSR
    /// clip) gives a level floor rather than a slope fitted to foot noise; capped at 15 degrees.
    /// `None` without any foot.
    pub fn fit(frames: &[Positions]) -> Option<Floor> {
        let pts: Vec<[f64; 3]> = frames.iter().filter_map(lowest_foot).collect();
        if pts.is_empty() {
            return None;
        }
        let mut zs: Vec<f64> = pts.iter().map(|p| p[2]).collect();
        zs.sort_by(f64::total_cmp);
        let mut floor = Floor { a: zs[zs.len() / 2], b: 0.0, c: 0.0 };
        for tol in [0.2, 0.1, 0.06, 0.06] {
            let inl: Vec<&[f64; 3]> = pts.iter().filter(|p| (p[2] - floor.height(p[0], p[1])).abs() < tol).collect();
            if inl.len() < 3 {
                break;
            }
            let n = inl.len() as f64;
            let mean = |k: usize| inl.iter().map(|p| p[k]).sum::<f64>() / n;
            let (mx, my, mz) = (mean(0), mean(1), mean(2));
            let (mut sxx, mut sxy, mut syy, mut sxz, mut syz) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for p in &inl {
                let (x, y, z) = (p[0] - mx, p[1] - my, p[2] - mz);
                sxx += x * x;
                sxy += x * y;
                syy += y * y;
                sxz += x * z;
                syz += y * z;
            }
            let ridge = n * 0.2 * 0.2;
            let (axx, ayy) = (sxx + ridge, syy + ridge);
            let det = axx * ayy - sxy * sxy;
            let (mut b, mut c) = ((ayy * sxz - sxy * syz) / det, (axx * syz - sxy * sxz) / det);
            let slope = b.hypot(c);
            if slope > MAX_SLOPE {
                (b, c) = (b * MAX_SLOPE / slope, c * MAX_SLOPE / slope);
            }
            floor = Floor { a: mz - b * mx - c * my, b, c };
        }
        Some(floor)
    }

    /// The floor's height under (x, y).
    pub fn height(&self, x: f64, y: f64) -> f64 {
        self.a + self.b * x + self.c * y
    }

    /// The tilt, degrees.
    pub fn tilt_deg(&self) -> f64 {
        self.b.hypot(self.c).atan().to_degrees()
    }

    /// Levels the frames (the rotation that turns the floor's normal to +Z, about the origin),
    /// puts the floor at Z = 0, and drops joints more than [`BELOW_FLOOR_M`] under it. Returns the
    /// number of joints dropped.
    pub fn apply(&self, frames: &mut [Positions]) -> usize {
        let normal = Vector3::new(-self.b, -self.c, 1.0);
        let len = normal.norm();
        // The normal's Z is 1, never opposite to +Z: the rotation always exists.
        let rot = Rotation3::rotation_between(&normal, &Vector3::z()).unwrap_or_else(Rotation3::identity);
        // The plane's points are at n . p = a / len; rotated, at Z = a / len.
        let z0 = self.a / len;
        let mut dropped = 0;
        for f in frames.iter_mut() {
            for slot in f.iter_mut() {
                if let Some(p) = *slot {
                    let r = rot * Vector3::from(p);
                    let q = [r.x, r.y, r.z - z0];
                    if q[2] < -BELOW_FLOOR_M {
                        *slot = None;
                        dropped += 1;
                    } else {
                        *slot = Some(q);
                    }
                }
            }
        }
        dropped
    }
}

/// Resamples time-stamped frames (`t_s` increasing) onto a uniform grid at `fps` from the first to
/// the last time. A joint is interpolated linearly where both neighbours have it, else taken from
/// the nearer neighbour if that is within `max_gap_s`, else missing.
pub fn resample(times_s: &[f64], frames: &[Positions], fps: f64, max_gap_s: f64) -> Vec<Positions> {
    let (Some(&t0), Some(&t1)) = (times_s.first(), times_s.last()) else { return Vec::new() };
    let n = ((t1 - t0) * fps).floor() as usize + 1;
    let mut out = Vec::with_capacity(n);
    let mut k = 0;
    for i in 0..n {
        let t = t0 + i as f64 / fps;
        while k + 1 < times_s.len() && times_s[k + 1] <= t {
            k += 1;
        }
        let k1 = (k + 1).min(times_s.len() - 1);
        let (ta, tb) = (times_s[k], times_s[k1]);
        let w = if tb > ta { ((t - ta) / (tb - ta)).clamp(0.0, 1.0) } else { 0.0 };
        let mut f = [None; NUM_JOINTS];
        for (j, slot) in f.iter_mut().enumerate() {
            *slot = match (frames[k][j], frames[k1][j]) {
                (Some(a), Some(b)) if tb - ta <= 2.0 * max_gap_s + 1e-9 || w == 0.0 => {
                    Some(std::array::from_fn(|c| a[c] + w * (b[c] - a[c])))
                }
                (Some(a), _) if t - ta <= max_gap_s + 1e-9 => Some(a),
                (_, Some(b)) if tb - t <= max_gap_s + 1e-9 => Some(b),
                _ => None,
            };
        }
        out.push(f);
    }
    out
}

/// Parses one whitespace-separated number; `None` for NaN or garbage.
pub(crate) fn finite(s: &str) -> Option<f64> {
    s.parse::<f64>().ok().filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resample_interpolates_and_respects_gaps() {
        let mut a = [None; NUM_JOINTS];
        a[0] = Some([0.0, 0.0, 0.0]);
        let mut b = [None; NUM_JOINTS];
        b[0] = Some([1.0, 0.0, 0.0]);
        let out = resample(&[0.0, 0.1], &[a, b], 30.0, 0.05);
        assert_eq!(out.len(), 4);
        assert!((out[1][0].unwrap()[0] - 1.0 / 3.0).abs() < 1e-9);
        // A gap far larger than max_gap: the middle frames are missing.
        let out = resample(&[0.0, 1.0], &[a, b], 30.0, 0.05);
        assert!(out[15][0].is_none());
        assert!(out[1][0].is_some() && out[29][0].is_some());
    }

    fn frame_with_feet(nose: [f64; 3], left: [f64; 3], right: [f64; 3]) -> Positions {
        let mut f = [None; NUM_JOINTS];
        f[0] = Some(nose);
        f[13] = Some(left);
        f[14] = Some(right);
        f
    }

    #[test]
    fn a_tilted_floor_is_levelled_and_a_foot_under_it_dropped() {
        // A walk towards the sensor on a floor tilted by 6 degrees (dZ/dY = -0.105), 1 m below the
        // origin, with a few frames whose left foot is 0.45 m under it (a hidden foot).
        let slope = -(6.0f64.to_radians().tan());
        let floor_z = |y: f64| -1.0 + slope * y;
        // The person is upright: along the floor's normal, not the sensor's Z.
        let len = (1.0 + slope * slope).sqrt();
        let up = [0.0, -slope / len, 1.0 / len];
        let mut frames: Vec<Positions> = (0..100)
            .map(|i| {
                let y = 1.0 + 3.0 * i as f64 / 100.0;
                let x = 0.3 * (i as f64 * 0.2).sin();
                let glitch = if (40..50).contains(&i) { -0.45 } else { 0.0 };
                let nose = [x, y + 1.6 * up[1], floor_z(y) + 1.6 * up[2]];
                frame_with_feet(nose, [x, y, floor_z(y) + glitch], [x + 0.2, y + 0.1, floor_z(y + 0.1)])
            })
            .collect();
        let floor = Floor::fit(&frames).unwrap();
        assert!((floor.tilt_deg() - 6.0).abs() < 0.3, "{floor:?}");
        assert!((floor.a + 1.0).abs() < 0.02, "{floor:?}");
        let raw = frames.clone();
        let dropped = floor.apply(&mut frames);
        assert_eq!(dropped, 10);
        for (i, f) in frames.iter().enumerate() {
            let right = f[14].unwrap();
            assert!(right[2].abs() < 0.01, "frame {i}: right foot at {right:?}");
            assert_eq!(f[13].is_none(), (40..50).contains(&i), "frame {i}");
            // Levelled, the upright person's nose is 1.6 m straight above the left foot's spot.
            let (nose, right) = (f[0].unwrap(), f[14].unwrap());
            assert!((nose[2] - 1.6).abs() < 0.02, "frame {i}: {nose:?}");
            assert!((right[1] - nose[1] - 0.1).abs() < 0.02, "frame {i}: {nose:?} {right:?}");
        }
        // A 5th-percentile shift would have lifted the floor by the glitch instead.
        let mut raw = raw;
        ground(&mut raw);
        assert!(raw[45][14].unwrap()[2] > 0.3, "{:?}", raw[45][14]);
    }

    #[test]
    fn standing_in_one_spot_gives_a_level_floor() {
        // Feet noise of a few cm about one spot: the slopes stay near level, the height is right.
        let mut frames: Vec<Positions> = (0..60)
            .map(|i| {
                let e = 0.03 * ((i * 7 % 11) as f64 / 11.0 - 0.5);
                let left = [0.01 * (i % 3) as f64, 2.5, -0.9 + e];
                frame_with_feet([0.0, 2.5, 0.7], left, [0.2, 2.5 + 0.02 * (i % 2) as f64, -0.9 - e])
            })
            .collect();
        let floor = Floor::fit(&frames).unwrap();
        assert!(floor.tilt_deg() < 2.0, "{floor:?}");
        floor.apply(&mut frames);
        assert!(frames.iter().all(|f| f[13].unwrap()[2].abs() < 0.05));
        assert!(Floor::fit(&[[None; NUM_JOINTS]]).is_none());
    }

    #[test]
    fn axis_conversions_are_rotations() {
        // Up stays up, and (x, y, z) keeps its handedness: the determinant is +1.
        assert_eq!(kinect_to_world([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(y_up_to_world([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        let det = |f: fn([f64; 3]) -> [f64; 3]| {
            let (a, b, c) = (f([1.0, 0.0, 0.0]), f([0.0, 1.0, 0.0]), f([0.0, 0.0, 1.0]));
            a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (b[0] * c[1] - b[1] * c[0])
        };
        assert_eq!(det(kinect_to_world), 1.0);
        assert_eq!(det(y_up_to_world), 1.0);
    }
}
