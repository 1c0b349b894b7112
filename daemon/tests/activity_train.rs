//! A tiny training run (feature `train`) that must be deterministic and learn, and whose int8 model
//! must keep what it learnt.

use hrc_guard::activity::class_index;
use hrc_guard::activity::dataset::Sequence;
use hrc_guard::activity::features::NUM_FEATURES;
use hrc_guard::activity::infer::Ensemble;
use hrc_guard::activity::model::{InputKind, ModelFile, Provenance};
use hrc_guard::activity::train::{TrainConfig, train};
use hrc_guard::safety::Activity;

#[test]
fn tiny_training_is_deterministic_and_learns() {
    let mut seqs = Vec::new();
    for k in 0..24 {
        let class = if k % 2 == 0 { class_index(Activity::Walking) } else { class_index(Activity::Hammering) }.unwrap();
        let freq = if k % 2 == 0 { 0.1 } else { 0.6 };
        let mut features = vec![0.0f32; 140 * NUM_FEATURES];
        for t in 0..140 {
            features[t * NUM_FEATURES] = ((t as f32 + k as f32) * freq).sin();
            features[t * NUM_FEATURES + 1] = 0.1 * k as f32;
        }
        seqs.push(Sequence {
            subject: format!("x:{}", k % 6),
            source: format!("t{k}"),
            class: class as u8,
            synthetic: false,
            cameras: 4,
            features,
        });
    }
    let all: Vec<(usize, usize)> =
        seqs.iter().enumerate().flat_map(|(i, s)| s.window_starts().map(move |w| (i, w))).collect();
    let cfg = TrainConfig { hidden: 8, epochs: 25, patience: 100, batch: 8, lr: 1e-2, dropout: 0.5, seed: 3 };
    let a = train(&seqs, &all, &all, &cfg, |_, _, _| {}).unwrap();
    let b = train(&seqs, &all, &all, &cfg, |_, _, _| {}).unwrap();
    assert_eq!(a.weights, b.weights, "same seed, same weights");
    assert!(a.val_accuracy > 0.9, "accuracy {}", a.val_accuracy);
    let model = ModelFile::new(InputKind::Fused3D, 8, a.mean, a.inv_std, a.weights, Provenance::default());
    let mut net = Ensemble::int8(&model);
    let right = all
        .iter()
        .filter(|(i, s)| {
            let rows = seqs[*i].window(*s).chunks_exact(NUM_FEATURES).map(|r| r.try_into().unwrap());
            let p = net.window(rows);
            let best = (0..10).fold(0, |b, c| if p[c] > p[b] { c } else { b });
            best == seqs[*i].class as usize
        })
        .count();
    assert!(right as f64 / all.len() as f64 > 0.9, "int8 accuracy {right}/{}", all.len());
}
