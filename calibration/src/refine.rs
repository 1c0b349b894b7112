//! Boardless refinement of a calibrated rig on tie points of unknown position (in hrc-guard: the
//! joints of a person walking through the scene, one tie point per joint and frame): selection of
//! the tie points that the starting rig already explains, then a robust (Huber) bundle adjustment
//! of the camera poses, optionally each camera's focal length, and every tie point.
//!
//! Gauge: tie points carry no world coordinates, so the solution is only defined up to a
//! similarity transform. It is fixed by holding the first camera's pose (rotation and centre) and
//! the distance between the first two cameras' centres: the world frame and the scale stay those of
//! the starting rig (the robot's, from `calibrate extrinsics`). A wrong starting baseline is a wrong
//! scale that no tie point can correct.
//!
//! The solver is its own Levenberg–Marquardt rather than [`crate::lm`]: a walk gives a thousand or
//! more tie points (three unknowns each), far too many for a dense normal matrix, so the points are
//! eliminated by the Schur complement (each point's block is 3x3) and only the cameras' system
//! (at most 7 unknowns per camera) is solved densely.

use nalgebra::{DMatrix, DVector, Matrix3, Point2, Point3, Rotation3, SMatrix, Vector2, Vector3};

use crate::bundle::{Observation, triangulate};
use crate::camera::project_point;
use crate::error::SolveError;
use crate::pnp::Pose;
use crate::{Distortion, Intrinsics};

/// How the refinement selects tie points and weighs residuals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineOptions {
    /// Also adjust each camera's focal length (fx and fy scaled together, their ratio kept).
    pub refine_focal: bool,
    /// A tie point is used when its triangulation from the starting rig reprojects within this
    /// many pixels in at least two cameras (views beyond it are dropped as outliers), px.
    pub max_reproj_px: f64,
    /// After the first adjustment the selection is made again from the adjusted rig with this
    /// tighter threshold, and the adjustment repeated, px.
    pub final_reproj_px: f64,
    /// Huber loss: residuals up to this are squared, larger ones count linearly, px.
    pub huber_px: f64,
    /// Fewest tie points accepted.
    pub min_points: usize,
    /// Fewest used observations per camera.
    pub min_camera_observations: usize,
    /// Most Levenberg–Marquardt iterations per adjustment.
    pub max_iterations: usize,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            refine_focal: false,
            max_reproj_px: 50.0,
            final_reproj_px: 15.0,
            huber_px: 3.0,
            min_points: 30,
            min_camera_observations: 30,
            max_iterations: 100,
        }
    }
}

/// Median and mean of a set of reprojection errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Median, px (`NaN` when empty).
    pub median_px: f64,
    /// Mean, px (`NaN` when empty).
    pub mean_px: f64,
    /// How many errors.
    pub count: usize,
}

impl ErrorStats {
    /// The statistics of `errors`.
    pub fn of(errors: &[f64]) -> Self {
        if errors.is_empty() {
            return ErrorStats { median_px: f64::NAN, mean_px: f64::NAN, count: 0 };
        }
        let mut e = errors.to_vec();
        e.sort_by(f64::total_cmp);
        let n = e.len();
        let median_px = if n % 2 == 1 { e[n / 2] } else { 0.5 * (e[n / 2 - 1] + e[n / 2]) };
        ErrorStats { median_px, mean_px: e.iter().sum::<f64>() / n as f64, count: n }
    }
}

/// One camera after the refinement.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinedCamera {
    /// Intrinsics (only the focal lengths change, and only with `refine_focal`).
    pub intrinsics: Intrinsics,
    /// The adjusted world->camera pose (the first camera's is the starting one).
    pub pose: Pose,
    /// Errors of this camera's used observations with the starting rig.
    pub before: ErrorStats,
    /// The same observations with the refined rig.
    pub after: ErrorStats,
}

/// The refined rig and how well it fits.
#[derive(Debug, Clone, PartialEq)]
pub struct Refinement {
    /// Per camera, in input order.
    pub cameras: Vec<RefinedCamera>,
    /// All used observations with the starting rig.
    pub before: ErrorStats,
    /// All used observations with the refined rig.
    pub after: ErrorStats,
    /// Tie points used.
    pub points: usize,
    /// The observations used (outlier views and unused points removed).
    pub observations: Vec<Observation>,
    /// Levenberg–Marquardt iterations, both adjustments together.
    pub iterations: usize,
}

/// Huber weight of a residual of length `e` (IRLS): 1 inside the threshold, `delta / e` beyond.
fn huber_weight(e: f64, delta: f64) -> f64 {
    if e <= delta { 1.0 } else { delta / e }
}

/// Huber cost of a residual of length `e`.
fn huber_cost(e: f64, delta: f64) -> f64 {
    if e <= delta { e * e } else { 2.0 * delta * e - delta * delta }
}

/// Pixel error of a point seen by a camera; behind the camera counts as very large.
fn residual(k: &Intrinsics, d: &Distortion, pose: &Pose, x: &Point3<f64>, px: &Point2<f64>) -> Vector2<f64> {
    project_point(k, d, &pose.rotation, &pose.translation_m, x).map(|q| q - px).unwrap_or(Vector2::repeat(1e4))
}

/// Refines one point with the cameras fixed (Gauss–Newton with Huber weights), from `x`.
fn refine_point(
    cams: &[(Intrinsics, Distortion)],
    poses: &[Pose],
    views: &[(usize, Point2<f64>)],
    mut x: Point3<f64>,
    delta: f64,
) -> Point3<f64> {
    let cost = |x: &Point3<f64>| -> f64 {
        views.iter().map(|&(c, px)| huber_cost(residual(&cams[c].0, &cams[c].1, &poses[c], x, &px).norm(), delta)).sum()
    };
    let mut c0 = cost(&x);
    for _ in 0..20 {
        let mut h = Matrix3::zeros();
        let mut g = Vector3::zeros();
        for &(c, px) in views {
            let (k, d) = &cams[c];
            let r = residual(k, d, &poses[c], &x, &px);
            let w = huber_weight(r.norm(), delta);
            let mut j = SMatrix::<f64, 2, 3>::zeros();
            for a in 0..3 {
                let step = 1e-6 * x[a].abs().max(1.0);
                let mut xp = x;
                xp[a] += step;
                let mut xm = x;
                xm[a] -= step;
                j.set_column(
                    a,
                    &((residual(k, d, &poses[c], &xp, &px) - residual(k, d, &poses[c], &xm, &px)) / (2.0 * step)),
                );
            }
            h += w * j.transpose() * j;
            g += w * j.transpose() * r;
        }
        let Some(step) = (h + Matrix3::identity() * 1e-9 * h.trace().max(1e-12)).try_inverse().map(|hi| -(hi * g))
        else {
            break;
        };
        let xn = x + step;
        let cn = cost(&xn);
        // NaN (a step behind a camera) stops as well as a higher cost.
        if cn.partial_cmp(&c0) != Some(std::cmp::Ordering::Less) {
            break;
        }
        let done = (c0 - cn) < 1e-10 * c0 || step.norm() < 1e-9;
        x = xn;
        c0 = cn;
        if done {
            break;
        }
    }
    x
}

/// Per observation, its pixel error after each point is triangulated (DLT, then refined with the
/// Huber loss of scale `huber_px`) from all its observations with these cameras fixed; `None` for
/// an observation whose point cannot be triangulated (fewer than two views, parallel rays). The same
/// measure serves for any rig on the same detections, so rigs can be compared.
pub fn reprojection_errors(
    cams: &[(Intrinsics, Distortion)],
    poses: &[Pose],
    obs: &[Observation],
    huber_px: f64,
) -> Vec<Option<f64>> {
    let tracks = tracks(obs);
    let mut out = vec![None; obs.len()];
    for t in tracks.iter().filter(|t| t.len() >= 2) {
        let views: Vec<(usize, Point2<f64>)> = t.iter().map(|&i| (obs[i].camera, obs[i].px)).collect();
        let Some(x) = triangulate(cams, poses, &views) else { continue };
        let x = refine_point(cams, poses, &views, x, huber_px);
        for &i in t {
            let o = &obs[i];
            let (k, d) = &cams[o.camera];
            out[i] = Some(residual(k, d, &poses[o.camera], &x, &o.px).norm());
        }
    }
    out
}

/// Observation indices grouped by point.
fn tracks(obs: &[Observation]) -> Vec<Vec<usize>> {
    let n = obs.iter().map(|o| o.point + 1).max().unwrap_or(0);
    let mut t = vec![Vec::new(); n];
    for (i, o) in obs.iter().enumerate() {
        t[o.point].push(i);
    }
    t
}

/// The tie points the rig explains: per track, the pair of views whose triangulation has the most
/// views within `threshold_px` (a wrong detection in one camera cannot spoil the others), then
/// re-triangulated from those views and refined. Returns each kept point with its inlier
/// observation indices (two or more, each within the threshold).
fn select(
    cams: &[(Intrinsics, Distortion)],
    poses: &[Pose],
    obs: &[Observation],
    threshold_px: f64,
    huber_px: f64,
) -> Vec<(Point3<f64>, Vec<usize>)> {
    let err = |i: usize, x: &Point3<f64>| {
        let o = &obs[i];
        residual(&cams[o.camera].0, &cams[o.camera].1, &poses[o.camera], x, &o.px).norm()
    };
    let mut out = Vec::new();
    for t in tracks(obs).iter().filter(|t| t.len() >= 2) {
        let mut best: Option<(usize, f64, Vec<usize>)> = None;
        for a in 0..t.len() {
            for b in a + 1..t.len() {
                let (oa, ob) = (&obs[t[a]], &obs[t[b]]);
                let Some(x) = triangulate(cams, poses, &[(oa.camera, oa.px), (ob.camera, ob.px)]) else { continue };
                let inl: Vec<usize> = t.iter().copied().filter(|&i| err(i, &x) < threshold_px).collect();
                let sum: f64 = inl.iter().map(|&i| err(i, &x)).sum();
                if best.as_ref().is_none_or(|(n, s, _)| inl.len() > *n || (inl.len() == *n && sum < *s)) {
                    best = Some((inl.len(), sum, inl));
                }
            }
        }
        let Some((n, _, inl)) = best else { continue };
        if n < 2 {
            continue;
        }
        let views: Vec<(usize, Point2<f64>)> = inl.iter().map(|&i| (obs[i].camera, obs[i].px)).collect();
        let Some(x) = triangulate(cams, poses, &views) else { continue };
        let x = refine_point(cams, poses, &views, x, huber_px);
        let inl: Vec<usize> = inl.into_iter().filter(|&i| err(i, &x) < threshold_px).collect();
        if inl.len() >= 2 {
            out.push((x, inl));
        }
    }
    out
}

/// Which local parameters a camera has in the adjustment.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    /// The first camera: pose held (gauge).
    Fixed,
    /// The second camera: rotation free, centre on the sphere around the first camera's centre
    /// (two parameters), which holds the scale.
    OnSphere,
    /// Every other camera: rotation and centre free.
    Free,
}

/// The adjustment's state: per camera, pose, centre and focal scale; per point, its position.
#[derive(Debug, Clone)]
struct State {
    rotations: Vec<Rotation3<f64>>,
    centres: Vec<Point3<f64>>,
    /// log of the focal scale.
    focal_log: Vec<f64>,
    points: Vec<Point3<f64>>,
}

struct Adjustment<'a> {
    cams: &'a [(Intrinsics, Distortion)],
    roles: Vec<Role>,
    refine_focal: bool,
    /// Offset of each camera's parameters in the reduced (camera) system, and their count.
    offsets: Vec<(usize, usize)>,
    n_cam_params: usize,
    /// (camera, point index into `State::points`, pixel) per used observation.
    obs: Vec<(usize, usize, Point2<f64>)>,
    huber_px: f64,
}

impl Adjustment<'_> {
    fn new<'a>(cams: &'a [(Intrinsics, Distortion)], refine_focal: bool, huber_px: f64) -> Adjustment<'a> {
        let roles: Vec<Role> = (0..cams.len())
            .map(|c| match c {
                0 => Role::Fixed,
                1 => Role::OnSphere,
                _ => Role::Free,
            })
            .collect();
        let mut offsets = Vec::with_capacity(cams.len());
        let mut n = 0;
        for r in &roles {
            let k = match r {
                Role::Fixed => 0,
                Role::OnSphere => 5,
                Role::Free => 6,
            } + usize::from(refine_focal);
            offsets.push((n, k));
            n += k;
        }
        Adjustment { cams, roles, refine_focal, offsets, n_cam_params: n, obs: Vec::new(), huber_px }
    }

    fn intrinsics(&self, s: &State, c: usize) -> Intrinsics {
        let f = s.focal_log[c].exp();
        let k = self.cams[c].0;
        Intrinsics { fx: k.fx * f, fy: k.fy * f, ..k }
    }

    fn pose(s: &State, c: usize) -> Pose {
        Pose { rotation: s.rotations[c], translation_m: -(s.rotations[c] * s.centres[c].coords) }
    }

    /// Camera `c` moved by its local parameters `d` (rotation increment first, then the centre's,
    /// then the focal's).
    fn moved_camera(&self, s: &State, c: usize, d: &[f64]) -> (Rotation3<f64>, Point3<f64>, f64) {
        let (mut r, mut centre, mut f) = (s.rotations[c], s.centres[c], s.focal_log[c]);
        let mut k = 0;
        match self.roles[c] {
            Role::Fixed => {}
            Role::OnSphere => {
                r = Rotation3::from_scaled_axis(Vector3::new(d[0], d[1], d[2])) * r;
                let c0 = s.centres[0];
                let v = centre - c0;
                let radius = v.norm();
                let u = v / radius;
                let e1 = u.cross(&if u.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }).normalize();
                let e2 = u.cross(&e1);
                centre = c0 + radius * (u + d[3] * e1 + d[4] * e2).normalize();
                k = 5;
            }
            Role::Free => {
                r = Rotation3::from_scaled_axis(Vector3::new(d[0], d[1], d[2])) * r;
                centre += Vector3::new(d[3], d[4], d[5]);
                k = 6;
            }
        }
        if self.refine_focal {
            f += d[k];
        }
        (r, centre, f)
    }

    /// Applies a step of the camera system and of every point.
    fn step(&self, s: &State, dc: &DVector<f64>, dp: &[Vector3<f64>]) -> State {
        let mut n = s.clone();
        for c in 0..self.cams.len() {
            let (o, k) = self.offsets[c];
            let (r, centre, f) = self.moved_camera(s, c, &dc.as_slice()[o..o + k]);
            n.rotations[c] = r;
            n.centres[c] = centre;
            n.focal_log[c] = f;
        }
        for (p, d) in n.points.iter_mut().zip(dp) {
            *p += d;
        }
        n
    }

    fn residual_with(
        &self,
        k: &Intrinsics,
        c: usize,
        r: &Rotation3<f64>,
        centre: &Point3<f64>,
        x: &Point3<f64>,
        px: &Point2<f64>,
    ) -> Vector2<f64> {
        let pose = Pose { rotation: *r, translation_m: -(r * centre.coords) };
        residual(k, &self.cams[c].1, &pose, x, px)
    }

    fn cost(&self, s: &State) -> f64 {
        self.obs
            .iter()
            .map(|&(c, p, px)| {
                huber_cost(
                    residual(&self.intrinsics(s, c), &self.cams[c].1, &Self::pose(s, c), &s.points[p], &px).norm(),
                    self.huber_px,
                )
            })
            .sum()
    }

    /// Levenberg–Marquardt with the points eliminated (Schur complement); returns the iterations.
    fn solve(&self, s: &mut State, max_iterations: usize) -> usize {
        let nc = self.n_cam_params;
        let np = s.points.len();
        let mut cost = self.cost(s);
        let mut lambda = 1e-3;
        let mut it = 0;
        while it < max_iterations {
            it += 1;
            let mut u = DMatrix::<f64>::zeros(nc, nc);
            let mut gc = DVector::<f64>::zeros(nc);
            let mut v = vec![Matrix3::<f64>::zeros(); np];
            let mut gp = vec![Vector3::<f64>::zeros(); np];
            let mut w = vec![DMatrix::<f64>::zeros(nc, 3); np];
            for &(c, p, px) in &self.obs {
                let (o, k) = self.offsets[c];
                let kin = self.intrinsics(s, c);
                let x = s.points[p];
                let r = residual(&kin, &self.cams[c].1, &Self::pose(s, c), &x, &px);
                let wt = huber_weight(r.norm(), self.huber_px);
                // Camera columns by central differences on the local parameters.
                let mut jc = DMatrix::<f64>::zeros(2, k);
                let mut d = vec![0.0; k];
                for a in 0..k {
                    let h = 1e-6;
                    d[a] = h;
                    let (rp, cp, fp) = self.moved_camera(s, c, &d);
                    d[a] = -h;
                    let (rm, cm, fm) = self.moved_camera(s, c, &d);
                    d[a] = 0.0;
                    let kp = Intrinsics { fx: self.cams[c].0.fx * fp.exp(), fy: self.cams[c].0.fy * fp.exp(), ..kin };
                    let km = Intrinsics { fx: self.cams[c].0.fx * fm.exp(), fy: self.cams[c].0.fy * fm.exp(), ..kin };
                    let col = (self.residual_with(&kp, c, &rp, &cp, &x, &px)
                        - self.residual_with(&km, c, &rm, &cm, &x, &px))
                        / (2.0 * h);
                    jc[(0, a)] = col.x;
                    jc[(1, a)] = col.y;
                }
                let pose = Self::pose(s, c);
                let mut jp = SMatrix::<f64, 2, 3>::zeros();
                for a in 0..3 {
                    let h = 1e-6 * x[a].abs().max(1.0);
                    let mut xp = x;
                    xp[a] += h;
                    let mut xm = x;
                    xm[a] -= h;
                    jp.set_column(
                        a,
                        &((residual(&kin, &self.cams[c].1, &pose, &xp, &px)
                            - residual(&kin, &self.cams[c].1, &pose, &xm, &px))
                            / (2.0 * h)),
                    );
                }
                if k > 0 {
                    let jct = jc.transpose();
                    let mut blk = u.view_mut((o, o), (k, k));
                    blk += wt * &jct * &jc;
                    let mut g = gc.rows_mut(o, k);
                    g += wt * &jct * DVector::from_column_slice(r.as_slice());
                    let jpd = DMatrix::from_column_slice(2, 3, jp.as_slice());
                    let mut wb = w[p].view_mut((o, 0), (k, 3));
                    wb += wt * &jct * jpd;
                }
                v[p] += wt * jp.transpose() * jp;
                gp[p] += wt * jp.transpose() * r;
            }
            let mut accepted = false;
            for _ in 0..10 {
                let mut s_mat = u.clone();
                for i in 0..nc {
                    s_mat[(i, i)] += lambda * u[(i, i)].max(1e-9);
                }
                let mut rhs = -gc.clone();
                let mut vinv = Vec::with_capacity(np);
                for p in 0..np {
                    let mut vp = v[p];
                    for i in 0..3 {
                        vp[(i, i)] += lambda * v[p][(i, i)].max(1e-9);
                    }
                    let vi = vp.try_inverse().unwrap_or_else(Matrix3::zeros);
                    if nc > 0 {
                        let wv = &w[p] * DMatrix::from_column_slice(3, 3, vi.as_slice());
                        s_mat -= &wv * w[p].transpose();
                        rhs += &wv * DVector::from_column_slice(gp[p].as_slice());
                    }
                    vinv.push(vi);
                }
                let dc = if nc > 0 {
                    match s_mat.cholesky() {
                        Some(ch) => ch.solve(&rhs),
                        None => {
                            lambda *= 10.0;
                            continue;
                        }
                    }
                } else {
                    DVector::zeros(0)
                };
                let dp: Vec<Vector3<f64>> = (0..np)
                    .map(|p| {
                        let wtd = if nc > 0 {
                            let m = w[p].transpose() * &dc;
                            Vector3::new(m[0], m[1], m[2])
                        } else {
                            Vector3::zeros()
                        };
                        -(vinv[p] * (gp[p] + wtd))
                    })
                    .collect();
                let cand = self.step(s, &dc, &dp);
                let cn = self.cost(&cand);
                if cn.is_finite() && cn < cost {
                    let rel = (cost - cn) / cost.max(1e-300);
                    *s = cand;
                    cost = cn;
                    lambda = (lambda * 0.3).max(1e-9);
                    accepted = true;
                    if rel < 1e-10 {
                        return it;
                    }
                    break;
                }
                lambda *= 10.0;
            }
            if !accepted {
                break;
            }
        }
        it
    }
}

/// Refines the rig's poses (and with `refine_focal` its focal lengths) on tie points of unknown
/// position. `names[c]`, `cams[c]` and `poses[c]` describe camera `c` (the first one fixes the
/// gauge with the second; see the module documentation); `obs` holds every detection, `point`
/// numbering the tie points. Refused with an error naming what is short: fewer than two cameras,
/// too few tie points, a camera with too few usable observations.
pub fn refine(
    names: &[&str],
    cams: &[(Intrinsics, Distortion)],
    poses: &[Pose],
    obs: &[Observation],
    opts: &RefineOptions,
) -> Result<Refinement, SolveError> {
    if cams.len() < 2 {
        return Err(SolveError::TooFew {
            what: "cameras with detections".into(),
            have: cams.len(),
            need: 2,
            advice: "refinement needs keypoints seen by two or more cameras".into(),
        });
    }
    if (poses[1].centre() - poses[0].centre()).norm() < 1e-6 {
        return Err(SolveError::Degenerate(format!(
            "cameras '{}' and '{}' have the same centre: the rig is not placed yet (run `calibrate extrinsics` first)",
            names[0], names[1]
        )));
    }
    let check = |sel: &[(Point3<f64>, Vec<usize>)], threshold: f64| -> Result<(), SolveError> {
        if sel.len() < opts.min_points {
            return Err(SolveError::TooFew {
                what: format!("keypoints (joint-frames) seen by 2 or more cameras within {threshold} px"),
                have: sel.len(),
                need: opts.min_points,
                advice: "record a longer walk through the area every camera sees, or check that the detections \
                         belong to this rig"
                    .into(),
            });
        }
        for (c, name) in names.iter().enumerate() {
            let n = sel.iter().flat_map(|(_, inl)| inl).filter(|&&i| obs[i].camera == c).count();
            if n < opts.min_camera_observations {
                return Err(SolveError::TooFew {
                    what: format!("keypoints camera '{name}' shares with other cameras"),
                    have: n,
                    need: opts.min_camera_observations,
                    advice: format!(
                        "walk where camera '{name}' and at least one other camera see the person, or check its \
                         detections and its pose in the rig"
                    ),
                });
            }
        }
        Ok(())
    };
    let mut state = State {
        rotations: poses.iter().map(|p| p.rotation).collect(),
        centres: poses.iter().map(|p| p.centre()).collect(),
        focal_log: vec![0.0; cams.len()],
        points: Vec::new(),
    };
    let mut iterations = 0;
    let mut used = Vec::new();
    for (round, threshold) in [opts.max_reproj_px, opts.final_reproj_px].into_iter().enumerate() {
        let adj = Adjustment::new(cams, opts.refine_focal, opts.huber_px);
        let cur_cams: Vec<(Intrinsics, Distortion)> =
            (0..cams.len()).map(|c| (adj.intrinsics(&state, c), cams[c].1)).collect();
        let cur_poses: Vec<Pose> = (0..cams.len()).map(|c| Adjustment::pose(&state, c)).collect();
        let sel = select(&cur_cams, &cur_poses, obs, threshold, opts.huber_px);
        // A refusal in the first round is reported: the start does not explain enough keypoints.
        // In the second (tighter) round it only means the first round's result stands.
        if let Err(e) = check(&sel, threshold) {
            if round == 0 {
                return Err(e);
            }
            break;
        }
        let mut adj = adj;
        state.points = sel.iter().map(|(x, _)| *x).collect();
        adj.obs = sel
            .iter()
            .enumerate()
            .flat_map(|(p, (_, inl))| inl.iter().map(move |&i| (obs[i].camera, p, obs[i].px)))
            .collect();
        iterations += adj.solve(&mut state, opts.max_iterations);
        used = sel.iter().flat_map(|(_, inl)| inl.iter().map(|&i| obs[i])).collect::<Vec<_>>();
    }
    let adj = Adjustment::new(cams, opts.refine_focal, opts.huber_px);
    let out_cams: Vec<(Intrinsics, Distortion)> =
        (0..cams.len()).map(|c| (adj.intrinsics(&state, c), cams[c].1)).collect();
    let out_poses: Vec<Pose> = (0..cams.len()).map(|c| Adjustment::pose(&state, c)).collect();
    let before = reprojection_errors(cams, poses, &used, opts.huber_px);
    let after = reprojection_errors(&out_cams, &out_poses, &used, opts.huber_px);
    let stats = |errs: &[Option<f64>], c: Option<usize>| {
        let e: Vec<f64> =
            used.iter().zip(errs).filter(|(o, _)| c.is_none_or(|c| o.camera == c)).filter_map(|(_, e)| *e).collect();
        ErrorStats::of(&e)
    };
    let cameras = (0..cams.len())
        .map(|c| RefinedCamera {
            intrinsics: out_cams[c].0,
            pose: out_poses[c],
            before: stats(&before, Some(c)),
            after: stats(&after, Some(c)),
        })
        .collect();
    let points = tracks(&used).iter().filter(|t| !t.is_empty()).count();
    Ok(Refinement {
        cameras,
        before: stats(&before, None),
        after: stats(&after, None),
        points,
        observations: used,
        iterations,
    })
}
