//! Helpers of the end-to-end tests: where the shared datasets are, and a clear skip when they are
//! absent (a fresh clone without `../shared` still passes, and says what it did not check).

use std::path::PathBuf;

/// `../shared/datasets` beside the checkout, if it is there.
pub fn shared_datasets() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/datasets");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("SKIPPED: {} is absent; the shared-dataset checks did not run", p.display());
        None
    }
}
