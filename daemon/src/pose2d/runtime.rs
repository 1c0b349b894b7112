//! Where ONNX Runtime and the BlazePose models come from, and loading them. The `ort` crate is
//! built with `load-dynamic`: `libonnxruntime.so` is opened at run time from a path given by, in
//! order, the environment (`HRC_GUARD_ONNXRUNTIME`, `HRC_GUARD_MODELS_DIR`), the config file's
//! `[pose2d]` table, or the cache `scripts/provision-models` fills
//! (`$HRC_GUARD_CACHE_DIR`, else `$XDG_CACHE_HOME/hrc-guard`, else `~/.cache/hrc-guard`).
//! Every miss names the path, where it came from and what to run.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use serde::Deserialize;

/// Most intra-op threads an auto `intra_threads` gives one session (the landmark model gains little
/// beyond).
pub const MAX_AUTO_INTRA_THREADS: usize = 4;

/// Environment variable naming libonnxruntime.so.
pub const ENV_ONNXRUNTIME: &str = "HRC_GUARD_ONNXRUNTIME";
/// Environment variable naming the folder with the two .onnx models.
pub const ENV_MODELS_DIR: &str = "HRC_GUARD_MODELS_DIR";
/// Environment variable naming the provisioning cache.
pub const ENV_CACHE_DIR: &str = "HRC_GUARD_CACHE_DIR";
/// The detector's file name in the models folder.
pub const DETECTOR_FILE: &str = "pose_detection.onnx";
/// The landmark model's file name in the models folder.
pub const LANDMARK_FILE: &str = "pose_landmark_full.onnx";

const HOW_TO_PROVISION: &str = "run scripts/provision-models (see the README's pose2d section)";

/// Why the 2D pose stage cannot start or run.
#[derive(Debug, thiserror::Error)]
pub enum Pose2dError {
    /// libonnxruntime.so is not where it was looked for.
    #[error(
        "libonnxruntime not found at {path} (from {origin}); {HOW_TO_PROVISION}, or point {ENV_ONNXRUNTIME} or the config's [pose2d] onnxruntime at it"
    )]
    OnnxRuntimeMissing {
        /// The path tried.
        path: PathBuf,
        /// Which setting gave it.
        origin: String,
    },
    /// The library exists but does not load (wrong architecture, too old, not ONNX Runtime).
    #[error("{path}: cannot load ONNX Runtime: {detail}")]
    OnnxRuntimeLoad {
        /// The library.
        path: PathBuf,
        /// The loader's message.
        detail: String,
    },
    /// A model file is missing.
    #[error(
        "model file {path} not found (from {origin}); {HOW_TO_PROVISION}, or point {ENV_MODELS_DIR} or the config's [pose2d] models_dir at the folder with {DETECTOR_FILE} and {LANDMARK_FILE}"
    )]
    ModelMissing {
        /// The file.
        path: PathBuf,
        /// Which setting gave the folder.
        origin: String,
    },
    /// A model does not load or is not the expected model.
    #[error("{path}: not a usable BlazePose model: {detail}")]
    ModelLoad {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        detail: String,
    },
    /// Inference failed on a frame.
    #[error("{model}: inference failed: {detail}")]
    Inference {
        /// Which model.
        model: &'static str,
        /// ONNX Runtime's message.
        detail: String,
    },
    /// The config file's [pose2d] table is unreadable.
    #[error("{path}: [pose2d]: {detail}")]
    Config {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
}

/// The `[pose2d]` table of the config file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Pose2dConfig {
    /// Path of libonnxruntime.so; `None`: the provisioning cache.
    pub onnxruntime: Option<PathBuf>,
    /// Folder with pose_detection.onnx and pose_landmark_full.onnx; `None`: the provisioning cache.
    pub models_dir: Option<PathBuf>,
    /// ONNX Runtime intra-op threads per session (each camera has its own sessions); 0 = auto:
    /// the machine's cores shared among the cameras running (one camera on the 2-core box: 2;
    /// four: 1 each), at most [`MAX_AUTO_INTRA_THREADS`].
    pub intra_threads: usize,
    /// Minimum detector score.
    pub min_detection_score: f32,
    /// Minimum landmark presence to keep tracking (below it the detector runs again).
    pub min_tracking_score: f32,
    /// Heatmap refinement window, cells (odd).
    pub refine_kernel: usize,
    /// Multi-person mode: most persons reported per camera frame (1..=8); more found are dropped
    /// and counted, which the tracker treats as a STOP-level doubt.
    pub max_persons: usize,
    /// Multi-person mode: most landmark runs on tracked persons per camera frame (0 = no cap:
    /// every tracked person on every frame). Over the cap the persons take turns, the one whose
    /// last run is oldest first (see [`super::multi`]); persons the pipeline marks urgent (within
    /// reach of a WARN or STOP, or not yet accounted for by the tracker) and a newcomer on its
    /// first [`super::multi::NEW_SLOT_FRAMES`] frames (so that the tracker can confirm it) run on
    /// every frame and count against the cap, the others share what it leaves, at least one run a
    /// frame: a frame costs at most `max(cap, urgent + 1)` runs and a non-urgent person waits at
    /// most `n - cap + 1` frames ([`super::multi::max_wait_frames`]: on the detector's periodic
    /// turn a cap of 2 or more leaves one run fewer, the detector costing about one). Default 2:
    /// the landmark model is most of the stage's cost (one run per person and frame, 12-14 ms of
    /// CPU; the detector 13.4 ms); on the 2-core x86_64 measured
    /// here (idle), 4 cameras with 2 persons each take 70.8 ms per frame set, 3 each 97.5 ms, over
    /// the shipped 80 ms `supervisor.pose2d_budget_ms` (an overrun is a STOP), and 3 each at cap 2
    /// 67.9 ms (each person is still seen by most cameras on each set: the cameras stagger whom
    /// they defer). With more urgent persons in one camera than the cap, the cost is not bounded.
    pub max_landmark_runs: usize,
    /// Multi-person mode: every this many frames the detector looks at one more square (the whole
    /// frame every other time, a tile in between) for newcomers; it also runs whenever a tracked
    /// person is lost or nobody is tracked; 0 = only then.
    pub detect_every_frames: u32,
    /// Multi-person mode: besides the whole frame, run the detector on a grid of squares of this
    /// side, px, over the frame, one tile at a time (a distant person is larger there); 0 = the
    /// whole frame only, else at least 128.
    pub detector_tile_px: u32,
}

impl Default for Pose2dConfig {
    fn default() -> Self {
        Pose2dConfig {
            onnxruntime: None,
            models_dir: None,
            intra_threads: 0,
            min_detection_score: 0.5,
            min_tracking_score: 0.5,
            refine_kernel: 9,
            max_persons: 4,
            max_landmark_runs: 2,
            detect_every_frames: 5,
            detector_tile_px: 720,
        }
    }
}

#[derive(Deserialize)]
struct ConfigFile {
    #[serde(default)]
    pose2d: Option<toml::Value>,
}

impl Pose2dConfig {
    /// The `[pose2d]` table of a config file (other tables are other stages' business); the
    /// defaults where the table or a field is absent.
    pub fn from_file(path: &Path) -> Result<Pose2dConfig, Pose2dError> {
        let err = |detail: String| Pose2dError::Config { path: path.to_owned(), detail };
        let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read the file: {e}")))?;
        let file: ConfigFile = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        let cfg: Pose2dConfig = match file.pose2d {
            Some(v) => v.try_into().map_err(|e: toml::de::Error| err(e.to_string()))?,
            None => Pose2dConfig::default(),
        };
        cfg.validate().map_err(err)?;
        Ok(cfg)
    }

    /// Checks the numeric fields.
    pub fn validate(&self) -> Result<(), String> {
        if self.intra_threads > 64 {
            return Err(format!("intra_threads = {} (0 = auto, or 1..=64)", self.intra_threads));
        }
        for (name, v) in
            [("min_detection_score", self.min_detection_score), ("min_tracking_score", self.min_tracking_score)]
        {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{name} = {v} (0..=1)"));
            }
        }
        if self.refine_kernel % 2 == 0 || self.refine_kernel > 63 {
            return Err(format!("refine_kernel = {} (odd, at most 63)", self.refine_kernel));
        }
        super::multi::validate(self.max_persons, self.detector_tile_px, self.max_landmark_runs)?;
        Ok(())
    }

    /// This config for `cameras` cameras running at once: an auto `intra_threads` (0) becomes the
    /// cores divided among them, at least 1, at most [`MAX_AUTO_INTRA_THREADS`].
    pub fn for_cameras(&self, cameras: usize) -> Pose2dConfig {
        let mut cfg = self.clone();
        if cfg.intra_threads == 0 {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            cfg.intra_threads = (cores / cameras.max(1)).clamp(1, MAX_AUTO_INTRA_THREADS);
        }
        cfg
    }

    /// libonnxruntime.so's path and where it came from.
    pub fn onnxruntime_path(&self) -> (PathBuf, String) {
        if let Some(p) = std::env::var_os(ENV_ONNXRUNTIME).filter(|p| !p.is_empty()) {
            return (PathBuf::from(p), format!("${ENV_ONNXRUNTIME}"));
        }
        if let Some(p) = &self.onnxruntime {
            return (p.clone(), "the config's [pose2d] onnxruntime".into());
        }
        let (cache, origin) = cache_dir();
        (cache.join("onnxruntime").join(std::env::consts::ARCH).join("libonnxruntime.so"), origin)
    }

    /// The models folder and where it came from.
    pub fn models_dir(&self) -> (PathBuf, String) {
        if let Some(p) = std::env::var_os(ENV_MODELS_DIR).filter(|p| !p.is_empty()) {
            return (PathBuf::from(p), format!("${ENV_MODELS_DIR}"));
        }
        if let Some(p) = &self.models_dir {
            return (p.clone(), "the config's [pose2d] models_dir".into());
        }
        let (cache, origin) = cache_dir();
        (cache.join("models"), origin)
    }
}

/// The provisioning cache and how it was chosen.
pub fn cache_dir() -> (PathBuf, String) {
    if let Some(p) = std::env::var_os(ENV_CACHE_DIR).filter(|p| !p.is_empty()) {
        return (PathBuf::from(p), format!("the provisioning cache ${ENV_CACHE_DIR}"));
    }
    if let Some(p) = std::env::var_os("XDG_CACHE_HOME").filter(|p| !p.is_empty()) {
        return (PathBuf::from(p).join("hrc-guard"), "the provisioning cache $XDG_CACHE_HOME/hrc-guard".into());
    }
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/"));
    (home.join(".cache/hrc-guard"), "the provisioning cache ~/.cache/hrc-guard".into())
}

/// The one ONNX Runtime environment of the process (ONNX Runtime allows one), with the library it
/// was loaded from.
static ENVIRONMENT: Mutex<Option<(PathBuf, Environment)>> = Mutex::new(None);

/// Loads libonnxruntime (once per process) and returns the environment sessions are built in.
pub fn environment(cfg: &Pose2dConfig) -> Result<Environment, Pose2dError> {
    let (path, origin) = cfg.onnxruntime_path();
    let mut guard = ENVIRONMENT.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((loaded, env)) = guard.as_ref() {
        if loaded != &path {
            tracing::warn!(
                "ONNX Runtime is already loaded from {}; {} is ignored (one library per process)",
                loaded.display(),
                path.display()
            );
        }
        return Ok(env.clone());
    }
    if !path.is_file() {
        return Err(Pose2dError::OnnxRuntimeMissing { path, origin });
    }
    let load_err = |detail: String| Pose2dError::OnnxRuntimeLoad { path: path.clone(), detail };
    let builder = ort::init_from(&path).map_err(|e| load_err(e.to_string()))?;
    let env = builder.with_name("hrc-guard").build().map_err(|e| load_err(e.to_string()))?;
    tracing::debug!("ONNX Runtime loaded from {} ({origin})", path.display());
    *guard = Some((path, env.clone()));
    Ok(env)
}

/// Opens one model as a session with `intra_threads` threads (auto: as for one camera); `file` inside
/// the configured folder.
pub fn open_session(env: &Environment, cfg: &Pose2dConfig, file: &str) -> Result<(Session, PathBuf), Pose2dError> {
    let (dir, origin) = cfg.models_dir();
    let path = dir.join(file);
    if !path.is_file() {
        return Err(Pose2dError::ModelMissing { path, origin });
    }
    let fail = |e: ort::Error| Pose2dError::ModelLoad { path: path.clone(), detail: e.to_string() };
    // A caller that did not say how many cameras share the cores runs one camera.
    let threads = cfg.for_cameras(1).intra_threads;
    let session = Session::builder(env)
        .map_err(fail)?
        .with_optimization_level(GraphOptimizationLevel::Level3)
        .map_err(|e| fail(e.into()))?
        .with_intra_threads(threads)
        .map_err(|e| fail(e.into()))?
        .with_inter_threads(1)
        .map_err(|e| fail(e.into()))?
        // ONNX Runtime's pool threads spin-wait for work by default: between two runs they hold a
        // core that ffmpeg's decoding and the other cameras need on a small box.
        .with_intra_op_spinning(false)
        .map_err(|e| fail(e.into()))?
        .with_inter_op_spinning(false)
        .map_err(|e| fail(e.into()))?
        .commit_from_file(&path)
        .map_err(fail)?;
    Ok((session, path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_table_is_read_checked_and_defaults_elsewhere() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.toml");
        std::fs::write(&f, "[safety]\nx = 1\n[pose2d]\nmodels_dir = \"/m\"\nintra_threads = 2\n").unwrap();
        let c = Pose2dConfig::from_file(&f).unwrap();
        assert_eq!((c.models_dir.as_deref(), c.intra_threads), (Some(Path::new("/m")), 2));
        assert_eq!(c.refine_kernel, 9);
        std::fs::write(&f, "[pose2d]\nrefine_kernel = 8\n").unwrap();
        let e = Pose2dConfig::from_file(&f).unwrap_err().to_string();
        assert!(e.contains("refine_kernel = 8") && e.contains("c.toml"), "{e}");
        std::fs::write(&f, "[pose2d]\nmodel_dir = \"/typo\"\n").unwrap();
        let e = Pose2dConfig::from_file(&f).unwrap_err().to_string();
        assert!(e.contains("model_dir"), "{e}");
        std::fs::write(&f, "[other]\n").unwrap();
        assert_eq!(Pose2dConfig::from_file(&f).unwrap(), Pose2dConfig::default());
        std::fs::write(&f, "[pose2d]\nintra_threads = 65\n").unwrap();
        let e = Pose2dConfig::from_file(&f).unwrap_err().to_string();
        assert!(e.contains("intra_threads = 65"), "{e}");
    }

    #[test]
    fn auto_threads_share_the_cores_among_the_cameras() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let auto = Pose2dConfig::default();
        assert_eq!(auto.intra_threads, 0);
        assert_eq!(auto.for_cameras(1).intra_threads, cores.clamp(1, MAX_AUTO_INTRA_THREADS));
        assert_eq!(auto.for_cameras(4).intra_threads, (cores / 4).clamp(1, MAX_AUTO_INTRA_THREADS));
        assert_eq!(auto.for_cameras(64).intra_threads, 1);
        let fixed = Pose2dConfig { intra_threads: 3, ..Pose2dConfig::default() };
        assert_eq!(fixed.for_cameras(4).intra_threads, 3, "a configured count stays");
    }

    #[test]
    fn a_missing_model_names_the_file_and_the_setting() {
        // The model check comes before any use of ONNX Runtime, so it needs no library.
        let cfg = Pose2dConfig { models_dir: Some("/nonexistent/models".into()), ..Pose2dConfig::default() };
        if std::env::var_os(ENV_MODELS_DIR).is_some() {
            return; // the environment overrides the config; the CLI tests cover that path
        }
        let (dir, origin) = cfg.models_dir();
        assert_eq!(dir, Path::new("/nonexistent/models"));
        assert!(origin.contains("[pose2d] models_dir"));
    }
}
