//! Multi-person evaluation (`eval fusion --hide-identities`): every person's detections in a
//! camera are handed to the tracker together, unlabelled and shuffled, so association, birth and
//! identity are measured with the fusion.
//!
//! Scoring per frame: live tracks are matched one-to-one to ground-truth people by MPJPE (greedy
//! on the smallest, under [`MATCH_GATE_M`]). MPJPE is over matched pairs' visible joints; an
//! identity switch is a ground-truth person matched to another track than the one it was last
//! matched to; a missed track-frame is a ground-truth person-frame with no matched track; a false
//! track is a track id never matched to anyone.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use calibration::Rig;
use serde_json::{Value, json};

use super::gt_check::GtDoubts;
use super::{mean, median, num};
use crate::fusion::FusionConfig;
use crate::io::openpose::OpenPoseCamera;
use crate::io::panoptic_gt::GtFrame;
use crate::rng::Rng;
use crate::sim::{SimConfig, Simulator};
use crate::skeleton::{NUM_JOINTS, Pose2D, Positions};
use crate::tracking::{CameraPersons, Tracker, TrackerConfig, TrackerError};

/// A track and a ground-truth person further apart than this (MPJPE) are not matched, m.
pub const MATCH_GATE_M: f64 = 0.5;

/// Frames at the start in which people are not yet expected to be tracked (birth needs two).
pub const WARM_UP_FRAMES: usize = 2;

/// The multi-person figures.
#[derive(Debug, Clone, Default)]
pub struct MultiResult {
    /// Per matched joint, mm (ground-truth joints the check of [`super::gt_check`] keeps).
    pub errors_mm: Vec<f64>,
    /// The same over every visible ground-truth joint.
    pub errors_all_gt_mm: Vec<f64>,
    /// Identity switches.
    pub identity_switches: usize,
    /// Ground-truth person-frames with no matched track.
    pub missed_track_frames: usize,
    /// The same after the first [`WARM_UP_FRAMES`] frames.
    pub missed_after_warm_up: usize,
    /// Track ids never matched.
    pub false_tracks: usize,
    /// Track-frames matched to nobody.
    pub false_track_frames: usize,
    /// Track ids created.
    pub tracks_created: usize,
    /// Ground-truth person-frames.
    pub person_frames: usize,
    /// Time per frame set (association and every track's fusion), µs.
    pub micros: Vec<f64>,
}

impl MultiResult {
    /// The JSON object of the shape, plus the context figures.
    pub fn to_json(&self) -> Value {
        json!({
            "mpjpe_mean_mm": num(mean(&self.errors_mm)),
            "mpjpe_median_mm": num(median(&self.errors_mm)),
            "mpjpe_mean_mm_all_gt": num(mean(&self.errors_all_gt_mm)),
            "identity_switches": self.identity_switches,
            "missed_track_frames": self.missed_track_frames,
            "missed_track_frames_after_warm_up": self.missed_after_warm_up,
            "false_tracks": self.false_tracks,
            "false_track_frames": self.false_track_frames,
            "tracks_created": self.tracks_created,
            "person_frames": self.person_frames,
            "us_per_frame_set": num(mean(&self.micros)),
        })
    }
}

fn mpjpe_m(a: &Positions, b: &Positions) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0);
    for (p, q) in a.iter().zip(b) {
        if let (Some(p), Some(q)) = (p, q) {
            s += ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            n += 1;
        }
    }
    (n > 0).then(|| s / n as f64)
}

/// Shuffles in place (Fisher-Yates) with the project's seeded generator.
pub fn shuffle<T>(v: &mut [T], rng: &mut Rng) {
    for i in (1..v.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
}

/// Live tracks' (id, joints) after a frame set.
fn live<S: crate::tracking::PersonSlot>(tracker: &Tracker<S>) -> Vec<(u32, Positions)> {
    tracker
        .tracks()
        .iter()
        .filter(|t| t.is_live())
        .map(|t| (t.id(), t.pose().joints.map(|j| j.map(|j| j.position_m))))
        .collect()
}

/// Greedy one-to-one matching of tracks to people by MPJPE under the gate: (track, person, m).
fn matching(tracks: &[(u32, Positions)], people: &[(i64, Positions)]) -> Vec<(usize, usize, f64)> {
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (t, (_, tj)) in tracks.iter().enumerate() {
        for (g, (_, gj)) in people.iter().enumerate() {
            if let Some(e) = mpjpe_m(tj, gj).filter(|e| *e <= MATCH_GATE_M) {
                pairs.push((e, t, g));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut used_t, mut used_g, mut out) = (BTreeSet::new(), BTreeSet::new(), Vec::new());
    for (e, t, g) in pairs {
        if used_t.contains(&t) || used_g.contains(&g) {
            continue;
        }
        used_t.insert(t);
        used_g.insert(g);
        out.push((t, g, e));
    }
    out
}

/// Runs the tracker over ground truth seen through the simulator, identities hidden. The
/// simulator is seeded as in [`super::simulated::run`] and called in the same order, so each person
/// gets exactly the detections the single-person run fuses.
pub fn run_simulated(
    rig: &Rig,
    frames: &[GtFrame],
    sim: SimConfig,
    fusion: &FusionConfig,
    tracking: &TrackerConfig,
    doubts: &GtDoubts,
    bar: &indicatif::ProgressBar,
) -> Result<MultiResult, TrackerError> {
    let mut simulator = Simulator::new(sim);
    let mut shuffler = Rng::new(sim.seed ^ 0x5_4FF1E);
    let mut tracker = Tracker::new(rig, *tracking, *fusion, || ())?;
    let mut frame: Vec<CameraPersons> = (0..rig.cameras.len()).map(|_| CameraPersons::empty(0)).collect();
    let mut per_cam: Vec<Vec<Pose2D>> = vec![Vec::new(); rig.cameras.len()];
    let mut scorer = Scorer::default();
    for (i, f) in frames.iter().enumerate() {
        per_cam.iter_mut().for_each(Vec::clear);
        for (_, truth) in &f.bodies {
            for (c, cam) in rig.cameras.iter().enumerate() {
                let d = simulator.detect(cam, truth);
                if d.iter().any(Option::is_some) {
                    per_cam[c].push(d);
                }
            }
        }
        for (c, cp) in frame.iter_mut().enumerate() {
            shuffle(&mut per_cam[c], &mut shuffler);
            cp.reset(f.timestamp_ns);
            per_cam[c].iter().for_each(|p| cp.push(*p));
        }
        let t0 = Instant::now();
        tracker.update(&frame);
        scorer.result.micros.push(t0.elapsed().as_secs_f64() * 1e6);
        scorer.score(i, &live(&tracker), &f.bodies, doubts);
        bar.inc(1);
    }
    Ok(scorer.finish())
}

#[derive(Debug, Default)]
struct Scorer {
    result: MultiResult,
    last_track: BTreeMap<i64, u32>,
    matched_ids: BTreeSet<u32>,
    all_ids: BTreeSet<u32>,
}

impl Scorer {
    fn score(&mut self, frame: usize, tracks: &[(u32, Positions)], people: &[(i64, Positions)], doubts: &GtDoubts) {
        let r = &mut self.result;
        r.person_frames += people.len();
        let m = matching(tracks, people);
        for (t, (id, _)) in tracks.iter().enumerate() {
            self.all_ids.insert(*id);
            if !m.iter().any(|x| x.0 == t) {
                r.false_track_frames += 1;
            }
        }
        for (g, (gid, gj)) in people.iter().enumerate() {
            let Some(&(t, _, _)) = m.iter().find(|x| x.1 == g) else {
                r.missed_track_frames += 1;
                r.missed_after_warm_up += usize::from(frame >= WARM_UP_FRAMES);
                continue;
            };
            let (tid, tj) = &tracks[t];
            self.matched_ids.insert(*tid);
            if self.last_track.insert(*gid, *tid).is_some_and(|prev| prev != *tid) {
                r.identity_switches += 1;
            }
            for j in 0..NUM_JOINTS {
                if let (Some(p), Some(q)) = (tj[j], gj[j]) {
                    let e = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                    r.errors_all_gt_mm.push(e * 1000.0);
                    if !doubts.contains(frame, *gid, j) {
                        r.errors_mm.push(e * 1000.0);
                    }
                }
            }
        }
    }

    fn finish(mut self) -> MultiResult {
        self.result.tracks_created = self.all_ids.len();
        self.result.false_tracks = self.all_ids.difference(&self.matched_ids).count();
        self.result
    }
}

/// One track's life over a real recording.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackLife {
    /// The track's id.
    pub id: u32,
    /// First and last frame index it was live.
    pub first_frame: usize,
    /// Last frame index.
    pub last_frame: usize,
    /// Frames it was live.
    pub frames: usize,
}

/// The tracker over a real recording's raw detections (every person of every file).
#[derive(Debug, Clone)]
pub struct RealRun {
    /// Every track that was ever live.
    pub tracks: Vec<TrackLife>,
    /// Per frame, the poses of the live tracks.
    pub poses: Vec<Vec<(u32, Positions)>>,
    /// Frames with at least one 2D person left unassociated (seen by one camera only).
    pub frames_with_unassociated: usize,
    /// Per rig camera (name), frames where that camera had a person left unassociated.
    pub unassociated_by_camera: Vec<(String, usize)>,
    /// Time per frame set, µs.
    pub micros: Vec<f64>,
    /// Frames.
    pub frames: usize,
}

impl RealRun {
    /// The longest-lived track.
    pub fn main_track(&self) -> Option<&TrackLife> {
        self.tracks.iter().max_by_key(|t| t.frames)
    }

    /// A track's joints per frame (`None` joints where it was not live).
    pub fn positions_of(&self, id: u32) -> Vec<Positions> {
        let id = Some(id);
        self.poses
            .iter()
            .map(|f| f.iter().find(|(i, _)| Some(*i) == id).map(|(_, p)| *p).unwrap_or([None; NUM_JOINTS]))
            .collect()
    }

    /// Each track's median 3D distance to a reference track (the peer's reconstruction of the
    /// participant), mm, over the frames both have.
    pub fn distances_to_mm(&self, reference: &[Positions]) -> Vec<(u32, f64)> {
        let r = reference.to_vec();
        self.tracks.iter().map(|t| (t.id, median(&super::real::distances_mm(&self.positions_of(t.id), &r)))).collect()
    }

    /// JSON summary; with a reference, each track's median distance to it and the participant's
    /// track (the nearest).
    pub fn to_json(&self, reference: Option<&[Positions]>) -> Value {
        let main = self.main_track();
        let d = reference.map(|r| self.distances_to_mm(r)).unwrap_or_default();
        let participant = d.iter().filter(|x| x.1.is_finite()).min_by(|a, b| a.1.total_cmp(&b.1)).copied();
        json!({
            "tracks_created": self.tracks.len(),
            "tracks": self.tracks.iter().map(|t| {
                let dist = d.iter().find(|x| x.0 == t.id).map(|x| num(x.1)).unwrap_or(Value::Null);
                json!({"id": t.id, "first_frame": t.first_frame, "last_frame": t.last_frame, "frames": t.frames, "ref_distance_median_mm": dist})
            }).collect::<Vec<_>>(),
            "participant_track": participant.map(|p| p.0),
            "participant_ref_distance_median_mm": participant.map(|p| num(p.1)).unwrap_or(Value::Null),
            "participant_track_frames": participant.and_then(|p| self.tracks.iter().find(|t| t.id == p.0)).map(|t| t.frames),
            "frames": self.frames,
            "main_track_frames": main.map(|t| t.frames).unwrap_or(0),
            "frames_with_unassociated_person": self.frames_with_unassociated,
            "unassociated_frames_by_camera": self.unassociated_by_camera.iter().map(|(n, k)| (n.clone(), json!(k))).collect::<serde_json::Map<_, _>>(),
            "us_per_frame_set": num(mean(&self.micros)),
        })
    }
}

/// Runs the tracker over OpenPose cameras (aligned to rig camera indices by `rig_index`), every
/// person of every file, at `fps`.
pub fn run_real(
    rig: &Rig,
    cams: &[(usize, &OpenPoseCamera)],
    fps: f64,
    fusion: &FusionConfig,
    tracking: &TrackerConfig,
) -> Result<RealRun, TrackerError> {
    let mut tracker = Tracker::new(rig, *tracking, *fusion, || ())?;
    let numbers: Vec<u64> =
        cams.iter().flat_map(|(_, c)| c.frames.iter().map(|f| f.frame)).collect::<BTreeSet<_>>().into_iter().collect();
    let first = numbers.first().copied().unwrap_or(0);
    let mut frame: Vec<CameraPersons> = (0..rig.cameras.len()).map(|_| CameraPersons::empty(0)).collect();
    let mut run = RealRun {
        tracks: Vec::new(),
        poses: Vec::new(),
        frames_with_unassociated: 0,
        unassociated_by_camera: rig.cameras.iter().map(|c| (c.name.clone(), 0)).collect(),
        micros: Vec::new(),
        frames: numbers.len(),
    };
    for (i, n) in numbers.iter().enumerate() {
        let t_ns = ((n - first) as f64 * 1e9 / fps).round() as u64;
        frame.iter_mut().for_each(|c| c.reset(t_ns));
        for (idx, c) in cams {
            if let Some(f) = c.frames.iter().find(|f| f.frame == *n) {
                f.people.iter().for_each(|p| frame[*idx].push(*p));
            }
        }
        let t0 = Instant::now();
        let report = tracker.update(&frame);
        run.micros.push(t0.elapsed().as_secs_f64() * 1e6);
        let unassociated =
            report.doubts.iter().any(|d| matches!(d.kind, crate::tracking::DoubtKind::Unassociated { .. }));
        run.frames_with_unassociated += usize::from(unassociated);
        for (c, slot) in run.unassociated_by_camera.iter_mut().enumerate() {
            let here = report
                .doubts
                .iter()
                .any(|d| matches!(d.kind, crate::tracking::DoubtKind::Unassociated { camera } if camera as usize == c));
            slot.1 += usize::from(here);
        }
        let now = live(&tracker);
        for (id, _) in &now {
            match run.tracks.iter_mut().find(|t| t.id == *id) {
                Some(t) => {
                    t.last_frame = i;
                    t.frames += 1;
                }
                None => run.tracks.push(TrackLife { id: *id, first_frame: i, last_frame: i, frames: 1 }),
            }
        }
        run.poses.push(now);
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64) -> Positions {
        [Some([x, 0.0, 1.0]); NUM_JOINTS]
    }

    #[test]
    fn scorer_counts_switches_misses_and_false_tracks() {
        let mut s = Scorer::default();
        let people = [(7, at(0.0)), (8, at(2.0))];
        s.score(0, &[(1, at(0.01)), (2, at(2.0))], &people, &GtDoubts::default());
        // Track 3 takes person 7: a switch; person 8 missed; track 4 far from anyone: false.
        s.score(1, &[(3, at(0.0)), (4, at(9.0))], &people, &GtDoubts::default());
        let r = s.finish();
        assert_eq!(r.identity_switches, 1);
        assert_eq!(r.missed_track_frames, 1);
        assert_eq!(r.false_tracks, 1);
        assert_eq!(r.false_track_frames, 1);
        assert_eq!(r.tracks_created, 4);
        assert!((mean(&r.errors_mm) - 10.0 / 3.0).abs() < 1e-6, "{:?}", r.errors_mm);
    }

    #[test]
    fn shuffle_is_a_seeded_permutation() {
        let mut v: Vec<u32> = (0..10).collect();
        shuffle(&mut v, &mut Rng::new(4));
        let mut w: Vec<u32> = (0..10).collect();
        shuffle(&mut w, &mut Rng::new(4));
        assert_eq!(v, w);
        assert_ne!(v, (0..10).collect::<Vec<_>>());
        v.sort();
        assert_eq!(v, (0..10).collect::<Vec<_>>());
    }
}
