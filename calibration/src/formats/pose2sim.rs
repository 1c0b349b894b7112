//! Pose2Sim's `Calib*.toml`: one table per camera with `name`, `size` [w, h], `matrix` K,
//! `distortions` [k1, k2, p1, p2], `rotation` (Rodrigues, world->camera), `translation` (m), and a
//! `[metadata]` table. Pose2Sim's world frame is the calibration's own (Z up for Qualisys and for
//! Pose2Sim's scene calibration), so it is taken as is.

use std::fmt::Write as _;
use std::path::Path;

use super::{Fields, check_camera, parse_toml, read_text, write_atomically};
use crate::{Camera, Distortion, Intrinsics, Rig, RigError};

/// Reads a Pose2Sim calibration file.
pub fn read(path: &Path) -> Result<Rig, RigError> {
    let text = read_text(path)?;
    parse(path, &text)
}

/// Parses a Pose2Sim calibration's text; `path` is only for messages.
pub fn parse(path: &Path, text: &str) -> Result<Rig, RigError> {
    let doc = parse_toml(path, text)?;
    let p = path.to_owned();
    let table = doc.as_object().expect("a TOML document is a table");
    let mut rig = Rig::default();
    for (key, value) in table {
        if key == "metadata" || !value.is_object() {
            continue;
        }
        let f = Fields { path: &p, camera: Some(key), value };
        let name = match value.get("name") {
            Some(_) => f.string("name")?,
            None => key.as_str(),
        };
        let f = Fields { path: &p, camera: Some(name), value };
        if value.get("fisheye").and_then(|v| v.as_bool()) == Some(true) {
            return Err(f.err("fisheye", "fisheye cameras are not supported (the model is pinhole + Brown-Conrady)"));
        }
        let k = f.matrix3("matrix")?;
        if k[(0, 1)].abs() > 1e-9
            || k[(1, 0)] != 0.0
            || k[(2, 0)] != 0.0
            || k[(2, 1)] != 0.0
            || (k[(2, 2)] - 1.0).abs() > 1e-9
        {
            return Err(f.err("matrix", "expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]"));
        }
        let cam = Camera::new(
            name,
            f.size("size")?,
            Intrinsics { fx: k[(0, 0)], fy: k[(1, 1)], cx: k[(0, 2)], cy: k[(1, 2)] },
            Distortion::from_slice(&f.numbers("distortions", 4..=5)?),
            f.vector3("rotation")?,
            f.vector3("translation")?,
        );
        check_camera(&cam).map_err(|(field, problem)| f.err(field, problem))?;
        if rig.camera(name).is_some() {
            return Err(f.err("name", "two cameras have this name"));
        }
        rig.cameras.push(cam);
    }
    if rig.cameras.is_empty() {
        return Err(crate::RigError::field(p, None, "[cam_..]", "no camera tables found"));
    }
    Ok(rig)
}

/// Pose2Sim's text of a rig. Pose2Sim stores four distortion coefficients: a non-zero k3 is
/// written as a fifth, which Pose2Sim's reader ignores, so say so rather than drop it silently.
pub fn to_string(rig: &Rig) -> String {
    let mut s = String::new();
    for c in &rig.cameras {
        let i = &c.intrinsics;
        let d = c.distortion.to_array();
        let r = c.rodrigues();
        let t = c.translation_m;
        let _ = writeln!(
            s,
            "[{}]\nname = {:?}\nsize = [ {:?}, {:?}]",
            c.name, c.name, c.width_px as f64, c.height_px as f64
        );
        let _ =
            writeln!(s, "matrix = [ [ {:?}, 0.0, {:?}], [ 0.0, {:?}, {:?}], [ 0.0, 0.0, 1.0]]", i.fx, i.cx, i.fy, i.cy);
        if d[4] != 0.0 {
            let _ = writeln!(s, "distortions = [ {:?}, {:?}, {:?}, {:?}, {:?}]", d[0], d[1], d[2], d[3], d[4]);
        } else {
            let _ = writeln!(s, "distortions = [ {:?}, {:?}, {:?}, {:?}]", d[0], d[1], d[2], d[3]);
        }
        let _ = writeln!(
            s,
            "rotation = [ {:?}, {:?}, {:?}]\ntranslation = [ {:?}, {:?}, {:?}]\nfisheye = false\n",
            r.x, r.y, r.z, t.x, t.y, t.z
        );
    }
    s.push_str("[metadata]\nadjusted = false\nerror = 0.0\n");
    s
}

/// Writes a Pose2Sim calibration file atomically.
pub fn write(path: &Path, rig: &Rig) -> Result<(), RigError> {
    write_atomically(path, &to_string(rig))
}
