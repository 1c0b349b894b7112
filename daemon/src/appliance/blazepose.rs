//! The BlazePose 2D stage of `run`: one worker thread per camera, each with its own multi-person
//! estimator (ONNX Runtime sessions, ROI tracking per person, detector schedule) and frame buffer,
//! all made at start-up. Per frame set the pipeline copies each member's newest frame into its
//! worker's buffer (under the capture lock, so capture is never held up by inference), wakes the
//! workers, and waits for all of them: the cameras' inference runs side by side on the box's cores
//! instead of one after another (on 2 cores about half the wall time of a sequential stage).
//!
//! Each worker's estimator caps its landmark runs per frame (`[pose2d] max_landmark_runs`, staggered
//! by camera index), and the pipeline's urgent hint ([`Pose2dStage::set_urgent`]: persons near the
//! robot) travels in the worker's slot to its estimator before the next frame.
//!
//! Hand-off is a mutex and a condition variable per worker (no channel, no allocation per set). A
//! worker that reports an inference error, or does not answer within [`WORKER_TIMEOUT`], ends the
//! stage: it reports itself absent from then on and the engine holds STOP (model_missing).

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use hal::frame::Frame;

use crate::pose2d::multi::{MultiPoseEstimator, max_wait_frames};
use crate::pose2d::runtime::Pose2dConfig;
use crate::safety::MAX_CAMERAS;
use crate::tracking::{CameraPersons, MAX_PERSONS_PER_CAMERA};

use super::frameset::FrameSet;
use super::shared::Shared;
use super::stage::{Pose2dStage, reset_all};

/// Longest wait for one set's 2D results before the stage is declared failed. Far above any
/// budget: the supervisor's pipeline deadline has stopped the robot long before.
pub const WORKER_TIMEOUT: Duration = Duration::from_secs(5);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Job {
    Idle,
    /// Estimate the buffered frame, stamping the persons with this member time.
    Run(u64),
    Done,
    Failed,
    Quit,
}

struct Slot {
    job: Job,
    frame: Frame,
    persons: CameraPersons,
    /// The pipeline's urgent hint for the last frame's persons, the first `urgent_len` of them.
    urgent: [bool; MAX_PERSONS_PER_CAMERA],
    urgent_len: usize,
}

struct Worker {
    slot: Mutex<Slot>,
    cv: Condvar,
}

impl Worker {
    fn lock(&self) -> MutexGuard<'_, Slot> {
        // A worker that panicked holding the lock leaves the slot as it was: read it anyway.
        self.slot.lock().unwrap_or_else(|e| e.into_inner())
    }
}

fn work(c: usize, w: Arc<Worker>, mut est: MultiPoseEstimator) {
    let mut slot = w.lock();
    loop {
        match slot.job {
            Job::Quit => return,
            Job::Run(ts) => {
                let s = &mut *slot;
                est.set_urgent(&s.urgent[..s.urgent_len]);
                slot.job = match est.estimate(&s.frame) {
                    Ok(_) => {
                        est.write_into(ts, &mut s.persons);
                        Job::Done
                    }
                    Err(e) => {
                        tracing::error!("2D stage: BlazePose failed on camera {c}: {e}; holding STOP (model_missing)");
                        Job::Failed
                    }
                };
                w.cv.notify_all();
            }
            Job::Idle | Job::Done | Job::Failed => {}
        }
        slot = w.cv.wait(slot).unwrap_or_else(|e| e.into_inner());
    }
}

/// BlazePose on the live frames, one worker per camera.
pub struct BlazePose {
    workers: Vec<Arc<Worker>>,
    threads: Vec<JoinHandle<()>>,
    failed: bool,
    max_wait_frames: usize,
}

impl std::fmt::Debug for BlazePose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BlazePose").field("cameras", &self.workers.len()).field("failed", &self.failed).finish()
    }
}

impl BlazePose {
    /// Loads the models once per camera and starts the workers; `width` x `height` is the capture
    /// size; up to `cfg.max_persons` persons are tracked per camera, at most
    /// `cfg.max_landmark_runs` of them run per frame (plus the urgent ones).
    pub fn load(cfg: &Pose2dConfig, cameras: usize, width: u32, height: u32) -> Result<BlazePose> {
        let mut workers = Vec::with_capacity(cameras);
        let mut threads = Vec::with_capacity(cameras);
        let cfg = &cfg.for_cameras(cameras);
        for c in 0..cameras {
            let est = MultiPoseEstimator::for_camera(cfg, c)
                .with_context(|| format!("2D stage: BlazePose for camera {c}"))?;
            let w = Arc::new(Worker {
                slot: Mutex::new(Slot {
                    job: Job::Idle,
                    frame: Frame::new(width, height),
                    persons: CameraPersons::empty(0),
                    urgent: [false; MAX_PERSONS_PER_CAMERA],
                    urgent_len: 0,
                }),
                cv: Condvar::new(),
            });
            let wc = Arc::clone(&w);
            threads.push(
                std::thread::Builder::new()
                    .name(format!("pose2d-{c}"))
                    .spawn(move || work(c, wc, est))
                    .context("2D stage: starting a worker thread")?,
            );
            workers.push(w);
        }
        let max_wait_frames = max_wait_frames(cfg.max_persons, cfg.max_landmark_runs);
        Ok(BlazePose { workers, threads, failed: false, max_wait_frames })
    }

    fn fail(&mut self, set: &FrameSet, out: &mut [CameraPersons; MAX_CAMERAS]) {
        self.failed = true;
        reset_all(set, out);
    }
}

impl Drop for BlazePose {
    fn drop(&mut self) {
        for w in &self.workers {
            w.lock().job = Job::Quit;
            w.cv.notify_all();
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Pose2dStage for BlazePose {
    fn name(&self) -> &'static str {
        "blazepose"
    }
    fn present(&self) -> bool {
        !self.failed
    }
    fn max_wait_frames(&self) -> usize {
        self.max_wait_frames
    }
    fn set_urgent(&mut self, camera: usize, urgent: &[bool]) {
        let Some(w) = self.workers.get(camera) else { return };
        let mut slot = w.lock();
        let n = urgent.len().min(MAX_PERSONS_PER_CAMERA);
        slot.urgent[..n].copy_from_slice(&urgent[..n]);
        slot.urgent_len = n;
    }
    fn detect(&mut self, set: &FrameSet, shared: &Shared, out: &mut [CameraPersons; MAX_CAMERAS]) {
        reset_all(set, out);
        if self.failed {
            return;
        }
        let n = self.workers.len().min(shared.cameras.len());
        let mut started = [false; MAX_CAMERAS];
        for (c, started) in started.iter_mut().enumerate().take(n) {
            let Some(member) = set.members[c] else { continue };
            let Ok(latest) = shared.cameras[c].latest.lock() else { continue };
            let w = &self.workers[c];
            let mut slot = w.lock();
            if !slot.frame.copy_from(&latest) {
                continue;
            }
            slot.job = Job::Run(member.timestamp_ns);
            drop(latest);
            w.cv.notify_all();
            *started = true;
        }
        let deadline = Instant::now() + WORKER_TIMEOUT;
        for c in (0..n).filter(|&c| started[c]) {
            let w = &self.workers[c];
            let mut slot = w.lock();
            while matches!(slot.job, Job::Run(_)) {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    break;
                }
                slot = w.cv.wait_timeout(slot, left).unwrap_or_else(|e| e.into_inner()).0;
            }
            match slot.job {
                Job::Done => {
                    out[c].clone_from(&slot.persons);
                    slot.job = Job::Idle;
                }
                Job::Run(_) => {
                    drop(slot);
                    tracing::error!(
                        "2D stage: camera {c}'s worker gave no result within {WORKER_TIMEOUT:?}; holding STOP (model_missing)"
                    );
                    return self.fail(set, out);
                }
                _ => {
                    drop(slot);
                    return self.fail(set, out);
                }
            }
        }
    }
}
