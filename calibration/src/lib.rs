//! Camera model (pinhole + Brown–Conrady, OpenCV conventions), multi-camera rigs in one world frame
//! (Z up, metres), the rig file formats hrc-guard reads and writes, and the field-calibration
//! solvers (checkerboard detection, Zhang + Levenberg–Marquardt intrinsics, PnP, bundle adjustment).
//!
//! Only declarations and re-exports live here; each concern has its own file.
#![deny(missing_docs)]

pub mod board_rig;
pub mod bundle;
pub mod camera;
pub mod checkerboard;
pub mod error;
pub mod formats;
pub mod gray;
pub mod homography;
pub mod image_set;
pub mod intrinsics;
pub mod lm;
pub mod pnp;
pub mod refine;
pub mod rig;
pub mod scene_points;
pub mod synth;
pub mod verify;
pub mod zhang;

pub use camera::{Camera, Distortion, Intrinsics, Projection};
pub use checkerboard::{BoardSpec, NotFound};
pub use error::{RigError, SolveError};
pub use gray::GrayImage;
pub use intrinsics::IntrinsicCalibration;
pub use pnp::Pose;
pub use rig::{Rig, RigSource};
