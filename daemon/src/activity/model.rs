//! The activity model file: a versioned header, then postcard. It holds one or more members (an
//! ensemble whose class probabilities are averaged), each with its float weights (for comparison
//! and re-quantisation), its int8 weights with one scale per output row, its input normalisation
//! and how it was trained; and the class names and the data the members share.
//!
//! Layout: 8 bytes magic `HRCACTv\0`, u32 LE format version, u64 LE payload length, u64 LE FNV-1a
//! hash of the payload, the postcard payload. Every way a file can be wrong has its own error.
//! Version 2 (one network, no member list) is still read, as a one-member model.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::features::NUM_FEATURES;
use super::{CLASSES, NUM_CLASSES};

const MAGIC: &[u8; 8] = b"HRCACTv\0";
/// The format version this build writes (3: a list of members). It also reads version 2 (the
/// one-camera features lifted onto the person's upright plane, see `features`, one network); a
/// version-1 file is refused, retrain.
pub const FORMAT_VERSION: u32 = 3;
/// The oldest version this build reads.
const OLDEST_READ: u32 = 2;
/// At most this many members (each costs one network's time per classification).
pub const MAX_MEMBERS: usize = 8;
/// Width of the two dense layers (the paper's 100).
pub const DENSE: usize = 100;

/// What the model reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum InputKind {
    /// Fused 3D joints (2-4 cameras).
    Fused3D,
    /// One camera's 2D joints.
    Camera2D,
}

/// Float weights. Matrices are row-major `[out][in]`; the LSTM's rows are the gates i, f, g, o
/// stacked (4H rows), its inputs the features then the previous hidden state (F + H columns).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FloatWeights {
    /// LSTM, 4H x (F + H).
    pub lstm_w: Vec<f32>,
    /// LSTM bias, 4H.
    pub lstm_b: Vec<f32>,
    /// Dense 1, 100 x H.
    pub d1_w: Vec<f32>,
    /// Dense 1 bias.
    pub d1_b: Vec<f32>,
    /// Dense 2, 100 x 100.
    pub d2_w: Vec<f32>,
    /// Dense 2 bias.
    pub d2_b: Vec<f32>,
    /// Output, 10 x 100.
    pub out_w: Vec<f32>,
    /// Output bias.
    pub out_b: Vec<f32>,
}

/// One int8 matrix: `w[r][c] ~ q[r][c] * scale[r]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QMatrix {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Quantised values, row-major.
    pub q: Vec<i8>,
    /// Per-row scale.
    pub scale: Vec<f32>,
}

impl QMatrix {
    /// Symmetric per-row quantisation of a row-major matrix.
    pub fn quantise(w: &[f32], rows: usize, cols: usize) -> QMatrix {
        let mut q = Vec::with_capacity(rows * cols);
        let mut scale = Vec::with_capacity(rows);
        for r in 0..rows {
            let row = &w[r * cols..(r + 1) * cols];
            let m = row.iter().fold(0.0f32, |a, v| a.max(v.abs()));
            let s = if m > 0.0 { m / 127.0 } else { 1.0 };
            scale.push(s);
            q.extend(row.iter().map(|v| (v / s).round().clamp(-127.0, 127.0) as i8));
        }
        QMatrix { rows, cols, q, scale }
    }
}

/// The int8 weights (biases stay f32: they are few and added once).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuantWeights {
    /// LSTM.
    pub lstm_w: QMatrix,
    /// Dense 1.
    pub d1_w: QMatrix,
    /// Dense 2.
    pub d2_w: QMatrix,
    /// Output.
    pub out_w: QMatrix,
}

/// How a model was made (shown by `eval`, kept for reproduction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Provenance {
    /// The command line that trained it.
    pub command: String,
    /// Seed.
    pub seed: u64,
    /// Epochs run, and the one kept (best validation accuracy).
    pub epochs: (usize, usize),
    /// Training windows.
    pub train_windows: usize,
    /// Validation accuracy of the kept epoch.
    pub val_accuracy: f64,
    /// The split (`subject` or `random`) and the test subjects.
    pub split: String,
    /// Test subjects (empty for the random split).
    pub test_subjects: Vec<String>,
    /// Camera counts of the training data.
    pub cameras: Vec<u8>,
    /// Placements per clip of the data preparation.
    pub placements: usize,
}

/// One trained network of a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Member {
    /// Per-feature mean subtracted before the network.
    pub feature_mean: Vec<f32>,
    /// Per-feature scale (1 / std) applied after the mean.
    pub feature_inv_std: Vec<f32>,
    /// Float weights.
    pub float: FloatWeights,
    /// int8 weights.
    pub int8: QuantWeights,
    /// How this network was trained.
    pub provenance: Provenance,
}

/// A complete model: one member, or an ensemble of members trained on the same data and split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    /// Input kind.
    pub input: InputKind,
    /// Class names in output order.
    pub classes: Vec<String>,
    /// LSTM hidden units H (the same in every member).
    pub hidden: usize,
    /// Features per frame F.
    pub features: usize,
    /// Frames per window.
    pub window: usize,
    /// The networks, at least one; their probabilities are averaged.
    pub members: Vec<Member>,
    /// The data the members share (seed, split, test subjects, cameras, placements) and the
    /// command that made this file; for one member, its own provenance.
    pub provenance: Provenance,
}

/// Version 2's payload: one network (read and turned into one member).
#[derive(Deserialize)]
struct ModelFileV2 {
    input: InputKind,
    classes: Vec<String>,
    hidden: usize,
    features: usize,
    window: usize,
    feature_mean: Vec<f32>,
    feature_inv_std: Vec<f32>,
    float: FloatWeights,
    int8: QuantWeights,
    provenance: Provenance,
}

impl From<ModelFileV2> for ModelFile {
    fn from(v: ModelFileV2) -> ModelFile {
        ModelFile {
            input: v.input,
            classes: v.classes,
            hidden: v.hidden,
            features: v.features,
            window: v.window,
            members: vec![Member {
                feature_mean: v.feature_mean,
                feature_inv_std: v.feature_inv_std,
                float: v.float,
                int8: v.int8,
                provenance: v.provenance.clone(),
            }],
            provenance: v.provenance,
        }
    }
}

/// A model file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// Could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not a model file.
    #[error("{path}: not an hrc-guard activity model (the file does not start with the model magic)")]
    NotAModel {
        /// The file.
        path: String,
    },
    /// A version this build does not read.
    #[error(
        "{path}: model format version {found}, this build reads versions {OLDEST_READ}-{FORMAT_VERSION}; retrain with `hrc-guard train`"
    )]
    Version {
        /// The file.
        path: String,
        /// The version found.
        found: u32,
    },
    /// Truncated, damaged, or inconsistent.
    #[error("{path}: corrupt model file: {problem}")]
    Corrupt {
        /// The file.
        path: String,
        /// What is wrong.
        problem: String,
    },
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ *b as u64).wrapping_mul(0x100_0000_01b3))
}

impl ModelFile {
    /// Builds a one-member model from float weights, quantising them.
    pub fn new(
        input: InputKind,
        hidden: usize,
        feature_mean: Vec<f32>,
        feature_inv_std: Vec<f32>,
        float: FloatWeights,
        provenance: Provenance,
    ) -> ModelFile {
        let f = NUM_FEATURES;
        let int8 = QuantWeights {
            lstm_w: QMatrix::quantise(&float.lstm_w, 4 * hidden, f + hidden),
            d1_w: QMatrix::quantise(&float.d1_w, DENSE, hidden),
            d2_w: QMatrix::quantise(&float.d2_w, DENSE, DENSE),
            out_w: QMatrix::quantise(&float.out_w, NUM_CLASSES, DENSE),
        };
        ModelFile {
            input,
            classes: CLASSES.iter().map(|c| c.name().to_owned()).collect(),
            hidden,
            features: f,
            window: super::WINDOW,
            members: vec![Member { feature_mean, feature_inv_std, float, int8, provenance: provenance.clone() }],
            provenance,
        }
    }

    /// One model of all the members of `parts`, which must read the same input with the same
    /// size and come from the same data, placements and split (else a part's training windows
    /// could be another's test windows). `command` is recorded; the validation accuracy is the
    /// members' mean.
    pub fn ensemble(parts: &[ModelFile], command: String) -> Result<ModelFile, String> {
        let first = parts.first().ok_or("no model to combine")?;
        let p0 = &first.provenance;
        for (i, m) in parts.iter().enumerate().skip(1) {
            let p = &m.provenance;
            let differs = [
                ("input", m.input != first.input),
                ("hidden units", m.hidden != first.hidden),
                ("classes", m.classes != first.classes),
                ("data seed", p.seed != p0.seed),
                ("split", p.split != p0.split),
                ("test subjects", p.test_subjects != p0.test_subjects),
                ("camera counts", p.cameras != p0.cameras),
                ("placements", p.placements != p0.placements),
            ];
            if let Some((what, _)) = differs.iter().find(|(_, d)| *d) {
                return Err(format!("model {} differs from model 1 in its {what}; members must share them", i + 1));
            }
        }
        let members: Vec<Member> = parts.iter().flat_map(|m| m.members.iter().cloned()).collect();
        if members.len() > MAX_MEMBERS {
            return Err(format!("{} members, at most {MAX_MEMBERS}", members.len()));
        }
        let val = members.iter().map(|m| m.provenance.val_accuracy).sum::<f64>() / members.len() as f64;
        let provenance = Provenance { command, epochs: (0, 0), val_accuracy: val, ..p0.clone() };
        let m = ModelFile {
            input: first.input,
            classes: first.classes.clone(),
            hidden: first.hidden,
            features: first.features,
            window: first.window,
            members,
            provenance,
        };
        m.validate()?;
        Ok(m)
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let payload = postcard::to_allocvec(self).expect("a model always serialises");
        let mut out = Vec::with_capacity(28 + payload.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&fnv1a(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        out
    }

    /// Reads a model from bytes; `path` is only for messages.
    pub fn from_bytes(path: &str, bytes: &[u8]) -> Result<ModelFile, ModelError> {
        let corrupt = |problem: String| ModelError::Corrupt { path: path.to_owned(), problem };
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(ModelError::NotAModel { path: path.to_owned() });
        }
        if bytes.len() < 28 {
            return Err(corrupt(format!("{} bytes, shorter than the header", bytes.len())));
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if !(OLDEST_READ..=FORMAT_VERSION).contains(&version) {
            return Err(ModelError::Version { path: path.to_owned(), found: version });
        }
        let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes")) as usize;
        let hash = u64::from_le_bytes(bytes[20..28].try_into().expect("8 bytes"));
        let payload = &bytes[28..];
        if payload.len() != len {
            return Err(corrupt(format!("payload is {} bytes, the header says {len} (truncated?)", payload.len())));
        }
        if fnv1a(payload) != hash {
            return Err(corrupt("checksum mismatch (the file was damaged)".into()));
        }
        let decoded = if version == 2 {
            postcard::from_bytes::<ModelFileV2>(payload).map(ModelFile::from)
        } else {
            postcard::from_bytes::<ModelFile>(payload)
        };
        let m = decoded.map_err(|e| corrupt(format!("decoding: {e}")))?;
        m.validate().map_err(corrupt)?;
        Ok(m)
    }

    /// Reads a model file.
    pub fn load(path: &Path) -> Result<ModelFile, ModelError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io { path: p.clone(), source })?;
        ModelFile::from_bytes(&p, &bytes)
    }

    /// Writes the model file.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let io = |source| ModelError::Io { path: path.display().to_string(), source };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        std::fs::write(path, self.to_bytes()).map_err(io)
    }

    /// Checks every shape against `hidden`, `features` and the class list.
    fn validate(&self) -> Result<(), String> {
        let (h, f) = (self.hidden, self.features);
        if f != NUM_FEATURES {
            return Err(format!("{f} features per frame, this build computes {NUM_FEATURES}"));
        }
        if h == 0 || h > 4096 {
            return Err(format!("{h} hidden units"));
        }
        if self.window != super::WINDOW {
            return Err(format!("window of {} frames, this build uses {}", self.window, super::WINDOW));
        }
        let names: Vec<&str> = CLASSES.iter().map(|c| c.name()).collect();
        if self.classes != names {
            return Err(format!("classes {:?}, expected {:?}", self.classes, names));
        }
        if self.members.is_empty() || self.members.len() > MAX_MEMBERS {
            return Err(format!("{} members, expected 1-{MAX_MEMBERS}", self.members.len()));
        }
        for (i, m) in self.members.iter().enumerate() {
            m.validate(h, f).map_err(|e| if self.members.len() > 1 { format!("member {}: {e}", i + 1) } else { e })?;
        }
        Ok(())
    }
}

impl Member {
    /// Checks every shape against `h` hidden units and `f` features.
    fn validate(&self, h: usize, f: usize) -> Result<(), String> {
        let w = &self.float;
        let checks: [(&str, usize, usize); 10] = [
            ("feature_mean", self.feature_mean.len(), f),
            ("feature_inv_std", self.feature_inv_std.len(), f),
            ("lstm_w", w.lstm_w.len(), 4 * h * (f + h)),
            ("lstm_b", w.lstm_b.len(), 4 * h),
            ("d1_w", w.d1_w.len(), DENSE * h),
            ("d1_b", w.d1_b.len(), DENSE),
            ("d2_w", w.d2_w.len(), DENSE * DENSE),
            ("d2_b", w.d2_b.len(), DENSE),
            ("out_w", w.out_w.len(), NUM_CLASSES * DENSE),
            ("out_b", w.out_b.len(), NUM_CLASSES),
        ];
        for (name, got, want) in checks {
            if got != want {
                return Err(format!("{name} has {got} values, expected {want}"));
            }
        }
        for (name, m, r, c) in [
            ("int8 lstm_w", &self.int8.lstm_w, 4 * h, f + h),
            ("int8 d1_w", &self.int8.d1_w, DENSE, h),
            ("int8 d2_w", &self.int8.d2_w, DENSE, DENSE),
            ("int8 out_w", &self.int8.out_w, NUM_CLASSES, DENSE),
        ] {
            if m.rows != r || m.cols != c || m.q.len() != r * c || m.scale.len() != r {
                return Err(format!("{name} is {}x{} with {} values, expected {r}x{c}", m.rows, m.cols, m.q.len()));
            }
            if m.scale.iter().any(|s| !s.is_finite() || *s <= 0.0) {
                return Err(format!("{name} has a non-positive scale"));
            }
        }
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if ![
            &w.lstm_w,
            &w.lstm_b,
            &w.d1_w,
            &w.d1_b,
            &w.d2_w,
            &w.d2_b,
            &w.out_w,
            &w.out_b,
            &self.feature_mean,
            &self.feature_inv_std,
        ]
        .iter()
        .all(|v| finite(v))
        {
            return Err("a weight or normalisation value is not finite".into());
        }
        Ok(())
    }
}

/// A model with seeded random weights of `hidden` units (tests and benchmarks).
pub fn random_model(input: InputKind, hidden: usize, seed: u64) -> ModelFile {
    let mut rng = crate::rng::Rng::new(seed);
    let mut v = |n: usize, k: f64| (0..n).map(|_| rng.uniform_in(-k, k) as f32).collect::<Vec<f32>>();
    let f = NUM_FEATURES;
    let k = 1.0 / (hidden as f64).sqrt();
    let float = FloatWeights {
        lstm_w: v(4 * hidden * (f + hidden), k),
        lstm_b: v(4 * hidden, k),
        d1_w: v(DENSE * hidden, k),
        d1_b: v(DENSE, k),
        d2_w: v(DENSE * DENSE, 0.1),
        d2_b: v(DENSE, 0.1),
        out_w: v(NUM_CLASSES * DENSE, 0.3),
        out_b: v(NUM_CLASSES, 0.1),
    };
    ModelFile::new(input, hidden, vec![0.0; f], vec![1.0; f], float, Provenance::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let m = random_model(InputKind::Fused3D, 8, 1);
        let back = ModelFile::from_bytes("m", &m.to_bytes()).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn wrong_or_corrupt_files_say_what() {
        let m = random_model(InputKind::Camera2D, 8, 2);
        let good = m.to_bytes();
        let err = |b: &[u8]| ModelFile::from_bytes("m.postcard", b).unwrap_err().to_string();
        assert!(err(b"{\"json\": 1}").contains("not an hrc-guard activity model"));
        let mut v = good.clone();
        v[8] = 9;
        assert!(err(&v).contains("version 9"), "{}", err(&v));
        // A version-1 file (pixel-offset 2D features) is refused with the way out, not misread.
        v[8] = 1;
        assert!(err(&v).contains("versions 2-3"), "{}", err(&v));
        assert!(err(&v).contains("version 1") && err(&v).contains("retrain"), "{}", err(&v));
        assert!(err(&good[..good.len() - 5]).contains("truncated"));
        let mut v = good.clone();
        let last = v.len() - 1;
        v[last] ^= 0x55;
        assert!(err(&v).contains("checksum"));
        assert!(err(&good[..20]).contains("shorter than the header"));
        // Consistent checksum, inconsistent shapes: caught by validation.
        let mut bad = m.clone();
        bad.members[0].float.d1_b.pop();
        assert!(err(&bad.to_bytes()).contains("d1_b has 99 values"), "{}", err(&bad.to_bytes()));
        let mut bad = m.clone();
        bad.classes.swap(0, 1);
        assert!(err(&bad.to_bytes()).contains("classes"));
        let e = ModelFile::load(Path::new("/nonexistent/model.postcard")).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/model.postcard"), "{e}");
    }

    /// Version 2's layout, written as that build wrote it.
    #[derive(Serialize)]
    struct V2<'a> {
        input: InputKind,
        classes: &'a [String],
        hidden: usize,
        features: usize,
        window: usize,
        feature_mean: &'a [f32],
        feature_inv_std: &'a [f32],
        float: &'a FloatWeights,
        int8: &'a QuantWeights,
        provenance: &'a Provenance,
    }

    #[test]
    fn a_version_2_file_reads_as_one_member() {
        let m = random_model(InputKind::Camera2D, 8, 5);
        let x = &m.members[0];
        let v2 = V2 {
            input: m.input,
            classes: &m.classes,
            hidden: m.hidden,
            features: m.features,
            window: m.window,
            feature_mean: &x.feature_mean,
            feature_inv_std: &x.feature_inv_std,
            float: &x.float,
            int8: &x.int8,
            provenance: &m.provenance,
        };
        let payload = postcard::to_allocvec(&v2).unwrap();
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&2u32.to_le_bytes());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&fnv1a(&payload).to_le_bytes());
        bytes.extend_from_slice(&payload);
        assert_eq!(ModelFile::from_bytes("old.postcard", &bytes).unwrap(), m);
        // The same payload called version 3 is not a version-3 model.
        bytes[8] = 3;
        let e = ModelFile::from_bytes("old.postcard", &bytes).unwrap_err().to_string();
        assert!(e.contains("corrupt") && e.contains("old.postcard"), "{e}");
    }

    #[test]
    fn an_ensemble_keeps_every_member_and_refuses_mixed_data() {
        let with = |seed, split: &str, subjects: &[&str]| {
            let mut m = random_model(InputKind::Fused3D, 8, seed);
            let p = Provenance {
                seed: 1,
                split: split.into(),
                test_subjects: subjects.iter().map(|s| s.to_string()).collect(),
                val_accuracy: seed as f64 / 10.0,
                placements: 2,
                cameras: vec![2, 3, 4],
                ..Provenance::default()
            };
            m.provenance = p.clone();
            m.members[0].provenance = p;
            m
        };
        let (a, b) = (with(1, "subject", &["s01"]), with(2, "subject", &["s01"]));
        let e = ModelFile::ensemble(&[a.clone(), b.clone()], "ensemble a b".into()).unwrap();
        assert_eq!(e.members.len(), 2);
        assert_eq!(e.members[1], b.members[0]);
        assert!((e.provenance.val_accuracy - 0.15).abs() < 1e-12);
        assert_eq!(e.provenance.command, "ensemble a b");
        assert_eq!(ModelFile::from_bytes("e", &e.to_bytes()).unwrap(), e);
        // An ensemble of an ensemble flattens.
        assert_eq!(ModelFile::ensemble(&[e.clone(), a.clone()], "x".into()).unwrap().members.len(), 3);
        let err = |parts: &[ModelFile]| ModelFile::ensemble(parts, "x".into()).unwrap_err();
        assert!(
            err(&[a.clone(), with(3, "subject", &["s02"])])
                .contains("model 2 differs from model 1 in its test subjects")
        );
        assert!(err(&[a.clone(), with(3, "random", &[])]).contains("split"));
        assert!(err(&[a.clone(), random_model(InputKind::Camera2D, 8, 4)]).contains("input"));
        assert!(
            err(&[a.clone(), {
                let mut m = with(3, "subject", &["s01"]);
                m.hidden = 9;
                m
            }])
            .contains("hidden units")
        );
        assert!(err(&vec![a.clone(); MAX_MEMBERS + 1]).contains("at most"));
        assert!(err(&[]).contains("no model"));
        // A damaged second member is named.
        let mut bad = e.clone();
        bad.members[1].float.out_b.pop();
        let msg = ModelFile::from_bytes("e.postcard", &bad.to_bytes()).unwrap_err().to_string();
        assert!(msg.contains("member 2: out_b has 9 values"), "{msg}");
    }

    #[test]
    fn quantisation_error_is_bounded_by_half_a_step() {
        let m = random_model(InputKind::Fused3D, 16, 3);
        let q = &m.members[0].int8.lstm_w;
        for r in 0..q.rows {
            for c in 0..q.cols {
                let w = m.members[0].float.lstm_w[r * q.cols + c];
                let back = q.q[r * q.cols + c] as f32 * q.scale[r];
                assert!((w - back).abs() <= 0.5 * q.scale[r] + 1e-7);
            }
        }
    }
}
