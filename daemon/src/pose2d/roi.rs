//! The rotated region of interest the landmark model looks at, and the two ways to get one:
//! from a detection's two keypoints (hip centre, and a point on the circle around the body), or
//! from the previous frame's two auxiliary landmarks (the same pair, tracked). MediaPipe's
//! `AlignmentPointsRectsCalculator` (target angle 90 degrees) then `RectTransformationCalculator`
//! (scale 1.25, square on the long side).

use std::f32::consts::PI;

/// Scale from the body circle to the crop.
const ROI_SCALE: f32 = 1.25;

/// A rotated rectangle, normalised to the image (x by its width, y by its height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roi {
    /// Centre x, normalised.
    pub x_centre: f32,
    /// Centre y, normalised.
    pub y_centre: f32,
    /// Width, normalised by the image width.
    pub width: f32,
    /// Height, normalised by the image height.
    pub height: f32,
    /// Rotation, radians, in [-pi, pi): the angle that turns the body upright.
    pub rotation: f32,
}

impl Roi {
    /// The ROI from a centre point and a scale point (normalised image coordinates) on an image of
    /// `width` x `height` px: a square of 2 x 1.25 x their distance, rotated so that the
    /// centre -> scale vector points up.
    pub fn from_alignment_points(centre: [f32; 2], scale: [f32; 2], width: u32, height: u32) -> Roi {
        let (w, h) = (width as f32, height as f32);
        let (x0, y0) = (centre[0] * w, centre[1] * h);
        let (x1, y1) = (scale[0] * w, scale[1] * h);
        let side_px = 2.0 * (x1 - x0).hypot(y1 - y0) * ROI_SCALE;
        let rotation = normalize_radians(0.5 * PI - (-(y1 - y0)).atan2(x1 - x0));
        Roi { x_centre: centre[0], y_centre: centre[1], width: side_px / w, height: side_px / h, rotation }
    }

    /// Centre and size in pixels of an image of `width` x `height`: (cx, cy, w, h).
    pub fn to_pixels(&self, width: u32, height: u32) -> [f32; 4] {
        let (w, h) = (width as f32, height as f32);
        [self.x_centre * w, self.y_centre * h, self.width * w, self.height * h]
    }

    /// Whether the ROI is usable: finite, non-degenerate and overlapping the image.
    pub fn is_usable(&self) -> bool {
        let finite =
            [self.x_centre, self.y_centre, self.width, self.height, self.rotation].iter().all(|v| v.is_finite());
        finite
            && self.width > 1e-4
            && self.height > 1e-4
            && self.x_centre + self.width > 0.0
            && self.x_centre - self.width < 1.0
            && self.y_centre + self.height > 0.0
            && self.y_centre - self.height < 1.0
    }
}

/// The angle in [-pi, pi).
pub fn normalize_radians(a: f32) -> f32 {
    a - 2.0 * PI * ((a + PI) / (2.0 * PI)).floor()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upright_body_needs_no_rotation_and_gets_a_square() {
        // Scale point straight above the centre on a portrait image.
        let r = Roi::from_alignment_points([0.5, 0.5], [0.5, 0.4], 1080, 1920);
        assert!(r.rotation.abs() < 1e-6);
        let [_, _, w_px, h_px] = r.to_pixels(1080, 1920);
        assert!((w_px - h_px).abs() < 1e-3);
        assert!((w_px - 2.0 * 192.0 * 1.25).abs() < 1e-2);
    }

    #[test]
    fn a_body_lying_to_the_right_is_turned_a_quarter() {
        let r = Roi::from_alignment_points([0.5, 0.5], [0.6, 0.5], 1000, 1000);
        assert!((r.rotation - 0.5 * PI).abs() < 1e-6, "{}", r.rotation);
        let r = Roi::from_alignment_points([0.5, 0.5], [0.4, 0.5], 1000, 1000);
        assert!((r.rotation + 0.5 * PI).abs() < 1e-6, "{}", r.rotation);
    }

    #[test]
    fn degenerate_and_far_away_rois_are_refused() {
        assert!(!Roi::from_alignment_points([0.5, 0.5], [0.5, 0.5], 100, 100).is_usable());
        assert!(!Roi { x_centre: 5.0, y_centre: 0.5, width: 0.2, height: 0.2, rotation: 0.0 }.is_usable());
        assert!(!Roi { x_centre: f32::NAN, y_centre: 0.5, width: 0.2, height: 0.2, rotation: 0.0 }.is_usable());
    }
}
