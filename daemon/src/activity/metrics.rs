//! Scores of a model on windows: accuracy, per-class and macro precision/recall/F1, the confusion
//! matrix, accuracy on real and on synthetic windows, precision-recall curves (one class against
//! the rest, from the predicted probability); a confusion-matrix PNG and an SVG of the curves;
//! how far an accuracy can be trusted when its windows come in clusters (a recording's windows
//! overlap and share a person, so they are not independent draws): a bootstrap over recordings.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::{Value, json};

use super::{CLASSES, NUM_CLASSES};

/// One scored window.
#[derive(Debug, Clone, Copy)]
pub struct Scored {
    /// True class.
    pub truth: usize,
    /// Probabilities.
    pub probs: [f32; NUM_CLASSES],
    /// From a synthetic class.
    pub synthetic: bool,
}

impl Scored {
    /// The predicted class.
    pub fn predicted(&self) -> usize {
        (0..NUM_CLASSES).fold(0, |b, i| if self.probs[i] > self.probs[b] { i } else { b })
    }
}

/// Accuracy of a list (0 when empty).
pub fn accuracy(s: &[Scored]) -> f64 {
    if s.is_empty() {
        return 0.0;
    }
    s.iter().filter(|w| w.predicted() == w.truth).count() as f64 / s.len() as f64
}

/// Confusion matrix, rows = truth, columns = prediction.
pub fn confusion(s: &[Scored]) -> [[usize; NUM_CLASSES]; NUM_CLASSES] {
    let mut m = [[0; NUM_CLASSES]; NUM_CLASSES];
    for w in s {
        m[w.truth][w.predicted()] += 1;
    }
    m
}

/// The JSON document of a scored list (classes without support are left out of the macro
/// averages and reported with `support: 0`).
pub fn report(s: &[Scored]) -> Value {
    let m = confusion(s);
    let mut per_class = serde_json::Map::new();
    let (mut sp, mut sr, mut sf, mut n) = (0.0, 0.0, 0.0, 0.0);
    for c in 0..NUM_CLASSES {
        let tp = m[c][c] as f64;
        let support: usize = m[c].iter().sum();
        let predicted: usize = (0..NUM_CLASSES).map(|r| m[r][c]).sum();
        let p = if predicted > 0 { tp / predicted as f64 } else { 0.0 };
        let r = if support > 0 { tp / support as f64 } else { 0.0 };
        let f = if p + r > 0.0 { 2.0 * p * r / (p + r) } else { 0.0 };
        if support > 0 {
            sp += p;
            sr += r;
            sf += f;
            n += 1.0;
        }
        per_class.insert(CLASSES[c].name().into(), json!({"precision": p, "recall": r, "f1": f, "support": support}));
    }
    let n = f64::max(n, 1.0);
    let real: Vec<Scored> = s.iter().filter(|w| !w.synthetic).copied().collect();
    let synth: Vec<Scored> = s.iter().filter(|w| w.synthetic).copied().collect();
    let mut v = json!({
        "classes": CLASSES.iter().map(|c| c.name()).collect::<Vec<_>>(),
        "accuracy": accuracy(s),
        "macro_precision": sp / n,
        "macro_recall": sr / n,
        "macro_f1": sf / n,
        "per_class": per_class,
        "confusion": m.iter().map(|r| r.to_vec()).collect::<Vec<_>>(),
        "windows": s.len(),
        "real_windows": real.len(),
    });
    if !real.is_empty() {
        v["accuracy_real"] = json!(accuracy(&real));
    }
    if !synth.is_empty() {
        v["accuracy_synthetic"] = json!(accuracy(&synth));
    }
    v
}

/// Precision-recall curve of class `c` against the rest: (recall, precision) per threshold.
pub fn pr_curve(s: &[Scored], c: usize) -> Vec<(f64, f64)> {
    let mut v: Vec<(f32, bool)> = s.iter().map(|w| (w.probs[c], w.truth == c)).collect();
    v.sort_by(|a, b| b.0.total_cmp(&a.0));
    let pos = v.iter().filter(|x| x.1).count();
    if pos == 0 {
        return Vec::new();
    }
    let (mut tp, mut fp) = (0.0, 0.0);
    let mut out = vec![(0.0, 1.0)];
    for (_, t) in v {
        if t {
            tp += 1.0
        } else {
            fp += 1.0
        }
        out.push((tp / pos as f64, tp / (tp + fp)));
    }
    out
}

/// Writes the confusion matrix as a PNG heat map (row-normalised; rows truth in class order, columns
/// prediction; a white frame marks the diagonal).
pub fn confusion_png(s: &[Scored], path: &Path) -> Result<(), image::ImageError> {
    let m = confusion(s);
    let cell = 40u32;
    let size = cell * NUM_CLASSES as u32;
    let mut img = image::RgbImage::new(size, size);
    for (r, row) in m.iter().enumerate() {
        let total: usize = row.iter().sum();
        for (c, n) in row.iter().enumerate() {
            let f = if total > 0 { *n as f64 / total as f64 } else { 0.0 };
            let colour = image::Rgb([(255.0 * (1.0 - f)) as u8, (255.0 * (1.0 - 0.6 * f)) as u8, 255]);
            for y in 0..cell {
                for x in 0..cell {
                    let edge = x == 0 || y == 0 || x == cell - 1 || y == cell - 1;
                    let px = if edge && r == c { image::Rgb([0, 0, 0]) } else { colour };
                    img.put_pixel(c as u32 * cell + x, r as u32 * cell + y, px);
                }
            }
        }
    }
    img.save(path)
}

/// SVG of the per-class precision-recall curves, with a legend.
pub fn pr_svg(s: &[Scored]) -> String {
    let (w, h, pad) = (520.0, 420.0, 40.0);
    let mut out = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' font-family='sans-serif' font-size='11'>\
         <rect width='100%' height='100%' fill='white'/>\
         <text x='{pad}' y='20'>precision-recall per class (one against the rest)</text>\
         <line x1='{pad}' y1='{}' x2='{}' y2='{}' stroke='black'/><line x1='{pad}' y1='{pad}' x2='{pad}' y2='{}' stroke='black'/>\
         <text x='{}' y='{}'>recall</text><text x='4' y='{pad}'>precision</text>",
        h - pad,
        w - 160.0,
        h - pad,
        h - pad,
        (w - 160.0) / 2.0,
        h - 10.0
    );
    let colours =
        ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
    for c in 0..NUM_CLASSES {
        let curve = pr_curve(s, c);
        if curve.is_empty() {
            continue;
        }
        let pts: Vec<String> = curve
            .iter()
            .map(|(r, p)| format!("{:.1},{:.1}", pad + r * (w - 160.0 - pad), (h - pad) - p * (h - 2.0 * pad)))
            .collect();
        let _ = write!(
            out,
            "<polyline fill='none' stroke='{}' stroke-width='1.5' points='{}'/>",
            colours[c],
            pts.join(" ")
        );
        let _ = write!(
            out,
            "<rect x='{}' y='{}' width='10' height='10' fill='{}'/><text x='{}' y='{}'>{}</text>",
            w - 150.0,
            pad + 16.0 * c as f64,
            colours[c],
            w - 135.0,
            pad + 9.0 + 16.0 * c as f64,
            CLASSES[c].name()
        );
    }
    out.push_str("</svg>");
    out
}

/// A 95 % interval of the accuracy of windows grouped by recording (`groups`: right and total
/// windows per recording), by resampling whole recordings with replacement `resamples` times
/// (percentile bootstrap, deterministic for `seed`). Windows of one recording overlap by 80 % and
/// are of one person; a binomial interval over windows would pretend they were independent and
/// come out too narrow. `None` without windows.
pub fn cluster_bootstrap_ci95(groups: &[(usize, usize)], resamples: usize, seed: u64) -> Option<(f64, f64)> {
    let total: usize = groups.iter().map(|g| g.1).sum();
    if total == 0 || resamples == 0 {
        return None;
    }
    let mut rng = crate::rng::Rng::new(seed);
    let mut acc: Vec<f64> = (0..resamples)
        .map(|_| {
            let (mut right, mut n) = (0, 0);
            for _ in 0..groups.len() {
                let g = groups[(rng.next_u64() % groups.len() as u64) as usize];
                right += g.0;
                n += g.1;
            }
            if n == 0 { 0.0 } else { right as f64 / n as f64 }
        })
        .collect();
    acc.sort_by(f64::total_cmp);
    let at = |q: f64| acc[((q * (resamples - 1) as f64).round() as usize).min(resamples - 1)];
    Some((at(0.025), at(0.975)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bootstrap_interval_holds_the_estimate_and_widens_with_uneven_recordings() {
        // 20 recordings of 10 windows, 90 % right: evenly (9 of 10 each) or all in two recordings.
        let even = vec![(9, 10); 20];
        let mut lumpy = vec![(10, 10); 18];
        lumpy.extend([(0, 10), (0, 10)]);
        let (lo, hi) = cluster_bootstrap_ci95(&even, 2000, 1).unwrap();
        assert!((lo - 0.9).abs() < 1e-12 && (hi - 0.9).abs() < 1e-12, "{lo} {hi}");
        let (lo, hi) = cluster_bootstrap_ci95(&lumpy, 2000, 1).unwrap();
        assert!(lo < 0.85 && hi == 1.0 && lo <= 0.9 && 0.9 <= hi, "{lo} {hi}");
        assert_eq!(cluster_bootstrap_ci95(&lumpy, 2000, 1), cluster_bootstrap_ci95(&lumpy, 2000, 1));
        assert_eq!(cluster_bootstrap_ci95(&[], 2000, 1), None);
        assert_eq!(cluster_bootstrap_ci95(&[(0, 0)], 2000, 1), None);
    }

    fn sc(truth: usize, pred: usize, synthetic: bool) -> Scored {
        let mut probs = [0.0; NUM_CLASSES];
        probs[pred] = 1.0;
        Scored { truth, probs, synthetic }
    }

    #[test]
    fn report_counts_and_averages() {
        let s = [sc(0, 0, false), sc(0, 1, false), sc(1, 1, false), sc(5, 5, true)];
        let r = report(&s);
        assert_eq!(r["windows"], 4);
        assert_eq!(r["real_windows"], 3);
        assert!((r["accuracy"].as_f64().unwrap() - 0.75).abs() < 1e-12);
        assert!((r["accuracy_real"].as_f64().unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(r["accuracy_synthetic"], 1.0);
        assert_eq!(r["confusion"][0][1], 1);
        assert!((r["per_class"]["sitting"]["precision"].as_f64().unwrap() - 0.5).abs() < 1e-12);
        // Macro over the three classes with support: P = (1 + 0.5 + 1) / 3.
        assert!((r["macro_precision"].as_f64().unwrap() - 2.5 / 3.0).abs() < 1e-12);
        assert_eq!(r["per_class"]["walking"]["support"], 0);
        let curve = pr_curve(&s, 0);
        assert_eq!(curve.last().unwrap().0, 1.0);
    }
}
