//! BVH motion capture (Biovision hierarchy): Bandai Namco Research Motion Dataset 2 (30 Hz, cm,
//! every joint with 6 channels) and CMU mocap (120 Hz, root with 6 channels, the rest with 3, scale
//! 0.056444 to metres) through one reader. Forward kinematics gives each joint's world position;
//! joints are matched to the 15 by name (both skeletons' names are listed); Y up is turned into the
//! world's Z up; the clip is grounded and resampled to [`BOX_FPS`].
//!
//! Labels: for Bandai files (`dataset-2_<content>_<style>_<nnn>.bvh`) the content (`walk`,
//! `raise-up-both-hands`) is the label and `<nnn>` the subject; for any other file the folder it
//! sits in is the label (`cmu/walk/02_01.bvh` -> `walk`) and the file name up to its first `_` the
//! subject (CMU's subject number).

use std::path::Path;

use nalgebra::{Rotation3, Vector3};

use super::motion::{BOX_FPS, MotionClip, ground, resample, y_up_to_world};
use super::{DataError, read_text};
use crate::skeleton::{NUM_JOINTS, Positions};

/// Scale of CMU mocap BVH files to metres.
pub const CMU_SCALE_M: f64 = 0.056444;
/// Scale of Bandai BVH files (centimetres) to metres.
pub const BANDAI_SCALE_M: f64 = 0.01;

/// Joint names (Bandai, CMU) for each of the 15 joints. The head joint stands in for the nose.
pub const NAMES: [&[&str]; NUM_JOINTS] = [
    &["Head"],
    &["UpperArm_L", "LeftArm"],
    &["UpperArm_R", "RightArm"],
    &["LowerArm_L", "LeftForeArm"],
    &["LowerArm_R", "RightForeArm"],
    &["Hand_L", "LeftHand"],
    &["Hand_R", "RightHand"],
    &["UpperLeg_L", "LeftUpLeg"],
    &["UpperLeg_R", "RightUpLeg"],
    &["LowerLeg_L", "LeftLeg"],
    &["LowerLeg_R", "RightLeg"],
    &["Foot_L", "LeftFoot"],
    &["Foot_R", "RightFoot"],
    &["Toes_L", "LeftToeBase"],
    &["Toes_R", "RightToeBase"],
];

#[derive(Debug, Clone)]
struct BvhJoint {
    name: String,
    parent: Option<usize>,
    offset: Vector3<f64>,
    /// Channel kinds in file order: 0..3 position x y z, 3..6 rotation about x y z.
    channels: Vec<u8>,
}

/// A parsed BVH file.
#[derive(Debug, Clone)]
pub struct Bvh {
    joints: Vec<BvhJoint>,
    /// Frame time, s.
    pub frame_time_s: f64,
    /// Channel values per frame.
    motion: Vec<Vec<f64>>,
}

impl Bvh {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.motion.len()
    }

    /// The 15 joints of frame `i`, scaled by `scale_m` and turned Z up.
    pub fn pose(&self, i: usize, scale_m: f64) -> Positions {
        let values = &self.motion[i];
        let mut world: Vec<(Rotation3<f64>, Vector3<f64>)> = Vec::with_capacity(self.joints.len());
        let mut k = 0;
        for j in &self.joints {
            let mut t = j.offset;
            let mut r = Rotation3::identity();
            let mut has_pos = false;
            let mut pos = Vector3::zeros();
            for &c in &j.channels {
                let v = values[k];
                k += 1;
                match c {
                    0..=2 => {
                        has_pos = true;
                        pos[c as usize] = v;
                    }
                    _ => {
                        let axis = Vector3::ith_axis((c - 3) as usize);
                        r *= Rotation3::from_axis_angle(&axis, v.to_radians());
                    }
                }
            }
            if has_pos {
                t = pos;
            }
            world.push(match j.parent {
                None => (r, t),
                Some(p) => {
                    let (pr, pt) = world[p];
                    (pr * r, pt + pr * t)
                }
            });
        }
        std::array::from_fn(|q| {
            NAMES[q].iter().find_map(|n| self.joints.iter().position(|j| j.name == *n)).map(|i| {
                let p = world[i].1 * scale_m;
                y_up_to_world([p.x, p.y, p.z])
            })
        })
    }
}

/// Parses a BVH file's text; `path` is only for messages.
pub fn parse(path: &Path, text: &str) -> Result<Bvh, DataError> {
    let mut tokens = text.split_whitespace().peekable();
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new();
    let err = |what: &str| DataError::content(path, "HIERARCHY", what.to_owned());
    let num = |t: Option<&str>, what: &str| -> Result<f64, DataError> {
        t.and_then(|s| s.parse::<f64>().ok()).filter(|v| v.is_finite()).ok_or_else(|| err(what))
    };
    if tokens.next() != Some("HIERARCHY") {
        return Err(err("the file does not start with HIERARCHY (not a BVH file)"));
    }
    let mut pending_end = false;
    loop {
        let Some(tok) = tokens.next() else { return Err(err("ends before MOTION")) };
        match tok {
            "ROOT" | "JOINT" => {
                let name = tokens.next().ok_or_else(|| err("joint without a name"))?.to_owned();
                let parent = stack.last().copied().flatten();
                if tok == "JOINT" && parent.is_none() {
                    return Err(err("JOINT outside ROOT"));
                }
                joints.push(BvhJoint { name, parent, offset: Vector3::zeros(), channels: Vec::new() });
            }
            "End" => {
                tokens.next();
                pending_end = true;
            }
            "{" => {
                if pending_end {
                    stack.push(None);
                    pending_end = false;
                } else {
                    stack.push(Some(joints.len().checked_sub(1).ok_or_else(|| err("`{` before any joint"))?));
                }
            }
            "}" => {
                stack.pop().ok_or_else(|| err("unbalanced `}`"))?;
            }
            "OFFSET" => {
                let o = [
                    num(tokens.next(), "bad OFFSET")?,
                    num(tokens.next(), "bad OFFSET")?,
                    num(tokens.next(), "bad OFFSET")?,
                ];
                if let Some(Some(j)) = stack.last() {
                    joints[*j].offset = Vector3::from(o);
                }
            }
            "CHANNELS" => {
                let n = num(tokens.next(), "bad CHANNELS count")? as usize;
                let j = stack.last().copied().flatten().ok_or_else(|| err("CHANNELS outside a joint"))?;
                for _ in 0..n {
                    let c = match tokens.next().map(|s| s.to_ascii_lowercase()) {
                        Some(s) if s == "xposition" => 0,
                        Some(s) if s == "yposition" => 1,
                        Some(s) if s == "zposition" => 2,
                        Some(s) if s == "xrotation" => 3,
                        Some(s) if s == "yrotation" => 4,
                        Some(s) if s == "zrotation" => 5,
                        _ => return Err(err("unknown channel name")),
                    };
                    joints[j].channels.push(c);
                }
            }
            "MOTION" => break,
            _ => return Err(err(&format!("unexpected `{tok}`"))),
        }
    }
    if joints.is_empty() || !stack.is_empty() {
        return Err(err("no joints, or unbalanced braces"));
    }
    let merr = |what: String| DataError::content(path, "MOTION", what);
    if tokens.next() != Some("Frames:") {
        return Err(merr("expected `Frames:`".into()));
    }
    let n = tokens.next().and_then(|s| s.parse::<usize>().ok()).ok_or_else(|| merr("bad frame count".into()))?;
    if (tokens.next(), tokens.next()) != (Some("Frame"), Some("Time:")) {
        return Err(merr("expected `Frame Time:`".into()));
    }
    let frame_time_s = tokens
        .next()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|v| *v > 0.0 && v.is_finite())
        .ok_or_else(|| merr("bad frame time".into()))?;
    let per_frame: usize = joints.iter().map(|j| j.channels.len()).sum();
    let mut motion = Vec::with_capacity(n);
    for f in 0..n {
        let mut row = Vec::with_capacity(per_frame);
        for c in 0..per_frame {
            let v = tokens
                .next()
                .ok_or_else(|| merr(format!("frame {f}: {c} of {per_frame} values, then the file ends")))?;
            row.push(
                v.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| merr(format!("frame {f}: `{v}` is not a number")))?,
            );
        }
        motion.push(row);
    }
    Ok(Bvh { joints, frame_time_s, motion })
}

/// Reads one BVH file as a labelled clip (label and subject as in the module doc). `scale_m` turns
/// file units into metres: [`BANDAI_SCALE_M`], [`CMU_SCALE_M`]; `None` picks Bandai's for
/// `dataset-2_*` files and CMU's for others.
pub fn read_clip(path: &Path, scale_m: Option<f64>) -> Result<MotionClip, DataError> {
    let bvh = parse(path, &read_text(path)?)?;
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_owned();
    let bandai = stem.starts_with("dataset-");
    let (label, subject) = if bandai {
        let parts: Vec<&str> = stem.split('_').collect();
        if parts.len() < 4 {
            return Err(DataError::content(path, "file name", "expected dataset-N_<content>_<style>_<nnn>.bvh"));
        }
        (parts[1].to_owned(), format!("bandai:{}", parts[parts.len() - 1]))
    } else {
        let folder = path.parent().and_then(|p| p.file_name()).and_then(|n| n.to_str()).unwrap_or_default();
        (folder.to_owned(), format!("bvh:{}", stem.split('_').next().unwrap_or(&stem)))
    };
    let scale = scale_m.unwrap_or(if bandai { BANDAI_SCALE_M } else { CMU_SCALE_M });
    let times: Vec<f64> = (0..bvh.frames()).map(|i| i as f64 * bvh.frame_time_s).collect();
    let poses: Vec<Positions> = (0..bvh.frames()).map(|i| bvh.pose(i, scale)).collect();
    let mut frames = resample(&times, &poses, BOX_FPS, 0.1);
    ground(&mut frames);
    Ok(MotionClip { source: format!("bvh:{stem}"), subject, label, fps: BOX_FPS, frames })
}

/// Reads every `.bvh` below `dir` (one level of sub-folders, for CMU's `<label>/<file>.bvh`).
pub fn read_dir(dir: &Path, scale_m: Option<f64>) -> Result<Vec<MotionClip>, DataError> {
    let mut paths = Vec::new();
    let io = |p: &Path| {
        let p = p.to_owned();
        move |source| DataError::Io { path: p, source }
    };
    let mut dirs = vec![dir.to_owned(), dir.join("data")];
    for e in std::fs::read_dir(dir).map_err(io(dir))?.flatten() {
        if e.path().is_dir() && e.path() != dir.join("data") {
            dirs.push(e.path());
        }
    }
    for d in dirs {
        let Ok(rd) = std::fs::read_dir(&d) else { continue };
        for e in rd.flatten() {
            if e.path().extension().is_some_and(|x| x.eq_ignore_ascii_case("bvh")) {
                paths.push(e.path());
            }
        }
    }
    paths.sort();
    paths.iter().map(|p| read_clip(p, scale_m)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const CMU_LIKE: &str = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n JOINT LeftUpLeg\n {\n  OFFSET 1 0 0\n  CHANNELS 3 Zrotation Yrotation Xrotation\n  JOINT LeftLeg\n  {\n   OFFSET 0 -10 0\n   CHANNELS 3 Zrotation Yrotation Xrotation\n   End Site\n   {\n    OFFSET 0 -1 0\n   }\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.0083333\n0 20 0 0 0 0 0 0 0 0 0 0\n0 20 0 0 0 0 0 0 90 0 0 0\n";

    #[test]
    fn forward_kinematics_cmu_layout() {
        let b = parse(Path::new("x.bvh"), CMU_LIKE).unwrap();
        assert_eq!(b.frames(), 2);
        assert!((b.frame_time_s - 1.0 / 120.0).abs() < 1e-6);
        let p = b.pose(0, CMU_SCALE_M);
        // LeftUpLeg -> left hip; Y up 20 -> world Z 20 * scale.
        let hip = p[7].unwrap();
        assert!((hip[2] - 20.0 * CMU_SCALE_M).abs() < 1e-12 && (hip[0] - CMU_SCALE_M).abs() < 1e-12);
        let knee = p[9].unwrap();
        assert!((knee[2] - 10.0 * CMU_SCALE_M).abs() < 1e-12);
        // Frame 1: the hip is rotated 90 degrees about X: the knee swings from below to in front (-Z in BVH -> +Y world? no: +Z bvh -> -Y world).
        let knee = b.pose(1, 1.0)[9].unwrap();
        assert!((knee[2] - 20.0).abs() < 1e-9, "{knee:?}");
        assert!((knee[1].abs() - 10.0).abs() < 1e-9, "{knee:?}");
        assert!(p[0].is_none(), "no head in this file: the nose stays missing");
    }

    #[test]
    fn bad_files_name_the_problem() {
        let e = parse(Path::new("x.bvh"), "hello").unwrap_err().to_string();
        assert!(e.contains("not a BVH"), "{e}");
        let cut = &CMU_LIKE[..CMU_LIKE.len() - 10];
        let e = parse(Path::new("x.bvh"), cut).unwrap_err().to_string();
        assert!(e.contains("frame 1"), "{e}");
        let e = parse(Path::new("x.bvh"), &CMU_LIKE.replace("Xrotation\n JOINT", "Wrotation\n JOINT")).unwrap_err();
        assert!(e.to_string().contains("channel"), "{e}");
    }
}
