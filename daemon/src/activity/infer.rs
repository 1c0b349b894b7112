//! Inference: the LSTM, the two dense layers and the softmax over a window, with int8 weights
//! (per-row scales) and f32 accumulation, in buffers taken once at start-up; and
//! [`ActivityClassifier`], the stage the daemon calls once per fused pose.
//!
//! f32 accumulation rather than integer: the activations are not quantised, so the only error is
//! the weights' rounding (the int8-vs-float test bounds it), and on the ARM box's NEON an f32 FMA of
//! a widened int8 costs about what an int32 multiply-add does.
//!
//! The classifier runs the window from a zero state every `hop` frames (the way it was trained).
//! Streaming (one LSTM step per frame, never reset) costs 1/100 of a window per frame but sees a
//! state the training never produced; `cargo bench --bench activity` measures both.

use super::features::{FeatureVec, Features2D, Features3D, NUM_FEATURES};
use super::model::{DENSE, InputKind, Member, ModelFile, QMatrix};
use super::{CLASSES, NUM_CLASSES, WINDOW};
use crate::safety::ActivityEstimate;
use crate::skeleton::{Pose2D, Pose3D};

/// Row-by-vector products of a weight matrix.
pub trait MatVec {
    /// Output rows.
    fn rows(&self) -> usize;
    /// `W[r][c0..c0 + x.len()] . x`.
    fn row_dot_from(&self, r: usize, c0: usize, x: &[f32]) -> f32;
    /// `W[r] . x`, x of length cols.
    fn row_dot(&self, r: usize, x: &[f32]) -> f32 {
        self.row_dot_from(r, 0, x)
    }
}

impl MatVec for QMatrix {
    fn rows(&self) -> usize {
        self.rows
    }
    fn row_dot_from(&self, r: usize, c0: usize, x: &[f32]) -> f32 {
        let start = r * self.cols + c0;
        let row = &self.q[start..start + x.len()];
        let mut acc = [0.0f32; 4];
        let mut chunks = row.chunks_exact(4).zip(x.chunks_exact(4));
        for (q, v) in &mut chunks {
            for k in 0..4 {
                acc[k] += q[k] as f32 * v[k];
            }
        }
        let tail: f32 = row[row.len() / 4 * 4..].iter().zip(&x[row.len() / 4 * 4..]).map(|(q, v)| *q as f32 * v).sum();
        (acc[0] + acc[1] + acc[2] + acc[3] + tail) * self.scale[r]
    }
}

/// A float matrix (the reference the int8 path is compared with).
#[derive(Debug, Clone)]
pub struct FMatrix {
    rows: usize,
    cols: usize,
    w: Vec<f32>,
}

impl MatVec for FMatrix {
    fn rows(&self) -> usize {
        self.rows
    }
    fn row_dot_from(&self, r: usize, c0: usize, x: &[f32]) -> f32 {
        let start = r * self.cols + c0;
        self.w[start..start + x.len()].iter().zip(x).map(|(a, b)| a * b).sum()
    }
}

/// One member's network with weights of type `M` and its scratch buffers.
///
/// A step is split in two: the frame's input projection (`W_x x + b`, which depends on the frame
/// alone) and the recurrence (`+ W_h h`, then the gates). A window that slides by one frame
/// shares 99 frames with the last one, so [`ActivityClassifier`] projects each frame once and keeps
/// the projections; the recurrence and the head still run over the whole window from a zero state,
/// as in training. Both paths do the same arithmetic in the same order, so they agree bit for bit.
#[derive(Debug, Clone)]
pub struct Network<M: MatVec> {
    hidden: usize,
    lstm_w: M,
    lstm_b: Vec<f32>,
    d1_w: M,
    d1_b: Vec<f32>,
    d2_w: M,
    d2_b: Vec<f32>,
    out_w: M,
    out_b: Vec<f32>,
    mean: Vec<f32>,
    inv_std: Vec<f32>,
    /// The normalised features of the frame being projected.
    xn: Vec<f32>,
    /// The hidden state.
    h: Vec<f32>,
    c: Vec<f32>,
    /// The current frame's input projection (4H).
    zx: Vec<f32>,
    z: Vec<f32>,
    d1: Vec<f32>,
    d2: Vec<f32>,
}

/// tanh as a rational function (the coefficients of Eigen's `generic_fast_tanh_float`): within
/// 1e-6 of `f32::tanh` everywhere (tested: 4e-7), branch-free so that a gate loop vectorises. With the
/// recurrence's products kept, the LSTM's 5 x H transcendental calls per frame were most of a
/// window's time; the weights' int8 rounding is thousands of times this error.
#[inline]
fn fast_tanh(x: f32) -> f32 {
    const A: [f32; 7] =
        [4.893_524_6e-3, 6.372_619_3e-4, 1.485_722_4e-5, 5.122_297e-8, -8.604_672e-11, 2.000_188e-13, -2.760_768_5e-16];
    const B: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347e-4, 1.198_258_4e-6];
    let x = x.clamp(-7.905_311, 7.905_311);
    let x2 = x * x;
    let p = x * (A[0] + x2 * (A[1] + x2 * (A[2] + x2 * (A[3] + x2 * (A[4] + x2 * (A[5] + x2 * A[6]))))));
    let q = B[0] + x2 * (B[1] + x2 * (B[2] + x2 * B[3]));
    p / q
}

#[inline]
fn fast_sigmoid(x: f32) -> f32 {
    0.5 + 0.5 * fast_tanh(0.5 * x)
}

impl<M: MatVec> Network<M> {
    fn with(hidden: usize, member: &Member, lstm_w: M, d1_w: M, d2_w: M, out_w: M) -> Self {
        let h = hidden;
        let f = &member.float;
        Network {
            hidden: h,
            lstm_w,
            lstm_b: f.lstm_b.clone(),
            d1_w,
            d1_b: f.d1_b.clone(),
            d2_w,
            d2_b: f.d2_b.clone(),
            out_w,
            out_b: f.out_b.clone(),
            mean: member.feature_mean.clone(),
            inv_std: member.feature_inv_std.clone(),
            xn: vec![0.0; NUM_FEATURES],
            h: vec![0.0; h],
            c: vec![0.0; h],
            zx: vec![0.0; 4 * h],
            z: vec![0.0; 4 * h],
            d1: vec![0.0; DENSE],
            d2: vec![0.0; DENSE],
        }
    }

    /// Values in one frame's input projection (4H).
    pub fn projection_len(&self) -> usize {
        4 * self.hidden
    }

    /// Zero state.
    pub fn reset(&mut self) {
        self.h.fill(0.0);
        self.c.fill(0.0);
    }

    /// One frame's raw features -> its input projection `W_x x + b` in `out` (4H values).
    pub fn project(&mut self, x: &FeatureVec, out: &mut [f32]) {
        for (((o, v), m), k) in self.xn.iter_mut().zip(x).zip(&self.mean).zip(&self.inv_std) {
            *o = (v - m) * k;
        }
        for (r, o) in out.iter_mut().enumerate().take(self.lstm_w.rows()) {
            *o = self.lstm_w.row_dot_from(r, 0, &self.xn) + self.lstm_b[r];
        }
    }

    /// One LSTM step from a frame's input projection.
    pub fn recur(&mut self, zx: &[f32]) {
        let h = self.hidden;
        for (r, z) in self.z.iter_mut().enumerate() {
            *z = zx[r] + self.lstm_w.row_dot_from(r, NUM_FEATURES, &self.h);
        }
        let (ifg, o) = self.z.split_at_mut(3 * h);
        let (if_, g) = ifg.split_at_mut(2 * h);
        for v in if_.iter_mut().chain(o.iter_mut()) {
            *v = fast_sigmoid(*v);
        }
        for v in g.iter_mut() {
            *v = fast_tanh(*v);
        }
        for u in 0..h {
            self.c[u] = if_[h + u] * self.c[u] + if_[u] * g[u];
            self.h[u] = o[u] * fast_tanh(self.c[u]);
        }
    }

    /// One LSTM step on one frame's raw features.
    pub fn step(&mut self, x: &FeatureVec) {
        // Taken out and put back (no allocation) so that `project` can borrow the network.
        let mut zx = std::mem::take(&mut self.zx);
        self.project(x, &mut zx);
        self.recur(&zx);
        self.zx = zx;
    }

    /// The head on the current hidden state: class probabilities.
    pub fn head(&mut self) -> [f32; NUM_CLASSES] {
        for r in 0..DENSE {
            self.d1[r] = (self.d1_w.row_dot(r, &self.h) + self.d1_b[r]).max(0.0);
        }
        for r in 0..DENSE {
            self.d2[r] = (self.d2_w.row_dot(r, &self.d1) + self.d2_b[r]).max(0.0);
        }
        let mut logits = [0.0f32; NUM_CLASSES];
        for (r, l) in logits.iter_mut().enumerate() {
            *l = self.out_w.row_dot(r, &self.d2) + self.out_b[r];
        }
        softmax(logits)
    }

    /// Probabilities for a window, from a zero state.
    pub fn window<'a>(&mut self, frames: impl IntoIterator<Item = &'a FeatureVec>) -> [f32; NUM_CLASSES] {
        self.reset();
        for x in frames {
            self.step(x);
        }
        self.head()
    }
}

fn softmax(logits: [f32; NUM_CLASSES]) -> [f32; NUM_CLASSES] {
    let m = logits.iter().fold(f32::NEG_INFINITY, |a, b| a.max(*b));
    let e = logits.map(|l| (l - m).exp());
    let s: f32 = e.iter().sum();
    e.map(|v| v / s)
}

impl Network<QMatrix> {
    /// The int8 network of a member.
    pub fn int8(hidden: usize, member: &Member) -> Self {
        let q = &member.int8;
        Network::with(hidden, member, q.lstm_w.clone(), q.d1_w.clone(), q.d2_w.clone(), q.out_w.clone())
    }
}

impl Network<FMatrix> {
    /// The float network of a member.
    pub fn float(hidden: usize, member: &Member) -> Self {
        let (h, f) = (hidden, &member.float);
        let m = |rows, cols, w: &Vec<f32>| FMatrix { rows, cols, w: w.clone() };
        Network::with(
            hidden,
            member,
            m(4 * h, NUM_FEATURES + h, &f.lstm_w),
            m(DENSE, h, &f.d1_w),
            m(DENSE, DENSE, &f.d2_w),
            m(NUM_CLASSES, DENSE, &f.out_w),
        )
    }
}

/// A model's members: the average of their class probabilities.
#[derive(Debug, Clone)]
pub struct Ensemble<M: MatVec> {
    nets: Vec<Network<M>>,
}

impl Ensemble<QMatrix> {
    /// Every member's int8 network.
    pub fn int8(model: &ModelFile) -> Self {
        Ensemble { nets: model.members.iter().map(|m| Network::int8(model.hidden, m)).collect() }
    }
}

impl Ensemble<FMatrix> {
    /// Every member's float network.
    pub fn float(model: &ModelFile) -> Self {
        Ensemble { nets: model.members.iter().map(|m| Network::float(model.hidden, m)).collect() }
    }
}

impl<M: MatVec> Ensemble<M> {
    /// Members.
    pub fn len(&self) -> usize {
        self.nets.len()
    }

    /// Never: a model has at least one member.
    pub fn is_empty(&self) -> bool {
        self.nets.is_empty()
    }

    /// The members' mean probabilities for a window, each from a zero state.
    pub fn window<'a, I>(&mut self, frames: I) -> [f32; NUM_CLASSES]
    where
        I: IntoIterator<Item = &'a FeatureVec> + Clone,
    {
        self.mean(|_, net| net.window(frames.clone()))
    }

    /// The mean over the members of `each(member index, its network)`, summed in member order
    /// (the one averaging both the eval path and the classifier use, so they agree bit for bit).
    fn mean(&mut self, mut each: impl FnMut(usize, &mut Network<M>) -> [f32; NUM_CLASSES]) -> [f32; NUM_CLASSES] {
        let mut sum = [0.0f32; NUM_CLASSES];
        for (i, net) in self.nets.iter_mut().enumerate() {
            for (s, v) in sum.iter_mut().zip(each(i, net)) {
                *s += v;
            }
        }
        let n = self.nets.len() as f32;
        sum.map(|v| v / n)
    }
}

/// The activity stage for one tracked person: poses in, class probabilities out.
pub struct ActivityClassifier {
    kind: InputKind,
    /// The members' int8 networks.
    ens: Ensemble<QMatrix>,
    /// Per member, the input projections of the last `WINDOW` frames: a ring whose oldest
    /// frame is at `next` once full.
    projections: Vec<Vec<f32>>,
    next: usize,
    filled: usize,
    f3: Features3D,
    f2: Features2D,
    hop: usize,
    since: usize,
    last: Option<[f32; NUM_CLASSES]>,
}

impl ActivityClassifier {
    /// A classifier for `model`, fed at `fps`, classifying every `hop` frames (>= 1) once a window
    /// is full. All memory is taken here.
    pub fn new(model: &ModelFile, fps: f64, hop: usize) -> Self {
        let ens = Ensemble::int8(model);
        ActivityClassifier {
            kind: model.input,
            projections: ens.nets.iter().map(|n| vec![0.0; WINDOW * n.projection_len()]).collect(),
            ens,
            next: 0,
            filled: 0,
            f3: Features3D::new(fps),
            f2: Features2D::new(fps),
            hop: hop.max(1),
            since: 0,
            last: None,
        }
    }

    /// What the model reads.
    pub fn input(&self) -> InputKind {
        self.kind
    }

    /// The model's members.
    pub fn members(&self) -> usize {
        self.ens.len()
    }

    fn push_features(&mut self, x: FeatureVec) -> Option<[f32; NUM_CLASSES]> {
        for (net, ring) in self.ens.nets.iter_mut().zip(&mut self.projections) {
            let n = net.projection_len();
            net.project(&x, &mut ring[self.next * n..(self.next + 1) * n]);
        }
        self.next = (self.next + 1) % WINDOW;
        self.filled = (self.filled + 1).min(WINDOW);
        self.since += 1;
        if self.filled < WINDOW || self.since < self.hop {
            return None;
        }
        self.since = 0;
        let (projections, oldest) = (&self.projections, self.next);
        let p = self.ens.mean(|i, net| {
            let n = net.projection_len();
            net.reset();
            for k in 0..WINDOW {
                let slot = (oldest + k) % WINDOW;
                net.recur(&projections[i][slot * n..(slot + 1) * n]);
            }
            net.head()
        });
        self.last = Some(p);
        Some(p)
    }

    /// One fused pose (a [`InputKind::Fused3D`] model): new probabilities when a classification
    /// ran. A pose with missing or NaN joints is fine (see [`super::features`]). For a 2D model this
    /// returns `None` and changes nothing.
    pub fn push(&mut self, pose: &Pose3D) -> Option<[f32; NUM_CLASSES]> {
        if self.kind != InputKind::Fused3D {
            return None;
        }
        let x = self.f3.push_pose(pose);
        self.push_features(x)
    }

    /// One camera's detections (a [`InputKind::Camera2D`] model) with that camera's calibration;
    /// `None` for a 3D model.
    pub fn push_2d(&mut self, pose: &Pose2D, cam: &calibration::Camera) -> Option<[f32; NUM_CLASSES]> {
        if self.kind != InputKind::Camera2D {
            return None;
        }
        let x = self.f2.push(pose, cam);
        self.push_features(x)
    }

    /// What the safety engine gets: the most likely class and its probability, `Unknown` until the
    /// first window is full.
    pub fn estimate(&self) -> ActivityEstimate {
        match self.last {
            None => ActivityEstimate::UNKNOWN,
            Some(p) => {
                let (i, pr) = p.iter().enumerate().fold((0, f32::MIN), |a, (i, v)| if *v > a.1 { (i, *v) } else { a });
                ActivityEstimate { class: CLASSES[i], probability: pr as f64 }
            }
        }
    }

    /// Forgets the person (a new track).
    pub fn reset(&mut self) {
        self.f3.reset();
        self.f2.reset();
        self.next = 0;
        self.filled = 0;
        self.since = 0;
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::activity::model::random_model;
    use crate::rng::Rng;
    use crate::skeleton::{Joint3D, NUM_JOINTS};

    fn pose(i: usize) -> Pose3D {
        let mut p = Pose3D::empty(i as u64 * 33_333_333);
        for (j, slot) in p.joints.iter_mut().enumerate() {
            let t = i as f64 / 30.0;
            *slot = Some(Joint3D {
                position_m: [1.0 + 0.3 * t + 0.01 * j as f64, 2.0 + 0.1 * (t * 4.0).sin(), 0.1 * j as f64],
                covariance_m2: [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-4]],
                confidence: 0.9,
            });
        }
        p
    }

    #[test]
    fn int8_follows_float() {
        let m = random_model(InputKind::Fused3D, 32, 7);
        let (mut q, mut f) = (Ensemble::int8(&m), Ensemble::float(&m));
        let mut rng = Rng::new(4);
        let mut worst = 0.0f32;
        for _ in 0..20 {
            let frames: Vec<FeatureVec> = (0..WINDOW).map(|_| std::array::from_fn(|_| rng.normal() as f32)).collect();
            let (a, b) = (q.window(&frames), f.window(&frames));
            assert!((a.iter().sum::<f32>() - 1.0).abs() < 1e-4);
            for k in 0..NUM_CLASSES {
                worst = worst.max((a[k] - b[k]).abs());
            }
        }
        assert!(worst < 0.02, "int8 and float differ by {worst}");
        assert!(worst > 0.0, "the int8 path must actually use the quantised weights");
    }

    #[test]
    fn classifier_waits_for_a_window_then_answers_every_hop() {
        let m = random_model(InputKind::Fused3D, 8, 1);
        let mut c = ActivityClassifier::new(&m, 30.0, 5);
        assert_eq!(c.estimate(), ActivityEstimate::UNKNOWN);
        for i in 0..WINDOW - 1 {
            assert!(c.push(&pose(i)).is_none());
        }
        let p = c.push(&pose(WINDOW)).expect("a full window");
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        assert_ne!(c.estimate().class, crate::safety::Activity::Unknown);
        let answers = (0..20).filter(|i| c.push(&pose(WINDOW + 1 + i)).is_some()).count();
        assert_eq!(answers, 4);
        // A 2D push to a 3D model changes nothing.
        assert!(c.push_2d(&[None; NUM_JOINTS], &crate::sim::lab::rig().cameras[0]).is_none());
        c.reset();
        assert_eq!(c.estimate(), ActivityEstimate::UNKNOWN);
    }

    #[test]
    fn fast_tanh_and_sigmoid_follow_the_library() {
        let (mut worst_t, mut worst_s) = (0.0f32, 0.0f32);
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4; // -20 .. 20
            worst_t = worst_t.max((fast_tanh(x) - x.tanh()).abs());
            worst_s = worst_s.max((fast_sigmoid(x) - 1.0 / (1.0 + (-x).exp())).abs());
        }
        assert!(worst_t < 1e-6, "tanh off by {worst_t}");
        assert!(worst_s < 1e-6, "sigmoid off by {worst_s}");
        assert_eq!(fast_tanh(f32::INFINITY), 1.0);
        assert_eq!(fast_tanh(-1e30), -1.0);
        assert_eq!(fast_tanh(0.0), 0.0);
    }

    /// Three members with different weights.
    fn three_members() -> ModelFile {
        let mut m = random_model(InputKind::Fused3D, 8, 11);
        for seed in [12, 13] {
            m.members.push(random_model(InputKind::Fused3D, 8, seed).members.remove(0));
        }
        m
    }

    #[test]
    fn an_ensemble_is_the_mean_of_its_members() {
        let m = three_members();
        let mut rng = Rng::new(9);
        let frames: Vec<FeatureVec> = (0..WINDOW).map(|_| std::array::from_fn(|_| rng.normal() as f32)).collect();
        let p = Ensemble::int8(&m).window(&frames);
        let each: Vec<[f32; NUM_CLASSES]> =
            m.members.iter().map(|x| Network::int8(m.hidden, x).window(&frames)).collect();
        for k in 0..NUM_CLASSES {
            let mean = each.iter().map(|e| e[k]).sum::<f32>() / 3.0;
            assert!((p[k] - mean).abs() < 1e-6, "class {k}: {} vs {mean}", p[k]);
        }
        // The members do differ, so the mean is not any one of them.
        assert!(each.iter().all(|e| e.iter().zip(&p).any(|(a, b)| (a - b).abs() > 1e-4)));
    }

    #[test]
    fn the_classifier_with_kept_projections_equals_the_window_from_scratch() {
        // The classifier projects each frame once and reruns only the recurrence; the eval path
        // steps every frame of every window. They must give the same bits, member by member,
        // on a window that has wrapped the ring several times.
        let m = three_members();
        let mut c = ActivityClassifier::new(&m, 30.0, 1);
        assert_eq!(c.members(), 3);
        let mut f3 = Features3D::new(30.0);
        let mut feats = Vec::new();
        let mut ens = Ensemble::int8(&m);
        let mut checked = 0;
        for i in 0..3 * WINDOW + 17 {
            let p = pose(i);
            feats.push(f3.push_pose(&p));
            if let Some(got) = c.push(&p) {
                let want = ens.window(&feats[feats.len() - WINDOW..]);
                assert_eq!(got, want, "frame {i}");
                checked += 1;
            }
        }
        assert_eq!(checked, 2 * WINDOW + 18);
        c.reset();
        assert!((0..WINDOW - 1).all(|i| c.push(&pose(i)).is_none()), "reset empties the window");
    }

    #[test]
    fn nan_and_empty_poses_give_finite_probabilities() {
        let m = random_model(InputKind::Fused3D, 8, 2);
        let mut c = ActivityClassifier::new(&m, 30.0, 1);
        let mut out = None;
        for i in 0..WINDOW + 3 {
            let mut p = pose(i);
            if i % 3 == 0 {
                p.joints[4] = p.joints[4].map(|mut j| {
                    j.position_m[0] = f64::NAN;
                    j
                });
            }
            if i % 7 == 0 {
                p = Pose3D::empty(p.timestamp_ns);
            }
            out = c.push(&p).or(out);
        }
        let p = out.expect("answers");
        assert!(p.iter().all(|v| v.is_finite()));
    }
}
