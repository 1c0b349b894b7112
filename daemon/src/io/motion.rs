//! Labelled motion clips: what the skeleton-sequence importers (UTKinect, MSR Action3D, BVH) hand to
//! the activity training, and the shared helpers they need: axis conversion to the world frame (Z up,
//! metres), grounding (the lowest foot on the floor) and resampling to the box's frame rate.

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
/// (Z = 0): Kinect's origin is the sensor, not the floor.
pub fn ground(frames: &mut [Positions]) {
    let mut lows: Vec<f64> =
        frames.iter().filter_map(|f| f[11..15].iter().flatten().map(|p| p[2]).min_by(f64::total_cmp)).collect();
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
