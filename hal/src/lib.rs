//! Hardware seams of hrc-guard and their real drivers. Today it holds the clock every stage stamps
//! its data with, the RGB frame every source delivers, and two frame sources: video files (system
//! ffmpeg) and image folders; V4L2 cameras and stop outputs join as their issues land.
#![deny(missing_docs)]

pub mod clock;
pub mod frame;
pub mod image_folder;
pub mod video;
