//! Hardware seams of hrc-guard and their real drivers: the clock every stage stamps its data with,
//! the frame type every camera source delivers, V4L2 capture, and the stop outputs (GPIO character
//! device, SocketCAN).
#![deny(missing_docs)]

pub mod can;
pub mod clock;
pub mod frame;
pub mod gpio;
pub mod mjpeg;
pub mod v4l2;
