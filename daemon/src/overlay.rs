//! Skeletons drawn over a camera frame and written as PNG, for the demo report: the 2D joints as
//! detected (amber dots, size = confidence, bones in amber) and the fused 3D pose reprojected
//! through the calibration (blue bones). A person would rather look at this than read numbers.

use std::path::Path;

use calibration::Camera;
use hal::frame::Frame;
use nalgebra::Point3;

use crate::skeleton::{BONES, NUM_JOINTS, Pose2D, Positions};

const AMBER: [u8; 3] = [255, 179, 0];
const BLUE: [u8; 3] = [79, 195, 247];

/// Draws on a copy of `frame` and writes it to `path`, scaled down by `downscale` (>= 1).
pub fn write_png(
    frame: &Frame,
    detected: &Pose2D,
    fused: Option<&Positions>,
    camera: &Camera,
    downscale: u32,
    path: &Path,
) -> Result<(), image::ImageError> {
    let mut img = image::RgbImage::from_raw(frame.width, frame.height, frame.rgb.clone())
        .expect("a Frame's buffer is width x height x 3");
    let thick = (frame.width.max(frame.height) / 400).max(2) as i64;
    if let Some(pos) = fused {
        let proj: [Option<(f64, f64)>; NUM_JOINTS] =
            pos.map(|j| j.and_then(|q| camera.project(&Point3::from(q))).map(|p| (p.x, p.y)));
        for (a, b) in BONES {
            if let (Some(p), Some(q)) = (proj[a.index()], proj[b.index()]) {
                line(&mut img, p, q, thick + 1, BLUE);
            }
        }
    }
    for (a, b) in BONES {
        if let (Some(p), Some(q)) = (detected[a.index()], detected[b.index()]) {
            line(&mut img, (p.x_px, p.y_px), (q.x_px, q.y_px), (thick / 2).max(1), AMBER);
        }
    }
    for kp in detected.iter().flatten() {
        disc(&mut img, (kp.x_px, kp.y_px), (thick as f64 * (1.5 + 2.5 * kp.confidence)) as i64, AMBER);
    }
    let d = downscale.max(1);
    let out = if d > 1 {
        image::imageops::resize(&img, frame.width / d, frame.height / d, image::imageops::FilterType::Triangle)
    } else {
        img
    };
    out.save_with_format(path, image::ImageFormat::Png)
}

fn disc(img: &mut image::RgbImage, c: (f64, f64), r: i64, color: [u8; 3]) {
    if !(c.0.is_finite() && c.1.is_finite()) {
        return;
    }
    let (cx, cy) = (c.0.round() as i64, c.1.round() as i64);
    for y in cy - r..=cy + r {
        for x in cx - r..=cx + r {
            if (x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r
                && x >= 0
                && y >= 0
                && (x as u32) < img.width()
                && (y as u32) < img.height()
            {
                img.put_pixel(x as u32, y as u32, image::Rgb(color));
            }
        }
    }
}

fn line(img: &mut image::RgbImage, a: (f64, f64), b: (f64, f64), r: i64, color: [u8; 3]) {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    if !len.is_finite() || len > 1e5 {
        return;
    }
    let steps = len.ceil().max(1.0) as usize;
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        disc(img, (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)), r, color);
    }
}
