//! Camera model (pinhole + Brown–Conrady, OpenCV conventions), multi-camera rigs in one world frame
//! (Z up, metres), and the rig file formats hrc-guard reads and writes.
//!
//! Only declarations and re-exports live here; each concern has its own file.
#![deny(missing_docs)]

pub mod camera;
pub mod error;
pub mod formats;
pub mod rig;

pub use camera::{Camera, Distortion, Intrinsics, Projection};
pub use error::RigError;
pub use rig::{Rig, RigSource};
