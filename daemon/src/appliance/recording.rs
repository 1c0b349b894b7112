//! The on-disk recording format, shared by `hrc-guard record` and the incident records `run`
//! keeps on every STOP, and its reader for replay and training.
//!
//! A recording is a directory:
//!
//! ```text
//! <recording>/
//!   manifest.json        format, version, kind, cameras (name, device, size), fps, stage, totals
//!   seg-000000.hrcs      segments of frame sets, in order
//!   seg-000001.hrcs
//! ```
//!
//! A segment starts with the 8 bytes `HRCSEG01`, then one record per frame set: a little-endian
//! `u32` header length, the header ([`SetHeader`], postcard), then for each camera whose member
//! has a frame (`MemberRecord::frame`), that camera's `width * height * 3` bytes of packed RGB24.
//! A member holds every person the 2D stage reported in that camera (version 2; version 1 held
//! one pose per camera and is still read, as a list of at most one person).
//!
//! Crash safety: every file is written as `<name>.tmp`, fsynced, renamed, and the directory fsynced,
//! so a file that has its final name is complete. A crash loses at most the segment being written
//! (a `.tmp` file the reader reports and skips); `manifest.json` is rewritten the same way at the
//! end with the set count (it is `null` in a recording that was cut off: count the sets instead).

use std::fs::File;
use std::io::{BufReader, BufWriter, ErrorKind, Read, Write};
use std::path::{Path, PathBuf};

use hal::frame::Frame;
use serde::{Deserialize, Serialize};

use crate::skeleton::{Keypoint2D, Pose2D};
use crate::tracking::CameraPersons;

/// `manifest.json`'s `format`.
pub const FORMAT: &str = "hrc-guard-recording";
/// The format version this build writes.
pub const VERSION: u32 = 2;
/// The oldest version this build reads (1: one pose per camera).
pub const OLDEST_VERSION: u32 = 1;
/// First bytes of a segment.
pub const SEGMENT_MAGIC: &[u8; 8] = b"HRCSEG01";
/// A set header larger than this is corrupt (4 cameras with poses take about 2 KiB).
const MAX_HEADER_BYTES: u32 = 1 << 20;

/// One camera in a recording.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Config name.
    pub name: String,
    /// Device (or source file).
    pub device: String,
    /// Frame width, px.
    pub width: u32,
    /// Frame height, px.
    pub height: u32,
}

impl CameraInfo {
    /// Bytes of one RGB24 frame.
    pub fn frame_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }
}

/// What made an incident record.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct IncidentInfo {
    /// When the STOP was seen, monotonic ns.
    pub stop_ns: u64,
    /// Its reason (the CAN reason name, e.g. "camera_fault").
    pub reason: String,
    /// Sets the ring could not take while its spare was being written (0 normally).
    pub sets_skipped: u64,
}

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// [`VERSION`].
    pub version: u32,
    /// "record" or "incident".
    pub kind: String,
    /// Wall-clock creation time, Unix seconds (for people; the data's times are monotonic).
    pub created_unix_s: u64,
    /// Capture rate, Hz.
    pub fps: u32,
    /// "rgb24" when frames are stored, `None` for detections only.
    pub pixel_format: Option<String>,
    /// The 2D stage whose detections are stored ("absent": none).
    pub stage: String,
    /// Cameras, in set-member order.
    pub cameras: Vec<CameraInfo>,
    /// Sets written; `None` until the recording was finished.
    pub sets: Option<u64>,
    /// For an incident record, what triggered it.
    pub incident: Option<IncidentInfo>,
}

impl Manifest {
    /// A new manifest of `kind`.
    pub fn new(kind: &str, fps: u32, frames: bool, stage: &str, cameras: Vec<CameraInfo>) -> Manifest {
        Manifest {
            format: FORMAT.into(),
            version: VERSION,
            kind: kind.into(),
            created_unix_s: unix_now_s(),
            fps,
            pixel_format: frames.then(|| "rgb24".into()),
            stage: stage.into(),
            cameras,
            sets: None,
            incident: None,
        }
    }
}

/// Wall-clock now, Unix seconds.
pub fn unix_now_s() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

/// One stored pose: per joint (x px, y px, confidence), in DESIGN.md's joint order.
pub type PoseRecord = Vec<Option<(f64, f64, f64)>>;

/// One camera's member of a set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemberRecord {
    /// The member's kernel timestamp, ns (what the set was matched on).
    pub timestamp_ns: u64,
    /// The source's sequence number.
    pub sequence: u64,
    /// The stored frame's own stamp, if a frame follows the header for this camera. It is the
    /// camera's newest frame when the set was taken, which can be one frame newer than the member
    /// (the capture threads keep only the newest frame).
    pub frame: Option<FrameStamp>,
    /// Every person the 2D stage reported in this camera (unlabelled, any order), if the
    /// recording keeps detections.
    pub persons: Option<Vec<PoseRecord>>,
    /// Persons the stage found beyond its maximum and did not report.
    pub dropped: u8,
}

impl MemberRecord {
    /// The stored persons as the tracker takes them (at the member's timestamp); more than a
    /// camera reports are counted as dropped.
    pub fn camera_persons(&self) -> CameraPersons {
        let mut cp = CameraPersons::empty(self.timestamp_ns);
        for p in self.persons.iter().flatten() {
            cp.push(pose_from_record(p));
        }
        cp.dropped = cp.dropped.saturating_add(self.dropped);
        cp
    }
}

/// A camera's persons as stored.
pub fn persons_record(cp: &CameraPersons) -> Vec<PoseRecord> {
    cp.persons.iter().map(pose_record).collect()
}

/// Version 1's member: one pose per camera.
#[derive(Debug, Clone, Deserialize)]
struct MemberRecordV1 {
    timestamp_ns: u64,
    sequence: u64,
    frame: Option<FrameStamp>,
    pose: Option<PoseRecord>,
}

#[derive(Debug, Clone, Deserialize)]
struct SetHeaderV1 {
    reference_ns: u64,
    skew_ns: u64,
    state: Option<u8>,
    reason: Option<u8>,
    members: Vec<Option<MemberRecordV1>>,
}

impl From<SetHeaderV1> for SetHeader {
    fn from(h: SetHeaderV1) -> SetHeader {
        let members = h
            .members
            .into_iter()
            .map(|m| {
                m.map(|m| MemberRecord {
                    timestamp_ns: m.timestamp_ns,
                    sequence: m.sequence,
                    frame: m.frame,
                    // Version 1 stored an empty pose for "nobody": that is no person.
                    persons: m.pose.map(|p| if p.iter().any(Option::is_some) { vec![p] } else { Vec::new() }),
                    dropped: 0,
                })
            })
            .collect();
        SetHeader { reference_ns: h.reference_ns, skew_ns: h.skew_ns, state: h.state, reason: h.reason, members }
    }
}

/// A stored frame's own timestamp and sequence number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameStamp {
    /// Kernel timestamp, ns.
    pub timestamp_ns: u64,
    /// The source's sequence number.
    pub sequence: u64,
}

/// One frame set's header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetHeader {
    /// The set's reference time, ns.
    pub reference_ns: u64,
    /// Newest minus oldest member, ns.
    pub skew_ns: u64,
    /// The decision's state code (0 run, 1 warn, 2 stop, as on CAN), if one was made.
    pub state: Option<u8>,
    /// The decision's reason code (as on CAN).
    pub reason: Option<u8>,
    /// Per camera (manifest order): its member, or `None` when it was not in the set.
    pub members: Vec<Option<MemberRecord>>,
}

/// A pose as stored.
pub fn pose_record(p: &Pose2D) -> PoseRecord {
    p.iter().map(|k| k.map(|k| (k.x_px, k.y_px, k.confidence))).collect()
}

/// A stored pose back as a [`Pose2D`].
pub fn pose_from_record(r: &[Option<(f64, f64, f64)>]) -> Pose2D {
    std::array::from_fn(|j| {
        r.get(j).copied().flatten().map(|(x_px, y_px, confidence)| Keypoint2D { x_px, y_px, confidence })
    })
}

/// Writing or reading a recording failed; names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// An I/O error (full disk, unwritable directory, ...).
    #[error("{path}: {what}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The content is not a valid recording.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where.
        what: String,
    },
}

fn io<'a>(path: &'a Path, what: &'static str) -> impl FnOnce(std::io::Error) -> RecordingError + 'a {
    move |source| RecordingError::Io { path: path.to_path_buf(), what, source }
}

fn sync_dir(dir: &Path) -> Result<(), RecordingError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir, "fsync directory"))
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

/// Writes `bytes` to `path` atomically: a temp file, fsync, rename, fsync of the directory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RecordingError> {
    let tmp = tmp_path(path);
    let mut f = File::create(&tmp).map_err(io(&tmp, "create"))?;
    f.write_all(bytes).map_err(io(&tmp, "write"))?;
    f.sync_all().map_err(io(&tmp, "fsync"))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(io(path, "rename into place"))?;
    sync_dir(path.parent().unwrap_or(Path::new(".")))
}

fn segment_name(i: u64) -> String {
    format!("seg-{i:06}.hrcs")
}

struct OpenSegment {
    tmp: PathBuf,
    path: PathBuf,
    out: BufWriter<File>,
    sets: u64,
}

/// Writes one recording; call [`RecordingWriter::finish`] at the end.
#[derive(Debug)]
pub struct RecordingWriter {
    dir: PathBuf,
    manifest: Manifest,
    sets_per_segment: u64,
    segment: Option<OpenSegment>,
    segments: u64,
    sets: u64,
    bytes: u64,
    header: Vec<u8>,
}

impl std::fmt::Debug for OpenSegment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenSegment").field("path", &self.path).field("sets", &self.sets).finish()
    }
}

impl RecordingWriter {
    /// Creates `dir` (it must not exist yet, or be empty) and writes the manifest. A segment is
    /// closed (made durable) every `sets_per_segment` sets.
    pub fn create(dir: &Path, manifest: Manifest, sets_per_segment: u64) -> Result<RecordingWriter, RecordingError> {
        if dir.exists() {
            let mut entries = std::fs::read_dir(dir).map_err(io(dir, "read directory"))?;
            if entries.next().is_some() {
                return Err(RecordingError::Format {
                    path: dir.to_path_buf(),
                    what: "already exists and is not empty (a recording is never overwritten)".into(),
                });
            }
        } else {
            std::fs::create_dir_all(dir).map_err(io(dir, "create directory"))?;
        }
        let w = RecordingWriter {
            dir: dir.to_path_buf(),
            manifest,
            sets_per_segment: sets_per_segment.max(1),
            segment: None,
            segments: 0,
            sets: 0,
            bytes: 0,
            header: Vec::with_capacity(4096),
        };
        w.write_manifest()?;
        Ok(w)
    }

    fn write_manifest(&self) -> Result<(), RecordingError> {
        let path = self.dir.join("manifest.json");
        let text = serde_json::to_vec_pretty(&self.manifest)
            .map_err(|e| RecordingError::Format { path: path.clone(), what: e.to_string() })?;
        write_atomic(&path, &text)
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Sets written so far.
    pub fn sets(&self) -> u64 {
        self.sets
    }

    /// Bytes written so far (segments).
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Appends one set; `frames[c]` is camera `c`'s RGB24 frame when its member says it has one.
    pub fn write_set(&mut self, header: &SetHeader, frames: &[Option<&[u8]>]) -> Result<(), RecordingError> {
        let cams = &self.manifest.cameras;
        if header.members.len() != cams.len() {
            return Err(RecordingError::Format {
                path: self.dir.clone(),
                what: format!("a set with {} members for {} cameras", header.members.len(), cams.len()),
            });
        }
        for (c, m) in header.members.iter().enumerate() {
            let has = m.as_ref().is_some_and(|m| m.frame.is_some());
            let given = frames.get(c).copied().flatten();
            match (has, given) {
                (false, None) => {}
                (true, Some(f)) if f.len() == cams[c].frame_bytes() => {}
                _ => {
                    return Err(RecordingError::Format {
                        path: self.dir.clone(),
                        what: format!(
                            "camera {}: frame given {} / announced {has}, or not {}x{} RGB24",
                            cams[c].name,
                            given.is_some(),
                            cams[c].width,
                            cams[c].height
                        ),
                    });
                }
            }
        }
        if self.segment.is_none() {
            let path = self.dir.join(segment_name(self.segments));
            let tmp = tmp_path(&path);
            let f = File::create(&tmp).map_err(io(&tmp, "create"))?;
            // Small writes: each system call copies little, so it holds a CPU for a short while only.
            let mut out = BufWriter::with_capacity(64 << 10, f);
            out.write_all(SEGMENT_MAGIC).map_err(io(&tmp, "write"))?;
            self.bytes += SEGMENT_MAGIC.len() as u64;
            self.segment = Some(OpenSegment { tmp, path, out, sets: 0 });
        }
        self.header.clear();
        let header_bytes = postcard::to_extend(header, std::mem::take(&mut self.header))
            .map_err(|e| RecordingError::Format { path: self.dir.clone(), what: format!("encode set: {e}") })?;
        self.header = header_bytes;
        let seg = self.segment.as_mut().expect("opened above");
        let w = &mut seg.out;
        let tmp = &seg.tmp;
        w.write_all(&(self.header.len() as u32).to_le_bytes()).map_err(io(tmp, "write"))?;
        w.write_all(&self.header).map_err(io(tmp, "write"))?;
        self.bytes += 4 + self.header.len() as u64;
        for f in frames.iter().flatten() {
            w.write_all(f).map_err(io(tmp, "write"))?;
            self.bytes += f.len() as u64;
        }
        seg.sets += 1;
        self.sets += 1;
        if seg.sets >= self.sets_per_segment {
            self.close_segment()?;
        }
        Ok(())
    }

    fn close_segment(&mut self) -> Result<(), RecordingError> {
        let Some(seg) = self.segment.take() else { return Ok(()) };
        let f = seg.out.into_inner().map_err(|e| RecordingError::Io {
            path: seg.tmp.clone(),
            what: "write",
            source: e.into_error(),
        })?;
        f.sync_all().map_err(io(&seg.tmp, "fsync"))?;
        drop(f);
        std::fs::rename(&seg.tmp, &seg.path).map_err(io(&seg.path, "rename into place"))?;
        sync_dir(&self.dir)?;
        self.segments += 1;
        Ok(())
    }

    /// Closes the last segment and rewrites the manifest with the totals.
    pub fn finish(mut self) -> Result<Manifest, RecordingError> {
        self.close_segment()?;
        self.manifest.sets = Some(self.sets);
        self.write_manifest()?;
        Ok(self.manifest)
    }
}

/// One set read back.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadSet {
    /// Its header.
    pub header: SetHeader,
    /// Per camera, its frame if stored (with the frame's own timestamp and sequence).
    pub frames: Vec<Option<Frame>>,
}

/// A recording opened for reading.
#[derive(Debug)]
pub struct RecordingReader {
    dir: PathBuf,
    manifest: Manifest,
    segments: Vec<PathBuf>,
    incomplete: Vec<PathBuf>,
}

impl RecordingReader {
    /// Opens `dir`: reads and checks the manifest, lists the segments.
    pub fn open(dir: &Path) -> Result<RecordingReader, RecordingError> {
        let mpath = dir.join("manifest.json");
        let text = std::fs::read(&mpath).map_err(io(&mpath, "read"))?;
        let manifest: Manifest = serde_json::from_slice(&text)
            .map_err(|e| RecordingError::Format { path: mpath.clone(), what: e.to_string() })?;
        if manifest.format != FORMAT || !(OLDEST_VERSION..=VERSION).contains(&manifest.version) {
            return Err(RecordingError::Format {
                path: mpath,
                what: format!(
                    "format {} version {}: this build reads {FORMAT} versions {OLDEST_VERSION} to {VERSION}",
                    manifest.format, manifest.version
                ),
            });
        }
        let mut segments = Vec::new();
        let mut incomplete = Vec::new();
        for e in std::fs::read_dir(dir).map_err(io(dir, "read directory"))? {
            let p = e.map_err(io(dir, "read directory"))?.path();
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if name.starts_with("seg-") && name.ends_with(".hrcs") {
                segments.push(p);
            } else if name.ends_with(".tmp") {
                incomplete.push(p);
            }
        }
        segments.sort();
        Ok(RecordingReader { dir: dir.to_path_buf(), manifest, segments, incomplete })
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Complete segments, in order.
    pub fn segments(&self) -> &[PathBuf] {
        &self.segments
    }

    /// Files a crash left unfinished (skipped).
    pub fn incomplete(&self) -> &[PathBuf] {
        &self.incomplete
    }

    /// Reads every set, in order.
    pub fn read_all(&self) -> Result<Vec<ReadSet>, RecordingError> {
        let mut out = Vec::new();
        self.for_each(|s| {
            out.push(s);
            Ok(())
        })?;
        Ok(out)
    }

    /// Calls `f` on every set, in order (a long recording need not fit in memory).
    pub fn for_each(&self, mut f: impl FnMut(ReadSet) -> Result<(), RecordingError>) -> Result<u64, RecordingError> {
        let mut n = 0;
        for seg in &self.segments {
            let file = File::open(seg).map_err(io(seg, "open"))?;
            let mut r = BufReader::with_capacity(1 << 20, file);
            let mut magic = [0u8; 8];
            r.read_exact(&mut magic).map_err(io(seg, "read"))?;
            if &magic != SEGMENT_MAGIC {
                return Err(RecordingError::Format { path: seg.clone(), what: "not a segment (bad magic)".into() });
            }
            let mut k = 0u64;
            loop {
                let mut len = [0u8; 4];
                match r.read_exact(&mut len) {
                    Ok(()) => {}
                    Err(e) if e.kind() == ErrorKind::UnexpectedEof => break,
                    Err(e) => return Err(io(seg, "read")(e)),
                }
                let bad = |what: String| RecordingError::Format { path: seg.clone(), what: format!("set {k}: {what}") };
                let len = u32::from_le_bytes(len);
                if len > MAX_HEADER_BYTES {
                    return Err(bad(format!("header of {len} bytes")));
                }
                let mut hb = vec![0u8; len as usize];
                r.read_exact(&mut hb).map_err(|e| bad(format!("truncated header ({e})")))?;
                let header: SetHeader = if self.manifest.version == 1 {
                    postcard::from_bytes::<SetHeaderV1>(&hb).map(SetHeader::from)
                } else {
                    postcard::from_bytes(&hb)
                }
                .map_err(|e| bad(format!("header: {e}")))?;
                if header.members.len() != self.manifest.cameras.len() {
                    return Err(bad(format!(
                        "{} members, the manifest has {} cameras",
                        header.members.len(),
                        self.manifest.cameras.len()
                    )));
                }
                let mut frames = Vec::with_capacity(header.members.len());
                for (c, m) in header.members.iter().enumerate() {
                    let frame = match m {
                        Some(MemberRecord { frame: Some(stamp), .. }) => {
                            let cam = &self.manifest.cameras[c];
                            let mut fr = Frame::new(cam.width, cam.height);
                            r.read_exact(&mut fr.rgb)
                                .map_err(|e| bad(format!("camera {}: truncated frame ({e})", cam.name)))?;
                            fr.timestamp_ns = stamp.timestamp_ns;
                            fr.sequence = stamp.sequence;
                            Some(fr)
                        }
                        _ => None,
                    };
                    frames.push(frame);
                }
                f(ReadSet { header, frames })?;
                k += 1;
                n += 1;
            }
        }
        if let Some(want) = self.manifest.sets
            && want != n
        {
            return Err(RecordingError::Format {
                path: self.dir.join("manifest.json"),
                what: format!("says {want} sets, the segments hold {n}"),
            });
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cams() -> Vec<CameraInfo> {
        vec![
            CameraInfo { name: "a".into(), device: "/dev/a".into(), width: 4, height: 2 },
            CameraInfo { name: "b".into(), device: "/dev/b".into(), width: 2, height: 2 },
        ]
    }

    fn person(x: f64) -> Pose2D {
        std::array::from_fn(|j| (j % 4 != 0).then_some(Keypoint2D { x_px: x + j as f64, y_px: 2.0, confidence: 0.5 }))
    }

    fn header(i: u64, frame_b: bool) -> SetHeader {
        let m = |ts: u64, fr: bool| MemberRecord {
            timestamp_ns: ts,
            sequence: i,
            frame: fr.then_some(FrameStamp { timestamp_ns: ts + 1, sequence: i + 1 }),
            persons: Some(vec![pose_record(&person(i as f64)); (i % 3) as usize]),
            dropped: (i % 2) as u8,
        };
        SetHeader {
            reference_ns: i * 100,
            skew_ns: 3,
            state: Some(2),
            reason: Some(5),
            members: vec![Some(m(i * 100, true)), frame_b.then(|| m(i * 100 + 3, true))],
        }
    }

    #[test]
    fn writes_and_reads_back_across_segments() {
        let dir = tempfile::tempdir().unwrap();
        let rec = dir.path().join("r");
        let mut w = RecordingWriter::create(&rec, Manifest::new("record", 15, true, "absent", cams()), 2).unwrap();
        let fa: Vec<u8> = (0..24).collect();
        let fb: Vec<u8> = (100..112).collect();
        for i in 0..5 {
            let b = i % 2 == 0;
            w.write_set(&header(i, b), &[Some(&fa), b.then_some(&fb[..])]).unwrap();
        }
        let m = w.finish().unwrap();
        assert_eq!(m.sets, Some(5));
        let r = RecordingReader::open(&rec).unwrap();
        assert_eq!(r.segments().len(), 3, "2 + 2 + 1 sets");
        let sets = r.read_all().unwrap();
        assert_eq!(sets.len(), 5);
        for (i, s) in sets.iter().enumerate() {
            assert_eq!(s.header, header(i as u64, i % 2 == 0));
            assert_eq!(s.frames[0].as_ref().unwrap().rgb, fa);
            assert_eq!(s.frames[1].as_ref().map(|f| f.rgb.clone()), (i % 2 == 0).then(|| fb.clone()));
        }
    }

    #[test]
    fn a_cut_off_recording_keeps_its_closed_segments_and_a_corrupt_one_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let rec = dir.path().join("r");
        let mut w = RecordingWriter::create(&rec, Manifest::new("record", 15, true, "absent", cams()), 2).unwrap();
        let fa = vec![7u8; 24];
        for i in 0..3 {
            w.write_set(&header(i, false), &[Some(&fa), None]).unwrap();
        }
        // "Crash": the writer is dropped without finish; the third set sits in a .tmp segment.
        drop(w);
        let r = RecordingReader::open(&rec).unwrap();
        assert_eq!(r.manifest().sets, None);
        assert_eq!(r.incomplete().len(), 1);
        assert_eq!(r.read_all().unwrap().len(), 2, "the closed segment survives");
        // Truncate the closed segment in the middle of a frame.
        let seg = &r.segments()[0];
        let len = std::fs::metadata(seg).unwrap().len();
        std::fs::OpenOptions::new().write(true).open(seg).unwrap().set_len(len - 5).unwrap();
        let e = r.read_all().unwrap_err().to_string();
        assert!(e.contains("seg-000000.hrcs") && e.contains("set 1") && e.contains("truncated frame"), "{e}");
    }

    #[test]
    fn refuses_to_overwrite_and_names_an_unwritable_place() {
        let dir = tempfile::tempdir().unwrap();
        let m = || Manifest::new("record", 15, false, "absent", cams());
        std::fs::write(dir.path().join("x"), b"keep").unwrap();
        let e = RecordingWriter::create(dir.path(), m(), 1).unwrap_err().to_string();
        assert!(e.contains("not empty"), "{e}");
        // A directory below a regular file cannot be made, even by root.
        let bad = dir.path().join("x").join("rec");
        let e = RecordingWriter::create(&bad, m(), 1).unwrap_err().to_string();
        assert!(e.contains("x/rec") && e.contains("create directory"), "{e}");
        assert_eq!(std::fs::read(dir.path().join("x")).unwrap(), b"keep");
        let mut w = RecordingWriter::create(&dir.path().join("ok"), m(), 1).unwrap();
        let bad_set = SetHeader { members: vec![None], ..header(0, false) };
        assert!(w.write_set(&bad_set, &[None]).unwrap_err().to_string().contains("1 members for 2 cameras"));
    }

    #[test]
    fn a_version_1_recording_reads_as_one_person_per_camera() {
        #[derive(Serialize)]
        struct M1 {
            timestamp_ns: u64,
            sequence: u64,
            frame: Option<FrameStamp>,
            pose: Option<PoseRecord>,
        }
        #[derive(Serialize)]
        struct H1 {
            reference_ns: u64,
            skew_ns: u64,
            state: Option<u8>,
            reason: Option<u8>,
            members: Vec<Option<M1>>,
        }
        let dir = tempfile::tempdir().unwrap();
        let rec = dir.path().join("v1");
        std::fs::create_dir(&rec).unwrap();
        let mut m = Manifest::new("record", 15, false, "recorded", cams());
        m.version = 1;
        m.sets = Some(1);
        std::fs::write(rec.join("manifest.json"), serde_json::to_vec(&m).unwrap()).unwrap();
        let p = pose_record(&person(1.0));
        let empty = pose_record(&crate::skeleton::EMPTY_POSE2D);
        let h = H1 {
            reference_ns: 5,
            skew_ns: 0,
            state: None,
            reason: None,
            members: vec![
                Some(M1 { timestamp_ns: 5, sequence: 0, frame: None, pose: Some(p.clone()) }),
                Some(M1 { timestamp_ns: 6, sequence: 0, frame: None, pose: Some(empty) }),
            ],
        };
        let hb = postcard::to_allocvec(&h).unwrap();
        let mut seg = SEGMENT_MAGIC.to_vec();
        seg.extend_from_slice(&(hb.len() as u32).to_le_bytes());
        seg.extend_from_slice(&hb);
        std::fs::write(rec.join("seg-000000.hrcs"), seg).unwrap();
        let sets = RecordingReader::open(&rec).unwrap().read_all().unwrap();
        let members = &sets[0].header.members;
        assert_eq!(members[0].as_ref().unwrap().persons, Some(vec![p]));
        assert_eq!(members[1].as_ref().unwrap().persons, Some(vec![]), "an empty v1 pose is nobody");
        let cp = members[0].as_ref().unwrap().camera_persons();
        assert_eq!((cp.timestamp_ns, cp.persons.len(), cp.dropped), (5, 1, 0));
        m.version = 3;
        std::fs::write(rec.join("manifest.json"), serde_json::to_vec(&m).unwrap()).unwrap();
        let e = RecordingReader::open(&rec).unwrap_err().to_string();
        assert!(e.contains("version 3") && e.contains("versions 1 to 2"), "{e}");
    }
}
