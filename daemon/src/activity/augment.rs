//! Training-only variants of a real clip, so that 19 recorded people look like more: the same
//! motion mirrored left-right (a left-handed hammerer is still hammering), played 0.8-1.25x as
//! fast (people work at their own pace), and the body scaled 0.9-1.1x (people differ in size).
//! Each is a physically possible person doing the same thing; none is a new recording, so variants
//! are only ever made of training subjects' clips and never scored (`train --augment`).

use std::collections::BTreeSet;

use super::dataset::{LabelledClip, pad};
use crate::io::motion::{MotionClip, resample};
use crate::rng::Rng;
use crate::skeleton::Positions;

/// Left/right joint pairs (DESIGN.md's order: nose, then shoulders, elbows, wrists, hips, knees,
/// ankles, feet, left first).
const PAIRS: [(usize, usize); 7] = [(1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14)];

/// How one variant differs from its clip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variant {
    /// Left and right swapped, the world's Y negated.
    pub mirror: bool,
    /// Playback speed (1 = as recorded).
    pub speed: f64,
    /// Body size (1 = as recorded; about the floor, so the feet stay on it).
    pub scale: f64,
}

impl Variant {
    /// A random variant: mirrored half the time, speed 0.8-1.25 (log-uniform), size 0.9-1.1.
    pub fn random(rng: &mut Rng) -> Variant {
        Variant {
            mirror: rng.chance(0.5),
            speed: (rng.uniform_in(0.8f64.ln(), 1.25f64.ln())).exp(),
            scale: rng.uniform_in(0.9, 1.1),
        }
    }
}

/// The clip as `v` changes it; `source` gains `#aug<k>` so that it is told apart from the original.
pub fn apply(clip: &MotionClip, v: Variant, k: usize) -> MotionClip {
    let mut frames: Vec<Positions> = clip
        .frames
        .iter()
        .map(|f| {
            let mut g: Positions = *f;
            if v.mirror {
                for (l, r) in PAIRS {
                    g.swap(l, r);
                }
            }
            for p in g.iter_mut().flatten() {
                if v.mirror {
                    p[1] = -p[1];
                }
                // The importers put the floor at Z = 0 (`motion::ground`), so scaling about the
                // origin keeps the feet on the floor; the placement re-centres X and Y.
                for c in p.iter_mut() {
                    *c *= v.scale;
                }
            }
            g
        })
        .collect();
    if (v.speed - 1.0).abs() > 1e-9 && frames.len() > 1 {
        // Recorded at `fps`, played `speed` times as fast: frame i is at i / (fps * speed).
        let times: Vec<f64> = (0..frames.len()).map(|i| i as f64 / (clip.fps * v.speed)).collect();
        frames = resample(&times, &frames, clip.fps, 1.5 / (clip.fps * v.speed));
    }
    MotionClip {
        source: format!("{}#aug{k}", clip.source),
        subject: clip.subject.clone(),
        label: clip.label.clone(),
        fps: clip.fps,
        frames,
    }
}

/// `per_clip` random variants of every clip whose subject is not in `held_out` (the validation and
/// test subjects), deterministic for `seed`. A faster variant of a clip near the shortest usable
/// length may fall under it and is dropped.
pub fn training_variants(
    clips: &[LabelledClip],
    held_out: &BTreeSet<&str>,
    per_clip: usize,
    seed: u64,
) -> Vec<LabelledClip> {
    let mut rng = Rng::new(seed ^ 0xA06_3E17);
    let mut out = Vec::new();
    for c in clips.iter().filter(|c| !held_out.contains(c.clip.subject.as_str())) {
        for k in 0..per_clip {
            let v = Variant::random(&mut rng);
            if let Ok(clip) = pad(apply(&c.clip, v, k)) {
                out.push(LabelledClip { clip, class: c.class, synthetic: c.synthetic });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(n: usize) -> MotionClip {
        // The left wrist rises over the clip; everything else stands still.
        let frames = (0..n)
            .map(|i| {
                let mut f: Positions = std::array::from_fn(|j| Some([0.0, if j % 2 == 1 { 0.2 } else { -0.2 }, 1.0]));
                f[5] = Some([0.3, 0.25, 1.0 + i as f64 / n as f64]);
                f[13] = Some([0.1, 0.1, 0.0]);
                f
            })
            .collect();
        MotionClip { source: "t:1".into(), subject: "t:s1".into(), label: "walk".into(), fps: 30.0, frames }
    }

    #[test]
    fn mirror_swaps_sides_and_flips_y() {
        let c = clip(60);
        let m = apply(&c, Variant { mirror: true, speed: 1.0, scale: 1.0 }, 0);
        assert_eq!(m.frames.len(), 60);
        // The rising wrist is now the right one, on the other side.
        let w = m.frames[59][6].unwrap();
        assert!((w[1] + 0.25).abs() < 1e-12 && (w[2] - c.frames[59][5].unwrap()[2]).abs() < 1e-12);
        // The left wrist is the old right one (y -0.2), mirrored.
        assert_eq!(m.frames[10][5].unwrap(), [0.0, 0.2, 1.0]);
        assert_eq!(m.source, "t:1#aug0");
        assert_eq!(m.subject, c.subject);
    }

    #[test]
    fn speed_changes_length_and_scale_keeps_the_floor() {
        let c = clip(60);
        let fast = apply(&c, Variant { mirror: false, speed: 1.25, scale: 1.0 }, 1);
        assert!((fast.frames.len() as i64 - 48).abs() <= 1, "{}", fast.frames.len());
        let slow = apply(&c, Variant { mirror: false, speed: 0.8, scale: 1.0 }, 2);
        assert!((slow.frames.len() as i64 - 74).abs() <= 1, "{}", slow.frames.len());
        // The wrist ends where it ended, only sooner or later.
        let end = |m: &MotionClip| m.frames.last().unwrap()[5].unwrap()[2];
        assert!((end(&fast) - end(&c)).abs() < 0.03 && (end(&slow) - end(&c)).abs() < 0.03);
        let big = apply(&c, Variant { mirror: false, speed: 1.0, scale: 1.1 }, 3);
        assert_eq!(big.frames[0][13].unwrap()[2], 0.0);
        assert!((big.frames[0][0].unwrap()[2] - 1.1).abs() < 1e-12);
    }

    #[test]
    fn variants_are_made_of_training_subjects_only() {
        let mut a = clip(120);
        a.subject = "t:train".into();
        let mut b = clip(120);
        b.subject = "t:test".into();
        let clips =
            [LabelledClip { clip: a, class: 3, synthetic: false }, LabelledClip { clip: b, class: 4, synthetic: true }];
        let held: BTreeSet<&str> = ["t:test"].into();
        let v = training_variants(&clips, &held, 3, 1);
        assert_eq!(v.len(), 3);
        assert!(v.iter().all(|c| c.clip.subject == "t:train" && c.class == 3 && !c.synthetic));
        let again = training_variants(&clips, &held, 3, 1);
        assert!(v.iter().zip(&again).all(|(x, y)| x.clip == y.clip), "deterministic for the seed");
    }

    #[test]
    fn random_variants_stay_in_their_ranges() {
        let mut rng = Rng::new(7);
        let vs: Vec<Variant> = (0..200).map(|_| Variant::random(&mut rng)).collect();
        assert!(vs.iter().all(|v| (0.8 - 1e-9..=1.25 + 1e-9).contains(&v.speed) && (0.9..=1.1).contains(&v.scale)));
        let mirrored = vs.iter().filter(|v| v.mirror).count();
        assert!((70..130).contains(&mirrored), "{mirrored}");
    }
}
