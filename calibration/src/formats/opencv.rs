//! OpenCV `cv::FileStorage` rig files, YAML (`.yml`, `.yaml`) or JSON (`.json`), in the multi-camera
//! layout EasyMocap and other OpenCV-based tools use: a `names` list and, per camera `<n>`,
//! `K_<n>` (3x3), `dist_<n>` (1x5, k1 k2 p1 p2 k3), `R_<n>` (3x1 Rodrigues, world->camera),
//! `Rot_<n>` (3x3, the same rotation), `T_<n>` (3x1, metres), and `W_<n>`, `H_<n>` (image size, px).
//!
//! Reading accepts `R_<n>` or `Rot_<n>`; matrices are `!!opencv-matrix` (`rows`, `cols`, `dt`,
//! `data`) in YAML or `{"type_id": "opencv-matrix", ...}` in JSON. The YAML reader understands the
//! subset FileStorage writes (top-level keys, matrices, flat lists), not YAML in general.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde_json::{Map, Value, json};

use super::{Fields, check_camera, parse_json, read_text, rotation_from_matrix, write_atomically};
use crate::{Camera, Distortion, Intrinsics, Rig, RigError};

fn is_json(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

/// Reads an OpenCV FileStorage rig (YAML or JSON by extension).
pub fn read(path: &Path) -> Result<Rig, RigError> {
    let text = read_text(path)?;
    let doc = if is_json(path) { parse_json(path, &text)? } else { parse_yaml(path, &text)? };
    from_value(path, &doc)
}

/// Parses FileStorage YAML into the same shape the JSON form has.
fn parse_yaml(path: &Path, text: &str) -> Result<Value, RigError> {
    let syntax = |line: usize, m: &str| RigError::Syntax {
        path: path.to_owned(),
        format: "OpenCV YAML",
        message: format!("line {line}: {m}"),
    };
    let mut top = Map::new();
    let mut current: Option<String> = None;
    let mut pending_data: Option<String> = None;
    let scalar = |s: &str| -> Value {
        let s = s.trim().trim_matches('"').trim_matches('\'');
        s.parse::<f64>().map(|v| json!(v)).unwrap_or_else(|_| json!(s))
    };
    let numbers = |line: usize, s: &str| -> Result<Value, RigError> {
        let inner = s.trim().trim_start_matches('[').trim_end_matches(']');
        let v: Result<Vec<Value>, _> = inner
            .split(',')
            .map(str::trim)
            .filter(|x| !x.is_empty())
            .map(|x| {
                x.trim_matches('"')
                    .parse::<f64>()
                    .map(|f| json!(f))
                    .or_else(|_| Ok::<_, ()>(json!(x.trim_matches('"'))))
            })
            .collect();
        v.map(Value::Array).map_err(|_| syntax(line, "bad list"))
    };
    for (i, raw) in text.lines().enumerate() {
        let ln = i + 1;
        let line = raw.trim_end();
        if let Some(acc) = pending_data.as_mut() {
            acc.push(' ');
            acc.push_str(line.trim());
            if line.contains(']') {
                let data = numbers(ln, &pending_data.take().unwrap_or_default())?;
                let key = current.clone().ok_or_else(|| syntax(ln, "data outside a matrix"))?;
                top.get_mut(&key).and_then(Value::as_object_mut).map(|m| m.insert("data".into(), data));
            }
            continue;
        }
        if line.trim().is_empty() || line.starts_with('%') || line.starts_with("---") || line.trim().starts_with('#') {
            continue;
        }
        let indented = line.starts_with(' ') || line.starts_with('\t');
        let body = line.trim();
        if indented {
            let key = current.clone().ok_or_else(|| syntax(ln, "indented line before any key"))?;
            if let Some(item) = body.strip_prefix("- ").or_else(|| (body == "-").then_some("")) {
                let entry = top.entry(key).or_insert_with(|| Value::Array(vec![]));
                if let Some(a) = entry.as_array_mut() {
                    // List items are names (EasyMocap numbers its cameras "1", "2"): keep the text.
                    a.push(json!(item.trim().trim_matches('"').trim_matches('\'')));
                } else {
                    return Err(syntax(ln, "list item inside a matrix"));
                }
                continue;
            }
            let (k, v) = body.split_once(':').ok_or_else(|| syntax(ln, "expected `key: value`"))?;
            let obj =
                top.get_mut(&key).and_then(Value::as_object_mut).ok_or_else(|| syntax(ln, "field outside a matrix"))?;
            let v = v.trim();
            if k.trim() == "data" {
                if v.contains(']') {
                    obj.insert("data".into(), numbers(ln, v)?);
                } else {
                    pending_data = Some(v.to_owned());
                }
            } else {
                obj.insert(k.trim().to_owned(), scalar(v));
            }
            continue;
        }
        let (k, v) = body.split_once(':').ok_or_else(|| syntax(ln, "expected `key: value`"))?;
        let (k, v) = (k.trim().to_owned(), v.trim());
        current = Some(k.clone());
        if v.starts_with("!!opencv-matrix") {
            top.insert(k, json!({"type_id": "opencv-matrix"}));
        } else if v.is_empty() {
            top.insert(k, Value::Array(vec![]));
        } else if v.starts_with('[') {
            top.insert(k, numbers(ln, v)?);
        } else {
            top.insert(k, scalar(v));
        }
    }
    if pending_data.is_some() {
        return Err(syntax(text.lines().count(), "a matrix's data list is not closed with ']'"));
    }
    Ok(Value::Object(top))
}

/// A matrix's `data` as rows x cols numbers, checked.
fn matrix(f: &Fields<'_>, key: &str, rows: usize, cols: usize) -> Result<Vec<f64>, RigError> {
    let m = f.get(key)?;
    let mf = Fields { path: f.path, camera: f.camera, value: m };
    let (r, c) = (mf.number("rows")? as usize, mf.number("cols")? as usize);
    let data = mf.numbers("data", 0..=64).map_err(|e| match e {
        RigError::Field { problem, .. } => f.err(&format!("{key}.data"), problem),
        e => e,
    })?;
    let ok = (r, c) == (rows, cols) || (rows == 1 || cols == 1) && r * c == rows * cols && (r == 1 || c == 1);
    if !ok || data.len() != r * c {
        return Err(f.err(key, format!("expected a {rows}x{cols} matrix, found {r}x{c} with {} numbers", data.len())));
    }
    Ok(data)
}

fn from_value(path: &Path, doc: &Value) -> Result<Rig, RigError> {
    let p = path.to_owned();
    let top = Fields { path: &p, camera: None, value: doc };
    let names: Vec<String> = match doc.get("names") {
        Some(Value::Array(a)) => a
            .iter()
            .map(|v| match v {
                Value::String(s) => Ok(s.clone()),
                Value::Number(n) => Ok(n.to_string()),
                _ => Err(top.err("names", "expected a list of camera names")),
            })
            .collect::<Result<_, _>>()?,
        Some(_) => return Err(top.err("names", "expected a list of camera names")),
        None => {
            let mut n: Vec<String> = doc
                .as_object()
                .map(|o| o.keys().filter_map(|k| k.strip_prefix("K_").map(str::to_owned)).collect())
                .unwrap_or_default();
            n.sort();
            n
        }
    };
    if names.is_empty() {
        return Err(top.err("names", "no cameras (expected `names` or `K_<camera>` matrices)"));
    }
    let mut rig = Rig::default();
    for name in &names {
        let f = Fields { path: &p, camera: Some(name), value: doc };
        let k = matrix(&f, &format!("K_{name}"), 3, 3)?;
        let d = match doc.get(format!("dist_{name}")) {
            Some(_) => {
                let m = doc[format!("dist_{name}")].get("data").and_then(Value::as_array).map(|a| a.len()).unwrap_or(0);
                let n = if (4..=5).contains(&m) { m } else { 5 };
                matrix(&f, &format!("dist_{name}"), 1, n)?
            }
            None => vec![0.0; 5],
        };
        let rotation = if doc.get(format!("Rot_{name}")).is_some() {
            let r = matrix(&f, &format!("Rot_{name}"), 3, 3)?;
            rotation_from_matrix(&f, &format!("Rot_{name}"), Matrix3::from_row_slice(&r))?
        } else if doc.get(format!("R_{name}")).is_some() {
            let r = matrix(&f, &format!("R_{name}"), 3, 1)?;
            Rotation3::from_scaled_axis(Vector3::new(r[0], r[1], r[2]))
        } else {
            Rotation3::identity()
        };
        let t = if doc.get(format!("T_{name}")).is_some() {
            let t = matrix(&f, &format!("T_{name}"), 3, 1)?;
            Vector3::new(t[0], t[1], t[2])
        } else {
            Vector3::zeros()
        };
        let w = f.number(&format!("W_{name}")).map_err(|_| {
            f.err(&format!("W_{name}"), "missing: the image width (and H_<camera>, the height) is needed")
        })?;
        let h = f
            .number(&format!("H_{name}"))
            .map_err(|_| f.err(&format!("H_{name}"), "missing: the image height is needed"))?;
        if !(w >= 1.0 && h >= 1.0 && w.fract() == 0.0 && h.fract() == 0.0) {
            return Err(f.err(&format!("W_{name}"), format!("expected whole pixels, found {w}x{h}")));
        }
        let mut cam = Camera::new(
            name.as_str(),
            (w as u32, h as u32),
            Intrinsics { fx: k[0], fy: k[4], cx: k[2], cy: k[5] },
            Distortion::from_slice(&d),
            Vector3::zeros(),
            t,
        );
        cam.set_rotation(rotation);
        check_camera(&cam).map_err(|(_, problem)| f.err(&format!("K_{name}"), problem))?;
        if rig.camera(name).is_some() {
            return Err(f.err("names", "two cameras have this name"));
        }
        rig.cameras.push(cam);
    }
    Ok(rig)
}

fn mat(rows: usize, cols: usize, data: &[f64]) -> Value {
    json!({"type_id": "opencv-matrix", "rows": rows, "cols": cols, "dt": "d", "data": data})
}

fn entries(rig: &Rig) -> Vec<(String, Value)> {
    let mut out = vec![("names".to_owned(), json!(rig.cameras.iter().map(|c| c.name.clone()).collect::<Vec<_>>()))];
    for c in &rig.cameras {
        let i = &c.intrinsics;
        let r = c.rodrigues();
        let m = c.rotation().matrix();
        let t = c.translation_m;
        let n = &c.name;
        out.push((format!("K_{n}"), mat(3, 3, &[i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0])));
        out.push((format!("dist_{n}"), mat(1, 5, &c.distortion.to_array())));
        out.push((format!("R_{n}"), mat(3, 1, &[r.x, r.y, r.z])));
        let rows: Vec<f64> = (0..3).flat_map(|a| (0..3).map(move |b| (a, b))).map(|(a, b)| m[(a, b)]).collect();
        out.push((format!("Rot_{n}"), mat(3, 3, &rows)));
        out.push((format!("T_{n}"), mat(3, 1, &[t.x, t.y, t.z])));
        out.push((format!("W_{n}"), json!(c.width_px)));
        out.push((format!("H_{n}"), json!(c.height_px)));
    }
    out
}

/// The FileStorage YAML text of a rig.
pub fn to_yaml(rig: &Rig) -> String {
    let mut s = String::from("%YAML:1.0\n---\n");
    for (k, v) in entries(rig) {
        match &v {
            Value::Array(a) => {
                let _ = writeln!(s, "{k}:");
                for x in a {
                    let _ = writeln!(s, "   - \"{}\"", x.as_str().unwrap_or_default());
                }
            }
            Value::Object(o) => {
                let data: Vec<String> = o["data"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .map(|x| format!("{:?}", x.as_f64().unwrap_or(0.0)))
                    .collect();
                let _ = writeln!(
                    s,
                    "{k}: !!opencv-matrix\n   rows: {}\n   cols: {}\n   dt: d\n   data: [ {} ]",
                    o["rows"],
                    o["cols"],
                    data.join(", ")
                );
            }
            other => {
                let _ = writeln!(s, "{k}: {other}");
            }
        }
    }
    s
}

/// The FileStorage JSON text of a rig.
pub fn to_json(rig: &Rig) -> String {
    let map: Map<String, Value> = entries(rig).into_iter().collect();
    serde_json::to_string_pretty(&Value::Object(map)).expect("plain JSON values") + "\n"
}

/// Writes a rig as FileStorage YAML or JSON (by extension), atomically.
pub fn write(path: &Path, rig: &Rig) -> Result<(), RigError> {
    let text = if is_json(path) { to_json(rig) } else { to_yaml(rig) };
    write_atomically(path, &text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> Rig {
        Rig {
            cameras: vec![
                Camera::new(
                    "cam01",
                    (1088, 1920),
                    Intrinsics { fx: 1674.0, fy: 1673.5, cx: 563.5, cy: 933.0 },
                    Distortion { k1: -0.044, k2: 0.045, p1: -1.5e-4, p2: 9.5e-4, k3: 0.398 },
                    Vector3::new(1.688, 1.048, -0.42),
                    Vector3::new(0.321, 0.956, 2.891),
                ),
                Camera::new(
                    "cam02",
                    (1920, 1080),
                    Intrinsics { fx: 1400.0, fy: 1401.0, cx: 960.0, cy: 540.0 },
                    Distortion::default(),
                    Vector3::new(0.1, 0.2, 0.3),
                    Vector3::new(1.0, 2.0, 3.0),
                ),
            ],
        }
    }

    fn same(a: &Rig, b: &Rig) {
        assert_eq!(a.cameras.len(), b.cameras.len());
        for (x, y) in a.cameras.iter().zip(&b.cameras) {
            assert_eq!((&x.name, x.width_px, x.height_px), (&y.name, y.width_px, y.height_px));
            assert_eq!(x.intrinsics, y.intrinsics);
            assert_eq!(x.distortion, y.distortion);
            assert!((x.rotation().matrix() - y.rotation().matrix()).norm() < 1e-12);
            assert_eq!(x.translation_m, y.translation_m);
        }
    }

    #[test]
    fn yaml_and_json_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        for f in ["rig.yml", "rig.json"] {
            let p = dir.path().join(f);
            write(&p, &rig()).unwrap();
            same(&read(&p).unwrap(), &rig());
        }
    }

    #[test]
    fn reads_multiline_data_and_reports_missing_fields() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("intri.yml");
        let text = "%YAML:1.0\n---\nnames:\n  - \"1\"\nK_1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1000., 0., 500.,\n       0., 1000., 400., 0., 0., 1. ]\nW_1: 1000\nH_1: 800\n";
        std::fs::write(&p, text).unwrap();
        let r = read(&p).unwrap();
        assert_eq!(r.cameras[0].intrinsics.cy, 400.0);
        std::fs::write(&p, text.replace("W_1: 1000\n", "")).unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("W_1") && e.contains("camera '1'"), "{e}");
    }
}
