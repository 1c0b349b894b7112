//! hrc-guard: the daemon's stages as a library, so the binary, the benchmarks and the end-to-end
//! tests share one code path. The data flow is DESIGN.md's: pose2d -> fusion -> activity -> safety.
#![deny(missing_docs)]

pub mod activity;
pub mod appliance;
pub mod cli;
pub mod eval;
pub mod fusion;
pub mod io;
pub mod overlay;
pub mod pose2d;
pub mod report;
pub mod rng;
pub mod safety;
pub mod sim;
pub mod skeleton;
pub mod tracking;
