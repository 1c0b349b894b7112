//! Surveyed scene points for the extrinsic calibration: the CSV a technician fills in, and the
//! solve (PnP per camera, then a joint bundle adjustment) that places every camera in the world.
//!
//! CSV layout, one row per point (a spreadsheet exports it as is):
//!
//! ```text
//! point,x_m,y_m,z_m,cam01_u,cam01_v,cam02_u,cam02_v
//! floor_a,-2.0,0.3,0.0,412.5,1203.0,655.1,998.2
//! floor_b,-2.0,0.0,0.0,440.0,1250.4,,
//! wall_mark,,,,501.2,333.0,780.9,410.6
//! ```
//!
//! World coordinates are in metres in the robot's frame (right-handed, Z up). A cell left empty
//! means the camera does not see the point; a point whose x, y, z are empty is a tie point
//! (unknown position, seen by two or more cameras), which the bundle adjustment estimates.

use std::path::Path;

use nalgebra::{Point2, Point3};

use crate::bundle::{Observation, ScenePoint, adjust, triangulate};
use crate::error::SolveError;
use crate::pnp::{Pose, solve_pnp};
use crate::{Distortion, Intrinsics};

/// The parsed CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneCsv {
    /// Camera names, in column order.
    pub cameras: Vec<String>,
    /// Point names, in row order.
    pub names: Vec<String>,
    /// Surveyed coordinates (`None` for a tie point), in row order.
    pub world_m: Vec<Option<Point3<f64>>>,
    /// Pixel observations (`camera` and `point` index into the two lists above).
    pub observations: Vec<Observation>,
}

/// Parses the CSV; errors name the file, line and column and say what was expected.
pub fn parse_csv(path: &Path, text: &str) -> Result<SceneCsv, String> {
    let at = |line: usize, msg: String| format!("{}:{line}: {msg}", path.display());
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let Some((hl, header)) = lines.next() else {
        return Err(format!(
            "{}: empty file; expected a header `point,x_m,y_m,z_m,<camera>_u,<camera>_v,...`",
            path.display()
        ));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols.len() < 6 || cols[..4] != ["point", "x_m", "y_m", "z_m"] || (cols.len() - 4) % 2 != 0 {
        return Err(at(
            hl + 1,
            format!("header '{header}': expected `point,x_m,y_m,z_m` then a `<camera>_u,<camera>_v` pair per camera"),
        ));
    }
    let mut cameras = Vec::new();
    for pair in cols[4..].chunks(2) {
        let (Some(u), Some(v)) = (pair[0].strip_suffix("_u"), pair[1].strip_suffix("_v")) else {
            return Err(at(hl + 1, format!("columns '{}', '{}': expected `<camera>_u,<camera>_v`", pair[0], pair[1])));
        };
        if u != v || u.is_empty() {
            return Err(at(hl + 1, format!("columns '{}', '{}' name different cameras", pair[0], pair[1])));
        }
        cameras.push(u.to_owned());
    }
    let mut out = SceneCsv { cameras, names: Vec::new(), world_m: Vec::new(), observations: Vec::new() };
    for (ln, line) in lines {
        let ln = ln + 1;
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != cols.len() {
            return Err(at(ln, format!("{} cells, the header has {}", cells.len(), cols.len())));
        }
        let num = |i: usize| -> Result<Option<f64>, String> {
            if cells[i].is_empty() {
                return Ok(None);
            }
            cells[i]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .map(Some)
                .ok_or_else(|| at(ln, format!("column '{}': '{}' is not a number", cols[i], cells[i])))
        };
        let xyz = [num(1)?, num(2)?, num(3)?];
        let world = match xyz {
            [Some(x), Some(y), Some(z)] => Some(Point3::new(x, y, z)),
            [None, None, None] => None,
            _ => return Err(at(ln, "give all of x_m, y_m, z_m, or none for a tie point".into())),
        };
        let point = out.names.len();
        if out.names.iter().any(|n| n == cells[0]) {
            return Err(at(ln, format!("point '{}' appears twice", cells[0])));
        }
        out.names.push(cells[0].to_owned());
        out.world_m.push(world);
        for c in 0..out.cameras.len() {
            match (num(4 + 2 * c)?, num(5 + 2 * c)?) {
                (Some(u), Some(v)) => out.observations.push(Observation { camera: c, point, px: Point2::new(u, v) }),
                (None, None) => {}
                _ => return Err(at(ln, format!("camera '{}': give both u and v, or neither", out.cameras[c]))),
            }
        }
    }
    if out.names.is_empty() {
        return Err(format!("{}: no points after the header", path.display()));
    }
    Ok(out)
}

/// Per camera, the solved pose and fit.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraPlacement {
    /// The pose after the joint adjustment.
    pub pose: Pose,
    /// Surveyed points this camera saw.
    pub surveyed_points: usize,
    /// Tie points this camera saw.
    pub tie_points: usize,
    /// RMS reprojection error after the adjustment, px.
    pub rms_px: f64,
}

/// The extrinsic solution.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// Per camera, in the CSV's column order.
    pub cameras: Vec<CameraPlacement>,
    /// Every point's coordinates after the adjustment (surveyed ones unchanged).
    pub points_m: Vec<Point3<f64>>,
}

/// Places every camera: PnP on its surveyed points, tie points triangulated, then the bundle
/// adjustment over all cameras and observations. `intrinsics[c]` belongs to `scene.cameras[c]`.
pub fn place_cameras(scene: &SceneCsv, intrinsics: &[(Intrinsics, Distortion)]) -> Result<Placement, SolveError> {
    let mut poses = Vec::with_capacity(scene.cameras.len());
    for (c, name) in scene.cameras.iter().enumerate() {
        let (w, px): (Vec<Point3<f64>>, Vec<Point2<f64>>) = scene
            .observations
            .iter()
            .filter(|o| o.camera == c)
            .filter_map(|o| scene.world_m[o.point].map(|w| (w, o.px)))
            .unzip();
        let (k, d) = &intrinsics[c];
        poses.push(solve_pnp(name, k, d, &w, &px)?);
    }
    let mut points = Vec::with_capacity(scene.names.len());
    for (i, w) in scene.world_m.iter().enumerate() {
        match w {
            Some(w) => points.push(ScenePoint { world_m: *w, fixed: true }),
            None => {
                let views: Vec<(usize, Point2<f64>)> =
                    scene.observations.iter().filter(|o| o.point == i).map(|o| (o.camera, o.px)).collect();
                match triangulate(intrinsics, &poses, &views) {
                    Some(p) => points.push(ScenePoint { world_m: p, fixed: false }),
                    None => {
                        return Err(SolveError::TooFew {
                            what: format!("cameras seeing tie point '{}'", scene.names[i]),
                            have: views.len(),
                            need: 2,
                            advice: "give its x_m, y_m, z_m, or its pixels in a second camera with a different view"
                                .into(),
                        });
                    }
                }
            }
        }
    }
    // A tie point seen by one camera was refused above, so every observation constrains something.
    let obs = &scene.observations;
    let res = adjust(intrinsics, &poses, &points, obs);
    let cameras = (0..scene.cameras.len())
        .map(|c| {
            let seen = obs.iter().filter(|o| o.camera == c);
            let surveyed = seen.clone().filter(|o| scene.world_m[o.point].is_some()).count();
            let total = seen.count();
            CameraPlacement {
                pose: res.poses[c],
                surveyed_points: surveyed,
                tie_points: total - surveyed,
                rms_px: res.rms_px[c],
            }
        })
        .collect();
    Ok(Placement { cameras, points_m: res.points })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_errors_name_line_and_column() {
        let p = Path::new("scene.csv");
        let ok = "point,x_m,y_m,z_m,cam01_u,cam01_v\na,0,0,0,1,2\ntie,,,,3,4\n";
        let s = parse_csv(p, ok).unwrap();
        assert_eq!(s.cameras, ["cam01"]);
        assert_eq!(s.world_m[1], None);
        assert_eq!(s.observations.len(), 2);
        let e = parse_csv(p, "point,x_m,y_m,z_m,cam01_u,cam01_v\na,0,zero,0,1,2\n").unwrap_err();
        assert!(e.starts_with("scene.csv:2:") && e.contains("y_m") && e.contains("not a number"), "{e}");
        let e = parse_csv(p, "point,x,y,z,cam01_u,cam01_v\n").unwrap_err();
        assert!(e.contains("expected `point,x_m,y_m,z_m`"), "{e}");
        let e = parse_csv(p, "point,x_m,y_m,z_m,cam01_u,cam01_v\na,0,0,0,1,\n").unwrap_err();
        assert!(e.contains("both u and v"), "{e}");
    }
}
