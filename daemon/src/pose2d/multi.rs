//! Several people per camera: the detector's whole list, not just its best, each person with its
//! own tracked ROI. Per frame, every tracked ROI gets one landmark run (its next ROI comes from
//! this frame's auxiliary landmarks, as in single-person tracking); two tracked persons whose
//! joints converged onto the same body, or a skeleton fitted onto a piece of another body, are
//! merged into the older one.
//!
//! The detector looks at "squares": the whole frame (letterboxed, as the single-person path) and
//! a grid of tiles of `detector_tile_px` (a person at the back of the room is too small for the
//! detector in the whole 1080x1920 frame: the Pose2Sim demo's bystander is found only in a tile).
//! On the first frame (and after [`MultiPoseEstimator::reset`]) it runs on every square. When nobody is tracked or a tracked person was lost on this frame, it runs on the whole frame
//! and one tile in turn; otherwise every `detect_every_frames` frames on one square in turn (the
//! whole frame every other time), so that no frame costs more than its landmark runs plus two
//! detector runs. A detection centred on an already reported person's ROI is that person. New
//! persons get landmark runs while fewer than `max_persons` are reported; detections beyond that
//! are counted as dropped and stay counted until their square is looked at again, which the
//! tracker turns into an `Overflow` doubt (someone is in view whom nobody looks at: STOP).
//!
//! Every buffer is sized at start-up (slots and output lists hold `max_persons`, the detection list
//! holds [`DETECTIONS_CAPACITY`], the per-square counts [`MAX_SQUARES`]); what ONNX Runtime
//! allocates inside `Session::run` is its own.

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
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    /// The ROI for the next frame.
    next_roi: Roi,
    /// Per-camera serial number of this tracked ROI (older = smaller), kept on merges.
    serial: u64,
}

/// BlazePose for several people on one camera's frames.
pub struct MultiPoseEstimator {
    est: PoseEstimator,
    max_persons: usize,
    detect_every_frames: u32,
    detector_tile_px: u32,
    slots: Vec<Slot>,
    next_slots: Vec<Slot>,
    persons: Vec<Person>,
    person_serials: Vec<u64>,
    next_serial: u64,
    dropped: u8,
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
            .field("detect_every_frames", &self.detect_every_frames)
            .field("tracked", &self.slots.len())
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl MultiPoseEstimator {
    /// Loads the models (as [`PoseEstimator::new`]) and sizes every buffer for
    /// `cfg.max_persons` (1..=[`MAX_PERSONS_PER_CAMERA`]).
    pub fn new(cfg: &Pose2dConfig) -> Result<MultiPoseEstimator, Pose2dError> {
        let mut est = PoseEstimator::new(cfg)?;
        est.detections.reserve(DETECTIONS_CAPACITY);
        let n = cfg.max_persons;
        Ok(MultiPoseEstimator {
            est,
            max_persons: n,
            detect_every_frames: cfg.detect_every_frames,
            detector_tile_px: cfg.detector_tile_px,
            slots: Vec::with_capacity(n),
            next_slots: Vec::with_capacity(n),
            persons: Vec::with_capacity(n),
            person_serials: Vec::with_capacity(n),
            next_serial: 0,
            dropped: 0,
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

    /// The last frame's persons (at most `max_persons`), oldest tracked first.
    pub fn persons(&self) -> &[Person] {
        &self.persons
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

        // 1. Every tracked ROI.
        for i in 0..self.slots.len() {
            let slot = self.slots[i];
            self.est.tracked = None;
            match self.est.landmarks_at(frame, slot.next_roi, None)? {
                Some(p) => {
                    if self.is_duplicate(&p) {
                        self.counters.merged += 1;
                        continue;
                    }
                    self.persons.push(p);
                    self.person_serials.push(slot.serial);
                    match self.est.tracked {
                        Some(next_roi) => self.next_slots.push(Slot { next_roi, serial: slot.serial }),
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
        } else if self.detect_every_frames > 0 && self.counters.frames % self.detect_every_frames as u64 == 0 {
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
            if self.persons.len() >= self.max_persons {
                // Someone nobody looks at: the tracker must know (Overflow doubt -> STOP).
                dropped = dropped.saturating_add(1);
                continue;
            }
            self.est.tracked = None;
            let Some(p) = self.est.landmarks_at(frame, roi, Some(det.score))? else {
                continue; // the landmark model does not see a person there: a false detection
            };
            if self.is_duplicate(&p) {
                self.counters.merged += 1;
                continue;
            }
            let serial = self.next_serial;
            self.next_serial += 1;
            self.persons.push(p);
            self.person_serials.push(serial);
            if let Some(next_roi) = self.est.tracked {
                self.next_slots.push(Slot { next_roi, serial });
            }
        }
        Ok(dropped)
    }

    /// Whether a detection's ROI is centred on one of this frame's persons' ROIs.
    fn near_a_tracked_person(&self, roi: &Roi, frame: Image<'_>) -> bool {
        let [cx, cy, sw, sh] = roi.to_pixels(frame.width(), frame.height());
        self.persons.iter().any(|p| {
            let [tx, ty, tw, th] = p.roi.to_pixels(frame.width(), frame.height());
            let side = sw.max(sh).min(tw.max(th));
            (cx - tx).hypot(cy - ty) < SAME_PERSON_CENTRE_FRAC * side
        })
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

/// Checks `max_persons` and `detector_tile_px` (called by [`Pose2dConfig::validate`]).
pub(super) fn validate(max_persons: usize, detector_tile_px: u32) -> Result<(), String> {
    if max_persons == 0 || max_persons > MAX_PERSONS_PER_CAMERA {
        return Err(format!("max_persons = {max_persons} (1..={MAX_PERSONS_PER_CAMERA})"));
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
        assert!(validate(0, 720).is_err());
        assert!(validate(MAX_PERSONS_PER_CAMERA + 1, 720).is_err());
        assert!(validate(4, 720).is_ok() && validate(4, 0).is_ok());
        assert!(validate(4, 16).unwrap_err().contains("detector_tile_px"));
    }
}
