//! The foundation issue's fusion targets on the original files in `../shared/datasets` (the full
//! 520-camera Panoptic calibration, the Pose2Sim demo as shipped), through the library, so the
//! bundled copies in `data/` are known to stand for them.

use calibration::RigSource;
use hrc_guard::eval::{gt_check, progress, real, simulated};
use hrc_guard::fusion::FusionConfig;
use hrc_guard::io::{openpose, panoptic_gt, trc};
use hrc_guard::sim::SimConfig;

fn pf_mean(results: &[(String, simulated::MethodResult)]) -> f64 {
    let r = &results.iter().find(|(n, _)| n == "particle_filter").unwrap().1;
    r.errors_mm.iter().sum::<f64>() / r.errors_mm.len() as f64
}

#[test]
fn panoptic_targets_on_the_original_calibration() {
    let Some(d) = hrc_tests::shared_datasets() else { return };
    let band = d.join("panoptic/160906_band1");
    let rig = RigSource::Panoptic(band.join("calibration_160906_band1.json")).load().unwrap();
    assert_eq!(rig.cameras.len(), 31, "the HD cameras only");
    let frames = panoptic_gt::read_dir(&band.join("hdPose3d_stage1_coco19")).unwrap();
    let bar = progress(0, "");
    let doubts = gt_check::implausible_joints(&frames);
    for (cams, outliers, target_mm) in [
        (&["00_03", "00_06", "00_12", "00_23"][..], 0.0, 8.0),
        (&["00_03", "00_06", "00_12", "00_23"][..], 0.1, 15.0),
        (&["00_03", "00_12"][..], 0.1, 40.0),
    ] {
        let r = rig.select(cams).unwrap();
        let sim = SimConfig { noise_px: 3.0, dropout: 0.2, outliers, seed: 1 };
        let mean = pf_mean(&simulated::run(&r, &frames, sim, &FusionConfig::default(), &doubts, &bar));
        assert!(mean <= target_mm, "{cams:?} outliers {outliers}: {mean:.1} mm > {target_mm}");
    }
}

#[test]
fn pose2sim_demo_as_shipped() {
    let Some(d) = hrc_tests::shared_datasets() else { return };
    let demo = d.join("pose2sim-demo");
    let rig = RigSource::Pose2Sim(demo.join("calibration/Calib_qualisys.toml")).load().unwrap();
    let det = demo.join("balancing-trial/pose-associated");
    let rec = real::Recording::align(&rig, &openpose::read_cameras(&det, None).unwrap(), &det).unwrap();
    let reference: real::Track = trc::read(
        &demo.join("balancing-trial/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc"),
        trc::TrcAxes::Pose2SimYUp,
    )
    .unwrap()
    .frames
    .into_iter()
    .map(|f| f.2)
    .collect();
    let runs = real::run(&rig, &rec, 60.0, &FusionConfig::default());
    let report = real::report(&rig, &rec, &runs, Some(&reference));
    let pf = &report["methods"]["particle_filter"];
    let ratio = pf["reproj_median_px"].as_f64().unwrap() / report["reference"]["reproj_median_px"].as_f64().unwrap();
    assert!(ratio <= 1.2, "{report}");
    assert!(pf["ref_distance_median_mm"].as_f64().unwrap() <= 30.0, "{report}");
}
