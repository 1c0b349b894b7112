//! One capture thread per camera: opens the camera by its stable path, streams, decodes each
//! frame into the camera's shared latest frame, tells the pipeline the frame's timestamp, and on
//! an unplug or stall closes the device and tries to reopen it every [`REOPEN_MS`] (a replugged
//! camera comes back by the same by-path name). It beats its heartbeat on every loop, frame or
//! error, so the supervisor can tell a hung thread from a dead camera.

use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::SyncSender;
use std::time::Duration;

use hal::clock::kernel_monotonic_ns;
use hal::frame::Frame;
use hal::v4l2::{Camera, CameraConfig, CaptureError};

use super::frameset::Member;
use super::shared::{DeathFlag, Shared};

/// Wait between reopen attempts, ms.
pub const REOPEN_MS: u64 = 250;

/// A new frame: camera index and its place.
pub type FrameEvent = (usize, Member);

/// Runs camera `index` until shutdown.
pub fn run(index: usize, cfg: CameraConfig, shared: Arc<Shared>, tx: SyncSender<FrameEvent>) {
    let cam = &shared.cameras[index];
    let _dead = DeathFlag(&cam.dead);
    let mut frame = Frame::new(cfg.width, cfg.height);
    let mut last_seq: Option<u64> = None;
    while !shared.shutdown.load(Relaxed) {
        cam.heartbeat_ns.store(kernel_monotonic_ns(), Relaxed);
        let mut camera = match Camera::open(cfg.clone()) {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(camera = %cam.name, "{e}");
                std::thread::sleep(Duration::from_millis(REOPEN_MS));
                continue;
            }
        };
        cam.opens.fetch_add(1, Relaxed);
        tracing::info!(camera = %cam.name, device = %cfg.path.display(), interval = ?camera.interval(), "streaming");
        loop {
            cam.heartbeat_ns.store(kernel_monotonic_ns(), Relaxed);
            if shared.shutdown.load(Relaxed) {
                return;
            }
            match camera.next(&mut frame) {
                Ok(()) => {
                    cam.connected.store(true, Relaxed);
                    // A frame cannot have been captured after it was dequeued. vivid stamps the
                    // nominal time of the frame period, which can lie ahead of now; the engine
                    // rightly refuses poses from the future, so the stamp is capped at now.
                    let now = kernel_monotonic_ns();
                    if frame.timestamp_ns > now {
                        cam.future_stamps.fetch_add(1, Relaxed);
                        frame.timestamp_ns = now;
                    }
                    if let Some(l) = last_seq
                        && frame.sequence > l + 1
                    {
                        cam.dropped.fetch_add(frame.sequence - l - 1, Relaxed);
                    }
                    last_seq = Some(frame.sequence);
                    cam.frozen_frames.store(camera.frozen_frames(), Relaxed);
                    if let Ok(mut latest) = cam.latest.lock() {
                        std::mem::swap(&mut *latest, &mut frame);
                    }
                    let ts = if let Ok(latest) = cam.latest.lock() { latest.timestamp_ns } else { 0 };
                    cam.last_frame_ns.store(ts, Relaxed);
                    cam.frames.fetch_add(1, Relaxed);
                    // A full queue means the pipeline is behind; it reads the latest state anyway.
                    let _ = tx.try_send((index, Member { timestamp_ns: ts, slot: last_seq.unwrap_or(0) as u32 }));
                }
                Err(CaptureError::Decode { .. }) => {
                    // One bad frame: counted, not fatal; a camera sending only bad frames goes stale.
                    cam.dropped.fetch_add(1, Relaxed);
                }
                Err(e) => {
                    tracing::error!(camera = %cam.name, "{e}");
                    cam.connected.store(false, Relaxed);
                    last_seq = None;
                    break;
                }
            }
        }
        drop(camera);
        std::thread::sleep(Duration::from_millis(REOPEN_MS));
    }
}
