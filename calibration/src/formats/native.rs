//! hrc-guard's native rig file: versioned TOML, one `[[camera]]` table per camera, SI units with
//! the unit in each key's name. Documented in the README ("Rig file").
//!
//! ```toml
//! format = "hrc-guard-rig"
//! version = 1
//! world = "right-handed, Z up, metres"
//!
//! [[camera]]
//! name = "cam01"
//! size_px = [1088, 1920]                 # width, height
//! fx_px = 1681.2
//! fy_px = 1681.1
//! cx_px = 533.0
//! cy_px = 948.1
//! distortion = [-0.0007, 0.0022, 0.0, 0.0, 0.0]   # k1 k2 p1 p2 k3 (OpenCV)
//! rotation_rodrigues = [1.688, 1.048, -0.420]      # world->camera, radians
//! translation_m = [0.321, 0.956, 2.891]            # world->camera
//! ```

use std::fmt::Write as _;
use std::path::Path;

use super::{Fields, check_camera, parse_toml, read_text, write_atomically};
use crate::{Camera, Distortion, Intrinsics, Rig, RigError};

/// The `format` key's value.
pub const FORMAT: &str = "hrc-guard-rig";
/// The version this build writes and reads.
pub const VERSION: i64 = 1;

/// Reads a native rig file.
pub fn read(path: &Path) -> Result<Rig, RigError> {
    let text = read_text(path)?;
    parse(path, &text)
}

/// Reads a native rig file, or an empty rig when the file does not exist yet (the calibration
/// commands create it); a file that exists but does not parse is an error, never overwritten.
pub fn read_or_empty(path: &Path) -> Result<Rig, RigError> {
    if !path.exists() {
        return Ok(Rig::default());
    }
    read(path)
}

/// Parses a native rig file's text; `path` is only for messages.
pub fn parse(path: &Path, text: &str) -> Result<Rig, RigError> {
    let doc = parse_toml(path, text)?;
    let p = path.to_owned();
    let top = Fields { path: &p, camera: None, value: &doc };
    let format = top.string("format")?;
    if format != FORMAT {
        return Err(top.err(
            "format",
            format!("expected \"{FORMAT}\", found \"{format}\" (is this a Pose2Sim file? use pose2sim:<file>)"),
        ));
    }
    let version = top.get("version")?.as_i64().ok_or_else(|| top.err("version", "expected a whole number"))?;
    if version != VERSION {
        return Err(top.err("version", format!("this build reads version {VERSION}, the file is version {version}")));
    }
    let cams = top.get("camera")?.as_array().ok_or_else(|| top.err("camera", "expected [[camera]] tables"))?;
    let mut rig = Rig::default();
    for (idx, c) in cams.iter().enumerate() {
        let label = format!("#{}", idx + 1);
        let f0 = Fields { path: &p, camera: Some(&label), value: c };
        let name = f0.string("name")?;
        let f = Fields { path: &p, camera: Some(name), value: c };
        if rig.camera(name).is_some() {
            return Err(f.err("name", "two cameras have this name"));
        }
        let d = f.numbers("distortion", 4..=5)?;
        let cam = Camera::new(
            name,
            f.size("size_px")?,
            Intrinsics {
                fx: f.number("fx_px")?,
                fy: f.number("fy_px")?,
                cx: f.number("cx_px")?,
                cy: f.number("cy_px")?,
            },
            Distortion::from_slice(&d),
            f.vector3("rotation_rodrigues")?,
            f.vector3("translation_m")?,
        );
        check_camera(&cam).map_err(|(_, problem)| f.err("fx_px", problem))?;
        rig.cameras.push(cam);
    }
    if rig.cameras.is_empty() {
        return Err(top.err("camera", "the rig has no cameras"));
    }
    Ok(rig)
}

/// The native text of a rig.
pub fn to_string(rig: &Rig) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# hrc-guard rig file: cameras in one world frame (right-handed, Z up, metres).");
    let _ = writeln!(s, "format = \"{FORMAT}\"\nversion = {VERSION}\nworld = \"right-handed, Z up, metres\"");
    for c in &rig.cameras {
        let i = &c.intrinsics;
        let r = c.rodrigues();
        let t = c.translation_m;
        let d = c.distortion.to_array();
        let _ = writeln!(s, "\n[[camera]]\nname = {:?}\nsize_px = [{}, {}]", c.name, c.width_px, c.height_px);
        let _ = writeln!(s, "fx_px = {:?}\nfy_px = {:?}\ncx_px = {:?}\ncy_px = {:?}", i.fx, i.fy, i.cx, i.cy);
        let _ =
            writeln!(s, "distortion = [{:?}, {:?}, {:?}, {:?}, {:?}]  # k1 k2 p1 p2 k3", d[0], d[1], d[2], d[3], d[4]);
        let _ = writeln!(s, "rotation_rodrigues = [{:?}, {:?}, {:?}]  # world->camera", r.x, r.y, r.z);
        let _ = writeln!(s, "translation_m = [{:?}, {:?}, {:?}]  # world->camera", t.x, t.y, t.z);
    }
    s
}

/// Writes a native rig file atomically (never half-written).
pub fn write(path: &Path, rig: &Rig) -> Result<(), RigError> {
    write_atomically(path, &to_string(rig))
}
