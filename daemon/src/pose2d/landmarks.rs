//! The landmark model's output decoded into image landmarks: 39 points (33 body landmarks, then
//! the auxiliary pair used to track the ROI, then 4 unused) of x, y, z in crop pixels, visibility
//! and presence logits; x, y refined on the 64x64 heatmaps (MediaPipe's
//! `RefineLandmarksFromHeatmapCalculator`: the sigmoid heatmap's weighted mean in a window around
//! the landmark, if the window's peak reaches 0.5); then projected from the crop to the image
//! (`LandmarkProjectionCalculator`).

use super::roi::Roi;

/// Points the landmark model outputs.
pub const MODEL_LANDMARKS: usize = 39;
/// The body landmarks (BlazePose topology).
pub const BODY_LANDMARKS: usize = 33;
/// Values per point in the landmark output.
pub const LANDMARK_VALUES: usize = 5;
/// Side of the landmark model's input, px.
pub const LANDMARK_INPUT_PX: usize = 256;
/// Side of the heatmaps.
pub const HEATMAP_PX: usize = 64;
/// The auxiliary landmarks that give the next frame's ROI: centre, scale point.
pub const AUX_CENTRE: usize = 33;
/// See [`AUX_CENTRE`].
pub const AUX_SCALE: usize = 34;

/// One landmark in the image, normalised (x by width, y by height; z by width, relative to the hips).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Landmark {
    /// x, normalised.
    pub x: f32,
    /// y, normalised.
    pub y: f32,
    /// z (depth), normalised by the ROI's width.
    pub z: f32,
    /// Visibility in [0, 1] (sigmoid of the logit).
    pub visibility: f32,
    /// Presence in [0, 1].
    pub presence: f32,
}

/// Heatmap refinement parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineParams {
    /// Window side, heatmap cells (odd). The 0.10.14 graph names 7; `mp.solutions.pose`'s output
    /// matches a window of 9, see the README's pose2d section.
    pub kernel: usize,
    /// Minimum heatmap peak in the window for the refinement to apply.
    pub min_confidence: f32,
}

impl Default for RefineParams {
    fn default() -> Self {
        RefineParams { kernel: 9, min_confidence: 0.5 }
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Decodes `raw` (39 x 5) with `heatmap` (64 x 64 x 39, NHWC logits; `None`: no refinement) for a
/// crop taken at `roi`, into `out`.
pub fn decode(
    raw: &[f32],
    heatmap: Option<&[f32]>,
    roi: &Roi,
    refine: RefineParams,
    out: &mut [Landmark; MODEL_LANDMARKS],
) {
    let side = LANDMARK_INPUT_PX as f32;
    for (i, lm) in out.iter_mut().enumerate() {
        let v = &raw[i * LANDMARK_VALUES..(i + 1) * LANDMARK_VALUES];
        let (mut x, mut y) = (v[0] / side, v[1] / side);
        if let Some(hm) = heatmap {
            if let Some((rx, ry)) = refine_one(hm, i, x, y, refine) {
                x = rx;
                y = ry;
            }
        }
        let (dx, dy) = (x - 0.5, y - 0.5);
        let (sin, cos) = roi.rotation.sin_cos();
        *lm = Landmark {
            x: (cos * dx - sin * dy) * roi.width + roi.x_centre,
            y: (sin * dx + cos * dy) * roi.height + roi.y_centre,
            z: v[2] / side * roi.width,
            visibility: sigmoid(v[3]),
            presence: sigmoid(v[4]),
        };
    }
}

/// The refined (x, y) of landmark `i`, normalised to the crop, or `None` to keep the regression.
fn refine_one(hm: &[f32], i: usize, x: f32, y: f32, p: RefineParams) -> Option<(f32, f32)> {
    let n = HEATMAP_PX as i64;
    // As the C++: truncation towards zero, but a negative coordinate is outside.
    let (fx, fy) = (x * n as f32, y * n as f32);
    if !(fx.is_finite() && fy.is_finite()) || fx < 0.0 || fy < 0.0 {
        return None;
    }
    let (col, row) = (fx as i64, fy as i64);
    if col >= n || row >= n {
        return None;
    }
    let half = (p.kernel as i64 - 1) / 2;
    let (c0, c1) = ((col - half).max(0), (col + half + 1).min(n));
    let (r0, r1) = ((row - half).max(0), (row + half + 1).min(n));
    let (mut sum, mut sx, mut sy, mut peak) = (0.0f64, 0.0f64, 0.0f64, 0.0f32);
    for r in r0..r1 {
        for c in c0..c1 {
            let v = sigmoid(hm[(r as usize * HEATMAP_PX + c as usize) * MODEL_LANDMARKS + i]);
            peak = peak.max(v);
            sum += v as f64;
            sx += c as f64 * v as f64;
            sy += r as f64 * v as f64;
        }
    }
    if peak >= p.min_confidence && sum > 0.0 {
        Some(((sx / sum / n as f64) as f32, (sy / sum / n as f64) as f32))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw_at(x_px: f32, y_px: f32) -> Vec<f32> {
        let mut raw = vec![0.0; MODEL_LANDMARKS * LANDMARK_VALUES];
        for i in 0..MODEL_LANDMARKS {
            raw[i * 5] = x_px;
            raw[i * 5 + 1] = y_px;
            raw[i * 5 + 3] = 2.0;
        }
        raw
    }

    #[test]
    fn projection_undoes_the_crop() {
        // ROI: centre (0.5, 0.5), a quarter of the image, turned 90 degrees.
        let roi =
            Roi { x_centre: 0.5, y_centre: 0.5, width: 0.25, height: 0.25, rotation: std::f32::consts::FRAC_PI_2 };
        let mut out = [Landmark::default(); MODEL_LANDMARKS];
        // A point right of the crop's centre lands below the ROI centre in the image.
        decode(&raw_at(192.0, 128.0), None, &roi, RefineParams::default(), &mut out);
        assert!((out[0].x - 0.5).abs() < 1e-6 && (out[0].y - (0.5 + 0.25 * 0.25)).abs() < 1e-6, "{:?}", out[0]);
        assert!((out[0].visibility - sigmoid(2.0)).abs() < 1e-6);
    }

    #[test]
    fn heatmap_peak_pulls_the_landmark_and_a_weak_one_does_not() {
        let roi = Roi { x_centre: 0.5, y_centre: 0.5, width: 1.0, height: 1.0, rotation: 0.0 };
        let mut hm = vec![-10.0f32; HEATMAP_PX * HEATMAP_PX * MODEL_LANDMARKS];
        // Landmark 3's heatmap peaks at cell (col 34, row 30); the regression says (32, 32).
        hm[(30 * HEATMAP_PX + 34) * MODEL_LANDMARKS + 3] = 10.0;
        let mut out = [Landmark::default(); MODEL_LANDMARKS];
        decode(&raw_at(128.0, 128.0), Some(&hm), &roi, RefineParams::default(), &mut out);
        assert!((out[3].x - 34.0 / 64.0).abs() < 1e-3 && (out[3].y - 30.0 / 64.0).abs() < 1e-3, "{:?}", out[3]);
        // Landmark 0's heatmap is flat and low: the regression stands.
        assert!((out[0].x - 0.5).abs() < 1e-6 && (out[0].y - 0.5).abs() < 1e-6);
        // Outside the window (kernel 9: +-4 cells) the peak is not seen.
        let mut hm2 = vec![-10.0f32; HEATMAP_PX * HEATMAP_PX * MODEL_LANDMARKS];
        hm2[(32 * HEATMAP_PX + 40) * MODEL_LANDMARKS] = 10.0;
        decode(&raw_at(128.0, 128.0), Some(&hm2), &roi, RefineParams::default(), &mut out);
        assert!((out[0].x - 0.5).abs() < 1e-6);
    }
}
