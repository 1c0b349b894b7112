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
