//! hrc-guard: the daemon's stages as a library, so the binary, the benchmarks and the end-to-end
//! tests share one code path. The data flow is DESIGN.md's: pose2d -> fusion -> activity -> safety.
#![deny(missing_docs)]

pub mod calibrate_cli;
pub mod skeleton;
