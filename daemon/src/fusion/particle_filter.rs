//! The particle filter that fuses per-camera 2D poses into one 3D pose.
//!
//! State layout (a choice, measured in the README): one independent 3-D particle cloud per joint,
//! not the paper's single 45-D particle per whole pose. With a random walk in 45 dimensions the
//! fraction of particles that land near the likelihood's peak falls like (sigma_lik/sigma_prior)^45,
//! so thousands of particles still degenerate; per joint it falls like the cube, and a few hundred
//! particles keep an effective sample size in the tens. Joints are coupled only through the shared
//! timestamps; the skeleton's bone lengths are not imposed (a later issue may add them).
//!
//! Motion: a random walk whose variance grows with the elapsed time (`diffusion^2 * dt`), around an
//! optional constant-velocity drift estimated from the filtered means. Every observation is applied
//! at its own timestamp (cameras need not be synchronous): the cloud is predicted to that time, then
//! weighted by that one view.
//!
//! Likelihood per view: a Gaussian core on the reprojection error plus a uniform outlier term over
//! the image, the inlier share scaled by the detection confidence. Missing joints and missing views
//! contribute nothing. Systematic resampling when the effective sample size falls below half, with a
//! small kernel jitter (regularised particle filter) so duplicates do not collapse the cloud.
//!
//! Everything is allocated in [`ParticleFilter::new`]; `update` and `estimate` do not allocate.

use calibration::Rig;
use nalgebra::{Matrix3, Point3, Vector3};

use super::observations::ObservationCache;
use super::triangulate::{RobustDltConfig, covariance, dlt_robust, mean_reprojection_px};
use super::{Fusion, FusionConfig, Motion};
use crate::rng::{NormalTable, Rng};
use crate::skeleton::{Joint3D, NUM_JOINTS, Pose2D, Pose3D};

/// One joint's particle cloud and bookkeeping.
#[derive(Debug, Clone)]
struct JointCloud {
    alive: bool,
    positions: Vec<[f64; 3]>,
    weights: Vec<f64>,
    scratch: Vec<[f64; 3]>,
    mean: Vector3<f64>,
    cov: Matrix3<f64>,
    velocity: Vector3<f64>,
    /// Mean and time at the last prediction that moved time forward (for the velocity).
    anchor: Option<(Vector3<f64>, u64)>,
    last_inlier_ns: u64,
    rejections: u32,
    /// One bit per recent update of this joint, 1 where the view disagreed with the cloud.
    reject_history: u8,
    /// A view disagreed; check, once enough current views are in, whether they agree elsewhere.
    check_pending: bool,
}

impl JointCloud {
    fn new(n: usize) -> Self {
        JointCloud {
            alive: false,
            positions: vec![[0.0; 3]; n],
            weights: vec![1.0 / n as f64; n],
            scratch: vec![[0.0; 3]; n],
            mean: Vector3::zeros(),
            cov: Matrix3::zeros(),
            velocity: Vector3::zeros(),
            anchor: None,
            last_inlier_ns: 0,
            rejections: 0,
            reject_history: 0,
            check_pending: false,
        }
    }

    fn kill(&mut self) {
        self.alive = false;
        self.anchor = None;
        self.velocity = Vector3::zeros();
        self.rejections = 0;
        self.reject_history = 0;
        self.check_pending = false;
    }

    fn recompute_moments(&mut self) {
        let mut m = Vector3::zeros();
        for (p, w) in self.positions.iter().zip(&self.weights) {
            m += Vector3::from(*p) * *w;
        }
        let mut c = Matrix3::zeros();
        for (p, w) in self.positions.iter().zip(&self.weights) {
            let d = Vector3::from(*p) - m;
            c += d * d.transpose() * *w;
        }
        self.mean = m;
        self.cov = c;
    }
}

/// The particle-filter fusion of one person.
#[derive(Debug, Clone)]
pub struct ParticleFilter {
    cfg: FusionConfig,
    rig: Rig,
    cache: ObservationCache,
    joints: Vec<JointCloud>,
    /// Per camera and joint: the last inlier responsibility and when (for the confidence).
    support: Vec<[(f64, Option<u64>); NUM_JOINTS]>,
    rng: Rng,
    normals: NormalTable,
    now_ns: Option<u64>,
    /// Consecutive frames dropped as older than the filter's time.
    late_frames: u32,
    image_area_px: Vec<f64>,
}

impl ParticleFilter {
    /// A filter for the cameras of `rig` with the pool size and model of `cfg`; all memory is taken
    /// here.
    pub fn new(rig: &Rig, cfg: FusionConfig) -> Self {
        let n = cfg.particles_per_joint.max(8);
        let cfg = FusionConfig { particles_per_joint: n, ..cfg };
        ParticleFilter {
            rng: Rng::new(cfg.seed),
            normals: NormalTable::default(),
            cache: ObservationCache::new(rig.cameras.len()),
            joints: (0..NUM_JOINTS).map(|_| JointCloud::new(n)).collect(),
            support: vec![[(0.0, None); NUM_JOINTS]; rig.cameras.len()],
            image_area_px: rig.cameras.iter().map(|c| (c.width_px as f64 * c.height_px as f64).max(1.0)).collect(),
            rig: rig.clone(),
            now_ns: None,
            late_frames: 0,
            cfg,
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &FusionConfig {
        &self.cfg
    }

    fn predict(&mut self, to_ns: u64) {
        let Some(now) = self.now_ns else {
            self.now_ns = Some(to_ns);
            return;
        };
        if to_ns <= now {
            return;
        }
        let dt = (to_ns - now) as f64 * 1e-9;
        let sigma = self.cfg.diffusion_m_per_sqrt_s * dt.sqrt();
        let lost_ns = (self.cfg.lost_after_ms * 1e6) as u64;
        for jc in self.joints.iter_mut() {
            if !jc.alive {
                continue;
            }
            if to_ns.saturating_sub(jc.last_inlier_ns) > lost_ns {
                jc.kill();
                continue;
            }
            if let Motion::ConstantVelocityDrift { smoothing } = self.cfg.motion {
                if let Some((m0, t0)) = jc.anchor {
                    let span = (now - t0) as f64 * 1e-9;
                    if span > 1e-4 {
                        let v = (jc.mean - m0) / span;
                        jc.velocity = jc.velocity * smoothing + v * (1.0 - smoothing);
                        let speed = jc.velocity.norm();
                        if speed > self.cfg.max_speed_m_s {
                            jc.velocity *= self.cfg.max_speed_m_s / speed;
                        }
                    }
                }
                jc.anchor = Some((jc.mean, now));
            }
            let drift = jc.velocity * dt;
            for p in jc.positions.iter_mut() {
                let z = self.normals.three(&mut self.rng);
                for k in 0..3 {
                    p[k] += drift[k] + sigma * z[k];
                }
            }
            jc.mean += drift;
            jc.cov += Matrix3::identity() * sigma * sigma;
        }
        self.now_ns = Some(to_ns);
    }

    /// (Re)starts a joint's cloud from a robust triangulation of the cached views; true on success.
    fn try_init(&mut self, j: usize, now_ns: u64) -> bool {
        let window_ns = (self.cfg.observation_window_ms * 1e6) as u64;
        let (views, _) = self.cache.views(&self.rig, j, now_ns, window_ns);
        let Some(tri) = dlt_robust(&views, &self.cfg.init) else { return false };
        if !self.near_the_body(j, &tri.point.coords) {
            return false;
        }
        let Some(cov) = covariance(&views, tri.mask, &tri.point, self.cfg.sigma_px) else { return false };
        // Start wider than the triangulation's own covariance: the views may be a few ms apart.
        let cov = cov * 2.0 + Matrix3::identity() * (self.cfg.init_floor_m * self.cfg.init_floor_m);
        let Some(chol) = cov.cholesky() else { return false };
        let l = chol.l();
        let jc = &mut self.joints[j];
        let n = jc.positions.len();
        for p in jc.positions.iter_mut() {
            let x = tri.point.coords + l * Vector3::from(self.normals.three(&mut self.rng));
            *p = [x.x, x.y, x.z];
        }
        jc.weights.fill(1.0 / n as f64);
        jc.recompute_moments();
        jc.alive = true;
        jc.anchor = None;
        jc.velocity = Vector3::zeros();
        jc.last_inlier_ns = now_ns;
        jc.rejections = 0;
        jc.reject_history = 0;
        jc.check_pending = false;
        true
    }

    /// Whether a candidate position for joint `j` lies within the body's reach of the person's
    /// other tracked joints (their per-axis median), so that a consistent pair of outliers metres
    /// away cannot start a joint. True while fewer than three other joints are tracked.
    fn near_the_body(&self, j: usize, p: &Vector3<f64>) -> bool {
        let mut axes = [[0.0; NUM_JOINTS]; 3];
        let mut n = 0;
        for (k, jc) in self.joints.iter().enumerate() {
            if k != j && jc.alive {
                for (axis, x) in axes.iter_mut().zip(jc.mean.iter()) {
                    axis[n] = *x;
                }
                n += 1;
            }
        }
        if n < 3 {
            return true;
        }
        let mut centre = Vector3::zeros();
        for a in 0..3 {
            let v = &mut axes[a][..n];
            v.sort_by(f64::total_cmp);
            centre[a] = v[n / 2];
        }
        (p - centre).norm() <= self.cfg.max_body_extent_m
    }

    /// The views disagree with the cloud: the joint moved faster than the motion model allows, or
    /// the cloud started on a consistent pair of outliers (a ghost, likeliest with two cameras).
    /// If the current views agree among themselves at a point that explains them far better than
    /// the cloud does, start again there.
    /// Returns false while fewer than two current views are in (the check must wait for the other
    /// cameras of the same instant).
    fn reinit_if_views_agree_elsewhere(&mut self, j: usize, now_ns: u64) -> bool {
        let window_ns = (self.cfg.observation_window_ms * 1e6) as u64;
        let better = {
            let (views, _) = self.cache.views(&self.rig, j, now_ns, window_ns);
            if views.len() < 2 {
                return false;
            }
            let Some(tri) = dlt_robust(&views, &self.cfg.init) else { return true };
            let cloud_px = mean_reprojection_px(&views, tri.mask, &Point3::from(self.joints[j].mean));
            // Two rays nearly always meet somewhere: two views agreeing may be an outlier that
            // happens to lie near the other view's epipolar line. Three or more views at once are
            // trusted; so is a pair when the cloud has been disagreeing with its views often (it is
            // a ghost: a consistent pair of outliers it started from).
            // Failing that, a pair is trusted when the jump it implies is one a body can make.
            let jc = &self.joints[j];
            let since_s = now_ns.saturating_sub(jc.last_inlier_ns) as f64 * 1e-9;
            let jump_m = (tri.point.coords - jc.mean).norm();
            let plausible = jump_m <= self.cfg.max_jump_speed_m_s * since_s + self.cfg.jump_margin_m;
            let ghost = (jc.reject_history & 0b11_1111).count_ones() >= 3;
            let enough = tri.mask.count_ones() >= 3 || plausible || ghost;
            enough && cloud_px > self.cfg.init.max_reprojection_px && cloud_px > 2.0 * tri.reprojection_px
        };
        if better {
            self.try_init(j, now_ns);
        }
        true
    }

    /// Weights joint `j`'s cloud by one view; returns the inlier responsibility at the new mean.
    fn weigh(&mut self, j: usize, camera: usize, px: (f64, f64), confidence: f64) -> f64 {
        let cam = &self.rig.cameras[camera];
        let s2 = self.cfg.sigma_px * self.cfg.sigma_px;
        let p_in = (1.0 - self.cfg.outlier_probability) * confidence.clamp(0.0, 1.0);
        let gauss_norm = p_in / (std::f64::consts::TAU * s2);
        let floor = (1.0 - p_in) / self.image_area_px[camera];
        let jc = &mut self.joints[j];
        let proj = FlatCamera::new(cam);
        let inv_2s2 = 1.0 / (2.0 * s2);
        let mut sum = 0.0;
        for (p, w) in jc.positions.iter().zip(jc.weights.iter_mut()) {
            let lik = match proj.project(p) {
                Some((u, v)) => {
                    let (dx, dy) = (u - px.0, v - px.1);
                    let e = (dx * dx + dy * dy) * inv_2s2;
                    // Past 40 the Gaussian term is below 1e-17 of its peak: the floor alone.
                    if e < 40.0 { gauss_norm * (-e).exp() + floor } else { floor }
                }
                None => floor,
            };
            *w *= lik;
            sum += *w;
        }
        if !(sum > 0.0 && sum.is_finite()) {
            let n = jc.weights.len();
            jc.weights.fill(1.0 / n as f64);
        } else {
            let inv = 1.0 / sum;
            jc.weights.iter_mut().for_each(|w| *w *= inv);
        }
        let ess = 1.0 / jc.weights.iter().map(|w| w * w).sum::<f64>();
        jc.recompute_moments();
        if ess < self.cfg.resample_below_ess * jc.weights.len() as f64 {
            resample(jc, &mut self.rng, &self.normals, self.cfg.jitter_bandwidth, self.cfg.jitter_floor_m);
        }
        match cam.project(&Point3::from(jc.mean)) {
            Some(q) => {
                let r2 = (q.x - px.0).powi(2) + (q.y - px.1).powi(2);
                let g = gauss_norm * (-r2 / (2.0 * s2)).exp();
                g / (g + floor)
            }
            None => 0.0,
        }
    }
}

/// A camera's parameters laid flat for the per-particle loop (the same model as
/// [`calibration::Camera::project`], without the generic matrix types in the way of the optimiser).
struct FlatCamera {
    r: [f64; 9],
    t: [f64; 3],
    k: [f64; 4],
    d: [f64; 5],
}

impl FlatCamera {
    fn new(c: &calibration::Camera) -> Self {
        let m = c.rotation().matrix();
        let i = &c.intrinsics;
        FlatCamera {
            r: [m[(0, 0)], m[(0, 1)], m[(0, 2)], m[(1, 0)], m[(1, 1)], m[(1, 2)], m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            t: [c.translation_m.x, c.translation_m.y, c.translation_m.z],
            k: [i.fx, i.fy, i.cx, i.cy],
            d: c.distortion.to_array(),
        }
    }

    #[inline]
    fn project(&self, p: &[f64; 3]) -> Option<(f64, f64)> {
        let r = &self.r;
        let z = r[6] * p[0] + r[7] * p[1] + r[8] * p[2] + self.t[2];
        if z < 1e-3 {
            return None;
        }
        let iz = 1.0 / z;
        let x = (r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + self.t[0]) * iz;
        let y = (r[3] * p[0] + r[4] * p[1] + r[5] * p[2] + self.t[1]) * iz;
        let [k1, k2, p1, p2, k3] = self.d;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        Some((self.k[0] * xd + self.k[2], self.k[1] * yd + self.k[3]))
    }
}

/// Systematic resampling (one uniform draw, N evenly spaced pointers), then a Gaussian kernel
/// jitter shaped by the cloud's covariance.
fn resample(jc: &mut JointCloud, rng: &mut Rng, normals: &NormalTable, bandwidth: f64, floor_m: f64) {
    let n = jc.positions.len();
    let step = 1.0 / n as f64;
    let mut u = rng.uniform() * step;
    let mut cum = jc.weights[0];
    let mut i = 0;
    for k in 0..n {
        while u > cum && i + 1 < n {
            i += 1;
            cum += jc.weights[i];
        }
        jc.scratch[k] = jc.positions[i];
        u += step;
    }
    std::mem::swap(&mut jc.positions, &mut jc.scratch);
    jc.weights.fill(step);
    let kernel = jc.cov * (bandwidth * bandwidth) + Matrix3::identity() * (floor_m * floor_m);
    let l = kernel.cholesky().map(|c| c.l()).unwrap_or_else(|| Matrix3::identity() * floor_m);
    for p in jc.positions.iter_mut() {
        let z = l * Vector3::from(normals.three(rng));
        p[0] += z.x;
        p[1] += z.y;
        p[2] += z.z;
    }
    jc.recompute_moments();
}

impl Fusion for ParticleFilter {
    fn name(&self) -> &'static str {
        "particle_filter"
    }

    fn update(&mut self, camera: usize, timestamp_ns: u64, pose: &Pose2D) {
        if camera >= self.rig.cameras.len() {
            return; // not a camera of this rig: nothing to weigh it with
        }
        let now = match self.now_ns {
            // A frame older than the filter's time is applied at the filter's time if it is
            // recent enough, else dropped: the filter cannot go back. When every camera keeps
            // sending such frames, their clock was reset: start over on the new time base.
            Some(now) if timestamp_ns < now => {
                if now - timestamp_ns > (self.cfg.observation_window_ms * 1e6) as u64 {
                    self.late_frames += 1;
                    if self.late_frames <= 2 * self.rig.cameras.len() as u32 {
                        return;
                    }
                    self.reset();
                    timestamp_ns
                } else {
                    now
                }
            }
            _ => timestamp_ns,
        };
        self.late_frames = 0;
        self.predict(now);
        self.cache.store(camera, timestamp_ns, pose, self.cfg.min_confidence);
        for j in 0..NUM_JOINTS {
            let Some(o) = self.cache.get(camera, j).copied() else { continue };
            if !self.joints[j].alive {
                if self.try_init(j, now) {
                    self.support[camera][j] = (1.0, Some(now));
                }
                continue;
            }
            let rho = self.weigh(j, camera, (o.px.x, o.px.y), o.confidence);
            self.support[camera][j] = (rho, Some(now));
            let jc = &mut self.joints[j];
            jc.reject_history = (jc.reject_history << 1) | u8::from(rho < 0.5);
            if rho >= 0.5 {
                jc.last_inlier_ns = now;
                jc.rejections = 0;
            } else {
                jc.rejections += 1;
                if jc.rejections >= self.cfg.reinit_after_rejections {
                    jc.check_pending = true;
                }
            }
        }
        for j in 0..NUM_JOINTS {
            if self.joints[j].alive && self.joints[j].check_pending && self.reinit_if_views_agree_elsewhere(j, now) {
                self.joints[j].check_pending = false;
            }
        }
    }

    fn estimate(&self) -> Pose3D {
        let now = self.now_ns.unwrap_or(0);
        let mut out = Pose3D::empty(now);
        let window_ns = (self.cfg.observation_window_ms * 1e6) as u64;
        for (j, jc) in self.joints.iter().enumerate() {
            if !jc.alive {
                continue;
            }
            let (mut support, mut views) = (0.0, 0usize);
            for s in &self.support {
                if let (rho, Some(t)) = s[j]
                    && now.saturating_sub(t) <= window_ns
                {
                    support += rho;
                    views += 1;
                }
            }
            let confidence = (support / views.max(2) as f64).clamp(0.0, 1.0);
            out.joints[j] = Some(Joint3D::from_estimate(&jc.mean, &jc.cov, confidence));
        }
        out
    }

    fn reset(&mut self) {
        self.joints.iter_mut().for_each(JointCloud::kill);
        self.cache.clear();
        self.support.iter_mut().for_each(|s| *s = [(0.0, None); NUM_JOINTS]);
        self.now_ns = None;
        self.late_frames = 0;
        self.rng = Rng::new(self.cfg.seed);
    }
}

/// The robust-triangulation settings the filter starts joints with.
pub fn default_init() -> RobustDltConfig {
    RobustDltConfig::default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::triangulate::tests::ring_camera;
    use crate::skeleton::{EMPTY_POSE2D, Keypoint2D};

    fn rig(n: usize) -> Rig {
        Rig { cameras: (0..n).map(|i| ring_camera(i, n)).collect() }
    }

    /// Every joint at `p` (offset a little per joint), seen exactly by every camera.
    fn views(rig: &Rig, p: [f64; 3], only: &[usize]) -> Vec<Pose2D> {
        rig.cameras
            .iter()
            .map(|c| {
                let mut pose = EMPTY_POSE2D;
                for (j, slot) in pose.iter_mut().enumerate() {
                    if !only.is_empty() && !only.contains(&j) {
                        continue;
                    }
                    let q = c.project(&Point3::new(p[0] + 0.05 * j as f64, p[1], p[2])).unwrap();
                    *slot = Some(Keypoint2D { x_px: q.x, y_px: q.y, confidence: 0.9 });
                }
                pose
            })
            .collect()
    }

    fn feed(pf: &mut ParticleFilter, t_ns: u64, v: &[Pose2D]) {
        for (c, pose) in v.iter().enumerate() {
            pf.update(c, t_ns, pose);
        }
    }

    #[test]
    fn converges_with_a_small_honest_uncertainty() {
        let r = rig(4);
        let mut pf = ParticleFilter::new(&r, FusionConfig::default());
        let v = views(&r, [0.1, -0.2, 1.2], &[]);
        for k in 0..10 {
            feed(&mut pf, k * 33_000_000, &v);
        }
        let e = pf.estimate();
        let j = e.joints[3].unwrap();
        let err =
            ((j.position_m[0] - 0.25).powi(2) + (j.position_m[1] + 0.2).powi(2) + (j.position_m[2] - 1.2).powi(2))
                .sqrt();
        assert!(err < 0.005, "error {err}");
        assert!(j.std_max_m() < 0.01 && j.std_max_m() > 1e-4, "std {}", j.std_max_m());
        assert!(j.confidence > 0.9, "confidence {}", j.confidence);
    }

    #[test]
    fn an_unseen_joint_grows_uncertain_then_is_lost() {
        let r = rig(4);
        let mut pf = ParticleFilter::new(&r, FusionConfig::default());
        feed(&mut pf, 0, &views(&r, [0.0, 0.0, 1.0], &[]));
        let before = pf.estimate().joints[5].unwrap().std_max_m();
        // Joint 5 disappears from every view; joint 0 stays.
        let only0 = views(&r, [0.0, 0.0, 1.0], &[0]);
        feed(&mut pf, 200_000_000, &only0);
        let during = pf.estimate().joints[5].unwrap();
        assert!(during.std_max_m() > 3.0 * before, "{} vs {before}", during.std_max_m());
        assert!(during.confidence < 0.1, "no view supports it now: {}", during.confidence);
        feed(&mut pf, 700_000_000, &only0);
        assert!(pf.estimate().joints[5].is_none(), "lost after 500 ms without support");
        assert!(pf.estimate().joints[0].is_some());
    }

    #[test]
    fn asynchronous_cameras_track_a_moving_joint() {
        let r = rig(4);
        let mut pf = ParticleFilter::new(&r, FusionConfig::default());
        // 1 m/s along x; each camera 8 ms after the previous one.
        let mut last = 0.0;
        for k in 0..40u64 {
            for c in 0..4u64 {
                let t = k * 33_000_000 + c * 8_000_000;
                let x = t as f64 * 1e-9;
                last = x;
                pf.update(c as usize, t, &views(&r, [x, 0.0, 1.0], &[0])[c as usize]);
            }
        }
        let j = pf.estimate().joints[0].unwrap();
        assert!((j.position_m[0] - last).abs() < 0.01, "{} vs {last}", j.position_m[0]);
    }

    #[test]
    fn bad_input_is_ignored_not_fatal() {
        let r = rig(4);
        let mut pf = ParticleFilter::new(&r, FusionConfig::default());
        let mut v = views(&r, [0.0, 0.0, 1.0], &[]);
        v[1][2] = Some(Keypoint2D { x_px: f64::NAN, y_px: 3.0, confidence: 0.9 });
        v[2][2] = Some(Keypoint2D { x_px: 5.0, y_px: 3.0, confidence: f64::NAN });
        feed(&mut pf, 0, &v);
        pf.update(17, 0, &v[0]); // no such camera
        let e = pf.estimate();
        assert!(e.joints.iter().flatten().all(|j| j.position_m.iter().all(|x| x.is_finite())));
        assert!(e.joints[2].is_some(), "two good views still start the joint");
    }

    #[test]
    fn a_clock_reset_starts_over_instead_of_dropping_everything() {
        let r = rig(4);
        let mut pf = ParticleFilter::new(&r, FusionConfig::default());
        feed(&mut pf, 5_000_000_000, &views(&r, [0.0, 0.0, 1.0], &[]));
        for k in 0..4 {
            feed(&mut pf, k * 33_000_000, &views(&r, [0.5, 0.0, 1.0], &[]));
        }
        let j = pf.estimate().joints[0].unwrap();
        assert!((j.position_m[0] - 0.5).abs() < 0.01, "follows the new time base: {:?}", j.position_m);
    }

    #[test]
    fn one_outlier_view_does_not_move_the_estimate() {
        let r = rig(4);
        let mut pf = ParticleFilter::new(&r, FusionConfig::default());
        for k in 0..5 {
            let mut v = views(&r, [0.0, 0.0, 1.0], &[0]);
            if k == 4 {
                v[1][0] = Some(Keypoint2D { x_px: 100.0, y_px: 900.0, confidence: 1.0 });
            }
            feed(&mut pf, k * 33_000_000, &v);
        }
        let j = pf.estimate().joints[0].unwrap();
        assert!(j.position_m[0].abs() < 0.005 && (j.position_m[2] - 1.0).abs() < 0.005, "{:?}", j.position_m);
    }
}
