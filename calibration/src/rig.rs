//! A rig: named cameras in one world frame (right-handed, Z up, metres), and how a rig is named on
//! the command line (`pose2sim:<file>`, `panoptic:<file>`, or a native rig file).

use std::path::{Path, PathBuf};

use crate::{Camera, RigError, formats};

/// Named cameras in one world frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Rig {
    /// The cameras, in file order.
    pub cameras: Vec<Camera>,
}

impl Rig {
    /// The camera with this name.
    pub fn camera(&self, name: &str) -> Option<&Camera> {
        self.cameras.iter().find(|c| c.name == name)
    }

    /// Index of the camera with this name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.cameras.iter().position(|c| c.name == name)
    }

    /// Index of the camera whose name matches `name` ignoring case, `_` and `-` (so the detections
    /// folder `cam01_json` finds the calibration's `cam_01`).
    pub fn index_of_loose(&self, name: &str) -> Option<usize> {
        let norm = |s: &str| s.chars().filter(|c| c.is_ascii_alphanumeric()).collect::<String>().to_ascii_lowercase();
        let want = norm(name);
        self.index_of(name).or_else(|| self.cameras.iter().position(|c| norm(&c.name) == want))
    }

    /// Puts a camera into the rig: replaces the one of the same name (keeping its place), or adds it.
    pub fn upsert(&mut self, camera: Camera) {
        match self.index_of(&camera.name) {
            Some(i) => self.cameras[i] = camera,
            None => self.cameras.push(camera),
        }
    }

    /// A rig of only the named cameras, in the order given; an unknown name is an error naming it.
    pub fn select(&self, names: &[&str]) -> Result<Rig, String> {
        let mut cameras = Vec::with_capacity(names.len());
        for n in names {
            match self.index_of_loose(n) {
                Some(i) => cameras.push(self.cameras[i].clone()),
                None => {
                    let known: Vec<_> = self.cameras.iter().map(|c| c.name.as_str()).collect();
                    return Err(format!("camera '{n}' is not in the rig (it has: {})", known.join(", ")));
                }
            }
        }
        Ok(Rig { cameras })
    }
}

/// Where a rig comes from, as written on the command line: `pose2sim:<Calib.toml>`,
/// `panoptic:<calibration.json>`, `native:<rig.toml>` or a bare path to a native rig file.
#[derive(Debug, Clone, PartialEq)]
pub enum RigSource {
    /// hrc-guard's own versioned TOML rig file.
    Native(PathBuf),
    /// A Pose2Sim `Calib*.toml`.
    Pose2Sim(PathBuf),
    /// A CMU Panoptic calibration JSON (HD cameras).
    Panoptic(PathBuf),
}

impl RigSource {
    /// Parses `kind:path`; a bare path is a native rig file.
    pub fn parse(spec: &str) -> Result<Self, String> {
        match spec.split_once(':') {
            Some(("pose2sim", p)) => Ok(RigSource::Pose2Sim(p.into())),
            Some(("panoptic", p)) => Ok(RigSource::Panoptic(p.into())),
            Some(("native", p)) => Ok(RigSource::Native(p.into())),
            Some((k, _)) if !k.contains('/') && k.len() > 1 => {
                Err(format!("unknown rig kind '{k}' in '{spec}': use pose2sim:, panoptic:, native: or a path"))
            }
            _ => Ok(RigSource::Native(spec.into())),
        }
    }

    /// Reads the rig.
    pub fn load(&self) -> Result<Rig, RigError> {
        match self {
            RigSource::Native(p) => formats::native::read(p),
            RigSource::Pose2Sim(p) => formats::pose2sim::read(p),
            RigSource::Panoptic(p) => formats::panoptic::read(p),
        }
    }

    /// The file behind the source.
    pub fn path(&self) -> &Path {
        match self {
            RigSource::Native(p) | RigSource::Pose2Sim(p) | RigSource::Panoptic(p) => p,
        }
    }
}

impl std::str::FromStr for RigSource {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        RigSource::parse(s)
    }
}
