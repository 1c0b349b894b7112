//! The one error type of rig reading and writing: it always names the file, and where it can the
//! camera and the field, so a technician can fix the file without reading code.

use std::path::PathBuf;

/// A rig file could not be read, parsed, validated or written.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is not valid TOML/JSON at all.
    #[error("{}: not valid {format}: {message}", path.display())]
    Syntax {
        /// The file.
        path: PathBuf,
        /// "TOML" or "JSON".
        format: &'static str,
        /// The parser's message (with line and column where it gives them).
        message: String,
    },
    /// A field is missing or has a bad value.
    #[error("{}: {}field '{field}': {problem}", path.display(), camera.as_ref().map(|c| format!("camera '{c}': ")).unwrap_or_default())]
    Field {
        /// The file.
        path: PathBuf,
        /// The camera the field belongs to, if any.
        camera: Option<String>,
        /// The field's name (dotted for nested fields).
        field: String,
        /// What is wrong and, where it helps, what was expected.
        problem: String,
    },
}

impl RigError {
    /// Shorthand for a [`RigError::Field`].
    pub fn field(
        path: impl Into<PathBuf>,
        camera: Option<&str>,
        field: impl Into<String>,
        problem: impl Into<String>,
    ) -> Self {
        RigError::Field {
            path: path.into(),
            camera: camera.map(str::to_owned),
            field: field.into(),
            problem: problem.into(),
        }
    }
}

/// A solver could not produce a trustworthy result; the message says why and what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Too few usable views or points.
    #[error("{what}: {have} usable, at least {need} needed; {advice}")]
    TooFew {
        /// What is counted ("board views", "points seen by camera 'cam01'").
        what: String,
        /// How many there are.
        have: usize,
        /// How many are needed.
        need: usize,
        /// What to do about it.
        advice: String,
    },
    /// The data do not determine the answer (coplanar/collinear points, parallel views).
    #[error("{0}")]
    Degenerate(String),
    /// Inputs disagree with each other (for example images of different sizes).
    #[error("{0}")]
    Inconsistent(String),
}
