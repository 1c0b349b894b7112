//! Rig files on real calibrations (the bundled Qualisys and Panoptic ones): importers give cameras
//! that reproduce the peers' geometry, exporters round-trip, and broken files get errors that name
//! the file, the camera and the field.

use std::path::{Path, PathBuf};

use calibration::formats::{native, panoptic, pose2sim};
use calibration::{Rig, RigSource};
use nalgebra::Point3;

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data").join(rel)
}

fn qualisys() -> Rig {
    pose2sim::read(&data("pose2sim-demo/calibration/Calib_qualisys.toml")).unwrap()
}

fn same_projections(a: &Rig, b: &Rig) {
    assert_eq!(a.cameras.len(), b.cameras.len());
    let p = Point3::new(-0.8, 0.1, 1.0);
    for (ca, cb) in a.cameras.iter().zip(&b.cameras) {
        assert_eq!(ca.name, cb.name);
        let (pa, pb) = (ca.project(&p).unwrap(), cb.project(&p).unwrap());
        assert!((pa - pb).norm() < 1e-6, "{}: {pa} vs {pb}", ca.name);
    }
}

#[test]
fn pose2sim_import_reads_the_qualisys_rig() {
    let rig = qualisys();
    let names: Vec<&str> = rig.cameras.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["cam_01", "cam_02", "cam_03", "cam_04"]);
    let c = &rig.cameras[0];
    assert_eq!((c.width_px, c.height_px), (1088, 1920));
    assert!((c.intrinsics.fx - 1681.244873046875).abs() < 1e-9);
    // The participant stands near (-0.9, -0.2, 1) m: in front of every camera and inside its image.
    for cam in &rig.cameras {
        let px = cam.project(&Point3::new(-0.9, -0.2, 1.0)).unwrap();
        assert!(cam.in_image(&px), "{}: {px}", cam.name);
    }
}

#[test]
fn native_and_pose2sim_round_trip() {
    let rig = qualisys();
    let dir = tempfile::tempdir().unwrap();
    let n = dir.path().join("rig.toml");
    native::write(&n, &rig).unwrap();
    same_projections(&rig, &RigSource::parse(n.to_str().unwrap()).unwrap().load().unwrap());
    let p = dir.path().join("Calib.toml");
    pose2sim::write(&p, &rig).unwrap();
    same_projections(&rig, &pose2sim::read(&p).unwrap());
    assert!(
        std::fs::read_dir(dir.path()).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp")),
        "no temporary file left"
    );
}

#[test]
fn panoptic_import_is_metres_and_z_up() {
    let rig = panoptic::read(&data("panoptic-band1/calibration_160906_band1_hd.json")).unwrap();
    assert_eq!(rig.cameras.len(), 31);
    let c = rig.camera("00_03").unwrap();
    assert_eq!((c.width_px, c.height_px), (1920, 1080));
    // The dome's HD cameras hang around the stage, 2 to 4 m from its centre and above the floor.
    for cam in &rig.cameras {
        let o = cam.centre_world();
        let r = (o.x * o.x + o.y * o.y).sqrt();
        assert!((1.5..5.0).contains(&r) && o.z > -0.5, "{}: centre {o}", cam.name);
    }
}

fn error_of(kind: &str, text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad");
    std::fs::write(&path, text).unwrap();
    let e = match kind {
        "pose2sim" => pose2sim::read(&path).unwrap_err(),
        "native" => native::read(&path).unwrap_err(),
        _ => panoptic::read(&path).unwrap_err(),
    };
    e.to_string().replace(path.to_str().unwrap(), "FILE")
}

#[test]
fn broken_files_name_file_camera_and_field() {
    let good = std::fs::read_to_string(data("pose2sim-demo/calibration/Calib_qualisys.toml")).unwrap();
    let cases = [
        ("pose2sim", good.replacen("matrix = [ [ 1681.244873046875, 0.0", "matrix = [ [ 1681.244873046875", 1), "camera 'cam_01': field 'matrix'"),
        ("pose2sim", good.replacen("translation = [ 0.3211048899999996,", "translation = [ nan,", 1), "camera 'cam_01': field 'translation': element 0 is not a finite number"),
        ("pose2sim", good.replacen("size = [ 1088.0, 1920.0]", "size = [ 1088.5, 1920.0]", 1), "field 'size'"),
        ("pose2sim", good.replacen("distortions", "distortion", 1), "camera 'cam_01': field 'distortions': missing"),
        ("pose2sim", good[..good.len() / 3].to_owned(), "FILE: not valid TOML"),
        ("native", "format = \"hrc-guard-rig\"\nversion = 2\n".into(), "field 'version': this build reads version 1"),
        ("native", good.clone(), "field 'format': missing"),
        ("panoptic", "{\"cameras\": [{\"name\": \"00_01\", \"type\": \"hd\", \"resolution\": [1920, 1080], \"K\": [[1,0,0],[0,1,0],[0,0,1]], \"distCoef\": [0,0,0,0,0], \"R\": [[2,0,0],[0,1,0],[0,0,1]], \"t\": [[0],[0],[0]]}]}".into(), "camera '00_01': field 'R': not a rotation matrix"),
        ("panoptic", "{\"cameras\": [".into(), "FILE: not valid JSON"),
    ];
    for (kind, text, want) in cases {
        let e = error_of(kind, &text);
        assert!(e.contains(want), "{kind}: expected '{want}' in: {e}");
        assert!(e.starts_with("FILE"), "the error names the file: {e}");
    }
}

#[test]
fn selecting_an_unknown_camera_lists_the_rig() {
    let e = qualisys().select(&["cam_01", "cam_09"]).unwrap_err();
    assert!(e.contains("cam_09") && e.contains("cam_04"), "{e}");
    assert_eq!(qualisys().select(&["cam01"]).unwrap().cameras[0].name, "cam_01", "loose names match");
}
