//! Fusion: per-camera 2D poses of one person -> one 3D pose with per-joint covariance and
//! confidence. The particle filter is the product; plain DLT and the Pose2Sim strategy are the
//! baselines, behind the same [`Fusion`] trait so the evaluation runs all three through one path.

pub mod baselines;
pub mod observations;
pub mod particle_filter;
pub mod triangulate;

pub use baselines::{DltFusion, DltMode};
pub use particle_filter::ParticleFilter;

use crate::skeleton::{Pose2D, Pose3D};
use triangulate::RobustDltConfig;

/// A fusion method for one person.
pub trait Fusion {
    /// The method's name in reports (`particle_filter`, `dlt`, `dlt_robust`).
    fn name(&self) -> &'static str;
    /// One camera's 2D pose of the person, taken at `timestamp_ns` (monotonic ns).
    fn update(&mut self, camera: usize, timestamp_ns: u64, pose: &Pose2D);
    /// The current 3D estimate.
    fn estimate(&self) -> Pose3D;
    /// Forgets the person (a new track starts from nothing).
    fn reset(&mut self);
}

/// The particle filter's motion model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// Pure random walk (the paper's model).
    RandomWalk,
    /// Random walk around a drift at the joint's estimated velocity; `smoothing` in [0, 1) is the
    /// weight of the previous velocity in its exponential average.
    ConstantVelocityDrift {
        /// Weight of the previous velocity estimate.
        smoothing: f64,
    },
}

/// Settings of the fusion methods. The defaults are the ones measured in the README.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionConfig {
    /// Particles per joint (the pool is `15 x` this, fixed at start-up).
    pub particles_per_joint: usize,
    /// Standard deviation of a detection around the true joint, px (the likelihood's core).
    pub sigma_px: f64,
    /// Share of detections that are outliers even at full confidence.
    pub outlier_probability: f64,
    /// Detections below this confidence are ignored.
    pub min_confidence: f64,
    /// Random-walk diffusion: the position's standard deviation grows by this times sqrt(dt).
    pub diffusion_m_per_sqrt_s: f64,
    /// The motion model.
    pub motion: Motion,
    /// Cap on the drift speed, m/s.
    pub max_speed_m_s: f64,
    /// Fastest a joint is believed to move when two views alone claim it jumped, m/s.
    pub max_jump_speed_m_s: f64,
    /// Slack on that jump, m.
    pub jump_margin_m: f64,
    /// Farthest a joint may start from the median of the person's other joints, m.
    pub max_body_extent_m: f64,
    /// Views at most this old are triangulated together, ms.
    pub observation_window_ms: f64,
    /// A joint with no agreeing view for this long is lost (reported missing), ms.
    pub lost_after_ms: f64,
    /// Consecutive disagreeing views after which the filter checks whether the views agree on
    /// another point (and restarts the joint there if they do).
    pub reinit_after_rejections: u32,
    /// Resample when the effective sample size falls below this share of the particles.
    pub resample_below_ess: f64,
    /// Kernel jitter after resampling, as a share of the cloud's standard deviation.
    pub jitter_bandwidth: f64,
    /// Smallest jitter, m (keeps a collapsed cloud alive).
    pub jitter_floor_m: f64,
    /// Added to a new cloud's spread, m.
    pub init_floor_m: f64,
    /// How joints are triangulated to start (and the robust DLT baseline).
    pub init: RobustDltConfig,
    /// Seed of the filter's random numbers.
    pub seed: u64,
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            particles_per_joint: 256,
            sigma_px: 4.0,
            outlier_probability: 0.1,
            min_confidence: 0.05,
            diffusion_m_per_sqrt_s: 0.07,
            motion: Motion::ConstantVelocityDrift { smoothing: 0.8 },
            max_speed_m_s: 3.0,
            max_jump_speed_m_s: 5.0,
            jump_margin_m: 0.05,
            max_body_extent_m: 1.5,
            observation_window_ms: 20.0,
            lost_after_ms: 500.0,
            reinit_after_rejections: 1,
            resample_below_ess: 0.5,
            jitter_bandwidth: 0.2,
            jitter_floor_m: 0.0005,
            init_floor_m: 0.005,
            init: RobustDltConfig::default(),
            seed: 1,
        }
    }
}
