//! Shared by the calibration tests: where the shared datasets are, with a clear skip when absent.

use std::path::PathBuf;

/// `../shared/datasets/pose2sim-demo` beside the checkout, or `None` after saying it is absent.
pub fn dataset(what: &str) -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/datasets/pose2sim-demo");
    if d.exists() {
        Some(d)
    } else {
        eprintln!("SKIPPED: {} is absent; {what}", d.display());
        None
    }
}
