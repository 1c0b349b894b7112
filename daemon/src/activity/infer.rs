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

use heapless::HistoryBuf;

use super::features::{FeatureVec, Features2D, Features3D, NUM_FEATURES};
use super::model::{DENSE, InputKind, ModelFile, QMatrix};
use super::{CLASSES, NUM_CLASSES, WINDOW};
use crate::safety::ActivityEstimate;
use crate::skeleton::{Pose2D, Pose3D};

/// Row-by-vector products of a weight matrix.
pub trait MatVec {
    /// Output rows.
    fn rows(&self) -> usize;
    /// `W[r] . x`, x of length cols.
    fn row_dot(&self, r: usize, x: &[f32]) -> f32;
}

impl MatVec for QMatrix {
    fn rows(&self) -> usize {
        self.rows
    }
    fn row_dot(&self, r: usize, x: &[f32]) -> f32 {
        let row = &self.q[r * self.cols..(r + 1) * self.cols];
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
    fn row_dot(&self, r: usize, x: &[f32]) -> f32 {
        self.w[r * self.cols..(r + 1) * self.cols].iter().zip(x).map(|(a, b)| a * b).sum()
    }
}

/// The network with weights of type `M` and its scratch buffers.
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
    /// [normalised features; h].
    xh: Vec<f32>,
    c: Vec<f32>,
    z: Vec<f32>,
    d1: Vec<f32>,
    d2: Vec<f32>,
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl<M: MatVec> Network<M> {
    fn with(model: &ModelFile, lstm_w: M, d1_w: M, d2_w: M, out_w: M) -> Self {
        let h = model.hidden;
        let f = &model.float;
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
            mean: model.feature_mean.clone(),
            inv_std: model.feature_inv_std.clone(),
            xh: vec![0.0; NUM_FEATURES + h],
            c: vec![0.0; h],
            z: vec![0.0; 4 * h],
            d1: vec![0.0; DENSE],
            d2: vec![0.0; DENSE],
        }
    }

    /// Zero state.
    pub fn reset(&mut self) {
        self.xh.fill(0.0);
        self.c.fill(0.0);
    }

    /// One LSTM step on one frame's raw features.
    pub fn step(&mut self, x: &FeatureVec) {
        let h = self.hidden;
        for (((o, v), m), k) in self.xh.iter_mut().zip(x).zip(&self.mean).zip(&self.inv_std) {
            *o = (v - m) * k;
        }
        for r in 0..self.lstm_w.rows() {
            self.z[r] = self.lstm_w.row_dot(r, &self.xh) + self.lstm_b[r];
        }
        for u in 0..h {
            let i = sigmoid(self.z[u]);
            let f = sigmoid(self.z[h + u]);
            let g = self.z[2 * h + u].tanh();
            let o = sigmoid(self.z[3 * h + u]);
            self.c[u] = f * self.c[u] + i * g;
            self.xh[NUM_FEATURES + u] = o * self.c[u].tanh();
        }
    }

    /// The head on the current hidden state: class probabilities.
    pub fn head(&mut self) -> [f32; NUM_CLASSES] {
        let h = &self.xh[NUM_FEATURES..];
        for r in 0..DENSE {
            self.d1[r] = (self.d1_w.row_dot(r, h) + self.d1_b[r]).max(0.0);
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
    /// The int8 network of a model.
    pub fn int8(model: &ModelFile) -> Self {
        let q = &model.int8;
        Network::with(model, q.lstm_w.clone(), q.d1_w.clone(), q.d2_w.clone(), q.out_w.clone())
    }
}

impl Network<FMatrix> {
    /// The float network of a model.
    pub fn float(model: &ModelFile) -> Self {
        let (h, f) = (model.hidden, &model.float);
        let m = |rows, cols, w: &Vec<f32>| FMatrix { rows, cols, w: w.clone() };
        Network::with(
            model,
            m(4 * h, NUM_FEATURES + h, &f.lstm_w),
            m(DENSE, h, &f.d1_w),
            m(DENSE, DENSE, &f.d2_w),
            m(NUM_CLASSES, DENSE, &f.out_w),
        )
    }
}

/// The activity stage for one tracked person: poses in, class probabilities out.
pub struct ActivityClassifier {
    kind: InputKind,
    net: Network<QMatrix>,
    f3: Features3D,
    f2: Features2D,
    window: HistoryBuf<FeatureVec, WINDOW>,
    hop: usize,
    since: usize,
    last: Option<[f32; NUM_CLASSES]>,
}

impl ActivityClassifier {
    /// A classifier for `model`, fed at `fps`, classifying every `hop` frames (>= 1) once a window
    /// is full. All memory is taken here.
    pub fn new(model: &ModelFile, fps: f64, hop: usize) -> Self {
        ActivityClassifier {
            kind: model.input,
            net: Network::int8(model),
            f3: Features3D::new(fps),
            f2: Features2D::new(fps),
            window: HistoryBuf::new(),
            hop: hop.max(1),
            since: 0,
            last: None,
        }
    }

    /// What the model reads.
    pub fn input(&self) -> InputKind {
        self.kind
    }

    fn push_features(&mut self, x: FeatureVec) -> Option<[f32; NUM_CLASSES]> {
        self.window.write(x);
        self.since += 1;
        if !self.window.is_full() || self.since < self.hop {
            return None;
        }
        self.since = 0;
        let p = self.net.window(self.window.oldest_ordered());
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
        self.window.clear();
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
        let (mut q, mut f) = (Network::int8(&m), Network::float(&m));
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
