//! Training with candle (CPU): the paper's network (LSTM, dropout 0.5, dense 100 ReLU x 2, softmax
//! 10), Adam, class-weighted cross-entropy, the epoch with the best validation accuracy kept.
//! Deterministic for a seed: initial weights, dropout masks and batch order come from the project's
//! own seeded generator, not candle's.

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};

use super::dataset::Sequence;
use super::features::NUM_FEATURES;
use super::model::{DENSE, FloatWeights};
use super::{NUM_CLASSES, WINDOW};
use crate::rng::Rng;

/// Training settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainConfig {
    /// LSTM units (the paper's 500).
    pub hidden: usize,
    /// Epochs (the paper's 100).
    pub epochs: usize,
    /// Stop after this many epochs without a better validation accuracy.
    pub patience: usize,
    /// Windows per batch.
    pub batch: usize,
    /// Adam learning rate (the paper's 2e-4).
    pub lr: f64,
    /// Dropout after the LSTM (the paper's 0.5).
    pub dropout: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig { hidden: 16, epochs: 100, patience: 15, batch: 32, lr: 2e-4, dropout: 0.5, seed: 1 }
    }
}

/// What training produced.
#[derive(Debug, Clone)]
pub struct Trained {
    /// The kept weights.
    pub weights: FloatWeights,
    /// Per-feature mean.
    pub mean: Vec<f32>,
    /// Per-feature 1/std.
    pub inv_std: Vec<f32>,
    /// Epochs run.
    pub epochs_run: usize,
    /// The kept epoch (1-based).
    pub best_epoch: usize,
    /// Its validation accuracy.
    pub val_accuracy: f64,
    /// Per epoch: (mean training loss, validation accuracy).
    pub history: Vec<(f64, f64)>,
}

struct Params {
    wx: Var,
    wh: Var,
    b: Var,
    w1: Var,
    b1: Var,
    w2: Var,
    b2: Var,
    w3: Var,
    b3: Var,
}

fn uniform(rng: &mut Rng, n: usize, bound: f64) -> Vec<f32> {
    (0..n).map(|_| rng.uniform_in(-bound, bound) as f32).collect()
}

impl Params {
    fn init(h: usize, rng: &mut Rng, dev: &Device) -> candle_core::Result<Params> {
        let f = NUM_FEATURES;
        let k = 1.0 / (h as f64).sqrt();
        let mut b = uniform(rng, 4 * h, k);
        // Forget-gate bias 1: remember by default early in training.
        for v in &mut b[h..2 * h] {
            *v += 1.0;
        }
        let v = |data: Vec<f32>, shape: (usize, usize)| Var::from_vec(data, shape, dev);
        let v1 = |data: Vec<f32>| {
            let n = data.len();
            Var::from_vec(data, n, dev)
        };
        Ok(Params {
            wx: v(uniform(rng, 4 * h * f, k), (4 * h, f))?,
            wh: v(uniform(rng, 4 * h * h, k), (4 * h, h))?,
            b: v1(b)?,
            w1: v(uniform(rng, DENSE * h, k), (DENSE, h))?,
            b1: v1(uniform(rng, DENSE, k))?,
            w2: v(uniform(rng, DENSE * DENSE, 0.1), (DENSE, DENSE))?,
            b2: v1(uniform(rng, DENSE, 0.1))?,
            w3: v(uniform(rng, NUM_CLASSES * DENSE, 0.1), (NUM_CLASSES, DENSE))?,
            b3: v1(uniform(rng, NUM_CLASSES, 0.1))?,
        })
    }

    fn vars(&self) -> Vec<Var> {
        [&self.wx, &self.wh, &self.b, &self.w1, &self.b1, &self.w2, &self.b2, &self.w3, &self.b3]
            .into_iter()
            .cloned()
            .collect()
    }

    /// Logits for normalised windows `x` (B, T, F); `dropout_mask` (B, H) already scaled, or None.
    fn forward(&self, x: &Tensor, dropout_mask: Option<&Tensor>) -> candle_core::Result<Tensor> {
        let (b, t, f) = x.dims3()?;
        let h = self.wh.dims()[1];
        // The input part of every step at once: (B*T, F) x (F, 4H).
        let xp = x.reshape((b * t, f))?.matmul(&self.wx.t()?)?.reshape((b, t, 4 * h))?;
        let xp = xp.broadcast_add(self.b.as_tensor())?;
        let mut hs = Tensor::zeros((b, h), DType::F32, x.device())?;
        let mut cs = Tensor::zeros((b, h), DType::F32, x.device())?;
        let wht = self.wh.t()?;
        for step in 0..t {
            let z = (xp.narrow(1, step, 1)?.squeeze(1)? + hs.matmul(&wht)?)?;
            let i = candle_nn::ops::sigmoid(&z.narrow(1, 0, h)?)?;
            let fg = candle_nn::ops::sigmoid(&z.narrow(1, h, h)?)?;
            let g = z.narrow(1, 2 * h, h)?.tanh()?;
            let o = candle_nn::ops::sigmoid(&z.narrow(1, 3 * h, h)?)?;
            cs = ((fg * &cs)? + (i * g)?)?;
            hs = (o * cs.tanh()?)?;
        }
        let hs = match dropout_mask {
            Some(m) => (hs * m)?,
            None => hs,
        };
        let d1 = hs.matmul(&self.w1.t()?)?.broadcast_add(self.b1.as_tensor())?.relu()?;
        let d2 = d1.matmul(&self.w2.t()?)?.broadcast_add(self.b2.as_tensor())?.relu()?;
        d2.matmul(&self.w3.t()?)?.broadcast_add(self.b3.as_tensor())
    }

    fn export(&self) -> candle_core::Result<FloatWeights> {
        let flat = |v: &Var| v.as_tensor().flatten_all()?.to_vec1::<f32>();
        let (wx, wh) = (flat(&self.wx)?, flat(&self.wh)?);
        let h = self.wh.dims()[1];
        let f = NUM_FEATURES;
        let mut lstm_w = Vec::with_capacity(4 * h * (f + h));
        for r in 0..4 * h {
            lstm_w.extend_from_slice(&wx[r * f..(r + 1) * f]);
            lstm_w.extend_from_slice(&wh[r * h..(r + 1) * h]);
        }
        Ok(FloatWeights {
            lstm_w,
            lstm_b: flat(&self.b)?,
            d1_w: flat(&self.w1)?,
            d1_b: flat(&self.b1)?,
            d2_w: flat(&self.w2)?,
            d2_b: flat(&self.b2)?,
            out_w: flat(&self.w3)?,
            out_b: flat(&self.b3)?,
        })
    }
}

/// Per-feature mean and 1/std over the frames of the training windows.
pub fn normalisation(seqs: &[Sequence], windows: &[(usize, usize)]) -> (Vec<f32>, Vec<f32>) {
    let mut sum = [0.0f64; NUM_FEATURES];
    let mut sq = [0.0f64; NUM_FEATURES];
    let mut n = 0.0;
    for &(i, s) in windows {
        for row in seqs[i].window(s).chunks_exact(NUM_FEATURES) {
            for k in 0..NUM_FEATURES {
                sum[k] += row[k] as f64;
                sq[k] += (row[k] as f64).powi(2);
            }
            n += 1.0;
        }
    }
    let n = f64::max(n, 1.0);
    let mean: Vec<f32> = sum.iter().map(|s| (s / n) as f32).collect();
    let inv: Vec<f32> = (0..NUM_FEATURES)
        .map(|k| (1.0 / ((sq[k] / n - (sum[k] / n).powi(2)).max(0.0).sqrt().max(1e-2))) as f32)
        .collect();
    (mean, inv)
}

fn batch_tensor(
    seqs: &[Sequence],
    ws: &[(usize, usize)],
    mean: &[f32],
    inv: &[f32],
    dev: &Device,
) -> candle_core::Result<Tensor> {
    let mut data = Vec::with_capacity(ws.len() * WINDOW * NUM_FEATURES);
    for &(i, s) in ws {
        for row in seqs[i].window(s).chunks_exact(NUM_FEATURES) {
            data.extend(row.iter().zip(mean).zip(inv).map(|((x, m), k)| (x - m) * k));
        }
    }
    Tensor::from_vec(data, (ws.len(), WINDOW, NUM_FEATURES), dev)
}

fn accuracy(
    p: &Params,
    seqs: &[Sequence],
    ws: &[(usize, usize)],
    mean: &[f32],
    inv: &[f32],
) -> candle_core::Result<f64> {
    if ws.is_empty() {
        return Ok(0.0);
    }
    let dev = Device::Cpu;
    let mut right = 0usize;
    for chunk in ws.chunks(128) {
        let logits = p.forward(&batch_tensor(seqs, chunk, mean, inv, &dev)?, None)?;
        let pred = logits.argmax(D::Minus1)?.to_vec1::<u32>()?;
        right += pred.iter().zip(chunk).filter(|(p, (i, _))| **p as u8 == seqs[*i].class).count();
    }
    Ok(right as f64 / ws.len() as f64)
}

/// Trains on `train`, keeps the epoch with the best accuracy on `val` (the last one when `val` is
/// empty). `progress` is called after each epoch with (epoch, loss, val accuracy).
pub fn train(
    seqs: &[Sequence],
    train: &[(usize, usize)],
    val: &[(usize, usize)],
    cfg: &TrainConfig,
    mut progress: impl FnMut(usize, f64, f64),
) -> candle_core::Result<Trained> {
    let dev = Device::Cpu;
    let mut rng = Rng::new(cfg.seed);
    let (mean, inv) = normalisation(seqs, train);
    let p = Params::init(cfg.hidden, &mut rng, &dev)?;
    let mut opt = AdamW::new(p.vars(), ParamsAdamW { lr: cfg.lr, weight_decay: 0.0, ..ParamsAdamW::default() })?;
    // Class weights: inverse frequency, so rare classes count as much as common ones.
    let mut counts = [0usize; NUM_CLASSES];
    for (i, _) in train {
        counts[seqs[*i].class as usize] += 1;
    }
    let present = counts.iter().filter(|c| **c > 0).count().max(1) as f32;
    let weights: Vec<f32> =
        counts.iter().map(|c| if *c > 0 { train.len() as f32 / (present * *c as f32) } else { 0.0 }).collect();
    let class_w = Tensor::from_vec(weights, NUM_CLASSES, &dev)?;
    let mut order: Vec<(usize, usize)> = train.to_vec();
    let (mut best, mut best_epoch, mut best_w) = (-1.0, 0, p.export()?);
    let mut history = Vec::new();
    for epoch in 1..=cfg.epochs {
        for i in (1..order.len()).rev() {
            let j = (rng.next_u64() % (i as u64 + 1)) as usize;
            order.swap(i, j);
        }
        let mut loss_sum = 0.0;
        for chunk in order.chunks(cfg.batch.max(1)) {
            let x = batch_tensor(seqs, chunk, &mean, &inv, &dev)?;
            let keep = 1.0 - cfg.dropout;
            let mask: Vec<f32> = (0..chunk.len() * cfg.hidden)
                .map(|_| if rng.uniform() < keep { (1.0 / keep) as f32 } else { 0.0 })
                .collect();
            let mask = Tensor::from_vec(mask, (chunk.len(), cfg.hidden), &dev)?;
            let logits = p.forward(&x, Some(&mask))?;
            let labels: Vec<u32> = chunk.iter().map(|(i, _)| seqs[*i].class as u32).collect();
            let labels = Tensor::from_vec(labels, (chunk.len(), 1), &dev)?;
            let logp = candle_nn::ops::log_softmax(&logits, D::Minus1)?;
            let picked = logp.gather(&labels, 1)?.squeeze(1)?;
            let w = class_w.gather(&labels.squeeze(1)?, 0)?;
            let loss = ((picked * &w)?.sum_all()? / (-(w.sum_all()?.to_scalar::<f32>()? as f64)))?;
            opt.backward_step(&loss)?;
            loss_sum += loss.to_scalar::<f32>()? as f64 * chunk.len() as f64;
        }
        let loss = loss_sum / order.len().max(1) as f64;
        let acc = if val.is_empty() { 0.0 } else { accuracy(&p, seqs, val, &mean, &inv)? };
        history.push((loss, acc));
        progress(epoch, loss, acc);
        if acc > best || val.is_empty() {
            best = acc;
            best_epoch = epoch;
            best_w = p.export()?;
        } else if epoch - best_epoch >= cfg.patience {
            break;
        }
    }
    Ok(Trained {
        weights: best_w,
        mean,
        inv_std: inv,
        epochs_run: history.len(),
        best_epoch,
        val_accuracy: best.max(0.0),
        history,
    })
}
