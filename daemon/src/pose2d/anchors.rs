//! The detector's SSD anchor grid (MediaPipe's `SsdAnchorsCalculator` as configured in
//! pose_detection_cpu.pbtxt for 0.10.14): 224x224 input, strides 8, 16, 32, 32, 32; two anchors
//! per cell and layer; `fixed_anchor_size`, so an anchor is only its centre.

/// Number of anchors (and so of raw detections) the model outputs.
pub const NUM_ANCHORS: usize = 2254;
/// Side of the detector's square input, px.
pub const DETECTOR_INPUT_PX: usize = 224;

const STRIDES: [usize; 5] = [8, 16, 32, 32, 32];

/// Anchor centres, normalised to the detector input, in the model's output order.
pub fn ssd_anchors() -> Vec<[f32; 2]> {
    let mut anchors = Vec::with_capacity(NUM_ANCHORS);
    let mut layer = 0;
    while layer < STRIDES.len() {
        // Consecutive layers of one stride share a feature map: their anchors interleave per cell.
        let mut last = layer;
        let mut per_cell = 0;
        while last < STRIDES.len() && STRIDES[last] == STRIDES[layer] {
            per_cell += 2; // aspect ratio 1.0 plus the interpolated scale
            last += 1;
        }
        let side = DETECTOR_INPUT_PX.div_ceil(STRIDES[layer]);
        for y in 0..side {
            for x in 0..side {
                let centre = [(x as f32 + 0.5) / side as f32, (y as f32 + 0.5) / side as f32];
                anchors.extend(std::iter::repeat_n(centre, per_cell));
            }
        }
        layer = last;
    }
    anchors
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_has_the_models_size_and_layout() {
        let a = ssd_anchors();
        assert_eq!(a.len(), NUM_ANCHORS);
        // Stride 8: 28x28 cells, two anchors each; the first cell's centre.
        assert_eq!(a[0], [0.5 / 28.0, 0.5 / 28.0]);
        assert_eq!(a[1], a[0]);
        assert_eq!(a[2], [1.5 / 28.0, 0.5 / 28.0]);
        // Then 14x14 x2 and the three stride-32 layers: 7x7 cells, six anchors each.
        assert_eq!(a[28 * 28 * 2], [0.5 / 14.0, 0.5 / 14.0]);
        let last = a[NUM_ANCHORS - 1];
        assert_eq!(last, [6.5 / 7.0, 6.5 / 7.0]);
        assert_eq!(a[NUM_ANCHORS - 6], last);
    }
}
