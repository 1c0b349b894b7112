//! Training and evaluation data: labelled clips from the shared recordings (and the synthetic
//! classes built from them), placed in the virtual lab ([`crate::sim::lab`]) at a random position
//! and heading, seen by 1-4 of its cameras through the rig simulator (pixel noise, dropout,
//! outliers, self-occlusion by the torso), fused by the real particle filter (2-4 cameras) or kept
//! as one camera's 2D detections (1 camera), and turned into per-frame features. Windows of 100
//! frames with a hop of 20 (80 % overlap) are cut from each placed sequence.
//!
//! Everything runs at the box's 30 Hz ([`BOX_FPS`]): UTKinect and Bandai are 30 Hz already, MSR
//! (15 Hz) is interpolated up, CMU (120 Hz) down. A clip shorter than a window but at least
//! [`MIN_FRAMES`] long is padded by holding its first and last pose (the person stands still
//! before and after; MSR's clips are 1.5-4 s); a shorter clip is skipped and counted.
//!
//! Prepared sequences are cached (postcard) under a key of the inputs, so a rerun of training or
//! evaluation skips the simulation and fusion.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use calibration::Rig;
use serde::{Deserialize, Serialize};

use super::features::{Features2D, Features3D, NUM_FEATURES};
use super::labels::{Mapped, UnknownLabel, map};
use super::{CLASSES, HOP, NUM_CLASSES, WINDOW, class_index, synth};
use crate::fusion::{Fusion, FusionConfig, ParticleFilter};
use crate::io::DataError;
use crate::io::motion::{BOX_FPS, MotionClip};
use crate::rng::Rng;
use crate::safety::Activity;
use crate::sim::{SimConfig, Simulator, lab, self_occluded};
use crate::skeleton::{NUM_JOINTS, Positions};

/// Shortest clip used (frames at 30 Hz); shorter ones are skipped.
pub const MIN_FRAMES: usize = 40;
/// Bump when the preparation changes, so old caches are not reused.
const PREP_VERSION: u32 = 3;

/// A dataset folder as named on the command line: `utkinect:<dir>`, `msr:<dir>`, `bvh:<dir>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// UTKinect-Action3D.
    Utkinect(PathBuf),
    /// MSR Action3D.
    Msr(PathBuf),
    /// BVH files (Bandai, CMU).
    Bvh(PathBuf),
}

impl std::str::FromStr for Source {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, dir) = s.split_once(':').ok_or_else(|| format!("`{s}`: expected KIND:DIR (utkinect, msr, bvh)"))?;
        let dir = PathBuf::from(dir);
        match kind {
            "utkinect" => Ok(Source::Utkinect(dir)),
            "msr" => Ok(Source::Msr(dir)),
            "bvh" => Ok(Source::Bvh(dir)),
            _ => Err(format!("`{kind}`: unknown dataset kind (utkinect, msr, bvh)")),
        }
    }
}

/// Why data could not be prepared.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file is bad.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A label outside the table.
    #[error(transparent)]
    Label(#[from] UnknownLabel),
    /// A class with no clip at all.
    #[error("no usable clip for class(es) {0:?}: add a recording of it (a folder named after the class works for BVH)")]
    EmptyClass(Vec<&'static str>),
    /// The cache could not be written or read.
    #[error("cache {path}: {problem}")]
    Cache {
        /// The cache file.
        path: String,
        /// What went wrong.
        problem: String,
    },
}

/// A clip with its class.
#[derive(Debug, Clone)]
pub struct LabelledClip {
    /// The motion.
    pub clip: MotionClip,
    /// Class index.
    pub class: usize,
    /// Built by [`synth`] rather than recorded.
    pub synthetic: bool,
}

/// What loading found besides the clips.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LoadReport {
    /// Clips per class (real, synthetic).
    pub clips: BTreeMap<String, (usize, usize)>,
    /// Clips left out by the label table, and why.
    pub excluded: Vec<String>,
    /// Clips shorter than [`MIN_FRAMES`].
    pub too_short: Vec<String>,
    /// Entries the importers skipped (e.g. UTKinect's NaN range).
    pub skipped: Vec<String>,
}

/// Reads every source, maps the labels, pads short clips, adds the synthetic classes. Unknown labels
/// are an error; `require_all` makes a class without any clip an error too.
pub fn load(sources: &[Source], seed: u64, require_all: bool) -> Result<(Vec<LabelledClip>, LoadReport), DatasetError> {
    let mut raw: Vec<MotionClip> = Vec::new();
    let mut report = LoadReport::default();
    for s in sources {
        match s {
            Source::Utkinect(d) => {
                let l = crate::io::utkinect::read_dir(d)?;
                report.skipped.extend(l.skipped);
                raw.extend(l.clips);
            }
            Source::Msr(d) => raw.extend(crate::io::msr_action3d::read_dir(d)?),
            Source::Bvh(d) => raw.extend(crate::io::bvh::read_dir(d, None)?),
        }
    }
    let mut clips = Vec::new();
    for c in raw {
        match map(&c.label, &c.source)? {
            Mapped::Excluded(why) => report.excluded.push(format!("{} ({}): {why}", c.source, c.label)),
            Mapped::Class(a) => {
                let class = class_index(a).expect("mapped classes are the ten");
                match pad(c) {
                    Ok(clip) => clips.push(LabelledClip { clip, class, synthetic: false }),
                    Err(name) => report.too_short.push(name),
                }
            }
        }
    }
    // The synthetic classes, from real clips of the right kind (deterministic for the seed).
    let mut rng = Rng::new(seed ^ 0x5_7E7);
    let of = |a: Activity| class_index(a).expect("a class");
    let mut synthetic = Vec::new();
    let has_real = |a: Activity, clips: &[LabelledClip]| clips.iter().any(|c| c.class == of(a) && !c.synthetic);
    for c in &clips {
        let a = CLASSES[c.class];
        if matches!(a, Activity::Standing | Activity::Hammering) && !has_real(Activity::Kneeling, &clips) {
            synthetic.push((synth::kneeling(&c.clip, &mut rng), Activity::Kneeling));
        }
        if a == Activity::Standing && !has_real(Activity::Measuring, &clips) {
            synthetic.push((synth::measuring(&c.clip, &mut rng), Activity::Measuring));
        }
        if a == Activity::Walking && !has_real(Activity::ClimbingLadder, &clips) {
            synthetic.push((synth::climbing_ladder(&c.clip, &mut rng), Activity::ClimbingLadder));
        }
    }
    for (clip, a) in synthetic {
        clips.push(LabelledClip { clip, class: of(a), synthetic: true });
    }
    for a in CLASSES {
        let (r, s) = clips
            .iter()
            .filter(|c| c.class == of(a))
            .fold((0, 0), |(r, s), c| if c.synthetic { (r, s + 1) } else { (r + 1, s) });
        report.clips.insert(a.name().to_owned(), (r, s));
    }
    let empty: Vec<&'static str> =
        CLASSES.iter().filter(|a| report.clips[a.name()] == (0, 0)).map(|a| a.name()).collect();
    if require_all && !empty.is_empty() {
        return Err(DatasetError::EmptyClass(empty));
    }
    Ok((clips, report))
}

/// Pads a clip shorter than a window by holding its ends; `Err(source)` when too short to use.
pub fn pad(mut c: MotionClip) -> Result<MotionClip, String> {
    let n = c.frames.len();
    if n < MIN_FRAMES {
        return Err(format!("{} ({} frames at {BOX_FPS} Hz, fewer than {MIN_FRAMES})", c.source, n));
    }
    if n < WINDOW {
        let before = (WINDOW - n) / 2;
        let after = WINDOW - n - before;
        let (first, last) = (c.frames[0], c.frames[n - 1]);
        let mut f = vec![first; before];
        f.append(&mut c.frames);
        f.extend(std::iter::repeat_n(last, after));
        c.frames = f;
    }
    Ok(c)
}

/// One clip placed once in the lab and seen by the box: per-frame features.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Sequence {
    /// The subject (split key).
    pub subject: String,
    /// Where it came from.
    pub source: String,
    /// Class index.
    pub class: u8,
    /// Synthetic class.
    pub synthetic: bool,
    /// Cameras that saw it.
    pub cameras: u8,
    /// Features, frame-major (`frames x NUM_FEATURES`).
    pub features: Vec<f32>,
}

impl Sequence {
    /// Frames.
    pub fn frames(&self) -> usize {
        self.features.len() / NUM_FEATURES
    }

    /// Start frames of the windows (hop [`HOP`]).
    pub fn window_starts(&self) -> impl Iterator<Item = usize> {
        let n = self.frames();
        (0..n.saturating_sub(WINDOW) / HOP + usize::from(n >= WINDOW)).map(|k| k * HOP)
    }

    /// The window at `start` as rows of features.
    pub fn window(&self, start: usize) -> &[f32] {
        &self.features[start * NUM_FEATURES..(start + WINDOW) * NUM_FEATURES]
    }
}

/// How the clips are seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrepConfig {
    /// Cameras, 1-4 (1: 2D features, else fused 3D).
    pub cameras: usize,
    /// Random placements per clip.
    pub placements: usize,
    /// Seed.
    pub seed: u64,
}

/// Detector-like noise of the simulated views.
pub const SIM_NOISE_PX: f64 = 3.0;
/// Dropout of joints in view.
pub const SIM_DROPOUT: f64 = 0.05;
/// Outliers.
pub const SIM_OUTLIERS: f64 = 0.01;
/// Probability that a joint behind the torso is missed.
pub const SIM_OCCLUDED_MISS: f64 = 0.8;

/// Places `clip` in the lab at a random position and heading.
pub fn place(clip: &MotionClip, rng: &mut Rng) -> Vec<Positions> {
    let [w, d, _] = lab::ROOM_M;
    let (x, y) = (rng.uniform_in(1.3, w - 1.3), rng.uniform_in(1.2, d - 1.2));
    let heading = rng.uniform_in(0.0, std::f64::consts::TAU);
    // Centre on the mean pelvis so that a walk passes through the placement point.
    let (mut cx, mut cy, mut n) = (0.0, 0.0, 0.0);
    for f in &clip.frames {
        if let (Some(l), Some(r)) = (f[7], f[8]) {
            cx += 0.5 * (l[0] + r[0]);
            cy += 0.5 * (l[1] + r[1]);
            n += 1.0;
        }
    }
    let (cx, cy) = if n > 0.0 { (cx / n, cy / n) } else { (0.0, 0.0) };
    let (s, c) = heading.sin_cos();
    clip.frames
        .iter()
        .map(|f| {
            f.map(|p| p.map(|p| [x + c * (p[0] - cx) - s * (p[1] - cy), y + s * (p[0] - cx) + c * (p[1] - cy), p[2]]))
        })
        .collect()
}

/// Sees one placed clip with `rig` (a subset of the lab's cameras) and returns its features.
pub fn observe(frames: &[Positions], rig: &Rig, seed: u64) -> Vec<f32> {
    let mut sim =
        Simulator::new(SimConfig { noise_px: SIM_NOISE_PX, dropout: SIM_DROPOUT, outliers: SIM_OUTLIERS, seed });
    let mut rng = Rng::new(seed ^ 0x00CC_10DE);
    let mut out = Vec::with_capacity(frames.len() * NUM_FEATURES);
    let period_ns = 1e9 / BOX_FPS;
    if rig.cameras.len() == 1 {
        let mut f2 = Features2D::new(BOX_FPS);
        for truth in frames {
            let det = sim.detect(&rig.cameras[0], &occlude(&rig.cameras[0], truth, &mut rng));
            out.extend_from_slice(&f2.push(&det, &rig.cameras[0]));
        }
        return out;
    }
    let mut pf = ParticleFilter::new(rig, FusionConfig { seed, ..FusionConfig::default() });
    let mut f3 = Features3D::new(BOX_FPS);
    for (i, truth) in frames.iter().enumerate() {
        let t_ns = (i as f64 * period_ns) as u64 + 1_000_000;
        for (c, cam) in rig.cameras.iter().enumerate() {
            let det = sim.detect(cam, &occlude(cam, truth, &mut rng));
            pf.update(c, t_ns, &det);
        }
        out.extend_from_slice(&f3.push_pose(&pf.estimate()));
    }
    out
}

fn occlude(cam: &calibration::Camera, truth: &Positions, rng: &mut Rng) -> Positions {
    let hidden = self_occluded(cam, truth, 0.13);
    let mut t = *truth;
    for j in 0..NUM_JOINTS {
        let u = rng.uniform();
        if hidden[j] && u < SIM_OCCLUDED_MISS {
            t[j] = None;
        }
    }
    t
}

/// Prepares every clip `cfg.placements` times: placement, camera subset, simulation, fusion,
/// features. Runs on `threads` threads; the result does not depend on their number.
pub fn prepare(clips: &[LabelledClip], cfg: PrepConfig, threads: usize, bar: &indicatif::ProgressBar) -> Vec<Sequence> {
    let full = lab::rig();
    let jobs: Vec<(usize, usize)> = (0..clips.len()).flat_map(|c| (0..cfg.placements).map(move |p| (c, p))).collect();
    bar.set_length(jobs.len() as u64);
    let run = |&(ci, p): &(usize, usize)| {
        let lc = &clips[ci];
        let seed = cfg.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ ((ci as u64) << 20)
            ^ (p as u64)
            ^ ((cfg.cameras as u64) << 50);
        let mut rng = Rng::new(seed);
        let frames = place(&lc.clip, &mut rng);
        let mut idx: Vec<usize> = (0..full.cameras.len()).collect();
        for i in (1..idx.len()).rev() {
            let j = (rng.uniform() * (i + 1) as f64) as usize % (i + 1);
            idx.swap(i, j);
        }
        idx.truncate(cfg.cameras.clamp(1, full.cameras.len()));
        idx.sort();
        let rig = Rig { cameras: idx.iter().map(|&i| full.cameras[i].clone()).collect() };
        let features = observe(&frames, &rig, seed);
        bar.inc(1);
        Sequence {
            subject: lc.clip.subject.clone(),
            source: lc.clip.source.clone(),
            class: lc.class as u8,
            synthetic: lc.synthetic,
            cameras: cfg.cameras as u8,
            features,
        }
    };
    let threads = threads.max(1);
    let mut out: Vec<Option<Sequence>> = vec![None; jobs.len()];
    std::thread::scope(|s| {
        let chunks: Vec<_> = out
            .chunks_mut(jobs.len().div_ceil(threads).max(1))
            .zip(jobs.chunks(jobs.len().div_ceil(threads).max(1)))
            .collect();
        for (slots, js) in chunks {
            s.spawn(move || {
                for (slot, j) in slots.iter_mut().zip(js) {
                    *slot = Some(run(j));
                }
            });
        }
    });
    out.into_iter().flatten().collect()
}

/// Prepared sequences, from the cache under `cache_dir` when the same inputs were prepared before.
pub fn prepare_cached(
    sources: &[Source],
    clips: &[LabelledClip],
    cfg: PrepConfig,
    threads: usize,
    cache_dir: Option<&Path>,
    bar: &indicatif::ProgressBar,
) -> Result<Vec<Sequence>, DatasetError> {
    let Some(dir) = cache_dir else { return Ok(prepare(clips, cfg, threads, bar)) };
    let key = cache_key(sources, clips, cfg);
    let path = dir.join(format!("activity-{key:016x}.postcard"));
    let cache_err = |problem: String| DatasetError::Cache { path: path.display().to_string(), problem };
    if let Ok(bytes) = std::fs::read(&path) {
        match postcard::from_bytes::<Vec<Sequence>>(&bytes) {
            Ok(s) => {
                tracing::info!(path = %path.display(), sequences = s.len(), "prepared windows from the cache");
                return Ok(s);
            }
            Err(e) => tracing::warn!(path = %path.display(), "cache unreadable ({e}); preparing again"),
        }
    }
    let seqs = prepare(clips, cfg, threads, bar);
    std::fs::create_dir_all(dir).map_err(|e| cache_err(e.to_string()))?;
    let bytes = postcard::to_allocvec(&seqs).map_err(|e| cache_err(e.to_string()))?;
    std::fs::write(&path, bytes).map_err(|e| cache_err(e.to_string()))?;
    Ok(seqs)
}

fn cache_key(sources: &[Source], clips: &[LabelledClip], cfg: PrepConfig) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |b: &[u8]| {
        for x in b {
            h = (h ^ *x as u64).wrapping_mul(0x100_0000_01b3);
        }
    };
    eat(&PREP_VERSION.to_le_bytes());
    eat(format!("{sources:?}{}{}{}", cfg.cameras, cfg.placements, cfg.seed).as_bytes());
    for c in clips {
        eat(c.clip.source.as_bytes());
        eat(&(c.clip.frames.len() as u64).to_le_bytes());
        if let Some(p) = c.clip.frames.get(c.clip.frames.len() / 2).and_then(|f| f[7]) {
            eat(&p[0].to_le_bytes());
        }
    }
    h
}

/// A split of the windows: (sequence index, start frame) for train, validation and test.
#[derive(Debug, Clone, Default)]
pub struct Split {
    /// Training windows.
    pub train: Vec<(usize, usize)>,
    /// Validation windows.
    pub val: Vec<(usize, usize)>,
    /// Test windows.
    pub test: Vec<(usize, usize)>,
    /// Test subjects (subject split only).
    pub test_subjects: Vec<String>,
}

/// The subject-wise split: per dataset (the subject's prefix), about 20 % of the subjects (at least
/// one) are test, about 15 % validation, the rest training; no window of a test subject is trained
/// on, synthetic clips included (they keep their source's subject).
pub fn split_by_subject(seqs: &[Sequence], seed: u64) -> Split {
    let mut by_set: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for s in seqs {
        by_set.entry(s.subject.split(':').next().unwrap_or("")).or_default().insert(&s.subject);
    }
    let mut rng = Rng::new(seed ^ 0x0005_B117);
    let (mut test, mut val) = (BTreeSet::new(), BTreeSet::new());
    for subjects in by_set.values() {
        let mut v: Vec<&str> = subjects.iter().copied().collect();
        for i in (1..v.len()).rev() {
            let j = (rng.uniform() * (i + 1) as f64) as usize % (i + 1);
            v.swap(i, j);
        }
        let n_test = ((v.len() as f64 * 0.2).round() as usize).max(1).min(v.len().saturating_sub(1).max(1));
        let n_val = (v.len() as f64 * 0.15).round() as usize;
        for (i, s) in v.iter().enumerate() {
            if i < n_test {
                test.insert(s.to_string());
            } else if i < n_test + n_val && v.len() - n_test - n_val >= 1 {
                val.insert(s.to_string());
            }
        }
    }
    let mut out = Split { test_subjects: test.iter().cloned().collect(), ..Split::default() };
    for (i, s) in seqs.iter().enumerate() {
        for w in s.window_starts() {
            if test.contains(&s.subject) {
                out.test.push((i, w));
            } else if val.contains(&s.subject) {
                out.val.push((i, w));
            } else {
                out.train.push((i, w));
            }
        }
    }
    out
}

/// The paper's random split of windows, 65/15/20: overlapping windows of one recording land on both
/// sides, so the test set is not independent of the training (reported for comparison only).
pub fn split_random(seqs: &[Sequence], seed: u64) -> Split {
    let mut all: Vec<(usize, usize)> =
        seqs.iter().enumerate().flat_map(|(i, s)| s.window_starts().map(move |w| (i, w))).collect();
    let mut rng = Rng::new(seed ^ 0x7A4D);
    for i in (1..all.len()).rev() {
        let j = (rng.uniform() * (i + 1) as f64) as usize % (i + 1);
        all.swap(i, j);
    }
    let n = all.len();
    let (a, b) = ((n as f64 * 0.65) as usize, (n as f64 * 0.80) as usize);
    Split { train: all[..a].to_vec(), val: all[a..b].to_vec(), test: all[b..].to_vec(), test_subjects: Vec::new() }
}

/// Windows per class of a list.
pub fn class_counts(seqs: &[Sequence], windows: &[(usize, usize)]) -> [usize; NUM_CLASSES] {
    let mut c = [0; NUM_CLASSES];
    for (i, _) in windows {
        c[seqs[*i].class as usize] += 1;
    }
    c
}
