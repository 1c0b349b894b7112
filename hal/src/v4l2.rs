//! V4L2 capture (`v4l` crate): one camera opened by its stable path (`/dev/v4l/by-path/...`), format
//! and frame rate set explicitly, mmap streaming, each buffer decoded (YUYV or MJPEG) into a
//! [`Frame`] stamped with the kernel's `CLOCK_MONOTONIC` buffer timestamp, and the buffer given
//! back to the driver by the very next `next()` call (so the driver is never short of buffers
//! while we decode: the frame rate is the camera's, not half of it).
//!
//! Faults a camera can show and how they surface: an unplug is `ENODEV` from the dequeue
//! ([`CaptureError::Disconnected`]); a stall is a dequeue timeout ([`CaptureError::Timeout`]); a
//! frozen stream (the same image again and again) is [`Camera::frozen_frames`].

use std::path::{Path, PathBuf};
use std::time::Duration;

use thiserror::Error;
use v4l::buffer::Type;
use v4l::io::mmap::Stream as MmapStream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::{Device, FourCC};

use crate::frame::Frame;
use crate::mjpeg;

/// Pixel formats we decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// Packed YUV 4:2:2.
    Yuyv,
    /// Motion JPEG (Huffman tables may be omitted: Annex K defaults are used).
    Mjpeg,
}

impl PixelFormat {
    fn fourcc(self) -> FourCC {
        match self {
            PixelFormat::Yuyv => FourCC::new(b"YUYV"),
            PixelFormat::Mjpeg => FourCC::new(b"MJPG"),
        }
    }

    /// The format named `name` ("yuyv" or "mjpeg").
    pub fn from_name(name: &str) -> Option<PixelFormat> {
        match name {
            "yuyv" => Some(PixelFormat::Yuyv),
            "mjpeg" => Some(PixelFormat::Mjpeg),
            _ => None,
        }
    }
}

/// What to ask the camera for.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// Stable device path.
    pub path: PathBuf,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Frames per second.
    pub fps: u32,
    /// Pixel format.
    pub format: PixelFormat,
    /// A dequeue waiting longer than this is a stall.
    pub timeout_ms: u32,
}

/// A capture fault.
#[derive(Debug, Error)]
pub enum CaptureError {
    /// Opening or configuring failed.
    #[error("camera {path}: {what}: {source}")]
    Setup {
        /// Device.
        path: PathBuf,
        /// Step.
        what: &'static str,
        /// Cause.
        source: std::io::Error,
    },
    /// The camera refused what was asked.
    #[error("camera {path}: asked for {asked}, the driver set {got}")]
    Refused {
        /// Device.
        path: PathBuf,
        /// Request.
        asked: String,
        /// Answer.
        got: String,
    },
    /// The device is gone (unplugged).
    #[error("camera {path}: disconnected")]
    Disconnected {
        /// Device.
        path: PathBuf,
    },
    /// No frame within the timeout.
    #[error("camera {path}: no frame for {timeout_ms} ms")]
    Timeout {
        /// Device.
        path: PathBuf,
        /// Timeout.
        timeout_ms: u32,
    },
    /// A dequeue failed otherwise.
    #[error("camera {path}: capture: {source}")]
    Io {
        /// Device.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A frame could not be decoded.
    #[error("camera {path}: frame {sequence}: {what}")]
    Decode {
        /// Device.
        path: PathBuf,
        /// Driver sequence.
        sequence: u32,
        /// Why.
        what: String,
    },
}

/// An open, streaming camera.
pub struct Camera {
    cfg: CameraConfig,
    // The stream borrows nothing from the device at run time (it holds its own handle); it is
    // declared first so it is dropped (STREAMOFF, unmap) before the device is closed.
    stream: MmapStream<'static>,
    _device: Device,
    last_checksum: u64,
    frozen_frames: u32,
    interval: (u32, u32),
}

impl std::fmt::Debug for Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Camera").field("cfg", &self.cfg).field("interval", &self.interval).finish()
    }
}

/// Buffers the driver cycles through.
const BUFFERS: u32 = 4;

impl Camera {
    /// Opens and configures the camera; streaming starts with the first [`Camera::next`].
    pub fn open(cfg: CameraConfig) -> Result<Camera, CaptureError> {
        let setup = |what| {
            let path = cfg.path.clone();
            move |source| CaptureError::Setup { path, what, source }
        };
        let device = Device::with_path(&cfg.path).map_err(setup("open"))?;
        let mut fmt = device.format().map_err(setup("VIDIOC_G_FMT"))?;
        fmt.width = cfg.width;
        fmt.height = cfg.height;
        fmt.fourcc = cfg.format.fourcc();
        let got = device.set_format(&fmt).map_err(setup("VIDIOC_S_FMT"))?;
        if got.width != cfg.width || got.height != cfg.height || got.fourcc != cfg.format.fourcc() {
            return Err(CaptureError::Refused {
                path: cfg.path.clone(),
                asked: format!("{}x{} {}", cfg.width, cfg.height, cfg.format.fourcc()),
                got: format!("{}x{} {}", got.width, got.height, got.fourcc),
            });
        }
        let params =
            device.set_params(&v4l::video::capture::Parameters::with_fps(cfg.fps)).map_err(setup("VIDIOC_S_PARM"))?;
        let interval = (params.interval.numerator, params.interval.denominator);
        if interval.0 == 0 || (f64::from(interval.1) / f64::from(interval.0) - f64::from(cfg.fps)).abs() > 0.5 {
            return Err(CaptureError::Refused {
                path: cfg.path.clone(),
                asked: format!("{} fps", cfg.fps),
                got: format!("frame interval {}/{} s", interval.0, interval.1),
            });
        }
        let mut stream =
            MmapStream::with_buffers(&device, Type::VideoCapture, BUFFERS).map_err(setup("VIDIOC_REQBUFS"))?;
        stream.set_timeout(Duration::from_millis(u64::from(cfg.timeout_ms)));
        Ok(Camera { cfg, stream, _device: device, last_checksum: 0, frozen_frames: 0, interval })
    }

    /// The device path.
    pub fn path(&self) -> &Path {
        &self.cfg.path
    }

    /// The frame interval the driver accepted, (numerator, denominator) seconds.
    pub fn interval(&self) -> (u32, u32) {
        self.interval
    }

    /// How many consecutive frames were byte-identical samples of the previous one.
    pub fn frozen_frames(&self) -> u32 {
        self.frozen_frames
    }

    /// Waits for the next frame and decodes it into `out` (same size as configured). The buffer
    /// returned by the previous call goes back to the driver first.
    pub fn next(&mut self, out: &mut Frame) -> Result<(), CaptureError> {
        let path = &self.cfg.path;
        let (buf, meta) = match self.stream.next() {
            Ok(x) => x,
            Err(e) if e.raw_os_error() == Some(libc::ENODEV) => {
                return Err(CaptureError::Disconnected { path: path.clone() });
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                return Err(CaptureError::Timeout { path: path.clone(), timeout_ms: self.cfg.timeout_ms });
            }
            Err(source) => return Err(CaptureError::Io { path: path.clone(), source }),
        };
        let used = &buf[..(meta.bytesused as usize).min(buf.len())];
        let decoded = match self.cfg.format {
            PixelFormat::Yuyv => yuyv_to_rgb(used, self.cfg.width, self.cfg.height, &mut out.rgb),
            PixelFormat::Mjpeg => mjpeg::decode_into(used, self.cfg.width, self.cfg.height, &mut out.rgb),
        };
        decoded.map_err(|what| CaptureError::Decode { path: path.clone(), sequence: meta.sequence, what })?;
        out.width = self.cfg.width;
        out.height = self.cfg.height;
        // V4L2 stamps buffers with CLOCK_MONOTONIC (V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC).
        out.timestamp_ns = meta.timestamp.sec as u64 * 1_000_000_000 + meta.timestamp.usec as u64 * 1000;
        out.sequence = u64::from(meta.sequence);
        let sum = sample_checksum(used);
        self.frozen_frames = if sum == self.last_checksum { self.frozen_frames + 1 } else { 0 };
        self.last_checksum = sum;
        Ok(())
    }
}

/// FNV-1a over every 61st byte: cheap, and any live sensor's noise changes it.
fn sample_checksum(bytes: &[u8]) -> u64 {
    bytes.iter().step_by(61).fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
}

/// YUYV (BT.601, limited range) to packed RGB.
pub fn yuyv_to_rgb(src: &[u8], width: u32, height: u32, rgb: &mut [u8]) -> Result<(), String> {
    let px = width as usize * height as usize;
    if width % 2 != 0 {
        return Err(format!("YUYV width {width} is odd"));
    }
    if src.len() < px * 2 {
        return Err(format!("YUYV buffer has {} bytes, {width}x{height} needs {}", src.len(), px * 2));
    }
    if rgb.len() != px * 3 {
        return Err(format!("RGB buffer has {} bytes, {width}x{height} needs {}", rgb.len(), px * 3));
    }
    let conv = |y: u8, u: i32, v: i32, out: &mut [u8]| {
        let c = (i32::from(y) - 16) * 298;
        out[0] = ((c + 409 * v + 128) >> 8).clamp(0, 255) as u8;
        out[1] = ((c - 100 * u - 208 * v + 128) >> 8).clamp(0, 255) as u8;
        out[2] = ((c + 516 * u + 128) >> 8).clamp(0, 255) as u8;
    };
    for (yuyv, out) in src[..px * 2].chunks_exact(4).zip(rgb.chunks_exact_mut(6)) {
        let (u, v) = (i32::from(yuyv[1]) - 128, i32::from(yuyv[3]) - 128);
        conv(yuyv[0], u, v, &mut out[..3]);
        conv(yuyv[2], u, v, &mut out[3..]);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_white_black_and_red() {
        // white (235,128,128), black (16,128,128) | red in BT.601: Y 81, U 90, V 240.
        let src = [235, 128, 16, 128, 81, 90, 81, 240];
        let mut rgb = [0u8; 12];
        yuyv_to_rgb(&src, 4, 1, &mut rgb).unwrap();
        assert_eq!(&rgb[..6], &[255, 255, 255, 0, 0, 0]);
        assert!(rgb[6] > 250 && rgb[7] < 5 && rgb[8] < 5, "red: {:?}", &rgb[6..9]);
    }

    #[test]
    fn yuyv_refuses_short_buffers() {
        let mut rgb = [0u8; 12];
        let e = yuyv_to_rgb(&[0; 6], 4, 1, &mut rgb).unwrap_err();
        assert!(e.contains("6 bytes") && e.contains("needs 8"), "{e}");
        assert!(yuyv_to_rgb(&[0; 6], 3, 1, &mut [0; 9]).unwrap_err().contains("odd"));
    }

    #[test]
    fn checksum_sees_changes() {
        let a = vec![7u8; 1000];
        let mut b = a.clone();
        b[61 * 3] = 8;
        assert_ne!(sample_checksum(&a), sample_checksum(&b));
    }
}
