//! Several people per camera: the detector's whole list, not just its best, each person with its
//! own tracked ROI, and the schedule of landmark runs over them. A tracked ROI's landmark run
//! gives this frame's person and its next ROI (from this frame's auxiliary landmarks, as in
//! single-person tracking); two tracked persons whose joints converged onto the same body, or a
//! skeleton fitted onto a piece of another body, are merged into the older one.
//!
//! Landmark runs per frame are capped (`max_landmark_runs`, 0 = no cap): the landmark model is
//! most of the stage's cost (one run per person), so without a cap the frame's cost grows with the
//! number of people in view. When more persons are tracked than the cap, [`select_runs`] picks
//! the slots whose last run is oldest (staleness round-robin; ties by the track's age, rotated by
//! the camera's index so that the cameras of a rig do not all skip the same person on the same
//! frame), and a slot waits at most [`max_wait_frames`] frames. A deferred slot keeps its ROI
//! and stays tracked: it is not reported on that frame (the 3D tracker gets one view fewer of that
//! person), a detection centred on its ROI is still that person, and a person run this frame that
//! is the same body as an older deferred slot's last pose is merged into it. Slots the pipeline
//! marks urgent ([`MultiPoseEstimator::set_urgent`]: a person within reach of a WARN or STOP, or
//! one the tracker has not accounted for) are run on every frame, and so is a slot on its first
//! [`NEW_SLOT_FRAMES`] frames (the tracker confirms a person seen in consecutive sets); they count
//! against the cap, and the others share what is left of it, at least one run a frame.
//!
//! The detector looks at "squares": the whole frame (letterboxed, as the single-person path) and
//! a grid of tiles of `detector_tile_px` (a person at the back of the room is too small for the
//! detector in the whole 1080x1920 frame: the Pose2Sim demo's bystander is found only in a tile).
//! On the first frame (and after [`MultiPoseEstimator::reset`]) it runs on every square. When
//! nobody is tracked or a tracked person was lost on this frame, it runs on the whole frame and one
//! tile in turn; otherwise every `detect_every_frames` frames on one square in turn (the whole
//! frame every other time; on that frame a cap of 2 or more leaves one landmark run fewer, since
//! the detector costs about one: with 3 people at cap 2 the frame sets of that turn were all over
//! the stage's 80 ms budget in `run_stage_4cams`, 40 of 40, the others 2-19 of 156), so that no
//! frame costs more than its landmark runs plus two detector runs. A detection centred on a
//! tracked person's ROI (reported or deferred) is that person. New persons get landmark runs
//! while fewer than `max_persons` are tracked; detections beyond that are counted as dropped and
//! stay counted until their square is looked at again, which the tracker turns into an `Overflow`
//! doubt (someone is in view whom nobody looks at: STOP).
//!
//! Every buffer is sized at start-up (slots and output lists hold `max_persons`, the detection list
//! holds [`DETECTIONS_CAPACITY`], the per-square counts [`MAX_SQUARES`], the schedule's scratch
//! [`MAX_PERSONS_PER_CAMERA`]); what ONNX Runtime allocates inside `Session::run` is its own.

use hal::frame::Image;

use super::roi::Roi;
use super::warp::{self, Border, RectPx};
use super::{Person, Pose2dConfig, Pose2dError, PoseEstimator, anchors::DETECTOR_INPUT_PX};
use crate::skeleton::NUM_JOINTS;
use crate::tracking::{CameraPersons, MAX_PERSONS_PER_CAMERA};

/// Most detector squares (the whole frame and the tiles).
pub const MAX_SQUARES: usize = 64;
/// Detections one detector run may hold without growing its list.
pub const DETECTIONS_CAPACITY: usize = 64;

/// A detection whose ROI centre is within this fraction of a tracked ROI's side from that ROI's
/// centre is the tracked person (the ROI side is about 1.25 body heights, so 0.2 is about a quarter
/// of a body height: two different people that close overlap most of their bodies anyway).
const SAME_PERSON_CENTRE_FRAC: f32 = 0.2;
/// Two persons whose confident joints lie, on median, within this fraction of the body's size
/// (bounding-box diagonal) of each other are one body seen twice.
const SAME_BODY_JOINT_FRAC: f64 = 0.08;
/// A smaller person with this fraction of its joints on a larger person's bones is a part of it.
const PART_OF_JOINT_FRAC: f64 = 0.8;
/// "On a bone": within this fraction of the larger body's size (joint box diagonal).
const PART_OF_BONE_FRAC: f64 = 0.05;
/// A slot is run on every frame, over the cap, for this many frames after the detector found it:
/// the tracker confirms a person only once seen in 2 consecutive frame sets by >= 2 cameras, so a
/// newcomer run every other frame would stay an unconfirmed doubt (a STOP near the robot); 3 also
/// leaves a frame of slack.
pub const NEW_SLOT_FRAMES: u64 = 3;
/// Joints below this confidence are not compared.
const JOINT_MIN_CONFIDENCE: f64 = 0.3;

/// What the multi-person estimator did, for logs and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MultiCounters {
    /// Frames processed.
    pub frames: u64,
    /// Detector runs.
    pub detector_runs: u64,
    /// Landmark model runs.
    pub landmark_runs: u64,
    /// Persons reported, summed over frames.
    pub persons: u64,
    /// Most persons reported on one frame.
    pub max_persons_in_frame: u64,
    /// Tracked persons lost (landmark presence too low or ROI unusable).
    pub lost: u64,
    /// Tracked or new persons merged into another because they were the same body.
    pub merged: u64,
    /// Detections over `max_persons`, summed over frames.
    pub dropped: u64,
    /// Landmark runs on tracked ROIs (the rest of `landmark_runs` are on the detector's finds).
    pub tracked_runs: u64,
    /// Of those, runs of slots marked urgent or new (run over the cap).
    pub urgent_runs: u64,
    /// Tracked slots not run on a frame because of the cap, summed over frames (they stay
    /// tracked; not `dropped`).
    pub deferred: u64,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    /// The ROI for the next frame.
    next_roi: Roi,
    /// Per-camera serial number of this tracked ROI (older = smaller), kept on merges.
    serial: u64,
    /// Frame number (`counters.frames`) of its last landmark run.
    last_run: u64,
    /// The person that run gave (compared with while the slot is deferred, for merges).
    last: Person,
    /// Run on every frame, over the cap (the pipeline's hint: near the robot).
    urgent: bool,
    /// Frame number on which the detector found it.
    found: u64,
}

/// BlazePose for several people on one camera's frames.
pub struct MultiPoseEstimator {
    est: PoseEstimator,
    max_persons: usize,
    max_landmark_runs: usize,
    camera_offset: usize,
    detect_every_frames: u32,
    detector_tile_px: u32,
    slots: Vec<Slot>,
    next_slots: Vec<Slot>,
    persons: Vec<Person>,
    person_serials: Vec<u64>,
    next_serial: u64,
    dropped: u8,
    deferred: usize,
    held_dropped: Vec<u8>,
    lost_rotation: usize,
    periodic_rotation: u64,
    swept: bool,
    counters: MultiCounters,
}

impl std::fmt::Debug for MultiPoseEstimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MultiPoseEstimator")
            .field("max_persons", &self.max_persons)
            .field("max_landmark_runs", &self.max_landmark_runs)
            .field("camera_offset", &self.camera_offset)
            .field("detect_every_frames", &self.detect_every_frames)
            .field("tracked", &self.slots.len())
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl MultiPoseEstimator {
    /// Loads the models (as [`PoseEstimator::new`]) and sizes every buffer for
    /// `cfg.max_persons` (1..=[`MAX_PERSONS_PER_CAMERA`]); camera index 0 (see
    /// [`MultiPoseEstimator::for_camera`]).
    pub fn new(cfg: &Pose2dConfig) -> Result<MultiPoseEstimator, Pose2dError> {
        Self::for_camera(cfg, 0)
    }

    /// As [`MultiPoseEstimator::new`], for camera `camera` of a rig: the index staggers the capped
    /// schedule between cameras (each starts its round-robin at another person), so that when every
    /// camera defers someone they do not all defer the same person on the same frame.
    pub fn for_camera(cfg: &Pose2dConfig, camera: usize) -> Result<MultiPoseEstimator, Pose2dError> {
        let mut est = PoseEstimator::new(cfg)?;
        est.detections.reserve(DETECTIONS_CAPACITY);
        let n = cfg.max_persons;
        Ok(MultiPoseEstimator {
            est,
            max_persons: n,
            max_landmark_runs: cfg.max_landmark_runs,
            camera_offset: camera,
            detect_every_frames: cfg.detect_every_frames,
            detector_tile_px: cfg.detector_tile_px,
            slots: Vec::with_capacity(n),
            next_slots: Vec::with_capacity(n),
            persons: Vec::with_capacity(n),
            person_serials: Vec::with_capacity(n),
            next_serial: 0,
            dropped: 0,
            deferred: 0,
            held_dropped: Vec::with_capacity(MAX_SQUARES),
            lost_rotation: 0,
            periodic_rotation: 0,
            swept: false,
            counters: MultiCounters::default(),
        })
    }

    /// What the estimator did so far.
    pub fn counters(&self) -> MultiCounters {
        self.counters
    }

    /// Forgets every tracked ROI (the next frame runs the detector on every square).
    pub fn reset(&mut self) {
        self.slots.clear();
        self.held_dropped.clear();
        self.swept = false;
    }

    /// The last frame's persons (at most `max_persons`), oldest tracked first; persons deferred
    /// by the cap are not among them.
    pub fn persons(&self) -> &[Person] {
        &self.persons
    }

    /// Per person of [`MultiPoseEstimator::persons`], the serial number of its tracked slot
    /// (stable while this camera tracks the person, never reused; older = smaller).
    pub fn serials(&self) -> &[u64] {
        &self.person_serials
    }

    /// Persons tracked into the next frame (reported on the last frame or deferred).
    pub fn tracked(&self) -> usize {
        self.slots.len()
    }

    /// Tracked persons the cap left without a landmark run on the last frame (still tracked).
    pub fn deferred(&self) -> usize {
        self.deferred
    }

    /// The pipeline's hint after a frame set: `urgent[i]` for the last frame's person `i` (as in
    /// [`MultiPoseEstimator::persons`] and the [`CameraPersons`] list written from it) says that
    /// the person must be run on every frame, over the cap (the tracker puts them near the robot).
    /// Persons past the slice's end are not urgent; a slot not reported on the last frame keeps
    /// what it had (it cannot have been urgent: urgent slots are run on every frame). The hint
    /// holds until the next call.
    pub fn set_urgent(&mut self, urgent: &[bool]) {
        for slot in self.slots.iter_mut() {
            if let Some(k) = self.person_serials.iter().position(|&s| s == slot.serial) {
                slot.urgent = urgent.get(k).copied().unwrap_or(false);
            }
        }
    }

    /// Detections of the last frame that no landmark run was given because `max_persons` were
    /// already reported.
    pub fn dropped(&self) -> u8 {
        self.dropped
    }

    /// Writes the last frame's persons into `out` (reset to `timestamp_ns` first) and adds the
    /// dropped count, so that the tracker sees the overflow.
    pub fn write_into(&self, timestamp_ns: u64, out: &mut CameraPersons) {
        out.reset(timestamp_ns);
        for p in &self.persons {
            out.push(p.pose2d());
        }
        out.dropped = out.dropped.saturating_add(self.dropped);
    }

    /// Every person in `frame`; see the module doc for the schedule.
    pub fn estimate<'a>(&mut self, frame: impl Into<Image<'a>>) -> Result<&[Person], Pose2dError> {
        let frame: Image<'_> = frame.into();
        let landmark_runs0 = self.est.counters.landmark_runs;
        let detector_runs0 = self.est.counters.detector_runs;
        self.persons.clear();
        self.person_serials.clear();
        self.next_slots.clear();
        self.dropped = 0;
        let mut lost = false;

        // 1. The tracked ROIs the schedule picks; the others keep their ROI for a later frame.
        let frame_no = self.counters.frames;
        let n = self.slots.len();
        let mut last_run = [0u64; MAX_PERSONS_PER_CAMERA];
        let mut urgent = [false; MAX_PERSONS_PER_CAMERA];
        let mut run = [false; MAX_PERSONS_PER_CAMERA];
        for (i, s) in self.slots.iter().enumerate() {
            // A newcomer runs on every frame until the tracker can have confirmed it.
            (last_run[i], urgent[i]) = (s.last_run, s.urgent || frame_no - s.found < NEW_SLOT_FRAMES);
        }
        let periodic = self.swept && self.detect_every_frames > 0 && frame_no % self.detect_every_frames as u64 == 0;
        let cap = frame_cap(self.max_landmark_runs, periodic);
        select_runs(&last_run[..n], &urgent[..n], cap, self.camera_offset, &mut run[..n]);
        self.deferred = run[..n].iter().filter(|&&r| !r).count();
        for i in 0..n {
            let slot = self.slots[i];
            if !run[i] {
                self.next_slots.push(slot);
                continue;
            }
            self.counters.tracked_runs += 1;
            self.counters.urgent_runs += urgent[i] as u64;
            self.est.tracked = None;
            match self.est.landmarks_at(frame, slot.next_roi, None)? {
                Some(p) => {
                    if self.is_duplicate(&p) || self.is_older_deferred(&p, slot.serial, &run[..n]) {
                        self.counters.merged += 1;
                        continue;
                    }
                    self.persons.push(p);
                    self.person_serials.push(slot.serial);
                    match self.est.tracked {
                        Some(next_roi) => {
                            self.next_slots.push(Slot { next_roi, last_run: frame_no, last: p, ..slot });
                        }
                        None => lost = true,
                    }
                }
                None => {
                    self.counters.lost += 1;
                    lost = true;
                }
            }
        }

        // 2. The detector, for the lost and for newcomers, at most two squares per frame so that
        // no frame costs more than the tracked persons' landmark runs plus two detector runs.
        let squares = self.square_count(frame);
        if self.held_dropped.len() != squares {
            self.held_dropped.clear();
            self.held_dropped.resize(squares, 0);
        }
        if !self.swept {
            self.swept = true;
            // Start-up: every square once, so that nobody already in view waits for a rotation.
            for k in 0..squares {
                self.run_square(frame, k)?;
            }
        } else if self.next_slots.is_empty() || lost {
            self.run_square(frame, 0)?;
            if squares > 1 {
                let t = 1 + self.lost_rotation % (squares - 1);
                self.lost_rotation += 1;
                self.run_square(frame, t)?;
            }
        } else if periodic {
            // The whole frame every other time, one tile in turn in between.
            let p = self.periodic_rotation;
            self.periodic_rotation += 1;
            let k = if p % 2 == 0 || squares == 1 { 0 } else { 1 + (p / 2) as usize % (squares - 1) };
            self.run_square(frame, k)?;
        }
        // A person over the maximum stays counted until the square that saw them is looked at
        // again and shows nobody unaccounted for (fail-safe between the rotations).
        self.dropped = self.held_dropped.iter().copied().max().unwrap_or(0);

        std::mem::swap(&mut self.slots, &mut self.next_slots);
        self.counters.frames += 1;
        self.est.counters.frames += 1;
        self.counters.landmark_runs += self.est.counters.landmark_runs - landmark_runs0;
        self.counters.detector_runs += self.est.counters.detector_runs - detector_runs0;
        self.counters.persons += self.persons.len() as u64;
        self.counters.max_persons_in_frame = self.counters.max_persons_in_frame.max(self.persons.len() as u64);
        self.counters.dropped += self.dropped as u64;
        self.counters.deferred += self.deferred as u64;
        Ok(&self.persons)
    }

    /// The tile grid: (columns, rows, side px); (0, 0, 0) without tiles. Square 0 is the whole
    /// frame, letterboxed; squares 1.. are tiles of `detector_tile_px` (grown until at most
    /// [`MAX_SQUARES`] - 1 fit), evenly spread and overlapping where the frame is not a multiple.
    fn grid(&self, frame: Image<'_>) -> (usize, usize, f32) {
        let (w, h) = (frame.width() as f32, frame.height() as f32);
        let mut side = self.detector_tile_px as f32;
        if side <= 0.0 || side >= w.max(h) {
            return (0, 0, 0.0);
        }
        side = side.min(w.min(h));
        while (w / side).ceil() * (h / side).ceil() > (MAX_SQUARES - 1) as f32 {
            side *= 1.25;
        }
        ((w / side).ceil() as usize, (h / side).ceil() as usize, side)
    }

    fn square_count(&self, frame: Image<'_>) -> usize {
        let (nx, ny, _) = self.grid(frame);
        1 + nx * ny
    }

    /// Square `k`'s centre and side, px.
    fn square(&self, frame: Image<'_>, k: usize) -> (f32, f32, f32) {
        let (w, h) = (frame.width() as f32, frame.height() as f32);
        if k == 0 {
            return (0.5 * w, 0.5 * h, w.max(h));
        }
        let (nx, ny, side) = self.grid(frame);
        let at = |i: usize, n: usize, len: f32| 0.5 * side + i as f32 * (len - side) / (n - 1).max(1) as f32;
        let (ix, iy) = ((k - 1) % nx, (k - 1) / nx);
        (at(ix, nx, w), at(iy, ny, h), side)
    }

    fn run_square(&mut self, frame: Image<'_>, k: usize) -> Result<(), Pose2dError> {
        let (cx, cy, side) = self.square(frame, k);
        let dropped = self.detect_in_square(frame, cx, cy, side)?;
        self.held_dropped[k] = dropped;
        Ok(())
    }

    /// The detector on the square (`cx`, `cy`, `side`, px) of `frame`, then a landmark run for
    /// every detection that is not a person already reported.
    fn detect_in_square(&mut self, frame: Image<'_>, cx: f32, cy: f32, side: f32) -> Result<u8, Pose2dError> {
        let mut dropped = 0u8;
        let (w, h) = (frame.width() as f32, frame.height() as f32);
        warp::warp_rect(
            frame,
            RectPx { cx, cy, w: side, h: side, rotation: 0.0 },
            &mut self.est.detector_input,
            DETECTOR_INPUT_PX,
            DETECTOR_INPUT_PX,
            Border::Zero,
            1.0 / 127.5,
            -1.0,
        );
        self.est.run_detector()?;
        let to_image = |p: [f32; 2]| [(cx + (p[0] - 0.5) * side) / w, (cy + (p[1] - 0.5) * side) / h];
        for d in 0..self.est.detections.len() {
            let det = self.est.detections[d];
            let roi = Roi::from_alignment_points(
                to_image(det.keypoints[0]),
                to_image(det.keypoints[1]),
                frame.width(),
                frame.height(),
            );
            tracing::trace!(score = det.score, x = roi.x_centre, y = roi.y_centre, side = roi.width, "detection");
            if !roi.is_usable() || self.near_a_tracked_person(&roi, frame) {
                continue;
            }
            if self.persons.len() + self.deferred >= self.max_persons {
                // Someone nobody looks at: the tracker must know (Overflow doubt -> STOP).
                dropped = dropped.saturating_add(1);
                continue;
            }
            self.est.tracked = None;
            let Some(p) = self.est.landmarks_at(frame, roi, Some(det.score))? else {
                continue; // the landmark model does not see a person there: a false detection
            };
            if self.is_duplicate(&p) || self.is_deferred_body(&p) {
                self.counters.merged += 1;
                continue;
            }
            let serial = self.next_serial;
            self.next_serial += 1;
            self.persons.push(p);
            self.person_serials.push(serial);
            if let Some(next_roi) = self.est.tracked {
                let last_run = self.counters.frames;
                self.next_slots.push(Slot { next_roi, serial, last_run, last: p, urgent: false, found: last_run });
            }
        }
        Ok(dropped)
    }

    /// Whether a detection's ROI is centred on one of this frame's persons' ROIs, or on the ROI a
    /// deferred slot keeps (that person is tracked, only not run on this frame).
    fn near_a_tracked_person(&self, roi: &Roi, frame: Image<'_>) -> bool {
        let [cx, cy, sw, sh] = roi.to_pixels(frame.width(), frame.height());
        let frame_no = self.counters.frames;
        let deferred = self.next_slots.iter().filter(|s| s.last_run != frame_no).map(|s| &s.next_roi);
        self.persons.iter().map(|p| &p.roi).chain(deferred).any(|r| {
            let [tx, ty, tw, th] = r.to_pixels(frame.width(), frame.height());
            let side = sw.max(sh).min(tw.max(th));
            (cx - tx).hypot(cy - ty) < SAME_PERSON_CENTRE_FRAC * side
        })
    }

    /// Whether `p` (a detector find) is the same body as, or a part of, the last pose of a slot
    /// deferred on this frame (already in `next_slots`): that person is tracked.
    fn is_deferred_body(&self, p: &Person) -> bool {
        let frame_no = self.counters.frames;
        self.next_slots.iter().filter(|s| s.last_run != frame_no).any(|s| same_body(p, &s.last) || part_of(p, &s.last))
    }

    /// Whether `p`, run for the slot `serial`, is the same body as (or a part of) the last pose of
    /// an older slot deferred on this frame (`run[j]` false): two slots on one body that the cap
    /// never runs on the same frame would otherwise never meet in [`Self::is_duplicate`].
    fn is_older_deferred(&self, p: &Person, serial: u64, run: &[bool]) -> bool {
        self.slots
            .iter()
            .zip(run)
            .any(|(s, &r)| !r && s.serial < serial && (same_body(p, &s.last) || part_of(p, &s.last)))
    }

    /// Whether `p` is the same body as one already reported this frame, or a part of one (a
    /// tile's detector run can see half a body; the landmark model then fits a whole skeleton
    /// onto the legs of the person already there).
    fn is_duplicate(&self, p: &Person) -> bool {
        self.persons.iter().any(|q| same_body(p, q) || part_of(p, q))
    }
}

/// Whether two persons' confident joints lie on one body: their median distance is small against
/// the body's size. Fewer than 4 joints confident in both: not the same (cannot tell; keep both).
pub fn same_body(a: &Person, b: &Person) -> bool {
    let mut d = [0.0f64; NUM_JOINTS];
    let mut n = 0;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (ja, jb) in a.joints.iter().zip(&b.joints) {
        if ja.confidence < JOINT_MIN_CONFIDENCE || jb.confidence < JOINT_MIN_CONFIDENCE {
            continue;
        }
        d[n] = (ja.x_px - jb.x_px).hypot(ja.y_px - jb.y_px);
        n += 1;
        for (k, v) in [ja.x_px, ja.y_px].into_iter().enumerate() {
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    if n < 4 {
        return false;
    }
    let size = (hi[0] - lo[0]).hypot(hi[1] - lo[1]);
    let d = &mut d[..n];
    d.sort_by(f64::total_cmp);
    d[n / 2] < SAME_BODY_JOINT_FRAC * size.max(1.0)
}

/// The bounding box (xmin, ymin, xmax, ymax, px) of a person's confident joints; `None` with
/// fewer than 4.
fn joint_box(p: &Person) -> Option<[f64; 4]> {
    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    let mut n = 0;
    for j in p.joints.iter().filter(|j| j.confidence >= JOINT_MIN_CONFIDENCE) {
        b = [b[0].min(j.x_px), b[1].min(j.y_px), b[2].max(j.x_px), b[3].max(j.y_px)];
        n += 1;
    }
    (n >= 4).then_some(b)
}

/// Bones of the 15-joint skeleton (DESIGN.md order), with the torso's diagonals so that a point
/// anywhere on the torso is near one.
const BONES: [(usize, usize); 18] = [
    (0, 1),
    (0, 2),
    (1, 2),
    (1, 3),
    (3, 5),
    (2, 4),
    (4, 6),
    (1, 7),
    (2, 8),
    (1, 8),
    (2, 7),
    (7, 8),
    (7, 9),
    (9, 11),
    (11, 13),
    (8, 10),
    (10, 12),
    (12, 14),
];

/// Whether `part` is a skeleton fitted onto a piece of `whole` (a tile's detector run can see half
/// a body, and the landmark model then fits a whole skeleton onto, say, its legs): `part` is the
/// smaller, and [`PART_OF_JOINT_FRAC`] of its confident joints lie on `whole`'s bones (within
/// [`PART_OF_BONE_FRAC`] of `whole`'s size). A neighbour whose box overlaps `whole`'s (an arm
/// stretched across them) keeps most of its joints off `whole`'s bones.
pub fn part_of(part: &Person, whole: &Person) -> bool {
    let (Some(a), Some(b)) = (joint_box(part), joint_box(whole)) else { return false };
    let area = |r: [f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    if area(a) >= area(b) {
        return false;
    }
    let tol = PART_OF_BONE_FRAC * (b[2] - b[0]).hypot(b[3] - b[1]);
    let w = &whole.joints;
    let ok = |i: usize| w[i].confidence >= JOINT_MIN_CONFIDENCE;
    let (mut n, mut on) = (0, 0);
    for j in part.joints.iter().filter(|j| j.confidence >= JOINT_MIN_CONFIDENCE) {
        n += 1;
        let near = BONES
            .iter()
            .filter(|&&(u, v)| ok(u) && ok(v))
            .any(|&(u, v)| segment_distance([j.x_px, j.y_px], [w[u].x_px, w[u].y_px], [w[v].x_px, w[v].y_px]) < tol);
        on += near as usize;
    }
    on as f64 >= PART_OF_JOINT_FRAC * n as f64
}

fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// Which of `n = last_run.len()` tracked slots (in the order of their age, oldest first) get a
/// landmark run this frame: `run[i]` is set for every urgent slot, which count against `cap`, and
/// for the non-urgent ones whose `last_run` (frame number of their last run) is oldest, as many as
/// the cap leaves but at least one while there are any (so that no slot waits without bound when
/// `cap` or more are urgent); ties go to the older track, the order rotated by `camera_offset`
/// (camera k's round-robin starts at its k-th slot, mod n). With `cap` = 0, or no more slots than
/// `cap`, every slot runs. A frame costs at most `max(cap, urgent + 1)` runs.
///
/// Why the wait is bounded ([`max_wait_frames`]): a non-urgent slot not picked on a frame saw at
/// least one slot picked before it with a last run no later than its own, which then comes after
/// it; urgent slots run on every frame and so also come after it. So the slots ahead of it, at
/// most `n - 1`, fall by at least `max(cap - u, 1)` on each frame it waits (`u` that frame's
/// urgent ones, who are not ahead of it).
pub fn select_runs(last_run: &[u64], urgent: &[bool], cap: usize, camera_offset: usize, run: &mut [bool]) {
    let n = last_run.len();
    if cap == 0 || n <= cap {
        run[..n].fill(true);
        return;
    }
    run[..n].copy_from_slice(&urgent[..n]);
    let u = urgent[..n].iter().filter(|&&x| x).count();
    let rotated = |i: usize| (i + n - camera_offset % n) % n;
    for _ in 0..cap.saturating_sub(u).max(1) {
        let next = (0..n).filter(|&i| !run[i]).min_by_key(|&i| (last_run[i], rotated(i)));
        if let Some(i) = next {
            run[i] = true;
        }
    }
}

/// The cap [`select_runs`] gets on one frame from `max_landmark_runs = cap` (0 = no cap): on the
/// detector's periodic turn a cap of 2 or more leaves one run fewer, since the detector costs about
/// one landmark run (13.4 vs 12.1 ms of CPU here), so that a frame costs at most the cap's model
/// runs whichever turn it is.
pub fn frame_cap(cap: usize, detector_turn: bool) -> usize {
    if detector_turn && cap >= 2 { cap - 1 } else { cap }
}

/// The most frames in a row a tracked, non-urgent person can go without a landmark run under
/// [`select_runs`] with at most `n` slots and `max_landmark_runs = cap` (0 = no cap): `n - c` for
/// the smallest [`frame_cap`] `c` when it binds (the worst case is `c - 1` urgent slots, leaving
/// one run a frame for the `n - c + 1` others), else 0.
pub fn max_wait_frames(n: usize, cap: usize) -> usize {
    if cap == 0 { 0 } else { n.saturating_sub(frame_cap(cap, true)) }
}

/// Checks `max_persons`, `detector_tile_px` and `max_landmark_runs` (called by
/// [`Pose2dConfig::validate`]).
pub(super) fn validate(max_persons: usize, detector_tile_px: u32, max_landmark_runs: usize) -> Result<(), String> {
    if max_persons == 0 || max_persons > MAX_PERSONS_PER_CAMERA {
        return Err(format!("max_persons = {max_persons} (1..={MAX_PERSONS_PER_CAMERA})"));
    }
    if max_landmark_runs > MAX_PERSONS_PER_CAMERA {
        return Err(format!(
            "max_landmark_runs = {max_landmark_runs} (0 = no cap, or 1..={MAX_PERSONS_PER_CAMERA}; above max_persons it never binds)"
        ));
    }
    if detector_tile_px != 0 && detector_tile_px < 128 {
        return Err(format!("detector_tile_px = {detector_tile_px} (0 = no tiles, or at least 128)"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Keypoint2D;

    fn person(dx: f64, conf: f64) -> Person {
        Person {
            joints: std::array::from_fn(|j| Keypoint2D {
                x_px: 100.0 + dx + 7.0 * (j % 3) as f64,
                y_px: 100.0 + 20.0 * j as f64,
                confidence: conf,
            }),
            presence: 0.9,
            roi: Roi { x_centre: 0.5, y_centre: 0.5, width: 0.3, height: 0.3, rotation: 0.0 },
            detection_score: None,
        }
    }

    #[test]
    fn the_same_body_twice_is_merged_and_a_neighbour_is_not() {
        // Body ~ 280 px tall: 8 % ~ 22 px.
        assert!(same_body(&person(0.0, 0.9), &person(10.0, 0.9)));
        assert!(!same_body(&person(0.0, 0.9), &person(60.0, 0.9)));
        // Unconfident joints are not evidence either way.
        assert!(!same_body(&person(0.0, 0.1), &person(0.0, 0.9)));
    }

    #[test]
    fn a_skeleton_fitted_onto_a_limb_is_a_part_and_a_neighbour_overlapping_the_box_is_not() {
        let whole = person(0.0, 0.9);
        // Every joint on the left thigh/shin line of `whole` (joints 7 -> 9 -> 11, x ~ 107..114).
        let mut legs = person(0.0, 0.9);
        for (j, k) in legs.joints.iter_mut().enumerate() {
            let t = j as f64 / 14.0;
            let (a, b) = (whole.joints[7], whole.joints[11]);
            k.x_px = a.x_px + t * (b.x_px - a.x_px);
            k.y_px = a.y_px + t * (b.y_px - a.y_px);
        }
        assert!(part_of(&legs, &whole));
        assert!(!part_of(&whole, &legs), "the larger body is not a part of the smaller");
        // A smaller person standing half inside `whole`'s box, joints off its bones.
        let mut near = person(0.0, 0.9);
        for (j, k) in near.joints.iter_mut().enumerate() {
            k.x_px = 130.0 + 3.0 * (j % 4) as f64;
            k.y_px = 150.0 + 10.0 * j as f64;
        }
        assert!(!part_of(&near, &whole));
    }

    #[test]
    fn max_persons_is_bounded_by_the_tracker_interface() {
        assert!(validate(0, 720, 0).is_err());
        assert!(validate(MAX_PERSONS_PER_CAMERA + 1, 720, 0).is_err());
        assert!(validate(4, 720, 0).is_ok() && validate(4, 0, 2).is_ok());
        assert!(validate(4, 16, 0).unwrap_err().contains("detector_tile_px"));
        assert!(validate(4, 720, MAX_PERSONS_PER_CAMERA + 1).unwrap_err().contains("max_landmark_runs"));
        assert!(validate(2, 720, MAX_PERSONS_PER_CAMERA).is_ok(), "a cap over max_persons is no cap");
    }

    fn picked(last_run: &[u64], urgent: &[bool], cap: usize, offset: usize) -> Vec<usize> {
        let mut run = vec![false; last_run.len()];
        select_runs(last_run, urgent, cap, offset, &mut run);
        (0..run.len()).filter(|&i| run[i]).collect()
    }

    #[test]
    fn the_stalest_slots_run_first_ties_by_age_rotated_by_camera() {
        let none = [false; 4];
        // No cap, or no more slots than the cap: all of them.
        assert_eq!(picked(&[5, 5, 5, 5], &none, 0, 0), [0, 1, 2, 3]);
        assert_eq!(picked(&[5, 5, 5], &none[..3], 3, 2), [0, 1, 2]);
        // The oldest last runs first.
        assert_eq!(picked(&[9, 7, 8, 6], &none, 2, 0), [1, 3]);
        // Ties: the older track (smaller index), the order rotated by the camera's offset.
        assert_eq!(picked(&[5, 5, 5, 5], &none, 1, 0), [0]);
        assert_eq!(picked(&[5, 5, 5, 5], &none, 1, 1), [1]);
        assert_eq!(picked(&[5, 5, 5, 5], &none, 2, 3), [0, 3]);
        assert_eq!(picked(&[5, 5, 5, 5], &none, 1, 6), [2], "offset modulo the slots");
        // Urgent slots always run and count against the cap; the others get what it leaves, at
        // least one run a frame.
        assert_eq!(picked(&[1, 9, 9, 9], &[false, true, true, false], 1, 0), [0, 1, 2]);
        assert_eq!(picked(&[1, 2, 3], &[true, true, true], 1, 0), [0, 1, 2]);
        assert_eq!(picked(&[1, 2, 3], &[true, false, false], 1, 0), [0, 1]);
        assert_eq!(picked(&[1, 2, 3], &[false, true, false], 2, 0), [0, 1], "one urgent of three: two runs");
        assert_eq!(picked(&[3, 2, 1, 4], &[false, true, false, false], 2, 0), [1, 2]);
        assert_eq!(picked(&[3, 2, 1, 4], &[true, true, false, false], 2, 0), [0, 1, 2], "cap reached: one more");
    }

    /// Simulates the schedule over frames with slots coming and going, urgent ones included, and
    /// checks the wait bound and the per-frame run count.
    #[test]
    fn no_slot_waits_longer_than_max_wait_frames() {
        let mut rng = crate::rng::Rng::new(7);
        for cap in 1..=3usize {
            for offset in 0..4 {
                // (last_run, urgent, frames waited, most slots tracked while waiting), oldest first.
                let mut slots: Vec<(u64, bool, u64, usize)> = vec![(0, false, 0, 3); 3];
                for frame in 1..400u64 {
                    if rng.next_u64() % 13 == 0 && slots.len() < 6 {
                        slots.push((frame - 1, false, 0, 0)); // a newcomer ran when it was found
                    }
                    if rng.next_u64() % 17 == 0 && slots.len() > 1 {
                        let k = (rng.next_u64() % slots.len() as u64) as usize;
                        slots.remove(k);
                    }
                    for s in slots.iter_mut() {
                        s.1 = rng.next_u64() % 11 == 0;
                    }
                    let last: Vec<u64> = slots.iter().map(|s| s.0).collect();
                    let urgent: Vec<bool> = slots.iter().map(|s| s.1).collect();
                    // Every fifth frame is the detector's turn.
                    let cap_now = frame_cap(cap, frame % 5 == 0);
                    let run = picked(&last, &urgent, cap_now, offset);
                    let u = urgent.iter().filter(|&&x| x).count();
                    if slots.len() > cap_now {
                        let most = cap_now.max(u + 1).min(slots.len());
                        assert!(run.len() <= most, "frame {frame}: {} runs, {u} urgent, cap {cap}", run.len());
                    }
                    let n = slots.len();
                    for (i, s) in slots.iter_mut().enumerate() {
                        s.3 = s.3.max(n);
                        if run.contains(&i) {
                            (s.0, s.2, s.3) = (frame, 0, 0);
                        } else {
                            s.2 += 1;
                            let bound = max_wait_frames(s.3, cap) as u64;
                            assert!(s.2 <= bound, "frame {frame}, cap {cap}: slot {i} waited {} > {bound}", s.2);
                        }
                    }
                }
            }
        }
    }
}
