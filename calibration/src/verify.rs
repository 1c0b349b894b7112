//! Verification pictures: a camera's image with every view's detected corners (green rings), the
//! model's reprojection of them (red crosses) and the error vectors magnified (yellow), so a
//! technician sees at a glance where the calibration does not fit and which part of the image
//! the board never covered.

use std::path::Path;

use nalgebra::Point2;

use crate::gray::GrayImage;

/// How much the error vectors are magnified in the picture.
pub const ERROR_MAGNIFICATION: f64 = 20.0;

/// One view's corners for the picture.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewCorners {
    /// Detected corners, px.
    pub detected: Vec<Point2<f64>>,
    /// The model's reprojection of the same corners, px.
    pub reprojected: Vec<Point2<f64>>,
}

fn put(img: &mut image::RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, image::Rgb(c));
    }
}

fn line(img: &mut image::RgbImage, a: Point2<f64>, b: Point2<f64>, c: [u8; 3]) {
    let n = ((b - a).norm().ceil() as usize).max(1);
    for k in 0..=n {
        let p = a + (b - a) * (k as f64 / n as f64);
        put(img, p.x.round() as i64, p.y.round() as i64, c);
    }
}

/// Draws the views over a dimmed copy of `background` and returns the picture.
pub fn draw(background: &GrayImage, views: &[ViewCorners]) -> image::RgbImage {
    let mut img = image::RgbImage::new(background.width as u32, background.height as u32);
    for (i, v) in background.data.iter().enumerate() {
        let g = (v * 0.6) as u8;
        img.put_pixel((i % background.width) as u32, (i / background.width) as u32, image::Rgb([g, g, g]));
    }
    let (green, red, yellow) = ([40, 230, 40], [255, 40, 40], [255, 230, 0]);
    for v in views {
        for (d, r) in v.detected.iter().zip(&v.reprojected) {
            if !r.x.is_finite() || !r.y.is_finite() {
                continue;
            }
            line(&mut img, *d, d + (r - d) * ERROR_MAGNIFICATION, yellow);
            for k in 0..48 {
                let a = k as f64 * std::f64::consts::TAU / 48.0;
                put(&mut img, (d.x + 6.0 * a.cos()).round() as i64, (d.y + 6.0 * a.sin()).round() as i64, green);
            }
            line(&mut img, Point2::new(r.x - 4.0, r.y), Point2::new(r.x + 4.0, r.y), red);
            line(&mut img, Point2::new(r.x, r.y - 4.0), Point2::new(r.x, r.y + 4.0), red);
        }
    }
    img
}

/// Draws and saves a PNG.
pub fn save_png(path: &Path, background: &GrayImage, views: &[ViewCorners]) -> Result<(), String> {
    draw(background, views).save(path).map_err(|e| format!("{}: cannot write the picture: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_detected_and_reprojected_corners() {
        let bg = GrayImage { width: 40, height: 40, data: vec![100.0; 1600] };
        let v = ViewCorners { detected: vec![Point2::new(20.0, 20.0)], reprojected: vec![Point2::new(20.5, 20.0)] };
        let img = draw(&bg, &[v]);
        assert_eq!(img.get_pixel(26, 20).0, [40, 230, 40], "green ring at radius 6");
        assert_eq!(img.get_pixel(21, 24).0, [255, 40, 40], "red cross at the reprojection");
        assert_eq!(img.get_pixel(5, 5).0, [60, 60, 60], "background dimmed");
        // The 0.5 px error magnified 20x reaches 10 px right of the corner.
        assert_eq!(img.get_pixel(30, 20).0, [255, 230, 0]);
    }
}
