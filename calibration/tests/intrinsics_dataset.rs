//! The intrinsic calibration on the full Pose2Sim demo board photos (../shared/datasets). Skips,
//! saying so, when the data set is absent. The figures compared against are read from the data
//! set's own Qualisys calibration, not written here; the OpenCV comparison is
//! `../shared/tools/check-targets intrinsics`.

mod common;

use calibration::checkerboard::BoardSpec;
use calibration::image_set::{common_size, detect_all, list_images};

#[test]
fn demo_cameras_calibrate_close_to_qualisys() {
    let Some(d) = common::dataset("the full intrinsics check needs it") else { return };
    let rig = calibration::formats::pose2sim::read(&d.join("calibration/Calib_qualisys.toml")).unwrap();
    let board = BoardSpec::parse("checkerboard:4x7:60mm").unwrap();
    for (cam, qual) in [("cam01", "cam_01"), ("cam02", "cam_02")] {
        let files = list_images(&d.join("calibration/intrinsics").join(cam)).unwrap();
        let dets = detect_all(&files, &board, 2, None, &|_| {});
        let views: Vec<_> = dets.iter().filter_map(|x| x.corners.clone()).collect();
        assert!(views.len() >= 6, "{cam}: {} of {} boards", views.len(), files.len());
        let c =
            calibration::intrinsics::calibrate(&board.object_points(), &views, common_size(&dets).unwrap()).unwrap();
        let q = rig.camera(qual).or_else(|| rig.cameras.iter().find(|c| c.name.contains(&cam[3..]))).unwrap();
        let fx_rel = (c.intrinsics.fx / q.intrinsics.fx - 1.0).abs();
        let fy_rel = (c.intrinsics.fy / q.intrinsics.fy - 1.0).abs();
        assert!(fx_rel < 0.01 && fy_rel < 0.01, "{cam}: {:?} vs Qualisys {:?}", c.intrinsics, q.intrinsics);
        assert!(c.rms_px < 0.3, "{cam}: RMS {}", c.rms_px);
        eprintln!("{cam}: {} boards, {:?}, RMS {:.3} px", views.len(), c.intrinsics, c.rms_px);
    }
}
