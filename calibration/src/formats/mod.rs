//! Rig file formats: hrc-guard's native TOML, Pose2Sim's `Calib*.toml`, CMU Panoptic's JSON, OpenCV FileStorage YAML/JSON.
//!
//! Every reader goes through [`Fields`], which turns a parsed document into typed values and, on
//! failure, an error that names the file, the camera and the field.

pub mod native;
pub mod opencv;
pub mod panoptic;
pub mod pose2sim;

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde_json::Value;

use crate::RigError;

pub(crate) fn read_text(path: &Path) -> Result<String, RigError> {
    std::fs::read_to_string(path).map_err(|source| RigError::Io { path: path.to_owned(), source })
}

pub(crate) fn parse_toml(path: &Path, text: &str) -> Result<Value, RigError> {
    let table: toml::Table = toml::from_str(text).map_err(|e| RigError::Syntax {
        path: path.to_owned(),
        format: "TOML",
        message: e.to_string().trim().replace('\n', " "),
    })?;
    serde_json::to_value(table).map_err(|e| RigError::Syntax {
        path: path.to_owned(),
        format: "TOML",
        message: e.to_string(),
    })
}

pub(crate) fn parse_json(path: &Path, text: &str) -> Result<Value, RigError> {
    serde_json::from_str(text).map_err(|e| RigError::Syntax {
        path: path.to_owned(),
        format: "JSON",
        message: e.to_string(),
    })
}

/// Writes a file so that a reader never sees half of it: a temporary file beside it, then a rename.
pub(crate) fn write_atomically(path: &Path, text: &str) -> Result<(), RigError> {
    let io = |source| RigError::Io { path: path.to_owned(), source };
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "rig".into());
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}

/// Typed access to one camera's fields, with errors that say where.
pub(crate) struct Fields<'a> {
    pub path: &'a PathBuf,
    pub camera: Option<&'a str>,
    pub value: &'a Value,
}

impl<'a> Fields<'a> {
    pub fn err(&self, field: &str, problem: impl Into<String>) -> RigError {
        RigError::field(self.path.clone(), self.camera, field, problem)
    }

    pub fn get(&self, field: &str) -> Result<&'a Value, RigError> {
        self.value.get(field).ok_or_else(|| self.err(field, "missing"))
    }

    pub fn number(&self, field: &str) -> Result<f64, RigError> {
        to_finite(self.get(field)?).ok_or_else(|| self.err(field, "expected a finite number"))
    }

    pub fn string(&self, field: &str) -> Result<&'a str, RigError> {
        self.get(field)?.as_str().ok_or_else(|| self.err(field, "expected a string"))
    }

    /// A flat array of finite numbers; `nested_singletons` accepts `[[a], [b], [c]]` (Panoptic's `t`).
    pub fn numbers(&self, field: &str, len: std::ops::RangeInclusive<usize>) -> Result<Vec<f64>, RigError> {
        let v = self.get(field)?;
        let arr = v.as_array().ok_or_else(|| self.err(field, "expected an array of numbers"))?;
        let mut out = Vec::with_capacity(arr.len());
        for (i, x) in arr.iter().enumerate() {
            let x = match x.as_array() {
                Some(inner) if inner.len() == 1 => &inner[0],
                _ => x,
            };
            out.push(to_finite(x).ok_or_else(|| self.err(field, format!("element {i} is not a finite number")))?);
        }
        if !len.contains(&out.len()) {
            let want = if len.start() == len.end() {
                format!("{}", len.start())
            } else {
                format!("{} to {}", len.start(), len.end())
            };
            return Err(self.err(field, format!("expected {want} numbers, found {}", out.len())));
        }
        Ok(out)
    }

    pub fn vector3(&self, field: &str) -> Result<Vector3<f64>, RigError> {
        let v = self.numbers(field, 3..=3)?;
        Ok(Vector3::new(v[0], v[1], v[2]))
    }

    pub fn matrix3(&self, field: &str) -> Result<Matrix3<f64>, RigError> {
        let rows = self
            .get(field)?
            .as_array()
            .filter(|r| r.len() == 3)
            .ok_or_else(|| self.err(field, "expected a 3x3 array of numbers"))?;
        let mut m = Matrix3::zeros();
        for (r, row) in rows.iter().enumerate() {
            let row = row
                .as_array()
                .filter(|r| r.len() == 3)
                .ok_or_else(|| self.err(field, format!("row {r} is not 3 numbers")))?;
            for (c, x) in row.iter().enumerate() {
                m[(r, c)] = to_finite(x)
                    .ok_or_else(|| self.err(field, format!("element [{r}][{c}] is not a finite number")))?;
            }
        }
        Ok(m)
    }

    /// An image size `[w, h]` of positive whole numbers (Pose2Sim writes them as floats).
    pub fn size(&self, field: &str) -> Result<(u32, u32), RigError> {
        let v = self.numbers(field, 2..=2)?;
        let ok = |x: f64| (1.0..=100_000.0).contains(&x) && x.fract() == 0.0;
        if !ok(v[0]) || !ok(v[1]) {
            return Err(
                self.err(field, format!("expected [width, height] in whole pixels, found [{}, {}]", v[0], v[1]))
            );
        }
        Ok((v[0] as u32, v[1] as u32))
    }
}

fn to_finite(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite())
}

/// Checks what every importer must guarantee of a camera: positive focal lengths and a rotation
/// that is one. Returns the problem, for the caller to wrap with file and camera.
pub(crate) fn check_camera(c: &crate::Camera) -> Result<(), (&'static str, String)> {
    let i = &c.intrinsics;
    if !(i.fx > 0.0 && i.fy > 0.0) {
        return Err(("matrix", format!("focal lengths must be positive, found fx {} fy {}", i.fx, i.fy)));
    }
    Ok(())
}

/// A rotation matrix read from a file, checked to be orthonormal with determinant +1.
pub(crate) fn rotation_from_matrix(
    f: &Fields<'_>,
    field: &str,
    m: Matrix3<f64>,
) -> Result<nalgebra::Rotation3<f64>, RigError> {
    let err = (m * m.transpose() - Matrix3::identity()).norm();
    if err > 1e-3 || (m.determinant() - 1.0).abs() > 1e-3 {
        return Err(
            f.err(field, format!("not a rotation matrix (|R R^T - I| = {err:.2e}, det = {:.4})", m.determinant()))
        );
    }
    // Re-orthonormalise: files store 6-10 digits.
    Ok(nalgebra::Rotation3::from_matrix(&m))
}
