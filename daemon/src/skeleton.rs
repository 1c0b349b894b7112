//! The 15 joints every part of hrc-guard speaks (DESIGN.md's order), and the per-frame pose types:
//! a 2D pose as one camera's detector reports it, and a fused 3D pose with per-joint uncertainty.
//!
//! A joint a source lacks is `None`, never invented.

/// Number of joints in hrc-guard's skeleton.
pub const NUM_JOINTS: usize = 15;

/// The joints, in DESIGN.md's order (the discriminant is the index).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Joint {
    /// Nose.
    Nose = 0,
    /// Left shoulder.
    LShoulder,
    /// Right shoulder.
    RShoulder,
    /// Left elbow.
    LElbow,
    /// Right elbow.
    RElbow,
    /// Left wrist.
    LWrist,
    /// Right wrist.
    RWrist,
    /// Left hip.
    LHip,
    /// Right hip.
    RHip,
    /// Left knee.
    LKnee,
    /// Right knee.
    RKnee,
    /// Left ankle.
    LAnkle,
    /// Right ankle.
    RAnkle,
    /// Left foot (toe).
    LFoot,
    /// Right foot (toe).
    RFoot,
}

impl Joint {
    /// All joints in index order.
    pub const ALL: [Joint; NUM_JOINTS] = [
        Joint::Nose,
        Joint::LShoulder,
        Joint::RShoulder,
        Joint::LElbow,
        Joint::RElbow,
        Joint::LWrist,
        Joint::RWrist,
        Joint::LHip,
        Joint::RHip,
        Joint::LKnee,
        Joint::RKnee,
        Joint::LAnkle,
        Joint::RAnkle,
        Joint::LFoot,
        Joint::RFoot,
    ];

    /// The joint's index, 0..15.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// snake_case name, as used in JSON and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Joint::Nose => "nose",
            Joint::LShoulder => "left_shoulder",
            Joint::RShoulder => "right_shoulder",
            Joint::LElbow => "left_elbow",
            Joint::RElbow => "right_elbow",
            Joint::LWrist => "left_wrist",
            Joint::RWrist => "right_wrist",
            Joint::LHip => "left_hip",
            Joint::RHip => "right_hip",
            Joint::LKnee => "left_knee",
            Joint::RKnee => "right_knee",
            Joint::LAnkle => "left_ankle",
            Joint::RAnkle => "right_ankle",
            Joint::LFoot => "left_foot",
            Joint::RFoot => "right_foot",
        }
    }
}

/// Bones for drawing (pairs of joint indices).
pub const BONES: [(Joint, Joint); 14] = [
    (Joint::LShoulder, Joint::RShoulder),
    (Joint::LShoulder, Joint::LElbow),
    (Joint::LElbow, Joint::LWrist),
    (Joint::RShoulder, Joint::RElbow),
    (Joint::RElbow, Joint::RWrist),
    (Joint::LShoulder, Joint::LHip),
    (Joint::RShoulder, Joint::RHip),
    (Joint::LHip, Joint::RHip),
    (Joint::LHip, Joint::LKnee),
    (Joint::LKnee, Joint::LAnkle),
    (Joint::LAnkle, Joint::LFoot),
    (Joint::RHip, Joint::RKnee),
    (Joint::RKnee, Joint::RAnkle),
    (Joint::RAnkle, Joint::RFoot),
];

/// One joint as a 2D detector reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint2D {
    /// Pixel x (distorted image, as detected).
    pub x_px: f64,
    /// Pixel y.
    pub y_px: f64,
    /// Detector confidence in [0, 1].
    pub confidence: f64,
}

/// One camera's view of one person at one instant: each joint detected or missing.
pub type Pose2D = [Option<Keypoint2D>; NUM_JOINTS];

/// The empty 2D pose (no joint detected).
pub const EMPTY_POSE2D: Pose2D = [None; NUM_JOINTS];

/// Joint positions in metres (world frame), `None` where missing: ground truth and references.
pub type Positions = [Option<[f64; 3]>; NUM_JOINTS];

/// One fused joint in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint3D {
    /// Position, metres (world frame, Z up).
    pub position_m: [f64; 3],
    /// Covariance of the position, m^2 (row-major 3x3).
    pub covariance_m2: [[f64; 3]; 3],
    /// Confidence in [0, 1]: how well the views that saw the joint agree, and how many did.
    pub confidence: f64,
}

impl Joint3D {
    /// A joint from a position and a covariance matrix.
    pub fn from_estimate(
        position_m: &nalgebra::Vector3<f64>,
        covariance_m2: &nalgebra::Matrix3<f64>,
        confidence: f64,
    ) -> Self {
        Joint3D {
            position_m: [position_m.x, position_m.y, position_m.z],
            covariance_m2: std::array::from_fn(|r| std::array::from_fn(|c| covariance_m2[(r, c)])),
            confidence,
        }
    }

    /// The largest standard deviation along any axis of the covariance's ellipsoid, metres (the
    /// square root of its largest eigenvalue): the figure a distance margin must cover.
    pub fn std_max_m(&self) -> f64 {
        let m = nalgebra::Matrix3::from_fn(|r, c| self.covariance_m2[r][c]);
        let ev = nalgebra::SymmetricEigen::new(m).eigenvalues;
        ev.max().max(0.0).sqrt()
    }
}

/// One person's fused 3D pose at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose3D {
    /// Monotonic nanoseconds of the estimate.
    pub timestamp_ns: u64,
    /// Each joint, or `None` where the fusion has no estimate.
    pub joints: [Option<Joint3D>; NUM_JOINTS],
}

impl Pose3D {
    /// A pose with no joints.
    pub const fn empty(timestamp_ns: u64) -> Self {
        Pose3D { timestamp_ns, joints: [None; NUM_JOINTS] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_follow_design_order() {
        for (i, j) in Joint::ALL.iter().enumerate() {
            assert_eq!(j.index(), i);
        }
        assert_eq!(Joint::RFoot.index(), NUM_JOINTS - 1);
    }

    #[test]
    fn std_max_is_the_largest_axis() {
        let j = Joint3D {
            position_m: [0.0; 3],
            covariance_m2: [[1e-4, 0.0, 0.0], [0.0, 4e-4, 0.0], [0.0, 0.0, 9e-4]],
            confidence: 1.0,
        };
        assert!((j.std_max_m() - 0.03).abs() < 1e-12);
    }
}
