//! The pose detector's output decoded into person detections: per anchor a score (sigmoid of the
//! clipped logit) and a box with four keypoints relative to the anchor, kept above the minimum
//! score, then merged by weighted non-maximum suppression (MediaPipe's `WEIGHTED` algorithm, IoU
//! threshold 0.3): each cluster becomes the score-weighted mean of its members, with the best
//! member's score. The result is a list, best first, so that several people can be handed to the
//! landmark model later; today the estimator uses the first.

use super::anchors::{DETECTOR_INPUT_PX, NUM_ANCHORS};

/// Values per anchor in the raw box output: box centre x, y, width, height, then 4 keypoints x, y.
pub const BOX_VALUES: usize = 12;
/// Keypoints per detection: hip centre, the body circle's scale point, and two face points.
pub const DETECTION_KEYPOINTS: usize = 4;

/// Detector parameters (pose_detection_cpu.pbtxt).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorParams {
    /// Minimum score of a raw detection.
    pub min_score: f32,
    /// IoU above which two detections are one person.
    pub nms_iou: f32,
    /// Logits are clipped to +-this before the sigmoid.
    pub score_clip: f32,
}

impl Default for DetectorParams {
    fn default() -> Self {
        DetectorParams { min_score: 0.5, nms_iou: 0.3, score_clip: 100.0 }
    }
}

/// One person found by the detector, in the detector's (letterboxed) input, normalised to [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Score in [0, 1].
    pub score: f32,
    /// xmin, ymin, xmax, ymax.
    pub bbox: [f32; 4],
    /// The keypoints (x, y).
    pub keypoints: [[f32; 2]; DETECTION_KEYPOINTS],
}

/// Decodes and merges detections with buffers sized at start-up.
#[derive(Debug)]
pub struct DetectionDecoder {
    params: DetectorParams,
    raw: Vec<Detection>,
    order: Vec<usize>,
    remaining: Vec<usize>,
}

impl DetectionDecoder {
    /// A decoder for the model's anchor count.
    pub fn new(params: DetectorParams) -> Self {
        DetectionDecoder {
            params,
            raw: Vec::with_capacity(NUM_ANCHORS),
            order: Vec::with_capacity(NUM_ANCHORS),
            remaining: Vec::with_capacity(NUM_ANCHORS),
        }
    }

    /// Decodes `raw_boxes` (NUM_ANCHORS x 12) and `raw_scores` (NUM_ANCHORS logits) against the
    /// anchors and writes the merged detections, best first, into `out` (cleared first; it should
    /// have capacity for a few, it grows only if more people are found than it holds).
    pub fn decode(&mut self, raw_boxes: &[f32], raw_scores: &[f32], anchors: &[[f32; 2]], out: &mut Vec<Detection>) {
        out.clear();
        self.raw.clear();
        let scale = DETECTOR_INPUT_PX as f32;
        let clip = self.params.score_clip;
        for (i, (anchor, logit)) in anchors.iter().zip(raw_scores).enumerate() {
            let score = 1.0 / (1.0 + (-logit.clamp(-clip, clip)).exp());
            if score < self.params.min_score || !score.is_finite() {
                continue;
            }
            let b = &raw_boxes[i * BOX_VALUES..(i + 1) * BOX_VALUES];
            let (xc, yc) = (b[0] / scale + anchor[0], b[1] / scale + anchor[1]);
            let (w, h) = (b[2] / scale, b[3] / scale);
            let keypoints =
                std::array::from_fn(|k| [b[4 + 2 * k] / scale + anchor[0], b[5 + 2 * k] / scale + anchor[1]]);
            self.raw.push(Detection {
                score,
                bbox: [xc - 0.5 * w, yc - 0.5 * h, xc + 0.5 * w, yc + 0.5 * h],
                keypoints,
            });
        }
        self.weighted_nms(out);
    }

    fn weighted_nms(&mut self, out: &mut Vec<Detection>) {
        let raw = &self.raw;
        self.order.clear();
        self.order.extend(0..raw.len());
        // Stable: equal scores keep the anchor order, as numpy's stable argsort and MediaPipe do.
        self.order.sort_by(|&a, &b| raw[b].score.total_cmp(&raw[a].score));
        while let Some(&top) = self.order.first() {
            let top_box = raw[top].bbox;
            let mut weight = 0.0f32;
            let mut bbox = [0.0f32; 4];
            let mut keypoints = [[0.0f32; 2]; DETECTION_KEYPOINTS];
            self.remaining.clear();
            for &i in &self.order {
                if iou(&raw[i].bbox, &top_box) > self.params.nms_iou {
                    let s = raw[i].score;
                    weight += s;
                    for (acc, v) in bbox.iter_mut().zip(raw[i].bbox) {
                        *acc += v * s;
                    }
                    for (acc, kp) in keypoints.iter_mut().zip(raw[i].keypoints) {
                        acc[0] += kp[0] * s;
                        acc[1] += kp[1] * s;
                    }
                } else {
                    self.remaining.push(i);
                }
            }
            if weight > 0.0 {
                bbox.iter_mut().for_each(|v| *v /= weight);
                keypoints.iter_mut().flatten().for_each(|v| *v /= weight);
                out.push(Detection { score: raw[top].score, bbox, keypoints });
            } else {
                // A degenerate (zero-area) top box overlaps nothing, not even itself: keep it alone.
                out.push(raw[top]);
                self.remaining.retain(|&i| i != top);
            }
            std::mem::swap(&mut self.order, &mut self.remaining);
        }
    }
}

/// Intersection over union of two boxes (xmin, ymin, xmax, ymax); 0 for empty boxes.
pub fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// Maps a point from the letterboxed square input back to the image, normalised: `pad` is the
/// padding on each side (left, top), as a fraction of the square.
pub fn remove_letterbox(p: [f32; 2], pad: [f32; 2]) -> [f32; 2] {
    [(p[0] - pad[0]) / (1.0 - 2.0 * pad[0]), (p[1] - pad[1]) / (1.0 - 2.0 * pad[1])]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose2d::anchors::ssd_anchors;

    fn logit(p: f32) -> f32 {
        (p / (1.0 - p)).ln()
    }

    #[test]
    fn overlapping_detections_merge_by_score_and_far_ones_stay_apart() {
        let anchors = ssd_anchors();
        let mut boxes = vec![0.0f32; NUM_ANCHORS * BOX_VALUES];
        let mut scores = vec![-20.0f32; NUM_ANCHORS];
        // Two anchors on the same cell (same centre) with slightly shifted boxes, one far away.
        let put = |boxes: &mut Vec<f32>, i: usize, dx: f32, size: f32| {
            let b = &mut boxes[i * BOX_VALUES..(i + 1) * BOX_VALUES];
            b[0] = dx;
            b[2] = size;
            b[3] = size;
            b[4] = dx; // keypoint 0 x offset, px
        };
        put(&mut boxes, 0, 0.0, 40.0);
        scores[0] = logit(0.9);
        put(&mut boxes, 1, 4.0, 40.0);
        scores[1] = logit(0.6);
        let far = NUM_ANCHORS - 1;
        put(&mut boxes, far, 0.0, 30.0);
        scores[far] = logit(0.7);
        scores[500] = logit(0.4); // below the minimum score

        let mut dec = DetectionDecoder::new(DetectorParams::default());
        let mut out = Vec::with_capacity(4);
        dec.decode(&boxes, &scores, &anchors, &mut out);
        assert_eq!(out.len(), 2, "{out:?}");
        assert!((out[0].score - 0.9).abs() < 1e-5 && (out[1].score - 0.7).abs() < 1e-5);
        let expected_kp_x = anchors[0][0] + (0.6 * 4.0 / 224.0) / 1.5;
        assert!((out[0].keypoints[0][0] - expected_kp_x).abs() < 1e-6, "{:?}", out[0].keypoints);
        assert!((out[1].keypoints[0][0] - anchors[far][0]).abs() < 1e-6);
    }

    #[test]
    fn no_score_above_the_minimum_is_no_detection() {
        let anchors = ssd_anchors();
        let mut dec = DetectionDecoder::new(DetectorParams::default());
        let mut out = Vec::new();
        dec.decode(&vec![0.0; NUM_ANCHORS * BOX_VALUES], &vec![-1.0; NUM_ANCHORS], &anchors, &mut out);
        assert!(out.is_empty());
        // NaN logits (a broken model) are not detections either.
        dec.decode(&vec![0.0; NUM_ANCHORS * BOX_VALUES], &vec![f32::NAN; NUM_ANCHORS], &anchors, &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn letterbox_removal_inverts_padding() {
        let pad = [0.21875, 0.0];
        let p = remove_letterbox([0.5, 0.25], pad);
        assert!((p[0] - 0.5).abs() < 1e-6 && (p[1] - 0.25).abs() < 1e-6);
        let edge = remove_letterbox([pad[0], 0.0], pad);
        assert!(edge[0].abs() < 1e-6);
    }
}
