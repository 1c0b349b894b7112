//! Whether a camera's frames fit its calibration. Joint pixels are only meaningful in the image
//! the intrinsics were solved for, so another size is refused, with one exception: an encoder pads
//! the coded width or height up to a multiple of 16 (H.264 macroblocks). The Pose2Sim demo's
//! Qualisys calibration says 1088 x 1920 for videos that decode to 1080 x 1920: the calibration was
//! made on the coded (padded) image, whose extra 8 columns lie right of the picture, so the pixel
//! grid, the principal point and the focal length are those of the 1080-wide frame. Frames up to 15
//! px smaller than the calibration on the right or bottom edge, with the other side equal, are
//! therefore accepted with a warning; anything else is an error naming the camera and both sizes.

/// Largest padding an encoder adds to reach a multiple of 16.
pub const MAX_CODEC_PADDING_PX: u32 = 15;

/// A frame size that cannot be used with the camera's calibration.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{camera}: frames are {frame_w}x{frame_h} px but the calibration is for {calib_w}x{calib_h} px; recalibrate at the capture size or capture at the calibrated size (only a frame narrower or shorter by the codec's padding to 16, at most {MAX_CODEC_PADDING_PX} px, is accepted)"
)]
pub struct FrameSizeError {
    /// Camera name.
    pub camera: String,
    /// Frame width.
    pub frame_w: u32,
    /// Frame height.
    pub frame_h: u32,
    /// Calibrated width.
    pub calib_w: u32,
    /// Calibrated height.
    pub calib_h: u32,
}

/// `Ok(None)`: sizes equal; `Ok(Some(note))`: accepted as codec padding, with the explanation to
/// log; `Err`: refused.
pub fn check_frame_size(camera: &str, frame: (u32, u32), calib: (u32, u32)) -> Result<Option<String>, FrameSizeError> {
    if frame == calib {
        return Ok(None);
    }
    let padded = |f: u32, c: u32| f <= c && c - f <= MAX_CODEC_PADDING_PX && c % 16 == 0;
    let (fw, fh) = frame;
    let (cw, ch) = calib;
    if (padded(fw, cw) && fh == ch) || (padded(fh, ch) && fw == cw) {
        return Ok(Some(format!(
            "{camera}: frames are {fw}x{fh} px, the calibration says {cw}x{ch}: taken as the encoder's padding to a multiple of 16 (the calibration was made on the coded image; the padding lies right of / below the picture, so the intrinsics apply unchanged)"
        )));
    }
    Err(FrameSizeError { camera: camera.to_owned(), frame_w: fw, frame_h: fh, calib_w: cw, calib_h: ch })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codec_padding_is_accepted_and_other_sizes_refused() {
        assert_eq!(check_frame_size("c", (1080, 1920), (1080, 1920)), Ok(None));
        let note = check_frame_size("cam01", (1080, 1920), (1088, 1920)).unwrap().unwrap();
        assert!(note.contains("cam01") && note.contains("1088x1920"), "{note}");
        assert!(check_frame_size("c", (1920, 1080), (1920, 1088)).unwrap().is_some());
        // Rotated, larger, smaller than any padding, both sides different: refused.
        for frame in [(1920, 1080), (1096, 1920), (1000, 1920), (1080, 1910)] {
            let e = check_frame_size("cam02", frame, (1088, 1920)).unwrap_err().to_string();
            assert!(e.contains("cam02") && e.contains("1088x1920"), "{e}");
        }
        // A calibration width that is not a multiple of 16 is not a padded one.
        assert!(check_frame_size("c", (1080, 1920), (1090, 1920)).is_err());
    }
}
