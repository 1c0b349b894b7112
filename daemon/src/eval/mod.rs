//! `hrc-guard eval`: measures the fusion methods, either on ground truth through the rig
//! simulator ([`simulated`]) or on a real recording against its detections and a peer's
//! reconstruction ([`real`]). Every method runs through the same [`Fusion`] trait.

pub mod gt_check;
pub mod multi_person;
pub mod real;
pub mod simulated;

use calibration::Rig;

use crate::fusion::{DltFusion, DltMode, Fusion, FusionConfig, ParticleFilter};

/// The three methods, in report order.
pub fn methods(rig: &Rig, cfg: &FusionConfig) -> Vec<Box<dyn Fusion>> {
    vec![
        Box::new(ParticleFilter::new(rig, *cfg)),
        Box::new(DltFusion::new(rig, DltMode::Plain, cfg)),
        Box::new(DltFusion::new(rig, DltMode::Robust, cfg)),
    ]
}

/// Median of a sample (NaN when empty).
pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Mean of a sample (NaN when empty).
pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() { f64::NAN } else { values.iter().sum::<f64>() / values.len() as f64 }
}

/// A number for JSON: NaN and infinities become null rather than invalid JSON.
pub fn num(x: f64) -> serde_json::Value {
    serde_json::Number::from_f64(x).map(serde_json::Value::Number).unwrap_or(serde_json::Value::Null)
}

/// A progress bar on stderr for a person waiting (hidden when stderr is not a terminal).
pub fn progress(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(what.to_owned());
    bar
}

#[cfg(test)]
mod tests {
    #[test]
    fn median_and_mean() {
        assert_eq!(super::median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(super::median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(super::median(&[]).is_nan());
        assert_eq!(super::mean(&[1.0, 2.0]), 1.5);
        assert!(super::num(f64::NAN).is_null());
    }
}
