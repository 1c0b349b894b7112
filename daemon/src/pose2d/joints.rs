//! BlazePose's 33 landmarks onto hrc-guard's 15 joints (DESIGN.md order), with the landmark's
//! visibility as the joint's confidence. The foot is BlazePose's foot index (toe) point.

use super::landmarks::Landmark;
use crate::skeleton::{Joint, Keypoint2D, NUM_JOINTS};

/// The BlazePose landmark index of each of the 15 joints, in [`Joint::ALL`] order.
pub const BLAZEPOSE_INDEX: [usize; NUM_JOINTS] = [0, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28, 31, 32];

/// The 15 joints in pixels of an image of `width` x `height`.
pub fn to_joints(landmarks: &[Landmark], width: u32, height: u32) -> [Keypoint2D; NUM_JOINTS] {
    std::array::from_fn(|j| {
        let lm = landmarks[BLAZEPOSE_INDEX[j]];
        Keypoint2D {
            x_px: lm.x as f64 * width as f64,
            y_px: lm.y as f64 * height as f64,
            confidence: lm.visibility.clamp(0.0, 1.0) as f64,
        }
    })
}

/// Name of the BlazePose landmark a joint comes from (for logs and docs).
pub fn source_name(j: Joint) -> &'static str {
    const NAMES: [&str; NUM_JOINTS] = [
        "nose",
        "left_shoulder",
        "right_shoulder",
        "left_elbow",
        "right_elbow",
        "left_wrist",
        "right_wrist",
        "left_hip",
        "right_hip",
        "left_knee",
        "right_knee",
        "left_ankle",
        "right_ankle",
        "left_foot_index",
        "right_foot_index",
    ];
    NAMES[j.index()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mapping_picks_the_named_landmarks_and_scales_to_pixels() {
        let mut lms = [Landmark::default(); 33];
        for (i, l) in lms.iter_mut().enumerate() {
            l.x = i as f32 / 100.0;
            l.y = 0.5;
            l.visibility = 0.9;
        }
        let j = to_joints(&lms, 1000, 200);
        assert_eq!(j[Joint::Nose.index()].x_px.round(), 0.0);
        assert_eq!(j[Joint::RWrist.index()].x_px.round(), 160.0);
        assert_eq!(j[Joint::LFoot.index()].x_px.round(), 310.0);
        assert_eq!(j[Joint::RFoot.index()].y_px, 100.0);
        assert!((j[Joint::LHip.index()].confidence - 0.9).abs() < 1e-6);
        assert_eq!(source_name(Joint::RFoot), "right_foot_index");
    }
}
