//! The bundled Panoptic band1 fixture the fusion and tracking benchmarks run on: the HD
//! calibration narrowed to four cameras, and the ground-truth frames.

use hrc_guard::io::panoptic_gt::{self, GtFrame};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/panoptic-band1");

/// The four cameras the benchmarks use.
pub const CAMERAS: [&str; 4] = ["00_03", "00_12", "00_06", "00_23"];

/// The rig of [`CAMERAS`] and every ground-truth frame.
pub fn load() -> (calibration::Rig, Vec<GtFrame>) {
    let rig = calibration::RigSource::Panoptic(format!("{DATA}/calibration_160906_band1_hd.json").into())
        .load()
        .expect("bundled calibration");
    let rig = rig.select(&CAMERAS).expect("cameras");
    let frames =
        panoptic_gt::read_dir(format!("{DATA}/hdPose3d_stage1_coco19").as_ref()).expect("bundled ground truth");
    (rig, frames)
}
