//! One camera image as every source delivers it (V4L2 device, video file, image folder) and every
//! consumer (pose2d, recorder) reads it: packed 8-bit RGB ([`Frame`]), with the monotonic timestamp
//! of its capture. A video file can also deliver its decoder's own planar YUV 4:2:0
//! ([`Yuv420Frame`]): half the bytes, and no full-frame colour conversion for a consumer that
//! samples only some pixels (pose2d reads ~3 % of a 1080p frame); [`Image`] is either kind, borrowed.
//! Sources decode into a buffer allocated once at start-up, so the hot path allocates nothing.

/// A packed RGB image (3 bytes a pixel, rows without padding) and when it was captured.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// `width * height * 3` bytes, row-major, R G B.
    pub rgb: Vec<u8>,
    /// Capture time, monotonic nanoseconds (the kernel's timestamp for V4L2, frame index / fps for
    /// a file).
    pub timestamp_ns: u64,
    /// Sequence number from the source, counting from 0; a gap means frames were dropped.
    pub sequence: u64,
}

impl Frame {
    /// A black frame of the given size, the buffer a source then decodes into.
    pub fn new(width: u32, height: u32) -> Frame {
        Frame { width, height, rgb: vec![0; width as usize * height as usize * 3], timestamp_ns: 0, sequence: 0 }
    }

    /// Copies `src`'s pixels, timestamp and sequence number into this frame's buffer (no
    /// allocation); false, and nothing copied, when their buffers differ in size.
    pub fn copy_from(&mut self, src: &Frame) -> bool {
        if src.rgb.len() != self.rgb.len() {
            return false;
        }
        self.rgb.copy_from_slice(&src.rgb);
        self.timestamp_ns = src.timestamp_ns;
        self.sequence = src.sequence;
        true
    }

    /// The pixel at (x, y) as [R, G, B]; `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        Some([self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]])
    }
}

/// The YUV -> RGB matrix of a video stream (limited "TV" range, as H.264/VP9 camera streams are).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum YuvMatrix {
    /// ITU-R BT.601 (also what ffmpeg assumes when the stream does not say).
    #[default]
    Bt601,
    /// ITU-R BT.709 (HD).
    Bt709,
    /// ITU-R BT.2020 non-constant luminance.
    Bt2020,
}

/// Limited-range YUV -> RGB in ffmpeg's own fixed-point arithmetic (libswscale's x86 SIMD
/// `yuv420p -> rgb24` path, which `-pix_fmt rgb24` takes): each term a 16-bit multiply-high of the
/// sample scaled by 8 with a 13-bit coefficient, the sum saturated to 0..=255. Converting the sampled
/// pixels this way gives exactly the bytes ffmpeg's rgb24 output has (checked against it in
/// hal/tests/video.rs), so a model sees the same input whichever layout the frames came in (the
/// BlazePose landmark model moves its joints by ~1 px median for sub-level input changes).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct YuvToRgb {
    y: [i16; 256],
    vr: [i16; 256],
    ug: [i16; 256],
    vg: [i16; 256],
    ub: [i16; 256],
}

impl YuvMatrix {
    /// The matrix ffmpeg would use for a stream whose `color_space` ffprobe reports as `name`.
    pub fn from_ffprobe(name: Option<&str>) -> YuvMatrix {
        match name {
            Some("bt709") => YuvMatrix::Bt709,
            Some("bt2020nc" | "bt2020c") => YuvMatrix::Bt2020,
            _ => YuvMatrix::Bt601,
        }
    }

    /// The conversion tables (luma 16..235, chroma 16..240 to 0..255).
    pub fn table(self) -> YuvToRgb {
        let (kr, kb) = match self {
            YuvMatrix::Bt601 => (0.299, 0.114),
            YuvMatrix::Bt709 => (0.2126, 0.0722),
            YuvMatrix::Bt2020 => (0.2627, 0.0593),
        };
        let kg = 1.0 - kr - kb;
        let c = 255.0 / 224.0;
        let q13 = |x: f64| (x * 8192.0).round() as i32;
        // pmulhw: the high 16 bits of the signed product.
        let mulhi = |a: i32, k: i32| ((a * k) >> 16) as i16;
        let (yc, vr, ub) = (q13(255.0 / 219.0), q13(c * 2.0 * (1.0 - kr)), q13(c * 2.0 * (1.0 - kb)));
        let (ug, vg) = (-q13(c * 2.0 * kb * (1.0 - kb) / kg), -q13(c * 2.0 * kr * (1.0 - kr) / kg));
        let luma = |v: usize| (v as i32) * 8 - 128;
        let chroma = |v: usize| (v as i32) * 8 - 1024;
        YuvToRgb {
            y: std::array::from_fn(|v| mulhi(luma(v), yc)),
            vr: std::array::from_fn(|v| mulhi(chroma(v), vr)),
            ug: std::array::from_fn(|v| mulhi(chroma(v), ug)),
            vg: std::array::from_fn(|v| mulhi(chroma(v), vg)),
            ub: std::array::from_fn(|v| mulhi(chroma(v), ub)),
        }
    }
}

impl YuvToRgb {
    /// RGB of one Y, U, V triple.
    #[inline(always)]
    pub fn rgb(&self, y: u8, u: u8, v: u8) -> [u8; 3] {
        let (y, u, v) = (self.y[y as usize] as i32, u as usize, v as usize);
        let sat = |x: i32| x.clamp(0, 255) as u8;
        [sat(y + self.vr[v] as i32), sat(y + self.ug[u] as i32 + self.vg[v] as i32), sat(y + self.ub[u] as i32)]
    }
}

/// A planar YUV 4:2:0 image (ffmpeg's `yuv420p`): the Y plane (`width * height`), then U and V,
/// each `ceil(width / 2) * ceil(height / 2)`, rows without padding; one chroma sample covers a 2x2
/// block of pixels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Yuv420Frame {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Y, U, V planes, one after the other.
    pub data: Vec<u8>,
    /// The stream's YUV -> RGB matrix.
    pub matrix: YuvMatrix,
    /// Capture time, monotonic nanoseconds.
    pub timestamp_ns: u64,
    /// Sequence number from the source, counting from 0.
    pub sequence: u64,
}

impl Yuv420Frame {
    /// A black frame of the given size.
    pub fn new(width: u32, height: u32, matrix: YuvMatrix) -> Yuv420Frame {
        let luma = width as usize * height as usize;
        let mut data = vec![128; Self::byte_len(width, height)];
        data[..luma].fill(16);
        Yuv420Frame { width, height, data, matrix, timestamp_ns: 0, sequence: 0 }
    }

    /// Bytes of a frame of this size.
    pub fn byte_len(width: u32, height: u32) -> usize {
        let (cw, ch) = (width.div_ceil(2) as usize, height.div_ceil(2) as usize);
        width as usize * height as usize + 2 * cw * ch
    }

    /// Width of the chroma planes, samples.
    pub fn chroma_width(&self) -> usize {
        self.width.div_ceil(2) as usize
    }

    /// The Y, U and V planes.
    pub fn planes(&self) -> (&[u8], &[u8], &[u8]) {
        let luma = self.width as usize * self.height as usize;
        let chroma = self.chroma_width() * self.height.div_ceil(2) as usize;
        let (y, uv) = self.data.split_at(luma);
        let (u, v) = uv.split_at(chroma);
        (y, u, &v[..chroma])
    }

    /// The pixel at (x, y) as [R, G, B] (the chroma sample of its 2x2 block); `None` outside.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let (yp, up, vp) = self.planes();
        let c = (y / 2) as usize * self.chroma_width() + (x / 2) as usize;
        let luma = yp[y as usize * self.width as usize + x as usize];
        Some(self.matrix.table().rgb(luma, up[c], vp[c]))
    }

    /// Converts the whole image into `out` (resized to this frame's size) — for pictures and
    /// recordings, not for the per-frame path.
    pub fn to_rgb_into(&self, out: &mut Frame) {
        out.width = self.width;
        out.height = self.height;
        out.rgb.resize(self.width as usize * self.height as usize * 3, 0);
        out.timestamp_ns = self.timestamp_ns;
        out.sequence = self.sequence;
        let k = self.matrix.table();
        let (yp, up, vp) = self.planes();
        let (w, cw) = (self.width as usize, self.chroma_width());
        for (row, out_row) in out.rgb.chunks_exact_mut(w * 3).enumerate() {
            for (x, o) in out_row.chunks_exact_mut(3).enumerate() {
                let c = (row / 2) * cw + x / 2;
                o.copy_from_slice(&k.rgb(yp[row * w + x], up[c], vp[c]));
            }
        }
    }

    /// The whole image as RGB.
    pub fn to_rgb(&self) -> Frame {
        let mut f = Frame::new(0, 0);
        self.to_rgb_into(&mut f);
        f
    }
}

/// A borrowed frame of either pixel layout, what the 2D pose stage reads.
#[derive(Debug, Clone, Copy)]
pub enum Image<'a> {
    /// Packed RGB.
    Rgb(&'a Frame),
    /// Planar YUV 4:2:0.
    Yuv420(&'a Yuv420Frame),
}

impl Image<'_> {
    /// Width, px.
    pub fn width(&self) -> u32 {
        match self {
            Image::Rgb(f) => f.width,
            Image::Yuv420(f) => f.width,
        }
    }

    /// Height, px.
    pub fn height(&self) -> u32 {
        match self {
            Image::Rgb(f) => f.height,
            Image::Yuv420(f) => f.height,
        }
    }

    /// The source's sequence number.
    pub fn sequence(&self) -> u64 {
        match self {
            Image::Rgb(f) => f.sequence,
            Image::Yuv420(f) => f.sequence,
        }
    }

    /// An RGB copy (pictures for a report; allocates).
    pub fn to_rgb(&self) -> Frame {
        match self {
            Image::Rgb(f) => (*f).clone(),
            Image::Yuv420(f) => f.to_rgb(),
        }
    }
}

impl<'a> From<&'a Frame> for Image<'a> {
    fn from(f: &'a Frame) -> Image<'a> {
        Image::Rgb(f)
    }
}

impl<'a> From<&'a Yuv420Frame> for Image<'a> {
    fn from(f: &'a Yuv420Frame) -> Image<'a> {
        Image::Yuv420(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copy_from_takes_pixels_and_stamps_of_the_same_size_only() {
        let mut src = Frame::new(2, 1);
        src.rgb.copy_from_slice(&[1, 2, 3, 4, 5, 6]);
        (src.timestamp_ns, src.sequence) = (7, 8);
        let mut dst = Frame::new(2, 1);
        assert!(dst.copy_from(&src));
        assert_eq!((dst.rgb.as_slice(), dst.timestamp_ns, dst.sequence), (&[1, 2, 3, 4, 5, 6][..], 7, 8));
        let mut other = Frame::new(1, 1);
        assert!(!other.copy_from(&src));
        assert_eq!((other.rgb.as_slice(), other.timestamp_ns), (&[0, 0, 0][..], 0), "nothing copied");
    }

    #[test]
    fn pixel_addresses_rows_and_refuses_outside() {
        let mut f = Frame::new(4, 2);
        let i = (4 + 2) * 3;
        f.rgb[i..i + 3].copy_from_slice(&[1, 2, 3]);
        assert_eq!(f.pixel(2, 1), Some([1, 2, 3]));
        assert_eq!(f.pixel(0, 0), Some([0, 0, 0]));
        assert_eq!(f.pixel(4, 0), None);
        assert_eq!(f.pixel(0, 2), None);
    }

    #[test]
    fn yuv_planes_and_conversion_follow_the_standard() {
        // 3x3: chroma 2x2, the odd last column/row share the last chroma sample.
        let mut f = Yuv420Frame::new(3, 3, YuvMatrix::Bt601);
        assert_eq!(f.data.len(), 9 + 2 * 4);
        assert_eq!(f.pixel(2, 2), Some([0, 0, 0]), "the new frame is black");
        f.data[..9].fill(235);
        assert_eq!(f.pixel(1, 1), Some([255, 255, 255]), "limited-range white");
        // Pure red in BT.601 limited range: Y 81, U 90, V 240; in the chroma sample of (2, 2).
        f.data[2 * 3 + 2] = 81;
        f.data[9 + 3] = 90;
        f.data[9 + 4 + 3] = 240;
        let red = f.pixel(2, 2).unwrap();
        assert!(red[0] >= 252 && red[1] <= 1 && red[2] <= 1, "{red:?}");
        // The same triple read as BT.709 is not red: the matrix matters.
        f.matrix = YuvMatrix::Bt709;
        assert!(f.pixel(2, 2).unwrap()[1] > 20);
        let rgb = f.to_rgb();
        assert_eq!((rgb.width, rgb.height), (3, 3));
        assert_eq!(rgb.pixel(2, 2), f.pixel(2, 2));
        assert_eq!(rgb.pixel(0, 0), Some([255, 255, 255]));
    }

    #[test]
    fn matrix_follows_ffprobe_like_ffmpeg() {
        assert_eq!(YuvMatrix::from_ffprobe(Some("bt709")), YuvMatrix::Bt709);
        assert_eq!(YuvMatrix::from_ffprobe(Some("unknown")), YuvMatrix::Bt601);
        assert_eq!(YuvMatrix::from_ffprobe(None), YuvMatrix::Bt601);
    }
}
