//! The classes no reachable recording covers (kneeling, measuring, climbing_ladder), built from
//! real poses and real motion, and always marked synthetic:
//!
//! - **kneeling**: the upper body (head, arms, their real motion) of a real standing or hammering
//!   clip; the legs placed by inverse kinematics with the subject's own segment lengths, on one knee
//!   or both, the pelvis lowered to thigh length above the floor, a random forward lean.
//! - **measuring**: a real standing clip's legs and pelvis; the torso leaned 15-40 degrees; the
//!   hands at a random height in front of the body, spread along the body's left axis by the real
//!   hand-separation signal of the clip (clapping and waving open and close the hands), stretched to
//!   0.2-1.0 m (pulling a tape out and back); elbows by two-link IK.
//! - **climbing_ladder**: a real walking clip with its forward progress turned into height (half a
//!   metre up per metre walked, a ladder's pitch): the pelvis stays at the ladder, each foot rises by
//!   how far the real step put it ahead of the pelvis, and the hands reach alternately to a rung
//!   above the shoulders in antiphase with the feet; elbows and knees by two-link IK.

use crate::io::motion::MotionClip;
use crate::rng::Rng;
use crate::skeleton::{NUM_JOINTS, Positions};

type V = [f64; 3];

fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn mul(a: V, k: f64) -> V {
    [a[0] * k, a[1] * k, a[2] * k]
}
fn norm(a: V) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}
fn mid(a: Option<V>, b: Option<V>) -> Option<V> {
    Some(mul(add(a?, b?), 0.5))
}

/// Median of a segment's length over a clip (joints a, b), or `default`.
fn seg(frames: &[Positions], a: usize, b: usize, default: f64) -> f64 {
    let mut l: Vec<f64> = frames.iter().filter_map(|f| Some(norm(sub(f[a]?, f[b]?)))).collect();
    if l.is_empty() {
        return default;
    }
    l.sort_by(f64::total_cmp);
    l[l.len() / 2].clamp(0.5 * default, 2.0 * default)
}

/// Per frame: pelvis and the horizontal left/forward unit vectors (held across missing frames).
fn body_frames(frames: &[Positions]) -> Vec<(V, V, V)> {
    let mut last = ([0.0, 0.0, 0.9], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]);
    frames
        .iter()
        .map(|f| {
            let pelvis = mid(f[7], f[8]).unwrap_or(last.0);
            let side = match (f[7], f[8]) {
                (Some(l), Some(r)) => Some(sub(l, r)),
                _ => match (f[1], f[2]) {
                    (Some(l), Some(r)) => Some(sub(l, r)),
                    _ => None,
                },
            };
            let left = side
                .map(|s| [s[0], s[1], 0.0])
                .filter(|s| norm(*s) > 0.02)
                .map(|s| mul(s, 1.0 / norm(s)))
                .unwrap_or(last.1);
            let fwd = [left[1], -left[0], 0.0];
            last = (pelvis, left, fwd);
            last
        })
        .collect()
}

/// Two-link IK: the middle joint between `root` and `end` for segments `l1`, `l2`, bent towards
/// `hint` (a direction).
fn ik(root: V, end: V, l1: f64, l2: f64, hint: V) -> V {
    let d = sub(end, root);
    let dist = norm(d).clamp(1e-6, l1 + l2 - 1e-6);
    let u = mul(d, 1.0 / norm(d).max(1e-6));
    let a = ((l1 * l1 - l2 * l2 + dist * dist) / (2.0 * dist)).clamp(-l1, l1);
    let h = (l1 * l1 - a * a).max(0.0).sqrt();
    // The hint's part perpendicular to the root-end line.
    let hp = sub(hint, mul(u, hint[0] * u[0] + hint[1] * u[1] + hint[2] * u[2]));
    let hn = norm(hp);
    let perp = if hn > 1e-9 { mul(hp, 1.0 / hn) } else { [0.0, 0.0, 1.0] };
    add(add(root, mul(u, a)), mul(perp, h))
}

/// `wrist` moved towards `shoulder` until it lies within 97 % of the arm's length `arm_m` (an arm
/// never quite straight, so the elbow's IK keeps a bend).
fn within_reach(shoulder: V, wrist: V, arm_m: f64) -> V {
    let reach = sub(wrist, shoulder);
    let r = norm(reach);
    if r > 0.97 * arm_m { add(shoulder, mul(reach, 0.97 * arm_m / r)) } else { wrist }
}

/// Rotates `p` about the horizontal axis through `pivot` along `axis` (unit, horizontal) by `angle`.
fn lean(p: V, pivot: V, axis: V, angle: f64) -> V {
    let v = sub(p, pivot);
    let (s, c) = angle.sin_cos();
    let dot = v[0] * axis[0] + v[1] * axis[1] + v[2] * axis[2];
    let cross = [axis[1] * v[2] - axis[2] * v[1], axis[2] * v[0] - axis[0] * v[2], axis[0] * v[1] - axis[1] * v[0]];
    add(pivot, add(add(mul(v, c), mul(cross, s)), mul(axis, dot * (1.0 - c))))
}

fn clip(src: &MotionClip, label: &str, frames: Vec<Positions>) -> MotionClip {
    MotionClip {
        source: format!("synthetic:{label}<-{}", src.source),
        subject: src.subject.clone(),
        label: label.to_owned(),
        fps: src.fps,
        frames,
    }
}

const UPPER: [usize; 7] = [0, 1, 2, 3, 4, 5, 6];

/// Kneeling from a clip of a standing person (the upper body's motion is kept).
pub fn kneeling(src: &MotionClip, rng: &mut Rng) -> MotionClip {
    let thigh = seg(&src.frames, 7, 9, 0.42);
    let shin = seg(&src.frames, 9, 11, 0.42);
    let foot = seg(&src.frames, 11, 13, 0.15);
    let both = rng.uniform() < 0.5;
    let lean_rad = rng.uniform_in(0.0, 0.45);
    let bodies = body_frames(&src.frames);
    let p0 = bodies.first().map_or([0.0; 3], |b| b.0);
    let frames = src
        .frames
        .iter()
        .zip(&bodies)
        .map(|(f, &(pelvis, left, fwd))| {
            let mut out: Positions = [None; NUM_JOINTS];
            // Keep a damped version of the real pelvis sway; lower the pelvis to kneeling height.
            let sway = mul(sub([pelvis[0], pelvis[1], 0.0], [p0[0], p0[1], 0.0]), 0.3);
            let new_pelvis = add([p0[0], p0[1], 0.05 + thigh * 0.97], sway);
            let shift = sub(new_pelvis, pelvis);
            for &j in &UPPER {
                out[j] = f[j].map(|p| lean(add(p, shift), new_pelvis, left, lean_rad));
            }
            for (hip_j, side) in [(7usize, 1.0f64), (8, -1.0)] {
                let hip = f[hip_j].map_or(add(new_pelvis, mul(left, 0.1 * side)), |h| add(h, shift));
                out[hip_j] = Some(hip);
                let (knee, ankle, toe);
                if both || side > 0.0 {
                    knee = add([hip[0], hip[1], 0.05], mul(fwd, 0.08));
                    ankle = add(sub(knee, mul(fwd, shin)), [0.0, 0.0, 0.03]);
                    toe = add(sub(ankle, mul(fwd, foot * 0.8)), [0.0, 0.0, -0.03]);
                } else {
                    knee = add(add(hip, mul(fwd, thigh * 0.95)), [0.0, 0.0, 0.02]);
                    ankle = add([knee[0], knee[1], 0.08], mul(fwd, -0.03));
                    toe = add(ankle, add(mul(fwd, foot), [0.0, 0.0, -0.06]));
                }
                let (k, a, t) = if side > 0.0 { (9, 11, 13) } else { (10, 12, 14) };
                out[k] = Some(knee);
                out[a] = Some(ankle);
                out[t] = Some(toe);
            }
            out
        })
        .collect();
    clip(src, "kneeling", frames)
}

/// Distance between the wrists per frame, normalised to [0, 1] over the clip.
fn hand_opening(frames: &[Positions]) -> Vec<f64> {
    let d: Vec<Option<f64>> = frames.iter().map(|f| Some(norm(sub(f[5]?, f[6]?)))).collect();
    let vals: Vec<f64> = d.iter().flatten().copied().collect();
    let (lo, hi) = vals.iter().fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
    let span = (hi - lo).max(1e-3);
    let mut last = 0.5;
    d.iter()
        .map(|v| {
            if let Some(v) = v {
                last = (v - lo) / span;
            }
            last
        })
        .collect()
}

/// Measuring from a clip of a standing person with moving hands.
pub fn measuring(src: &MotionClip, rng: &mut Rng) -> MotionClip {
    let upper = seg(&src.frames, 1, 3, 0.3);
    let fore = seg(&src.frames, 3, 5, 0.27);
    let lean_rad = rng.uniform_in(0.26, 0.7);
    let height_m = rng.uniform_in(0.8, 1.3);
    let (lo, hi) = (rng.uniform_in(0.15, 0.3), rng.uniform_in(0.6, 1.0));
    let open = hand_opening(&src.frames);
    let bodies = body_frames(&src.frames);
    let frames = src
        .frames
        .iter()
        .zip(&bodies)
        .zip(&open)
        .map(|((f, &(pelvis, left, fwd)), &o)| {
            let mut out = *f;
            for j in [0, 1, 2] {
                out[j] = f[j].map(|p| lean(p, pelvis, left, lean_rad));
            }
            let spread = lo + (hi - lo) * o;
            let centre = add([pelvis[0], pelvis[1], height_m], mul(fwd, 0.45));
            for (sh, el, wr, side) in [(1usize, 3usize, 5usize, 1.0f64), (2, 4, 6, -1.0)] {
                let Some(shoulder) = out[sh] else { continue };
                let wrist = add(centre, mul(left, side * spread * 0.5));
                let wrist = within_reach(shoulder, wrist, upper + fore);
                let elbow = ik(shoulder, wrist, upper, fore, add([0.0, 0.0, -1.0], mul(left, side * 0.5)));
                out[el] = Some(elbow);
                out[wr] = Some(wrist);
            }
            out
        })
        .collect();
    clip(src, "measuring", frames)
}

/// Climbing a ladder from a clip of a walking person.
pub fn climbing_ladder(src: &MotionClip, rng: &mut Rng) -> MotionClip {
    let thigh = seg(&src.frames, 7, 9, 0.42);
    let shin = seg(&src.frames, 9, 11, 0.42);
    let upper = seg(&src.frames, 1, 3, 0.3);
    let fore = seg(&src.frames, 3, 5, 0.27);
    let pitch = rng.uniform_in(0.4, 0.6);
    let bodies = body_frames(&src.frames);
    let Some(&(p0, _, _)) = bodies.first() else { return clip(src, "climbing_ladder", Vec::new()) };
    // The walk's overall direction: first to last pelvis.
    let p1 = bodies.last().map_or(p0, |b| b.0);
    let dir = {
        let d = [p1[0] - p0[0], p1[1] - p0[1], 0.0];
        let n = norm(d);
        if n > 0.1 { mul(d, 1.0 / n) } else { bodies[0].2 }
    };
    let left = [-dir[1], dir[0], 0.0];
    let frames = src
        .frames
        .iter()
        .zip(&bodies)
        .map(|(f, &(pelvis, _, _))| {
            let progress = (pelvis[0] - p0[0]) * dir[0] + (pelvis[1] - p0[1]) * dir[1];
            let rise = pitch * progress.abs();
            let lateral = (pelvis[0] - p0[0]) * left[0] + (pelvis[1] - p0[1]) * left[1];
            let new_pelvis = add(add([p0[0], p0[1], pelvis[2] + rise], mul(left, lateral * 0.3)), mul(dir, 0.05));
            let shift = sub(new_pelvis, pelvis);
            let mut out: Positions = [None; NUM_JOINTS];
            for j in [0, 1, 2, 7, 8] {
                out[j] = f[j].map(|p| add(p, shift));
            }
            // Feet: how far ahead of the pelvis the real step put each foot becomes its lift.
            let mut ahead = [0.0; 2];
            for (i, (hip_j, knee_j, ank_j, toe_j)) in
                [(7usize, 9usize, 11usize, 13usize), (8, 10, 12, 14)].into_iter().enumerate()
            {
                let (Some(hip), Some(ank)) = (out[hip_j], f[ank_j]) else { continue };
                let a = (ank[0] - pelvis[0]) * dir[0] + (ank[1] - pelvis[1]) * dir[1];
                ahead[i] = a;
                let lift = (a + 0.1).max(0.0) * 1.2;
                let side = (ank[0] - pelvis[0]) * left[0] + (ank[1] - pelvis[1]) * left[1];
                let ankle = add(
                    add([new_pelvis[0], new_pelvis[1], new_pelvis[2] - thigh - shin + 0.05 + lift], mul(dir, 0.12)),
                    mul(left, side),
                );
                let knee = ik(hip, ankle, thigh, shin, dir);
                out[knee_j] = Some(knee);
                out[ank_j] = Some(ankle);
                out[toe_j] = Some(add(ankle, add(mul(dir, 0.14), [0.0, 0.0, -0.04])));
            }
            // Hands alternate with the feet: the hand opposite the higher foot reaches up.
            let phase = ((ahead[0] - ahead[1]) * 4.0).clamp(-1.0, 1.0);
            for (sh, el, wr, reach_up, side) in [(1usize, 3usize, 5usize, -phase, 1.0f64), (2, 4, 6, phase, -1.0)] {
                let Some(shoulder) = out[sh] else { continue };
                let up = 0.15 + 0.3 * (0.5 + 0.5 * reach_up);
                let wrist =
                    add(add([shoulder[0], shoulder[1], shoulder[2] + up], mul(dir, 0.35)), mul(left, side * -0.05));
                let wrist = within_reach(shoulder, wrist, upper + fore);
                out[el] = Some(ik(shoulder, wrist, upper, fore, add([0.0, 0.0, -1.0], mul(left, side))));
                out[wr] = Some(wrist);
            }
            out
        })
        .collect();
    clip(src, "climbing_ladder", frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn standing_clip(n: usize) -> MotionClip {
        let frames = (0..n)
            .map(|i| {
                let t = i as f64 / 30.0;
                let w = 0.2 + 0.15 * (t * 3.0).sin();
                let body: [[f64; 3]; NUM_JOINTS] = [
                    [0.1, 0.0, 1.6],
                    [0.0, 0.2, 1.4],
                    [0.0, -0.2, 1.4],
                    [0.1, 0.25, 1.15],
                    [0.1, -0.25, 1.15],
                    [0.3, w, 1.1],
                    [0.3, -w, 1.1],
                    [0.0, 0.1, 0.9],
                    [0.0, -0.1, 0.9],
                    [0.05, 0.1, 0.5],
                    [0.05, -0.1, 0.5],
                    [0.0, 0.1, 0.08],
                    [0.0, -0.1, 0.08],
                    [0.2, 0.1, 0.0],
                    [0.2, -0.1, 0.0],
                ];
                std::array::from_fn(|j| Some([body[j][0] + 0.3 * t, body[j][1], body[j][2]]))
            })
            .collect();
        MotionClip { source: "t".into(), subject: "s".into(), label: "x".into(), fps: 30.0, frames }
    }

    #[test]
    fn kneeling_lowers_the_pelvis_and_puts_a_knee_down() {
        let c = kneeling(&standing_clip(60), &mut Rng::new(1));
        for f in &c.frames {
            let pelvis = mid(f[7], f[8]).unwrap();
            assert!(pelvis[2] < 0.6, "pelvis {pelvis:?}");
            assert!(f[9].unwrap()[2] < 0.1, "left knee on the floor");
        }
        assert!(c.source.starts_with("synthetic:"));
    }

    #[test]
    fn ladder_rises_and_measuring_keeps_segments() {
        let c = climbing_ladder(&standing_clip(90), &mut Rng::new(2));
        let z0 = mid(c.frames[0][7], c.frames[0][8]).unwrap()[2];
        let z1 = mid(c.frames[89][7], c.frames[89][8]).unwrap()[2];
        assert!(z1 - z0 > 0.3, "rose {}", z1 - z0);
        let m = measuring(&standing_clip(60), &mut Rng::new(3));
        for f in &m.frames {
            let ua = norm(sub(f[3].unwrap(), f[1].unwrap()));
            assert!((ua - 0.27).abs() < 0.05, "upper arm {ua}");
        }
    }
}
