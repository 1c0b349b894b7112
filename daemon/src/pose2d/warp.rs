//! Cropping a rotated rectangle of a frame into a model's input tensor: for every output pixel the
//! matching source point, sampled bilinearly, normalised (`value * scale + offset`) into NHWC f32.
//! This is what MediaPipe's OpenCV `ImageToTensorConverter` does with `warpPerspective`
//! (INTER_LINEAR) for a rotated rect: output pixel (u, v) samples the source at
//! `centre + (u / out_w - 1/2) * w * e_x + (v / out_h - 1/2) * h * e_y`, with pixel centres at
//! integer coordinates, e_x = (cos r, sin r), e_y = (-sin r, cos r). The frame is packed RGB or
//! planar YUV 4:2:0 (a video's decoder output): YUV is converted only at the points sampled (~116 k
//! of a 1080p frame's 2 M pixels for the detector's and the landmark model's inputs).

use hal::frame::{Frame, Image, YuvToRgb};

/// What a sample outside the image reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    /// Black (the detector's letterbox).
    Zero,
    /// The nearest edge pixel (the landmark crop).
    Replicate,
}

/// The rotated rect in pixels: centre, size, rotation (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectPx {
    /// Centre x, px.
    pub cx: f32,
    /// Centre y, px.
    pub cy: f32,
    /// Width, px.
    pub w: f32,
    /// Height, px.
    pub h: f32,
    /// Rotation, radians.
    pub rotation: f32,
}

/// Crops `rect` of `image` into `out` (`out_w * out_h * 3` floats, NHWC RGB), each channel value
/// `v` stored as `v * scale + offset`. A YUV image is converted only at the four taps of each
/// sampled point, with ffmpeg's own arithmetic ([`YuvToRgb`]), each tap reading the chroma sample of
/// its 2x2 block: the result is the crop of ffmpeg's rgb24 frame, bit for bit.
#[allow(clippy::too_many_arguments)]
pub fn warp_rect<'a>(
    image: impl Into<Image<'a>>,
    rect: RectPx,
    out: &mut [f32],
    out_w: usize,
    out_h: usize,
    border: Border,
    scale: f32,
    offset: f32,
) {
    match image.into() {
        Image::Rgb(f) => warp_with(&RgbPixels(f), rect, out, out_w, out_h, border, scale, offset),
        Image::Yuv420(f) => {
            let (y, u, v) = f.planes();
            let pixels = Yuv420Pixels {
                y,
                u,
                v,
                width: f.width as usize,
                height: f.height as usize,
                chroma_width: f.chroma_width(),
                k: f.matrix.table(),
            };
            warp_with(&pixels, rect, out, out_w, out_h, border, scale, offset)
        }
    }
}

/// One pixel as RGB, for the warp.
trait Pixels {
    fn size(&self) -> (usize, usize);
    fn rgb(&self, x: usize, y: usize) -> [u8; 3];
}

struct RgbPixels<'a>(&'a Frame);

impl Pixels for RgbPixels<'_> {
    fn size(&self) -> (usize, usize) {
        (self.0.width as usize, self.0.height as usize)
    }

    #[inline(always)]
    fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.0.width as usize + x) * 3;
        let p = &self.0.rgb[i..i + 3];
        [p[0], p[1], p[2]]
    }
}

struct Yuv420Pixels<'a> {
    y: &'a [u8],
    u: &'a [u8],
    v: &'a [u8],
    width: usize,
    height: usize,
    chroma_width: usize,
    k: YuvToRgb,
}

impl Pixels for Yuv420Pixels<'_> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    #[inline(always)]
    fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let c = (y >> 1) * self.chroma_width + (x >> 1);
        self.k.rgb(self.y[y * self.width + x], self.u[c], self.v[c])
    }
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn warp_with<P: Pixels>(
    src: &P,
    rect: RectPx,
    out: &mut [f32],
    out_w: usize,
    out_h: usize,
    border: Border,
    scale: f32,
    offset: f32,
) {
    debug_assert_eq!(out.len(), out_w * out_h * 3);
    let (sin, cos) = rect.rotation.sin_cos();
    // Source step per output pixel along u and v.
    let du = [rect.w / out_w as f32 * cos, rect.w / out_w as f32 * sin];
    let dv = [-rect.h / out_h as f32 * sin, rect.h / out_h as f32 * cos];
    let origin = [rect.cx - 0.5 * rect.w * cos + 0.5 * rect.h * sin, rect.cy - 0.5 * rect.w * sin - 0.5 * rect.h * cos];
    let (w, h) = src.size();
    let (fw, fh) = (w as i64, h as i64);
    for v in 0..out_h {
        let row = &mut out[v * out_w * 3..(v + 1) * out_w * 3];
        let mut sx = origin[0] + v as f32 * dv[0];
        let mut sy = origin[1] + v as f32 * dv[1];
        for o in row.chunks_exact_mut(3) {
            let x0f = sx.floor();
            let y0f = sy.floor();
            let (ax, ay) = (sx - x0f, sy - y0f);
            let (x0, y0) = (x0f as i64, y0f as i64);
            let inside = x0 >= 0 && y0 >= 0 && x0 + 1 < fw && y0 + 1 < fh;
            let mut acc = [0.0f32; 3];
            if inside {
                let (x, y) = (x0 as usize, y0 as usize);
                let (p00, p10, p01, p11) = (src.rgb(x, y), src.rgb(x + 1, y), src.rgb(x, y + 1), src.rgb(x + 1, y + 1));
                for c in 0..3 {
                    let top = p00[c] as f32 * (1.0 - ax) + p10[c] as f32 * ax;
                    let bottom = p01[c] as f32 * (1.0 - ax) + p11[c] as f32 * ax;
                    acc[c] = top * (1.0 - ay) + bottom * ay;
                }
            } else {
                let weights = [(1.0 - ax) * (1.0 - ay), ax * (1.0 - ay), (1.0 - ax) * ay, ax * ay];
                for (k, wgt) in weights.iter().enumerate() {
                    let (mut x, mut y) = (x0 + (k as i64 & 1), y0 + (k as i64 >> 1));
                    match border {
                        Border::Zero if x < 0 || y < 0 || x >= fw || y >= fh => continue,
                        Border::Zero => {}
                        Border::Replicate => {
                            x = x.clamp(0, fw - 1);
                            y = y.clamp(0, fh - 1);
                        }
                    }
                    let p = src.rgb(x as usize, y as usize);
                    for c in 0..3 {
                        acc[c] += p[c] as f32 * wgt;
                    }
                }
            }
            for c in 0..3 {
                o[c] = acc[c] * scale + offset;
            }
            sx += du[0];
            sy += du[1];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32) -> Frame {
        let mut f = Frame::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let i = ((y * w + x) * 3) as usize;
                f.rgb[i] = x as u8;
                f.rgb[i + 1] = y as u8;
                f.rgb[i + 2] = 7;
            }
        }
        f
    }

    #[test]
    fn identity_crop_copies_pixels() {
        let f = gradient(8, 6);
        let mut out = vec![0.0; 8 * 6 * 3];
        let rect = RectPx { cx: 4.0, cy: 3.0, w: 8.0, h: 6.0, rotation: 0.0 };
        warp_rect(&f, rect, &mut out, 8, 6, Border::Zero, 1.0, 0.0);
        for y in 0..6 {
            for x in 0..8 {
                let i = (y * 8 + x) * 3;
                assert_eq!([out[i], out[i + 1], out[i + 2]], [x as f32, y as f32, 7.0]);
            }
        }
    }

    #[test]
    fn quarter_turn_maps_the_output_rows_onto_source_columns() {
        let f = gradient(20, 20);
        let mut out = vec![0.0; 4 * 4 * 3];
        // Rotated by +90 degrees: moving right in the output moves down in the source.
        let rect = RectPx { cx: 10.0, cy: 10.0, w: 4.0, h: 4.0, rotation: std::f32::consts::FRAC_PI_2 };
        warp_rect(&f, rect, &mut out, 4, 4, Border::Zero, 1.0, 0.0);
        let at = |u: usize, v: usize| (out[(v * 4 + u) * 3], out[(v * 4 + u) * 3 + 1]);
        let (x00, y00) = at(0, 0);
        let (x10, y10) = at(1, 0);
        let (x01, y01) = at(0, 1);
        assert!(((y10 - y00) - 1.0).abs() < 1e-4 && (x10 - x00).abs() < 1e-4);
        assert!(((x01 - x00) + 1.0).abs() < 1e-4 && (y01 - y00).abs() < 1e-4);
    }

    #[test]
    fn borders_are_black_or_the_edge() {
        let f = gradient(4, 4);
        let mut out = vec![0.0; 3];
        let far = RectPx { cx: -10.0, cy: 2.0, w: 1.0, h: 1.0, rotation: 0.0 };
        warp_rect(&f, far, &mut out, 1, 1, Border::Zero, 1.0 / 127.5, -1.0);
        assert_eq!(out, vec![-1.0; 3]);
        warp_rect(&f, far, &mut out, 1, 1, Border::Replicate, 1.0, 0.0);
        // Output pixel 0 samples the rect's corner (MediaPipe's corner-to-corner mapping): y = 2 - 0.5.
        assert_eq!(out, vec![0.0, 1.5, 7.0]);
    }

    #[test]
    fn yuv_crops_are_the_crops_of_the_converted_frame() {
        use hal::frame::{Yuv420Frame, YuvMatrix};
        let (w, h) = (37u32, 29u32);
        let mut yuv = Yuv420Frame::new(w, h, YuvMatrix::Bt709);
        let luma = (w * h) as usize;
        // Every value, out-of-gamut colours (saturated) included, varying per pixel and block.
        for (i, b) in yuv.data.iter_mut().enumerate() {
            *b = if i < luma { (i * 37 % 256) as u8 } else { (i * 101 % 256) as u8 };
        }
        let rgb = yuv.to_rgb();
        for (rect, border) in [
            (RectPx { cx: 18.0, cy: 14.0, w: 30.0, h: 20.0, rotation: 0.3 }, Border::Replicate),
            (RectPx { cx: 5.0, cy: 25.0, w: 40.0, h: 40.0, rotation: -1.1 }, Border::Replicate),
            (RectPx { cx: 18.5, cy: 14.5, w: 37.0, h: 37.0, rotation: 0.0 }, Border::Zero),
        ] {
            let (mut a, mut b) = (vec![0.0; 16 * 12 * 3], vec![0.0; 16 * 12 * 3]);
            warp_rect(&yuv, rect, &mut a, 16, 12, border, 1.0, 0.0);
            warp_rect(&rgb, rect, &mut b, 16, 12, border, 1.0, 0.0);
            let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
            // The same arithmetic on the same bytes.
            assert_eq!(worst, 0.0, "{rect:?} {border:?}");
            assert!(a.iter().any(|&v| v > 50.0), "a real picture");
        }
    }
}
