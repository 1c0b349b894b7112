//! The appliance's own configuration (`/etc/hrc-guard/appliance.toml`): capture settings, the 2D
//! stage, supervisor deadlines, metrics. Cameras (names and stable device paths), the outputs'
//! wiring (`[outputs]`: GPIO chip and lines, CAN interface, id and period) and everything the
//! safety decision depends on stay in the safety config it points to, so each fact has one home.

use std::path::{Path, PathBuf};

use serde::Deserialize;

/// `appliance.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApplianceConfig {
    /// The safety config (zones, cameras, faults), relative to this file's folder.
    pub safety: PathBuf,
    /// Capture.
    pub capture: CaptureConfig,
    /// The 2D stage.
    pub pose2d: Pose2dConfig,
    /// Supervisor deadlines.
    #[serde(default)]
    pub supervisor: SupervisorConfig,
    /// Fusion and tracking settings.
    #[serde(default)]
    pub fusion: FusionSection,
    /// The activity classifier; none: every person's activity is unknown (the base separation
    /// applies).
    #[serde(default)]
    pub activity: Option<ActivitySection>,
    /// Incident records on every STOP; none if absent.
    #[serde(default)]
    pub incident: Option<IncidentSection>,
    /// Prometheus text metrics on this address (localhost only), e.g. "127.0.0.1:9187"; none if absent.
    pub metrics_addr: Option<String>,
}

/// `[capture]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaptureConfig {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Frames per second, set on every camera.
    pub fps: u32,
    /// "yuyv" or "mjpeg".
    pub format: String,
    /// Frames further apart than this do not make a set, ms.
    pub frame_set_tolerance_ms: f64,
    /// A camera repeating the same image this many frames in a row is flagged frozen.
    #[serde(default = "default_frozen_frames")]
    pub frozen_after_frames: u32,
}

fn default_frozen_frames() -> u32 {
    5
}

/// `[pose2d]`: which 2D stage runs.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose2dConfig {
    /// "blazepose" (the pose model on the live frames), "absent" (no 2D stage: the engine sees
    /// the model missing and holds STOP) or "recorded" (replays recorded per-camera 2D detections
    /// onto the live frame sets; commissioning and tests).
    pub stage: String,
    /// For "blazepose": libonnxruntime.so (default: the provisioning cache, or
    /// $HRC_GUARD_ONNXRUNTIME).
    #[serde(default)]
    pub onnxruntime: Option<PathBuf>,
    /// For "blazepose": the folder with the two ONNX models (default: the provisioning cache, or
    /// $HRC_GUARD_MODELS_DIR).
    #[serde(default)]
    pub models_dir: Option<PathBuf>,
    /// For "recorded": OpenPose JSON folders, one per camera, named like the cameras.
    pub detections: Option<PathBuf>,
    /// The rig calibration (Pose2Sim TOML), needed by fusion.
    pub calibration: Option<PathBuf>,
    /// For "blazepose": most persons per camera frame, each one landmark run (1..=8, default 4).
    /// More found are counted, and one near the robot is a STOP (too_many_persons).
    #[serde(default)]
    pub max_persons: Option<usize>,
    /// For "blazepose": most landmark runs on tracked persons per camera frame (default 2; 0 = no
    /// cap). Over it the persons take turns (the longest unseen first), except newcomers and
    /// those near the robot or not yet tracked, who run on every frame.
    #[serde(default)]
    pub max_landmark_runs: Option<usize>,
    /// For "blazepose": every this many frames the detector looks for newcomers in one more
    /// square of the frame (default 5; 0 = only when someone is lost or nobody is tracked).
    #[serde(default)]
    pub detect_every_frames: Option<u32>,
    /// For "blazepose": side of the detector's tiles, px (default 720; 0 = whole frame only).
    #[serde(default)]
    pub detector_tile_px: Option<u32>,
    /// For "blazepose": ONNX Runtime intra-op threads per camera (default 0 = auto: the cores
    /// divided among the cameras, at least 1).
    #[serde(default)]
    pub intra_threads: Option<usize>,
}

impl Pose2dConfig {
    /// The 2D stage's runtime settings: the defaults, with what this table sets.
    pub fn runtime(&self) -> crate::pose2d::runtime::Pose2dConfig {
        let d = crate::pose2d::runtime::Pose2dConfig::default();
        crate::pose2d::runtime::Pose2dConfig {
            onnxruntime: self.onnxruntime.clone(),
            models_dir: self.models_dir.clone(),
            max_persons: self.max_persons.unwrap_or(d.max_persons),
            max_landmark_runs: self.max_landmark_runs.unwrap_or(d.max_landmark_runs),
            detect_every_frames: self.detect_every_frames.unwrap_or(d.detect_every_frames),
            detector_tile_px: self.detector_tile_px.unwrap_or(d.detector_tile_px),
            intra_threads: self.intra_threads.unwrap_or(d.intra_threads),
            ..d
        }
    }
}

/// `[activity]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActivitySection {
    /// The activity model file (`hrc-guard train`'s output; relative to this file's folder).
    pub model: PathBuf,
}

/// `[fusion]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionSection {
    /// Particles per joint (the filter's cost is linear in it).
    pub particles_per_joint: usize,
    /// Persons tracked at once (1..=8): one particle filter each, made at start-up. One more
    /// near the robot is a STOP (too_many_persons).
    pub max_tracks: usize,
}

impl Default for FusionSection {
    fn default() -> Self {
        FusionSection {
            particles_per_joint: crate::fusion::FusionConfig::default().particles_per_joint,
            max_tracks: crate::tracking::TrackerConfig::default().max_tracks,
        }
    }
}

/// `[incident]`: the last seconds of input before every STOP, kept on disk.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IncidentSection {
    /// Folder of the incident records (relative to this file's folder; created if missing).
    pub dir: PathBuf,
    /// Seconds of frame sets kept before each STOP.
    pub seconds: f64,
    /// Keep the frames' pixels (RGB24) too; else sets, 2D detections and decisions only.
    #[serde(default = "default_true")]
    pub frames: bool,
    /// The two rings' frame memory may not exceed this, MiB (checked at start-up).
    #[serde(default = "default_ring_mib")]
    pub max_memory_mib: f64,
}

fn default_true() -> bool {
    true
}

fn default_ring_mib() -> f64 {
    256.0
}

impl IncidentSection {
    /// Frame memory of both rings for `cameras` cameras, MiB.
    pub fn memory_mib(&self, cameras: usize, width: u32, height: u32, fps: u32) -> f64 {
        if !self.frames {
            return 0.0;
        }
        let sets = (self.seconds * f64::from(fps)).ceil();
        2.0 * sets * cameras as f64 * f64::from(width) * f64::from(height) * 3.0 / (1u64 << 20) as f64
    }
}

/// `[supervisor]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisorConfig {
    /// The pipeline thread must complete a cycle within this, ms.
    pub pipeline_deadline_ms: f64,
    /// A camera thread must report within this (frame, or a capture error), ms.
    pub capture_deadline_ms: f64,
    /// The 2D stage's per-set budget, ms.
    pub pose2d_budget_ms: f64,
    /// Fusion's per-set budget, ms.
    pub fusion_budget_ms: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig {
            pipeline_deadline_ms: 150.0,
            capture_deadline_ms: 500.0,
            pose2d_budget_ms: 80.0,
            fusion_budget_ms: 20.0,
        }
    }
}

/// Loading or checking failed; names the file and key.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {what}")]
pub struct ApplianceConfigError {
    /// File.
    pub path: PathBuf,
    /// What is wrong.
    pub what: String,
}

impl ApplianceConfig {
    /// Reads and checks `path`; relative paths inside are resolved against its folder.
    pub fn load(path: &Path) -> Result<ApplianceConfig, ApplianceConfigError> {
        let err = |what: String| ApplianceConfigError { path: path.to_path_buf(), what };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let mut c: ApplianceConfig = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let resolve = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        resolve(&mut c.safety);
        c.pose2d.detections.as_mut().map(resolve);
        c.pose2d.calibration.as_mut().map(resolve);
        if let Some(i) = c.incident.as_mut() {
            resolve(&mut i.dir);
        }
        if let Some(a) = c.activity.as_mut() {
            resolve(&mut a.model);
        }
        c.check().map_err(err)?;
        Ok(c)
    }

    fn check(&self) -> Result<(), String> {
        let cap = &self.capture;
        if !(1..=240).contains(&cap.fps) {
            return Err(format!("capture.fps = {}: must be 1..=240", cap.fps));
        }
        if cap.width == 0 || cap.height == 0 || cap.width % 2 != 0 {
            return Err(format!("capture: {}x{} is not a valid (even-width) size", cap.width, cap.height));
        }
        if hal::v4l2::PixelFormat::from_name(&cap.format).is_none() {
            return Err(format!("capture.format = \"{}\": expected \"yuyv\" or \"mjpeg\"", cap.format));
        }
        if !(cap.frame_set_tolerance_ms.is_finite() && cap.frame_set_tolerance_ms > 0.0) {
            return Err("capture.frame_set_tolerance_ms must be > 0".into());
        }
        match self.pose2d.stage.as_str() {
            "absent" => {}
            "blazepose" => {
                if self.pose2d.calibration.is_none() {
                    return Err("pose2d.stage = \"blazepose\" needs pose2d.calibration (fusion needs the rig)".into());
                }
            }
            "recorded" => {
                if self.pose2d.detections.is_none() || self.pose2d.calibration.is_none() {
                    return Err("pose2d.stage = \"recorded\" needs pose2d.detections and pose2d.calibration".into());
                }
            }
            s => return Err(format!("pose2d.stage = \"{s}\": expected \"blazepose\", \"absent\" or \"recorded\"")),
        }
        if !(16..=4096).contains(&self.fusion.particles_per_joint) {
            return Err(format!("fusion.particles_per_joint = {}: must be 16..=4096", self.fusion.particles_per_joint));
        }
        if !(1..=crate::tracking::MAX_TRACKS).contains(&self.fusion.max_tracks) {
            return Err(format!(
                "fusion.max_tracks = {}: must be 1..={}",
                self.fusion.max_tracks,
                crate::tracking::MAX_TRACKS
            ));
        }
        self.pose2d.runtime().validate().map_err(|e| format!("pose2d.{e}"))?;
        let s = &self.supervisor;
        for (k, v) in [
            ("pipeline_deadline_ms", s.pipeline_deadline_ms),
            ("capture_deadline_ms", s.capture_deadline_ms),
            ("pose2d_budget_ms", s.pose2d_budget_ms),
            ("fusion_budget_ms", s.fusion_budget_ms),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("supervisor.{k} = {v}: must be > 0"));
            }
        }
        if let Some(i) = &self.incident {
            if !(i.seconds.is_finite() && (0.1..=60.0).contains(&i.seconds)) {
                return Err(format!("incident.seconds = {}: must be 0.1..=60", i.seconds));
            }
            if !(i.max_memory_mib.is_finite() && i.max_memory_mib > 0.0) {
                return Err(format!("incident.max_memory_mib = {}: must be > 0", i.max_memory_mib));
            }
        }
        if let Some(a) = &self.metrics_addr {
            let addr: std::net::SocketAddr = a.parse().map_err(|_| format!("metrics_addr = \"{a}\": not ip:port"))?;
            if !addr.ip().is_loopback() {
                return Err(format!("metrics_addr = \"{a}\": metrics are served on localhost only"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

    #[test]
    fn shipped_and_guest_configs_load_and_their_incident_rings_fit() {
        let shipped = ApplianceConfig::load(&Path::new(ROOT).join("systemd/appliance.toml")).unwrap();
        let i = shipped.incident.as_ref().expect("the box keeps incident records");
        assert_eq!(i.dir, Path::new("/var/lib/hrc-guard/incidents"), "the unit's StateDirectory");
        let c = &shipped.capture;
        assert!(i.memory_mib(4, c.width, c.height, c.fps) <= i.max_memory_mib);
        let guest = ApplianceConfig::load(&Path::new(ROOT).join("tests/vm/guest/appliance.toml")).unwrap();
        assert!(guest.incident.is_some());
    }

    #[test]
    fn a_bad_incident_value_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.toml");
        let text = "safety = \"s.toml\"\n[capture]\nwidth = 320\nheight = 180\nfps = 15\nformat = \"yuyv\"\n\
                    frame_set_tolerance_ms = 40.0\n[pose2d]\nstage = \"absent\"\n[incident]\ndir = \"inc\"\nseconds = 0.0\n";
        std::fs::write(&p, text).unwrap();
        let e = ApplianceConfig::load(&p).unwrap_err().to_string();
        assert!(e.contains("a.toml") && e.contains("incident.seconds = 0"), "{e}");
        std::fs::write(&p, text.replace("seconds = 0.0", "seconds = 2.0")).unwrap();
        let c = ApplianceConfig::load(&p).unwrap();
        assert_eq!(c.incident.unwrap().dir, dir.path().join("inc"), "relative to the config's folder");
    }

    #[test]
    fn persons_tracks_and_the_activity_model_are_configured_and_checked() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.toml");
        let base = "safety = \"s.toml\"\n[capture]\nwidth = 320\nheight = 180\nfps = 30\nformat = \"yuyv\"\n\
                    frame_set_tolerance_ms = 20.0\n";
        let load = |extra: &str| {
            std::fs::write(&p, format!("{base}{extra}")).unwrap();
            ApplianceConfig::load(&p)
        };
        let c = load("[pose2d]\nstage = \"absent\"\n").unwrap();
        assert_eq!(c.pose2d.runtime().max_persons, 4, "default");
        assert_eq!(c.fusion.max_tracks, 4, "default");
        assert!(c.activity.is_none());
        let c = load("[pose2d]\nstage = \"absent\"\nmax_persons = 2\n[fusion]\nmax_tracks = 3\n[activity]\nmodel = \"m.postcard\"\n")
            .unwrap();
        assert_eq!((c.pose2d.runtime().max_persons, c.fusion.max_tracks), (2, 3));
        assert_eq!(c.activity.unwrap().model, dir.path().join("m.postcard"), "relative to the config's folder");
        assert_eq!(c.fusion.particles_per_joint, crate::fusion::FusionConfig::default().particles_per_joint);
        let e = load("[pose2d]\nstage = \"absent\"\nmax_persons = 9\n").unwrap_err().to_string();
        assert!(e.contains("a.toml") && e.contains("pose2d.max_persons = 9"), "{e}");
        let e = load("[pose2d]\nstage = \"absent\"\n[fusion]\nmax_tracks = 0\n").unwrap_err().to_string();
        assert!(e.contains("fusion.max_tracks = 0"), "{e}");
        assert_eq!(c.pose2d.runtime().max_landmark_runs, 2, "default");
        let c = load("[pose2d]\nstage = \"absent\"\nmax_landmark_runs = 0\n").unwrap();
        assert_eq!(c.pose2d.runtime().max_landmark_runs, 0);
        let e = load("[pose2d]\nstage = \"absent\"\nmax_landmark_runs = 9\n").unwrap_err().to_string();
        assert!(e.contains("pose2d.max_landmark_runs = 9"), "{e}");
        let e = load("[pose2d]\nstage = \"absent\"\ndetector_tile_px = 64\n").unwrap_err().to_string();
        assert!(e.contains("pose2d.detector_tile_px = 64"), "{e}");
    }
}
