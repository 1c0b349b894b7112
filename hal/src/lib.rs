//! Hardware seams of hrc-guard and their real drivers: the clock every stage stamps its data with,
//! the RGB frame every source delivers (and a video's YUV 4:2:0 one), the frame sources (V4L2
//! capture, video files through the system ffmpeg, image folders), and the stop outputs (GPIO
//! character device, SocketCAN).
#![deny(missing_docs)]

pub mod can;
pub mod clock;
pub mod frame;
pub mod gpio;
pub mod image_folder;
pub mod mjpeg;
pub mod v4l2;
pub mod video;
