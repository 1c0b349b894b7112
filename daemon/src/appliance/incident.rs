//! Incident records: on every STOP, `run` keeps the last seconds of input (frame sets with their
//! frames, 2D detections and decisions) as a recording ([`super::recording`]).
//!
//! Two rings of the last N seconds of sets are allocated at start-up. The pipeline fills the
//! active one (copies into buffers that already exist: no allocation, no disk). When the output
//! state goes to STOP it swaps in the spare ring and hands the full one to the writer thread over
//! a bounded channel (`try_send`/`try_recv`: it never waits); the writer writes it out as
//! `<dir>/incident-<unix s>-<monotonic ms>-<reason>/` (built under a `.tmp-` name, fsynced,
//! renamed), empties it and gives it back as the spare. A STOP while the spare is still being
//! written is counted (`hrc_incidents_skipped_total`) and recorded on: nothing is lost from the
//! active ring. The writer runs at nice 19 (background work: it yields to the capture threads
//! and the pipeline, the output thread is SCHED_FIFO anyway). A failed write is logged and counted (`hrc_incident_errors_total`); it never
//! touches the safety decision.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use hal::can::{Reason, SafetyMessage, WireState};

use crate::safety::MAX_CAMERAS;
use crate::tracking::CameraPersons;

use super::frameset::{FrameSet, Member};
use super::pixels::PixelArena;
use super::recording::{
    CameraInfo, FrameStamp, IncidentInfo, Manifest, MemberRecord, RecordingWriter, SetHeader, persons_record,
    unix_now_s,
};
use super::shared::Shared;

/// `[incident]` of the appliance config, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct IncidentSettings {
    /// Where incident records go (created if missing).
    pub dir: PathBuf,
    /// Seconds of input kept before each STOP.
    pub seconds: f64,
    /// Keep the frames' pixels too (else sets, detections and decisions only).
    pub frames: bool,
}

#[derive(Debug)]
struct Slot {
    reference_ns: u64,
    skew_ns: u64,
    members: [Option<Member>; MAX_CAMERAS],
    poses: [CameraPersons; MAX_CAMERAS],
    state: u8,
    reason: u8,
    /// Per camera: the timestamp and sequence number of its newest frame when the set was taken,
    /// whose pixels are this slot's in the ring's [`PixelArena`] (when `frame_ok`).
    stamps: [FrameStamp; MAX_CAMERAS],
    frame_ok: [bool; MAX_CAMERAS],
}

/// A fixed ring of the last sets; every buffer is made by [`Ring::new`].
#[derive(Debug)]
pub struct Ring {
    slots: Vec<Slot>,
    /// Slot `k`'s frames: one mapping on huge pages, so that a killed daemon's memory is torn down
    /// quickly (see [`super::pixels`]).
    pixels: PixelArena,
    head: usize,
    len: usize,
}

impl Ring {
    /// `capacity` sets of `cameras`; with `frames`, one RGB buffer per camera per set, all
    /// committed now (an error when the memory cannot be mapped).
    pub fn new(capacity: usize, cameras: &[CameraInfo], frames: bool) -> std::io::Result<Ring> {
        let capacity = capacity.max(1);
        let lens: Vec<usize> =
            if frames { cameras.iter().take(MAX_CAMERAS).map(CameraInfo::frame_bytes).collect() } else { Vec::new() };
        let pixels = PixelArena::new(capacity, &lens)?;
        let slots = (0..capacity)
            .map(|_| Slot {
                reference_ns: 0,
                skew_ns: 0,
                members: [None; MAX_CAMERAS],
                poses: std::array::from_fn(|_| CameraPersons::empty(0)),
                state: 0,
                reason: 0,
                stamps: [FrameStamp { timestamp_ns: 0, sequence: 0 }; MAX_CAMERAS],
                frame_ok: [false; MAX_CAMERAS],
            })
            .collect();
        Ok(Ring { slots, pixels, head: 0, len: 0 })
    }

    /// The pixel memory (for its huge-page figures).
    pub fn pixels(&self) -> &PixelArena {
        &self.pixels
    }

    /// Sets held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Capacity, sets.
    pub fn capacity(&self) -> usize {
        self.slots.len()
    }

    /// Bytes of frame buffers this ring holds.
    pub fn frame_bytes(&self) -> usize {
        self.pixels.frame_bytes()
    }

    /// Forgets every set (buffers kept).
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    /// Takes `set` with its persons, the decision and (if kept) each member camera's newest frame,
    /// over the oldest set when full. Allocates nothing.
    pub fn push(&mut self, set: &FrameSet, poses: &[CameraPersons; MAX_CAMERAS], msg: &SafetyMessage, shared: &Shared) {
        let cap = self.slots.len();
        let k = self.head;
        let slot = &mut self.slots[k];
        slot.reference_ns = set.reference_ns;
        slot.skew_ns = set.skew_ns;
        slot.members = set.members;
        slot.poses.clone_from(poses);
        slot.state = msg.state as u8;
        slot.reason = msg.reason as u8;
        slot.frame_ok = [false; MAX_CAMERAS];
        for c in 0..MAX_CAMERAS {
            if set.members[c].is_none() {
                continue;
            }
            let Some(buf) = self.pixels.frame_mut(k, c) else { continue };
            let Some(cam) = shared.cameras.get(c) else { continue };
            let Ok(latest) = cam.latest.lock() else { continue };
            // A frame of another size (a camera reopened at another mode) is not kept.
            if latest.rgb.len() == buf.len() {
                buf.copy_from_slice(&latest.rgb);
                slot.stamps[c] = FrameStamp { timestamp_ns: latest.timestamp_ns, sequence: latest.sequence };
                slot.frame_ok[c] = true;
            }
        }
        self.head = (self.head + 1) % cap;
        self.len = (self.len + 1).min(cap);
    }

    /// Writes the held sets, oldest first, to `w`.
    pub fn write_to(&self, w: &mut RecordingWriter) -> Result<(), super::recording::RecordingError> {
        let cap = self.slots.len();
        let n = w.manifest().cameras.len();
        let start = (self.head + cap - self.len) % cap;
        for k in 0..self.len {
            let i = (start + k) % cap;
            let s = &self.slots[i];
            let members = (0..n)
                .map(|c| {
                    s.members[c].map(|m| MemberRecord {
                        timestamp_ns: m.timestamp_ns,
                        sequence: u64::from(m.slot),
                        frame: s.frame_ok[c].then_some(s.stamps[c]),
                        persons: Some(persons_record(&s.poses[c])),
                        dropped: s.poses[c].dropped,
                    })
                })
                .collect();
            let header = SetHeader {
                reference_ns: s.reference_ns,
                skew_ns: s.skew_ns,
                state: Some(s.state),
                reason: Some(s.reason),
                members,
            };
            let frames: Vec<Option<&[u8]>> =
                (0..n).map(|c| if s.frame_ok[c] { self.pixels.frame(i, c) } else { None }).collect();
            w.write_set(&header, &frames)?;
        }
        Ok(())
    }
}

struct Full {
    ring: Box<Ring>,
    stop_ns: u64,
    reason: &'static str,
    skipped: u64,
}

/// The pipeline's side of the incident records.
pub struct IncidentRecorder {
    active: Box<Ring>,
    spare_rx: Receiver<Box<Ring>>,
    full_tx: SyncSender<Full>,
    was_stop: bool,
    skipped_since: u64,
}

impl std::fmt::Debug for IncidentRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IncidentRecorder").field("capacity", &self.active.capacity()).finish()
    }
}

impl IncidentRecorder {
    /// Allocates both rings for `seconds * fps` sets and starts the writer thread.
    pub fn start(
        settings: &IncidentSettings,
        manifest: Manifest,
        shared: Arc<Shared>,
    ) -> std::io::Result<IncidentRecorder> {
        let capacity = (settings.seconds * f64::from(manifest.fps)).ceil().max(1.0) as usize;
        let active = Box::new(Ring::new(capacity, &manifest.cameras, settings.frames)?);
        let spare = Box::new(Ring::new(capacity, &manifest.cameras, settings.frames)?);
        let huge = |r: &Ring| r.pixels().huge_bytes().unwrap_or(0);
        tracing::info!(
            sets = capacity,
            mib = 2.0 * active.frame_bytes() as f64 / (1 << 20) as f64,
            huge_page_mib = (huge(&active) + huge(&spare)) as f64 / (1 << 20) as f64,
            dir = %settings.dir.display(),
            "incident records: the last {} s before every STOP",
            settings.seconds
        );
        let (spare_tx, spare_rx) = sync_channel(1);
        let (full_tx, full_rx) = sync_channel(1);
        spare_tx.send(spare).expect("the receiver is here");
        let dir = settings.dir.clone();
        std::thread::Builder::new()
            .name("incidents".into())
            .spawn(move || writer(dir, manifest, shared, full_rx, spare_tx))?;
        Ok(IncidentRecorder { active, spare_rx, full_tx, was_stop: true, skipped_since: 0 })
    }

    /// Sets in the active ring.
    pub fn held(&self) -> usize {
        self.active.len()
    }

    /// Records a set into the active ring.
    pub fn record(
        &mut self,
        set: &FrameSet,
        poses: &[CameraPersons; MAX_CAMERAS],
        msg: &SafetyMessage,
        shared: &Shared,
    ) {
        self.active.push(set, poses, msg, shared);
    }

    /// Called every cycle with the state now; on a change to STOP hands the ring to the writer.
    /// Never waits, never allocates.
    pub fn observe(&mut self, msg: &SafetyMessage, now_ns: u64, shared: &Shared) {
        let stop = msg.state == WireState::Stop;
        // A shutdown is not an incident (and the process would end before the write).
        if stop && !self.was_stop && !self.active.is_empty() && msg.reason != Reason::Shutdown {
            match self.spare_rx.try_recv() {
                Ok(mut spare) => {
                    std::mem::swap(&mut self.active, &mut spare);
                    let full =
                        Full { ring: spare, stop_ns: now_ns, reason: msg.reason.name(), skipped: self.skipped_since };
                    self.skipped_since = 0;
                    if let Err(e) = self.full_tx.try_send(full) {
                        // The writer is gone (it never should be): keep the ring, count it.
                        let full = match e {
                            std::sync::mpsc::TrySendError::Full(f) | std::sync::mpsc::TrySendError::Disconnected(f) => {
                                f
                            }
                        };
                        self.active = full.ring;
                        shared.incident_errors.fetch_add(1, Relaxed);
                    }
                }
                Err(_) => {
                    // The previous incident is still being written.
                    shared.incidents_skipped.fetch_add(1, Relaxed);
                    self.skipped_since += 1;
                }
            }
        }
        self.was_stop = stop;
    }
}

fn writer(
    dir: PathBuf,
    template: Manifest,
    shared: Arc<Shared>,
    full_rx: Receiver<Full>,
    spare_tx: SyncSender<Box<Ring>>,
) {
    super::realtime::lower_to_background("incidents");
    while let Ok(mut full) = full_rx.recv() {
        let name = format!("incident-{}-{}-{}", unix_now_s(), full.stop_ns / 1_000_000, full.reason);
        match write_incident(&dir, &name, &template, &full) {
            Ok(sets) => {
                shared.incidents_written.fetch_add(1, Relaxed);
                tracing::info!(sets, "incident record {}", dir.join(&name).display());
            }
            Err(e) => {
                shared.incident_errors.fetch_add(1, Relaxed);
                tracing::error!("incident record {name} not written: {e:#}");
            }
        }
        full.ring.clear();
        if spare_tx.send(full.ring).is_err() {
            return;
        }
    }
}

fn write_incident(
    dir: &std::path::Path,
    name: &str,
    template: &Manifest,
    full: &Full,
) -> Result<u64, super::recording::RecordingError> {
    use super::recording::RecordingError;
    std::fs::create_dir_all(dir).map_err(|source| RecordingError::Io {
        path: dir.to_path_buf(),
        what: "create directory",
        source,
    })?;
    let tmp = dir.join(format!(".tmp-{name}"));
    let mut m = template.clone();
    m.kind = "incident".into();
    m.created_unix_s = unix_now_s();
    m.incident = Some(IncidentInfo { stop_ns: full.stop_ns, reason: full.reason.into(), sets_skipped: full.skipped });
    let mut w = RecordingWriter::create(&tmp, m, u64::MAX)?;
    full.ring.write_to(&mut w)?;
    let m = w.finish()?;
    let path = dir.join(name);
    std::fs::rename(&tmp, &path).map_err(|source| RecordingError::Io {
        path: path.clone(),
        what: "rename into place",
        source,
    })?;
    std::fs::File::open(dir).and_then(|d| d.sync_all()).map_err(|source| RecordingError::Io {
        path: dir.to_path_buf(),
        what: "fsync directory",
        source,
    })?;
    Ok(m.sets.unwrap_or(0))
}
