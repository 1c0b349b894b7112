//! The video source on the bundled real videos (H.264 and VP9, through the system ffmpeg), and on
//! broken copies of them: a truncated or corrupted file ends in an error naming the file, never
//! in a silently short recording.

use std::path::{Path, PathBuf};

use hal::video::{VideoError, VideoOptions, VideoSource, probe};

fn video(cam: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/pose2sim-demo/videos").join(format!("{cam}.mp4"))
}

fn read_all(src: &mut VideoSource) -> Result<u64, VideoError> {
    let mut f = src.new_frame();
    while src.read_into(&mut f)? {}
    Ok(src.frames_read())
}

#[test]
fn h264_and_vp9_decode_every_frame_at_full_size() {
    for (cam, codec) in [("cam01", "h264"), ("cam02", "vp9")] {
        let info = probe(&video(cam)).unwrap();
        assert_eq!((info.width, info.height, info.codec.as_str()), (1080, 1920, codec), "{cam}");
        assert!((info.fps - 60.0).abs() < 1e-9);
        let mut src = VideoSource::open(&video(cam)).unwrap();
        let mut f = src.new_frame();
        assert!(src.read_into(&mut f).unwrap());
        // A real picture, not a black buffer.
        let mean = f.rgb.iter().map(|&v| v as f64).sum::<f64>() / f.rgb.len() as f64;
        assert!(mean > 20.0 && mean < 235.0, "{cam}: mean {mean}");
        assert!(src.read_into(&mut f).unwrap());
        assert_eq!((f.sequence, f.timestamp_ns), (1, 16_666_667));
        while src.read_into(&mut f).unwrap() {}
        assert_eq!(src.frames_read(), 100, "{cam}");
        assert!(!src.read_into(&mut f).unwrap(), "stays at the end");
    }
}

#[test]
fn sampling_keeps_one_frame_every_n_seconds() {
    let mut src = VideoSource::open_with(&video("cam03"), VideoOptions { sample_every_s: Some(0.5) }).unwrap();
    // 100 frames at 60 fps = 1.67 s: frames at 0, 0.5, 1.0, 1.5 s.
    let n = read_all(&mut src).unwrap();
    assert!((3..=4).contains(&n), "{n}");
}

#[test]
fn a_wrong_buffer_size_is_refused() {
    let mut src = VideoSource::open(&video("cam01")).unwrap();
    let mut f = hal::frame::Frame::new(1088, 1920);
    let e = src.read_into(&mut f).unwrap_err().to_string();
    assert!(e.contains("1088x1920") && e.contains("1080x1920"), "{e}");
}

#[test]
fn missing_and_non_video_files_are_named() {
    let e = VideoSource::open(Path::new("/nonexistent/cam9.mp4")).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/cam9.mp4") && e.contains("not found"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let txt = dir.path().join("notes.mp4");
    std::fs::write(&txt, "not a video at all").unwrap();
    let e = VideoSource::open(&txt).unwrap_err();
    assert!(matches!(e, VideoError::Unreadable { .. }), "{e}");
    assert!(e.to_string().contains("notes.mp4"), "{e}");
}

#[test]
fn a_truncated_video_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(video("cam04")).unwrap();
    // These files keep their index (moov) at the end: cutting the tail loses it and half the frames.
    let cut = dir.path().join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let result = VideoSource::open(&cut).and_then(|mut s| read_all(&mut s));
    let e = result.expect_err("a truncated video must not read as complete");
    let msg = e.to_string();
    assert!(msg.contains("cut.mp4"), "{msg}");
    assert!(matches!(e, VideoError::Corrupt { .. } | VideoError::Unreadable { .. }), "{msg}");
}

#[test]
fn a_corrupted_video_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(video("cam03")).unwrap();
    // Overwrite a stretch in the middle of the media data with garbage.
    let mid = bytes.len() / 2;
    for (i, b) in bytes[mid..mid + 20_000].iter_mut().enumerate() {
        *b = (i * 7919 % 251) as u8;
    }
    let bad = dir.path().join("bad.mp4");
    std::fs::write(&bad, &bytes).unwrap();
    let e = VideoSource::open(&bad).and_then(|mut s| read_all(&mut s)).expect_err("corrupt data must be reported");
    let msg = e.to_string();
    assert!(msg.contains("bad.mp4") && msg.contains("corrupt"), "{msg}");
}

#[test]
fn yuv420_frames_are_the_rgb_frames_before_ffmpeg_converts_them() {
    use hal::frame::YuvMatrix;
    use hal::video::Pixels;
    // cam01 (H.264) does not state its matrix (ffmpeg assumes BT.601); cam02 (VP9) says BT.709.
    for (cam, matrix) in [("cam01", YuvMatrix::Bt601), ("cam02", YuvMatrix::Bt709)] {
        let mut rgb_src = VideoSource::open(&video(cam)).unwrap();
        let mut yuv_src = VideoSource::open_as(&video(cam), VideoOptions::default(), Pixels::Yuv420).unwrap();
        assert_eq!(yuv_src.info().matrix, matrix, "{cam}");
        let mut rgb = rgb_src.new_frame();
        let mut yuv = yuv_src.new_yuv420_frame();
        assert_eq!(yuv.data.len(), 1080 * 1920 * 3 / 2);
        for _ in 0..3 {
            assert!(rgb_src.read_into(&mut rgb).unwrap() && yuv_src.read_yuv420_into(&mut yuv).unwrap());
        }
        assert_eq!((yuv.sequence, yuv.timestamp_ns, yuv.matrix), (2, 33_333_334, matrix));
        let ours = yuv.to_rgb();
        let max = ours.rgb.iter().zip(&rgb.rgb).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
        // The same bytes as ffmpeg's rgb24 (its x86 SIMD arithmetic, which YuvToRgb follows; other
        // builds of ffmpeg may round differently by a level). The standard float formula is off
        // by up to 3 levels, the wrong matrix by up to ~20.
        let allowed = if cfg!(target_arch = "x86_64") { 0 } else { 2 };
        assert!(max <= allowed, "{cam}: up to {max} levels from ffmpeg's rgb24");
        while yuv_src.read_yuv420_into(&mut yuv).unwrap() {}
        assert_eq!(yuv_src.frames_read(), 100, "{cam}");
    }
}

#[test]
fn a_buffer_of_the_other_layout_is_refused() {
    let mut src = VideoSource::open_as(&video("cam01"), VideoOptions::default(), hal::video::Pixels::Yuv420).unwrap();
    let mut f = src.new_frame();
    let e = src.read_into(&mut f).unwrap_err().to_string();
    assert!(e.contains("Yuv420") && e.contains("Rgb24") && e.contains("cam01.mp4"), "{e}");
}
