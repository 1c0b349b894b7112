//! Sanity check of ground truth before it scores anything: a ground-truth joint whose every bone is
//! far from that person's usual length is a failure of the ground truth's own reconstruction, not a
//! place where a method erred.
//!
//! Why: CMU Panoptic's `hdPose3d_stage1_coco19` is itself a multi-view reconstruction. On
//! 160906_band1 a few low-confidence joints are pulled towards the world origin for a frame (a
//! shin 66 cm long where that person's is 42 cm, a knee and an ankle 3 cm apart). Detections
//! simulated from such a joint agree across views on a point the body cannot reach in 33 ms; a
//! filter that refuses the jump is right about the body and is charged hundreds of millimetres for
//! it. The evaluation reports both figures: over the joints this check keeps (`mpjpe_mean_mm`) and
//! over every visible ground-truth joint (`mpjpe_mean_mm_all_gt`), and lists what it set aside.
//!
//! The rule, per person over the whole sequence: each bone of [`BONES`] gets its median length
//! over the frames where both ends are visible (at least [`MIN_SAMPLES`] of them). In a frame, a
//! joint is implausible when it has at least one such bone with its other end visible and *every*
//! one of them is off its median by more than [`MAX_BONE_DEVIATION`]. "Every" puts the blame on
//! the joint that moved: a wrong ankle spoils the shin only, so the knee (whose thigh is fine)
//! stays, and the ankle (whose only bone is the shin) goes.

use std::collections::{BTreeMap, BTreeSet};

use crate::io::panoptic_gt::GtFrame;
use crate::skeleton::{BONES, NUM_JOINTS};

/// A bone longer or shorter than its median by more than this share marks its joints.
pub const MAX_BONE_DEVIATION: f64 = 0.3;

/// Frames a bone must be seen in before its median is trusted.
pub const MIN_SAMPLES: usize = 3;

/// Ground-truth joints set aside: (index of the frame in the sequence, body id, joint).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GtDoubts {
    set: BTreeSet<(usize, i64, usize)>,
}

impl GtDoubts {
    /// Whether joint `joint` of body `body` in frame number `frame` (its index in the sequence) is
    /// set aside.
    pub fn contains(&self, frame: usize, body: i64, joint: usize) -> bool {
        self.set.contains(&(frame, body, joint))
    }

    /// How many joint-frames are set aside.
    pub fn len(&self) -> usize {
        self.set.len()
    }

    /// Whether nothing is set aside.
    pub fn is_empty(&self) -> bool {
        self.set.is_empty()
    }

    /// The set-aside joint-frames in order.
    pub fn iter(&self) -> impl Iterator<Item = &(usize, i64, usize)> {
        self.set.iter()
    }
}

fn length(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The implausible ground-truth joints of a sequence.
pub fn implausible_joints(frames: &[GtFrame]) -> GtDoubts {
    let mut lengths: BTreeMap<(i64, usize), Vec<f64>> = BTreeMap::new();
    for f in frames {
        for (id, pose) in &f.bodies {
            for (b, (p, q)) in BONES.iter().enumerate() {
                if let (Some(p), Some(q)) = (pose[*p as usize], pose[*q as usize]) {
                    lengths.entry((*id, b)).or_default().push(length(&p, &q));
                }
            }
        }
    }
    let medians: BTreeMap<(i64, usize), f64> = lengths
        .into_iter()
        .filter(|(_, v)| v.len() >= MIN_SAMPLES)
        .map(|(k, v)| (k, super::median(&v)))
        .filter(|(_, m)| *m > 0.0)
        .collect();
    let mut doubts = GtDoubts::default();
    for (i, f) in frames.iter().enumerate() {
        for (id, pose) in &f.bodies {
            let (mut bones, mut off) = ([0usize; NUM_JOINTS], [0usize; NUM_JOINTS]);
            for (b, (p, q)) in BONES.iter().enumerate() {
                let (p, q) = (*p as usize, *q as usize);
                let (Some(pp), Some(qq), Some(m)) = (pose[p], pose[q], medians.get(&(*id, b))) else { continue };
                let bad = (length(&pp, &qq) / m - 1.0).abs() > MAX_BONE_DEVIATION;
                for j in [p, q] {
                    bones[j] += 1;
                    off[j] += usize::from(bad);
                }
            }
            for j in 0..NUM_JOINTS {
                if bones[j] > 0 && off[j] == bones[j] {
                    doubts.set.insert((i, *id, j));
                }
            }
        }
    }
    doubts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{Joint, Positions};

    /// A standing person, metres, without nose and feet.
    fn person(dx: f64) -> Positions {
        let mut p: Positions = [None; NUM_JOINTS];
        // (left joint, right joint, |x|, z): a symmetric standing pose.
        let sides = [
            (Joint::LShoulder, Joint::RShoulder, 0.2, 1.45),
            (Joint::LElbow, Joint::RElbow, 0.25, 1.15),
            (Joint::LWrist, Joint::RWrist, 0.27, 0.9),
            (Joint::LHip, Joint::RHip, 0.12, 0.95),
            (Joint::LKnee, Joint::RKnee, 0.13, 0.5),
            (Joint::LAnkle, Joint::RAnkle, 0.13, 0.08),
        ];
        for (l, r, x, z) in sides {
            p[l as usize] = Some([x + dx, 0.0, z]);
            p[r as usize] = Some([-x + dx, 0.0, z]);
        }
        p
    }

    fn frames(n: usize, edit: impl Fn(usize, &mut Positions)) -> Vec<GtFrame> {
        (0..n)
            .map(|i| {
                let mut p = person(0.01 * i as f64);
                edit(i, &mut p);
                GtFrame { frame: i as u64, timestamp_ns: i as u64 * 33_366_700, bodies: vec![(7, p)] }
            })
            .collect()
    }

    #[test]
    fn a_clean_sequence_keeps_every_joint() {
        assert!(implausible_joints(&frames(10, |_, _| ())).is_empty());
    }

    #[test]
    fn an_ankle_pulled_away_is_set_aside_and_its_knee_is_not() {
        let f = frames(10, |i, p| {
            if i == 4 {
                p[Joint::RAnkle as usize] = Some([-0.45, 0.3, 0.05]);
            }
        });
        let d = implausible_joints(&f);
        assert_eq!(d.iter().copied().collect::<Vec<_>>(), vec![(4, 7, Joint::RAnkle as usize)]);
    }

    #[test]
    fn a_leg_collapsed_to_the_origin_sets_aside_knee_and_ankle() {
        let f = frames(10, |i, p| {
            if i == 9 {
                p[Joint::RKnee as usize] = Some([0.01, 0.0, 0.02]);
                p[Joint::RAnkle as usize] = Some([0.0, 0.01, 0.0]);
            }
        });
        let d = implausible_joints(&f);
        assert!(d.contains(9, 7, Joint::RKnee as usize) && d.contains(9, 7, Joint::RAnkle as usize), "{d:?}");
        assert!(!d.contains(9, 7, Joint::RHip as usize), "the hip's other bones are fine: {d:?}");
        assert_eq!(d.len(), 2);
    }

    #[test]
    fn a_person_seen_too_rarely_is_not_judged() {
        let f = frames(2, |i, p| {
            if i == 1 {
                p[Joint::LWrist as usize] = Some([3.0, 3.0, 3.0]);
            }
        });
        assert!(implausible_joints(&f).is_empty(), "two frames give no trusted median");
    }
}
