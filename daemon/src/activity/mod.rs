//! Activity recognition: ten classes from a window of 100 frames of joints (fused 3D with 2-4
//! cameras, one camera's 2D joints with one camera). The model is the paper's shape (an LSTM, two
//! dense layers of 100 with ReLU, softmax over ten) trained in Rust ([`train`], candle) on real
//! labelled motion placed in a virtual copy of the paper's lab ([`dataset`]); the daemon runs it
//! with int8 weights in fixed buffers ([`infer`]).
//!
//! Files: [`augment`] makes training-only variants of real clips; [`labels`] maps the datasets' labels onto the classes; [`synth`] builds the classes no
//! recording covers from real poses and motion; [`features`] turns a pose into the network's input
//! (one code path for training and the daemon); [`model`] is the versioned model file; [`metrics`]
//! scores a model (`hrc-guard eval activity`).

pub mod augment;
pub mod dataset;
pub mod features;
pub mod infer;
pub mod labels;
pub mod metrics;
pub mod model;
pub mod synth;
#[cfg(feature = "train")]
pub mod train;

pub use infer::ActivityClassifier;
pub use model::{InputKind, ModelError, ModelFile};

use crate::safety::Activity;

/// Frames in a window (the paper's 100).
pub const WINDOW: usize = 100;
/// Hop between training windows: 80 % overlap.
pub const HOP: usize = 20;
/// Number of classes.
pub const NUM_CLASSES: usize = 10;

/// The ten classes in the network's output order (DESIGN.md's order): the safety engine's list
/// without its `Unknown`.
pub const CLASSES: [Activity; NUM_CLASSES] = {
    let mut out = [Activity::Unknown; NUM_CLASSES];
    let mut i = 0;
    while i < NUM_CLASSES {
        out[i] = Activity::ALL[i];
        i += 1;
    }
    out
};

/// The output index of a class (`None` for `Unknown`).
pub fn class_index(a: Activity) -> Option<usize> {
    CLASSES.iter().position(|c| *c == a)
}
