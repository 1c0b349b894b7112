//! One camera image as every source delivers it (V4L2 device, video file, image folder) and every
//! consumer (pose2d, recorder) reads it: packed 8-bit RGB, with the monotonic timestamp of its
//! capture. Sources decode into a buffer allocated once at start-up, so the hot path allocates
//! nothing.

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

    /// The pixel at (x, y) as [R, G, B]; `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        Some([self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
