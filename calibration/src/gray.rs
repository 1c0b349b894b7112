//! A grayscale image in `f32` (0..255) and the few operations the board detector needs: loading
//! from JPEG/PNG, box downscaling, separable Gaussian blur, bilinear sampling.
//!
//! Floats, not bytes, because sub-pixel corner refinement interpolates and differentiates.

use std::path::Path;

/// A grayscale image, row-major, values 0..255.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Row-major pixels.
    pub data: Vec<f32>,
}

/// Why an image could not be loaded.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot read the image: {message} (is it a JPEG or PNG file?)", path.display())]
pub struct ImageError {
    /// The file.
    pub path: std::path::PathBuf,
    /// The decoder's message.
    pub message: String,
}

impl GrayImage {
    /// A black image.
    pub fn new(width: usize, height: usize) -> Self {
        GrayImage { width, height, data: vec![0.0; width * height] }
    }

    /// Loads a JPEG or PNG file and converts it to gray (ITU-R 601 luma, as OpenCV's `COLOR_BGR2GRAY`).
    pub fn load(path: &Path) -> Result<Self, ImageError> {
        let img = image::ImageReader::open(path)
            .map_err(|e| ImageError { path: path.to_owned(), message: e.to_string() })?
            .with_guessed_format()
            .map_err(|e| ImageError { path: path.to_owned(), message: e.to_string() })?
            .decode()
            .map_err(|e| ImageError { path: path.to_owned(), message: e.to_string() })?;
        let rgb = img.to_rgb8();
        let (w, h) = rgb.dimensions();
        let data =
            rgb.pixels().map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).collect::<Vec<_>>();
        Ok(GrayImage { width: w as usize, height: h as usize, data })
    }

    /// Writes the image as an 8-bit gray PNG.
    pub fn save_png(&self, path: &Path) -> Result<(), ImageError> {
        let bytes: Vec<u8> = self.data.iter().map(|v| v.round().clamp(0.0, 255.0) as u8).collect();
        image::GrayImage::from_raw(self.width as u32, self.height as u32, bytes)
            .expect("width * height pixels")
            .save(path)
            .map_err(|e| ImageError { path: path.to_owned(), message: e.to_string() })
    }

    /// The pixel at integer coordinates (no bounds check beyond the slice's).
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Bilinear sample; coordinates outside are clamped to the border.
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> f32 {
        let xm = (self.width - 1) as f64;
        let ym = (self.height - 1) as f64;
        let x = x.clamp(0.0, xm);
        let y = y.clamp(0.0, ym);
        let x0 = (x.floor() as usize).min(self.width.saturating_sub(2));
        let y0 = (y.floor() as usize).min(self.height.saturating_sub(2));
        let fx = (x - x0 as f64) as f32;
        let fy = (y - y0 as f64) as f32;
        let i = y0 * self.width + x0;
        let a = self.data[i];
        let b = self.data[i + 1];
        let c = self.data[i + self.width];
        let d = self.data[i + self.width + 1];
        (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
    }

    /// Averages `factor` x `factor` blocks (anti-aliased downscaling).
    pub fn downscale(&self, factor: usize) -> GrayImage {
        if factor <= 1 {
            return self.clone();
        }
        let (w, h) = (self.width / factor, self.height / factor);
        let mut out = GrayImage::new(w, h);
        let norm = 1.0 / (factor * factor) as f32;
        for y in 0..h {
            for x in 0..w {
                let mut s = 0.0;
                for dy in 0..factor {
                    let row = (y * factor + dy) * self.width + x * factor;
                    s += self.data[row..row + factor].iter().sum::<f32>();
                }
                out.data[y * w + x] = s * norm;
            }
        }
        out
    }

    /// Separable Gaussian blur (kernel radius 3 sigma, border replicated).
    pub fn blur(&self, sigma: f32) -> GrayImage {
        let r = (3.0 * sigma).ceil().max(1.0) as isize;
        let k: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp()).collect();
        let ks: f32 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|v| v / ks).collect();
        let (w, h) = (self.width as isize, self.height as isize);
        let mut tmp = GrayImage::new(self.width, self.height);
        for y in 0..h {
            for x in 0..w {
                let mut s = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let xx = (x + j as isize - r).clamp(0, w - 1);
                    s += kv * self.data[(y * w + xx) as usize];
                }
                tmp.data[(y * w + x) as usize] = s;
            }
        }
        let mut out = GrayImage::new(self.width, self.height);
        for y in 0..h {
            for x in 0..w {
                let mut s = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let yy = (y + j as isize - r).clamp(0, h - 1);
                    s += kv * tmp.data[(yy * w + x) as usize];
                }
                out.data[(y * w + x) as usize] = s;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_interpolates_a_ramp_exactly() {
        let mut g = GrayImage::new(12, 10);
        for y in 0..10 {
            for x in 0..12 {
                g.data[y * 12 + x] = (3 * x + 5 * y) as f32;
            }
        }
        assert!((g.sample(2.25, 3.5) - (3.0 * 2.25 + 5.0 * 3.5)).abs() < 1e-4);
        assert!((g.downscale(2).at(1, 1) - (3.0 * 2.5 + 5.0 * 2.5)).abs() < 1e-4);
        // A blur keeps a linear ramp in the interior.
        assert!((g.blur(0.8).at(5, 4) - 35.0).abs() < 1e-3);
    }
}
