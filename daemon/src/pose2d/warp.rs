//! Cropping a rotated rectangle of a frame into a model's input tensor: for every output pixel the
//! matching source point, sampled bilinearly, normalised (`value * scale + offset`) into NHWC f32.
//! This is what MediaPipe's OpenCV `ImageToTensorConverter` does with `warpPerspective`
//! (INTER_LINEAR) for a rotated rect: output pixel (u, v) samples the source at
//! `centre + (u / out_w - 1/2) * w * e_x + (v / out_h - 1/2) * h * e_y`, with pixel centres at
//! integer coordinates, e_x = (cos r, sin r), e_y = (-sin r, cos r).

use hal::frame::Frame;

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

/// Crops `rect` of `frame` into `out` (`out_w * out_h * 3` floats, NHWC), each channel value
/// `v` stored as `v * scale + offset`.
#[allow(clippy::too_many_arguments)]
pub fn warp_rect(
    frame: &Frame,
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
    let (fw, fh) = (frame.width as i64, frame.height as i64);
    let stride = frame.width as usize * 3;
    let px = &frame.rgb;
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
                let i00 = y0 as usize * stride + x0 as usize * 3;
                let i10 = i00 + stride;
                for c in 0..3 {
                    let top = px[i00 + c] as f32 * (1.0 - ax) + px[i00 + 3 + c] as f32 * ax;
                    let bottom = px[i10 + c] as f32 * (1.0 - ax) + px[i10 + 3 + c] as f32 * ax;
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
                    let i = y as usize * stride + x as usize * 3;
                    for c in 0..3 {
                        acc[c] += px[i + c] as f32 * wgt;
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
}
