//! Bad input to the intrinsic calibration, on real board photos (tests/fixtures, from the Pose2Sim
//! demo): each case must end in a reason that names the problem and what to do.

use std::path::{Path, PathBuf};

use calibration::checkerboard::{BoardSpec, DetectOptions, NotFound, detect};
use calibration::image_set::{detect_all, list_images};
use calibration::{GrayImage, SolveError};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn board() -> BoardSpec {
    BoardSpec::parse("checkerboard:4x7:60mm").unwrap()
}

fn save(g: &GrayImage, path: &Path) {
    let bytes: Vec<u8> = g.data.iter().map(|v| v.round().clamp(0.0, 255.0) as u8).collect();
    image::GrayImage::from_raw(g.width as u32, g.height as u32, bytes).unwrap().save(path).unwrap();
}

fn crop(g: &GrayImage, y0: usize, h: usize) -> GrayImage {
    GrayImage { width: g.width, height: h, data: g.data[y0 * g.width..(y0 + h) * g.width].to_vec() }
}

#[test]
fn real_photos_are_found() {
    for f in ["cam01_01_int.jpg", "cam01_03_int.jpg"] {
        let g = GrayImage::load(&fixture(f)).unwrap();
        let c = detect(&g, &board(), &DetectOptions::default()).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(c.len(), 28);
        // Neighbouring corners along a row are about one square apart, never on top of each other.
        let d = (c[1] - c[0]).norm();
        assert!(d > 20.0 && d < 300.0, "{f}: {d}");
    }
}

#[test]
fn image_without_a_board_says_so() {
    // The top of the photo shows the room, not the board.
    let g = GrayImage::load(&fixture("cam01_01_int.jpg")).unwrap();
    let top = crop(&g, 0, 400);
    let e = detect(&top, &board(), &DetectOptions::default()).unwrap_err();
    assert!(matches!(e, NotFound::NoCorners | NotFound::Partial { .. }), "{e:?}");
    assert!(e.to_string().contains("whole board"), "{e}");
}

#[test]
fn wrong_board_size_is_named_with_the_size_found() {
    // In this photo the board and its white margin are wholly in view, so a smaller or larger
    // board is told apart from a board cut by the image's edge.
    let g = GrayImage::load(&fixture("cam01_03_int.jpg")).unwrap();
    for spec in ["checkerboard:4x6:60mm", "checkerboard:5x7:60mm", "checkerboard:3x7:60mm"] {
        let e = detect(&g, &BoardSpec::parse(spec).unwrap(), &DetectOptions::default()).unwrap_err();
        assert_eq!(e, NotFound::WrongSize { cols: 4, rows: 7 }, "{spec}");
        assert!(e.to_string().contains("4x7") && e.to_string().contains("--board"), "{e}");
    }
}

#[test]
fn partial_board_is_reported_as_partial() {
    let g = GrayImage::load(&fixture("cam02_06_int.jpg")).unwrap();
    let e = detect(&g, &board(), &DetectOptions::default()).unwrap_err();
    assert!(matches!(e, NotFound::Partial { expected: 28, .. }), "{e:?}");
    assert!(e.to_string().contains("partly outside the image"), "{e}");
}

#[test]
fn blurred_board_is_not_used() {
    let g = GrayImage::load(&fixture("cam01_03_int.jpg")).unwrap().blur(12.0);
    let e = detect(&g, &board(), &DetectOptions::default()).unwrap_err();
    assert!(e.to_string().contains("blurred") || e.to_string().contains("sharp"), "{e}");
}

#[test]
fn mismatched_image_sizes_are_named() {
    let dir = tempfile::tempdir().unwrap();
    for f in ["cam01_01_int.jpg", "cam01_03_int.jpg"] {
        std::fs::copy(fixture(f), dir.path().join(f)).unwrap();
    }
    let g = GrayImage::load(&fixture("cam01_03_int.jpg")).unwrap();
    save(&g.downscale(2), &dir.path().join("half.png"));
    let files = list_images(dir.path()).unwrap();
    let dets = detect_all(&files, &board(), 2, None, &|_| {});
    let half = dets.iter().find(|d| d.file_name() == "half.png").unwrap();
    let reason = half.reason.as_deref().unwrap();
    assert!(reason.contains("544x960") && reason.contains("1088x1920") && half.corners.is_none(), "{reason}");
    assert_eq!(dets.iter().filter(|d| d.corners.is_some()).count(), 2);
}

#[test]
fn fewer_than_three_views_is_refused() {
    let files = vec![fixture("cam01_01_int.jpg"), fixture("cam01_03_int.jpg"), fixture("cam02_06_int.jpg")];
    let dets = detect_all(&files, &board(), 2, None, &|_| {});
    let views: Vec<_> = dets.iter().filter_map(|d| d.corners.clone()).collect();
    assert_eq!(views.len(), 2);
    let e = calibration::intrinsics::calibrate(&board().object_points(), &views, (1088, 1920)).unwrap_err();
    assert!(matches!(e, SolveError::TooFew { have: 2, need: 3, .. }), "{e}");
    assert!(e.to_string().contains("take more photos"), "{e}");
}

#[test]
fn folder_errors_name_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    let e = list_images(dir.path()).unwrap_err();
    assert!(e.contains("no .jpg") && e.contains(&dir.path().display().to_string()), "{e}");
    let e = list_images(&fixture("cam01_01_int.jpg")).unwrap_err();
    assert!(e.contains("not a folder"), "{e}");
}
