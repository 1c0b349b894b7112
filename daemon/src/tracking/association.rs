//! Cross-view association geometry, one frame set at a time:
//! - a 3D track against a 2D person: the track's (predicted) joints reprojected into the camera and
//!   compared joint by joint with the person ([`reprojection_cost`]), relative to the person's size
//!   in the image so one gate fits near and far people;
//! - two 2D persons in two cameras: each joint both report triangulated from the pair and judged by
//!   its reprojection error, i.e. how well the two detections satisfy the epipolar constraint
//!   joint by joint ([`triangulate_pair`]);
//! - a group of views of one person: a robust triangulation per joint ([`triangulate_views`]).
//!
//! Nothing here allocates: views sit in fixed-capacity vectors and results are joint arrays.

use calibration::{Camera, Rig};
use nalgebra::{Point2, Point3};

use crate::fusion::triangulate::{View, dlt, dlt_robust, mean_reprojection_px};
use crate::skeleton::{NUM_JOINTS, Pose2D, Positions};

/// Settings of the association.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssociationConfig {
    /// Joints below this detector confidence are not used to associate.
    pub min_confidence: f64,
    /// Fewest joints a 2D person must have (above `min_confidence`) to be considered at all.
    pub min_joints: usize,
    /// Fewest joints a track and a 2D person must share to be compared.
    pub min_shared_joints: usize,
    /// A track explains a 2D person when the mean reprojection error is below this share of the
    /// person's size in the image (the diagonal of its joints' bounding box).
    pub gate: f64,
    /// Per-joint errors are clipped at this share of the person's size (one wrong joint must not
    /// decide).
    pub clip: f64,
    /// A match is ambiguous (not used) when the best cost is above this share of the second best.
    pub ambiguity_ratio: f64,
    /// A joint triangulated from two views agrees when its reprojection error is below this, px.
    pub pair_max_reprojection_px: f64,
    /// Fewest agreeing joints for two views to be the same person.
    pub min_agreeing_joints: usize,
    /// Smallest share of the shared joints that must agree.
    pub min_agreeing_share: f64,
    /// Farthest a triangulated joint may lie from the person's median, m (a body's reach).
    pub max_body_extent_m: f64,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        AssociationConfig {
            min_confidence: 0.3,
            min_joints: 4,
            min_shared_joints: 3,
            gate: 0.2,
            clip: 0.5,
            ambiguity_ratio: 0.6,
            pair_max_reprojection_px: 15.0,
            min_agreeing_joints: 5,
            min_agreeing_share: 0.6,
            max_body_extent_m: 1.5,
        }
    }
}

/// Joints of a 2D person usable for association.
pub fn usable_joints(p: &Pose2D, cfg: &AssociationConfig) -> usize {
    p.iter()
        .flatten()
        .filter(|k| k.confidence >= cfg.min_confidence && k.x_px.is_finite() && k.y_px.is_finite())
        .count()
}

/// The person's size in the image: the diagonal of its usable joints' bounding box, px (at least
/// 20 px, so a person reduced to two close joints does not make every error look huge).
pub fn size_px(p: &Pose2D, cfg: &AssociationConfig) -> f64 {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for k in p.iter().flatten().filter(|k| k.confidence >= cfg.min_confidence) {
        lo = [lo[0].min(k.x_px), lo[1].min(k.y_px)];
        hi = [hi[0].max(k.x_px), hi[1].max(k.y_px)];
    }
    if lo[0].is_finite() { ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2)).sqrt().max(20.0) } else { 20.0 }
}

/// The centre of a 2D person's usable joints, px.
pub fn centre_px(p: &Pose2D, cfg: &AssociationConfig) -> Option<Point2<f64>> {
    let (mut s, mut n) = ([0.0; 2], 0);
    for k in p.iter().flatten().filter(|k| k.confidence >= cfg.min_confidence) {
        s = [s[0] + k.x_px, s[1] + k.y_px];
        n += 1;
    }
    (n > 0).then(|| Point2::new(s[0] / n as f64, s[1] / n as f64))
}

/// Relative reprojection cost of 3D joints against a 2D person in `camera`: the mean over shared
/// joints of the pixel error (each clipped), divided by the person's size. `None` when they share
/// fewer than `min_shared_joints` joints.
pub fn reprojection_cost(camera: &Camera, joints: &Positions, person: &Pose2D, cfg: &AssociationConfig) -> Option<f64> {
    let size = size_px(person, cfg);
    let clip = cfg.clip * size;
    let (mut sum, mut n) = (0.0, 0);
    for (p, k) in joints.iter().zip(person) {
        let (Some(p), Some(k)) = (p, k) else { continue };
        if k.confidence < cfg.min_confidence {
            continue;
        }
        let e = match camera.project(&Point3::from(*p)) {
            Some(q) => ((q.x - k.x_px).powi(2) + (q.y - k.y_px).powi(2)).sqrt().min(clip),
            None => clip,
        };
        sum += e;
        n += 1;
    }
    (n >= cfg.min_shared_joints).then(|| sum / n as f64 / size)
}

/// Two 2D persons in two cameras, judged as one person: the joints both report, triangulated.
#[derive(Debug, Clone, Copy)]
pub struct PairFit {
    /// The agreeing joints' positions, m.
    pub joints: Positions,
    /// How many joints agree.
    pub agreeing: usize,
    /// Their mean reprojection error, px.
    pub reprojection_px: f64,
}

fn view<'a>(camera: &'a Camera, p: &Pose2D, j: usize, cfg: &AssociationConfig) -> Option<View<'a>> {
    p[j].filter(|k| k.confidence >= cfg.min_confidence && k.x_px.is_finite() && k.y_px.is_finite()).map(|k| View {
        camera,
        px: Point2::new(k.x_px, k.y_px),
        confidence: k.confidence,
    })
}

/// Triangulates each joint two persons in two cameras share; `None` unless enough joints agree
/// (epipolar-consistent within `pair_max_reprojection_px`) and they form a body-sized figure.
pub fn triangulate_pair(
    ca: &Camera,
    pa: &Pose2D,
    cb: &Camera,
    pb: &Pose2D,
    cfg: &AssociationConfig,
) -> Option<PairFit> {
    let mut fit = PairFit { joints: [None; NUM_JOINTS], agreeing: 0, reprojection_px: 0.0 };
    let mut shared = 0;
    for j in 0..NUM_JOINTS {
        let (Some(va), Some(vb)) = (view(ca, pa, j, cfg), view(cb, pb, j, cfg)) else { continue };
        shared += 1;
        let views = [va, vb];
        let Some(x) = dlt(&views, 0b11, true) else { continue };
        let e = mean_reprojection_px(&views, 0b11, &x);
        if e <= cfg.pair_max_reprojection_px {
            fit.joints[j] = Some([x.x, x.y, x.z]);
            fit.agreeing += 1;
            fit.reprojection_px += e;
        }
    }
    if fit.agreeing < cfg.min_agreeing_joints || (fit.agreeing as f64) < cfg.min_agreeing_share * shared as f64 {
        return None;
    }
    fit.reprojection_px /= fit.agreeing as f64;
    body_sized(&fit.joints, cfg.max_body_extent_m).then_some(fit)
}

/// The per-axis median of the joints present.
pub fn median_point(joints: &Positions) -> Option<[f64; 3]> {
    let mut axes = [[0.0; NUM_JOINTS]; 3];
    let mut n = 0;
    for p in joints.iter().flatten() {
        for a in 0..3 {
            axes[a][n] = p[a];
        }
        n += 1;
    }
    if n == 0 {
        return None;
    }
    let mut out = [0.0; 3];
    for a in 0..3 {
        let v = &mut axes[a][..n];
        v.sort_unstable_by(f64::total_cmp);
        out[a] = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
    }
    Some(out)
}

/// Whether every joint lies within `extent_m` of the joints' median.
pub fn body_sized(joints: &Positions, extent_m: f64) -> bool {
    let Some(m) = median_point(joints) else { return false };
    joints
        .iter()
        .flatten()
        .all(|p| ((p[0] - m[0]).powi(2) + (p[1] - m[1]).powi(2) + (p[2] - m[2]).powi(2)).sqrt() <= extent_m)
}

/// Most views of one person in a frame set.
pub const MAX_MEMBER_VIEWS: usize = crate::safety::MAX_CAMERAS;

/// Triangulates every joint of one person from its views (camera index, 2D person) with the robust
/// (Pose2Sim) strategy; joints fewer than two views agree on are `None`.
pub fn triangulate_views(rig: &Rig, members: &[(usize, &Pose2D)], cfg: &AssociationConfig) -> Positions {
    let robust = crate::fusion::triangulate::RobustDltConfig {
        min_confidence: cfg.min_confidence,
        max_reprojection_px: cfg.pair_max_reprojection_px,
        min_cameras: 2,
    };
    let mut out = [None; NUM_JOINTS];
    for (j, slot) in out.iter_mut().enumerate() {
        let mut views: heapless::Vec<View<'_>, MAX_MEMBER_VIEWS> = heapless::Vec::new();
        for (c, p) in members {
            if let Some(v) = view(&rig.cameras[*c], p, j, cfg) {
                let _ = views.push(v);
            }
        }
        if let Some(t) = dlt_robust(&views, &robust) {
            *slot = Some([t.point.x, t.point.y, t.point.z]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Keypoint2D;
    use calibration::{Distortion, Intrinsics};
    use nalgebra::Vector3;

    fn cam(name: &str, rodrigues: Vector3<f64>, t: Vector3<f64>) -> Camera {
        Camera::new(
            name,
            (1280, 720),
            Intrinsics { fx: 900.0, fy: 900.0, cx: 640.0, cy: 360.0 },
            Distortion::default(),
            rodrigues,
            t,
        )
    }

    /// Two cameras 4 m from the origin, 90 degrees apart, both looking at it.
    fn pair() -> (Camera, Camera) {
        // Camera a on the -Y axis looking +Y (world Z up = image -y); camera b on +X looking -X.
        let ra = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0,
        ));
        let rb = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 1.0, 0.0, 0.0, 0.0, -1.0, -1.0, 0.0, 0.0,
        ));
        let ca = cam("a", ra.scaled_axis(), -(ra * Vector3::new(0.0, -4.0, 1.0)));
        let cb = cam("b", rb.scaled_axis(), -(rb * Vector3::new(4.0, 0.0, 1.0)));
        (ca, cb)
    }

    fn body(at: [f64; 2]) -> Positions {
        std::array::from_fn(|j| {
            let h = 1.7 - 0.1 * j as f64;
            let side = if j % 2 == 0 { 0.15 } else { -0.15 };
            Some([at[0] + side, at[1] + 0.05 * side, h])
        })
    }

    fn seen(c: &Camera, b: &Positions) -> Pose2D {
        b.map(|p| {
            let q = c.project(&Point3::from(p.unwrap())).unwrap();
            Some(Keypoint2D { x_px: q.x, y_px: q.y, confidence: 0.9 })
        })
    }

    #[test]
    fn the_same_person_pairs_and_two_people_do_not() {
        let (ca, cb) = pair();
        let cfg = AssociationConfig::default();
        // Two cameras at one height check only how the image heights scale with depth: q must
        // stand where the depths disagree (two people at similar depths in both views can pair:
        // the two-view ghost that births over two frame sets and the tracks' gates guard against).
        let (p, q) = (body([0.0, 0.0]), body([1.5, -2.5]));
        let fit = triangulate_pair(&ca, &seen(&ca, &p), &cb, &seen(&cb, &p), &cfg).expect("same person");
        assert_eq!(fit.agreeing, NUM_JOINTS);
        assert!(fit.reprojection_px < 1e-6);
        let e = fit.joints[3].unwrap();
        assert!((Vector3::from(e) - Vector3::from(p[3].unwrap())).norm() < 1e-6);
        assert!(triangulate_pair(&ca, &seen(&ca, &p), &cb, &seen(&cb, &q), &cfg).is_none());
    }

    #[test]
    fn the_cost_tells_people_apart_and_ignores_missing_joints() {
        let (ca, _) = pair();
        let cfg = AssociationConfig::default();
        let (p, q) = (body([0.0, 0.0]), body([1.0, 0.8]));
        let mut dp = seen(&ca, &p);
        assert!(reprojection_cost(&ca, &p, &dp, &cfg).unwrap() < 1e-9);
        assert!(reprojection_cost(&ca, &q, &dp, &cfg).unwrap() > cfg.gate);
        dp.iter_mut().skip(2).for_each(|k| *k = None);
        assert!(reprojection_cost(&ca, &p, &dp, &cfg).is_none(), "two shared joints are too few");
    }
}
