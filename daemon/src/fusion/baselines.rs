//! The two triangulation baselines behind the [`Fusion`] trait: plain DLT over every view, and
//! the Pose2Sim strategy. Neither has memory beyond the latest view per camera, so each frame set
//! is triangulated on its own.

use calibration::Rig;

use super::observations::ObservationCache;
use super::triangulate::{RobustDltConfig, covariance, dlt, dlt_robust};
use super::{Fusion, FusionConfig};
use crate::skeleton::{Joint3D, NUM_JOINTS, Pose2D, Pose3D};

/// Which baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DltMode {
    /// Unweighted DLT over every view that has the joint.
    Plain,
    /// Pose2Sim: weighted DLT, dropping the worst camera while reprojection > threshold.
    Robust,
}

/// A triangulation baseline.
#[derive(Debug, Clone)]
pub struct DltFusion {
    mode: DltMode,
    rig: Rig,
    cache: ObservationCache,
    sigma_px: f64,
    window_ns: u64,
    robust: RobustDltConfig,
    now_ns: u64,
}

impl DltFusion {
    /// A baseline over `rig`'s cameras; `cfg` gives the pixel noise (for the covariance), the
    /// window of views triangulated together and the Pose2Sim thresholds.
    pub fn new(rig: &Rig, mode: DltMode, cfg: &FusionConfig) -> Self {
        DltFusion {
            mode,
            rig: rig.clone(),
            cache: ObservationCache::new(rig.cameras.len()),
            sigma_px: cfg.sigma_px,
            window_ns: (cfg.observation_window_ms * 1e6) as u64,
            robust: cfg.init,
            now_ns: 0,
        }
    }
}

impl Fusion for DltFusion {
    fn name(&self) -> &'static str {
        match self.mode {
            DltMode::Plain => "dlt",
            DltMode::Robust => "dlt_robust",
        }
    }

    fn update(&mut self, camera: usize, timestamp_ns: u64, pose: &Pose2D) {
        // Plain DLT takes any detection, as a naive system would; the robust one filters by
        // confidence itself.
        self.cache.store(camera, timestamp_ns, pose, f64::MIN_POSITIVE);
        self.now_ns = self.now_ns.max(timestamp_ns);
    }

    fn estimate(&self) -> Pose3D {
        let mut out = Pose3D::empty(self.now_ns);
        for j in 0..NUM_JOINTS {
            let (views, _) = self.cache.views(&self.rig, j, self.now_ns, self.window_ns);
            let all = if views.len() >= 32 { u32::MAX } else { (1u32 << views.len()) - 1 };
            let (point, mask) = match self.mode {
                DltMode::Plain => match dlt(&views, all, false) {
                    Some(p) => (p, all),
                    None => continue,
                },
                DltMode::Robust => match dlt_robust(&views, &self.robust) {
                    Some(t) => (t.point, t.mask),
                    None => continue,
                },
            };
            let cov = covariance(&views, mask, &point, self.sigma_px).unwrap_or_else(nalgebra::Matrix3::identity);
            let (mut sum, mut n) = (0.0, 0usize);
            for (_, v) in views.iter().enumerate().filter(|(i, _)| mask & (1 << i) != 0) {
                sum += v.confidence;
                n += 1;
            }
            let confidence = sum / n.max(2) as f64;
            out.joints[j] = Some(Joint3D::from_estimate(&point.coords, &cov, confidence.clamp(0.0, 1.0)));
        }
        out
    }

    fn reset(&mut self) {
        self.cache.clear();
        self.now_ns = 0;
    }
}
