//! Evaluation on ground truth: every ground-truth body is its own track over the consecutive
//! frames; the simulator turns its joints into detections in each camera; each method fuses them;
//! the error is the 3D distance to the truth over the visible ground-truth joints (MPJPE), and
//! again over those the ground-truth check ([`super::gt_check`]) keeps.

use std::collections::BTreeMap;
use std::time::Instant;

use calibration::Rig;
use serde_json::{Value, json};

use super::gt_check::GtDoubts;
use super::{mean, median, methods, num};
use crate::fusion::{Fusion, FusionConfig};
use crate::io::panoptic_gt::GtFrame;
use crate::sim::{SimConfig, Simulator};
use crate::skeleton::{NUM_JOINTS, Pose2D};

/// One method's figures.
#[derive(Debug, Clone, Default)]
pub struct MethodResult {
    /// Per scored joint, the 3D error in mm (ground-truth joints the check keeps).
    pub errors_mm: Vec<f64>,
    /// The same over every visible ground-truth joint, the check's doubtful ones included.
    pub errors_all_gt_mm: Vec<f64>,
    /// The same, over the joints that at least two cameras reported in that frame (the joints a
    /// triangulation can estimate at all).
    pub errors_2plus_views_mm: Vec<f64>,
    /// Visible ground-truth joints the method gave no estimate for.
    pub joints_missed: usize,
    /// Time per person-frame (all views fused and the estimate read), µs.
    pub micros: Vec<f64>,
}

impl MethodResult {
    /// The JSON object of the shape.
    pub fn to_json(&self) -> Value {
        json!({
            "mpjpe_mean_mm": num(mean(&self.errors_mm)),
            "mpjpe_median_mm": num(median(&self.errors_mm)),
            "joints_scored": self.errors_mm.len(),
            "mpjpe_mean_mm_all_gt": num(mean(&self.errors_all_gt_mm)),
            "joints_scored_all_gt": self.errors_all_gt_mm.len(),
            "mpjpe_mean_mm_2plus_views": num(mean(&self.errors_2plus_views_mm)),
            "joints_scored_2plus_views": self.errors_2plus_views_mm.len(),
            "joints_missed": self.joints_missed,
            "us_per_frame": num(mean(&self.micros)),
        })
    }
}

/// Runs every method over every body of `frames`, seen by `rig`'s cameras through the simulator.
pub fn run(
    rig: &Rig,
    frames: &[GtFrame],
    sim: SimConfig,
    fusion: &FusionConfig,
    doubts: &GtDoubts,
    bar: &indicatif::ProgressBar,
) -> Vec<(String, MethodResult)> {
    let mut simulator = Simulator::new(sim);
    let mut tracks: BTreeMap<i64, Vec<Box<dyn Fusion>>> = BTreeMap::new();
    let names: Vec<String> = methods(rig, fusion).iter().map(|m| m.name().to_owned()).collect();
    let mut results: Vec<MethodResult> = vec![MethodResult::default(); names.len()];
    let mut detections: Vec<Pose2D> = Vec::with_capacity(rig.cameras.len());
    for (i, frame) in frames.iter().enumerate() {
        for (id, truth) in &frame.bodies {
            detections.clear();
            detections.extend(rig.cameras.iter().map(|c| simulator.detect(c, truth)));
            let track = tracks.entry(*id).or_insert_with(|| {
                // Each body gets its own filter seed so tracks are independent.
                let cfg = FusionConfig { seed: fusion.seed.wrapping_add(*id as u64), ..*fusion };
                methods(rig, &cfg)
            });
            for (m, result) in track.iter_mut().zip(results.iter_mut()) {
                let t0 = Instant::now();
                for (c, d) in detections.iter().enumerate() {
                    m.update(c, frame.timestamp_ns, d);
                }
                let est = m.estimate();
                result.micros.push(t0.elapsed().as_secs_f64() * 1e6);
                for j in 0..NUM_JOINTS {
                    let Some(gt) = truth[j] else { continue };
                    match est.joints[j] {
                        Some(e) => {
                            let d = (0..3).map(|k| (e.position_m[k] - gt[k]).powi(2)).sum::<f64>().sqrt();
                            result.errors_all_gt_mm.push(d * 1000.0);
                            if doubts.contains(i, *id, j) {
                                continue;
                            }
                            result.errors_mm.push(d * 1000.0);
                            if detections.iter().filter(|p| p[j].is_some()).count() >= 2 {
                                result.errors_2plus_views_mm.push(d * 1000.0);
                            }
                        }
                        None => result.joints_missed += usize::from(!doubts.contains(i, *id, j)),
                    }
                }
            }
        }
        bar.inc(1);
    }
    names.into_iter().zip(results).collect()
}

/// The report of the shape: `{"methods": {name: {...}}}` plus what was run.
pub fn report(
    results: &[(String, MethodResult)],
    cameras: &[String],
    sim: &SimConfig,
    frames: usize,
    bodies: usize,
    fusion: &FusionConfig,
    doubts: &GtDoubts,
) -> Value {
    let methods: serde_json::Map<String, Value> = results.iter().map(|(n, r)| (n.clone(), r.to_json())).collect();
    json!({
        "methods": methods,
        "setup": {
            "cameras": cameras,
            "noise_px": sim.noise_px,
            "dropout": sim.dropout,
            "outliers": sim.outliers,
            "seed": sim.seed,
            "frames": frames,
            "bodies": bodies,
            "particles_per_joint": fusion.particles_per_joint,
        },
        "ground_truth_check": {
            "rule": format!(
                "a joint whose every bone is off that person's median length by more than {:.0} % is not scored",
                super::gt_check::MAX_BONE_DEVIATION * 100.0
            ),
            "joints_set_aside": doubts.len(),
            "set_aside": doubts.iter().map(|(f, b, j)| json!({
                "frame_index": f,
                "body": b,
                "joint": crate::skeleton::Joint::ALL[*j].name(),
            })).collect::<Vec<_>>(),
        }
    })
}
