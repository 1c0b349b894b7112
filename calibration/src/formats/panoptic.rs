//! CMU Panoptic Studio calibration JSON: `{"cameras": [{"name", "type", "resolution", "K",
//! "distCoef", "R", "t"}]}` with `t` in centimetres and the world's Y axis pointing down.
//!
//! Only the HD cameras are read (the VGA and Kinect ones have other resolutions and are not used by
//! any of hrc-guard's evaluations). The world is converted to hrc-guard's convention: metres, and
//! `(x, y, z)_panoptic -> (x, z, -y)`, so Z points up and the frame stays right-handed. Panoptic's
//! ground-truth importer applies the same map ([`PANOPTIC_TO_WORLD`]).

use std::path::Path;

use nalgebra::Matrix3;

use super::{Fields, check_camera, parse_json, read_text, rotation_from_matrix};
use crate::{Camera, Distortion, Intrinsics, Rig, RigError};

/// The rotation that takes Panoptic's world axes (Y down) to hrc-guard's (Z up).
pub const PANOPTIC_TO_WORLD: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]];
/// Panoptic's length unit in metres.
pub const PANOPTIC_UNIT_M: f64 = 0.01;

/// Reads the HD cameras of a Panoptic calibration file.
pub fn read(path: &Path) -> Result<Rig, RigError> {
    let text = read_text(path)?;
    parse(path, &text)
}

/// Parses a Panoptic calibration's text; `path` is only for messages.
pub fn parse(path: &Path, text: &str) -> Result<Rig, RigError> {
    let doc = parse_json(path, text)?;
    let p = path.to_owned();
    let top = Fields { path: &p, camera: None, value: &doc };
    let cams = top.get("cameras")?.as_array().ok_or_else(|| top.err("cameras", "expected an array"))?;
    let m = Matrix3::from_row_slice(&PANOPTIC_TO_WORLD.concat());
    let mut rig = Rig::default();
    for (idx, c) in cams.iter().enumerate() {
        let label = format!("#{idx}");
        let f0 = Fields { path: &p, camera: Some(&label), value: c };
        let name = f0.string("name")?;
        let f = Fields { path: &p, camera: Some(name), value: c };
        if c.get("type").and_then(|t| t.as_str()).is_some_and(|t| t != "hd") {
            continue;
        }
        let k = f.matrix3("K")?;
        let r = rotation_from_matrix(&f, "R", f.matrix3("R")?)?;
        // X_cam = R X_pan + t = (R M^T) X_world + t, with X_world = M X_pan.
        let r_world = nalgebra::Rotation3::from_matrix(&(r.matrix() * m.transpose()));
        let t = f.vector3("t")? * PANOPTIC_UNIT_M;
        let cam = Camera::new(
            name,
            f.size("resolution")?,
            Intrinsics { fx: k[(0, 0)], fy: k[(1, 1)], cx: k[(0, 2)], cy: k[(1, 2)] },
            Distortion::from_slice(&f.numbers("distCoef", 4..=5)?),
            r_world.scaled_axis(),
            t,
        );
        check_camera(&cam).map_err(|(_, problem)| f.err("K", problem))?;
        rig.cameras.push(cam);
    }
    if rig.cameras.is_empty() {
        return Err(top.err("cameras", "no HD cameras found"));
    }
    Ok(rig)
}
