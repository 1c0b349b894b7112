//! The pool of person tracks: one particle-filter fusion per person, a fixed number of them made at
//! start-up, and per frame set: association of every camera's 2D persons with the tracks, births,
//! deaths, gross-error checks, and a report of the people the box could not account for.
//!
//! Per frame set, in order:
//! 1. Each live track's joints are predicted to now (constant velocity of its median) and
//!    reprojected into every camera; each camera's 2D persons are matched to tracks greedily by
//!    relative reprojection cost under a gate. A person two tracks explain about equally well (two
//!    people crossing in that view), or a track two persons fit about equally well, is left out of
//!    that camera: the other cameras carry the tracks through the crossing.
//! 2. The persons no track explains are grouped across cameras: pairs whose joints triangulate
//!    consistently (epipolar agreement joint by joint) seed a group, which takes every other camera's
//!    person its triangulated skeleton reprojects onto. A group near a live track that got no view
//!    from those cameras is given to that track (it lost them to the gate); otherwise it is a birth
//!    candidate, born once seen in `birth_frames` consecutive frame sets. A person left alone in
//!    one camera creates nothing; it is reported as a doubt with its viewing ray.
//! 3. Every live track's filter takes its views. A track whose median moved farther than a body can
//!    is a gross association error: it is ended and reported. A track unseen for `death_after_ms`
//!    ends.
//!
//! Doubts (unexplained persons, unconfirmed candidates, a full pool, a 2D list overflow, a jump)
//! go to [`super::guard`], which makes them a stop reason near the robot.

use calibration::Rig;
use thiserror::Error;

use super::MAX_TRACKS;
use super::association::{
    AssociationConfig, MAX_MEMBER_VIEWS, centre_px, median_point, reprojection_cost, triangulate_pair,
    triangulate_views, usable_joints,
};
use super::detections::{CameraPersons, MAX_PERSONS_PER_CAMERA};
use crate::fusion::{Fusion, FusionConfig, ParticleFilter};
use crate::safety::{ActivityEstimate, MAX_CAMERAS, PersonInput};
use crate::skeleton::{EMPTY_POSE2D, NUM_JOINTS, Pose2D, Pose3D, Positions};

/// Settings of the tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Tracks in the pool (1..=[`MAX_TRACKS`]): the most people tracked at once.
    pub max_tracks: usize,
    /// Consecutive frame sets a candidate must be seen in (by >= 2 cameras) before it is born.
    pub birth_frames: u32,
    /// A candidate matches last frame's candidate when their medians are this close, m.
    pub birth_match_m: f64,
    /// A track unseen this long ends, ms.
    pub death_after_ms: f64,
    /// Fastest a person's median is believed to move, m/s (faster is a gross association error).
    pub max_speed_m_s: f64,
    /// Slack on that, m.
    pub jump_margin_m: f64,
    /// A group this close to a live track's median is that track's, m.
    pub same_person_m: f64,
    /// After its update, a track whose pose reprojects worse than this (relative cost, as the
    /// association's gate) onto most of the views it was given disagrees with them: a gross
    /// association error.
    pub max_fit: f64,
    /// The association's geometry.
    pub association: AssociationConfig,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            max_tracks: 4,
            birth_frames: 2,
            birth_match_m: 0.5,
            death_after_ms: 1000.0,
            max_speed_m_s: 4.0,
            jump_margin_m: 0.5,
            same_person_m: 0.5,
            max_fit: 0.3,
            association: AssociationConfig::default(),
        }
    }
}

/// A tracker that cannot be built.
#[derive(Debug, Error, PartialEq)]
pub enum TrackerError {
    /// A setting out of range.
    #[error("tracker setting {name} = {value} is out of range ({range})")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        range: &'static str,
    },
    /// More cameras than a frame set holds.
    #[error("the rig has {0} cameras; the tracker takes at most {MAX_CAMERAS}")]
    TooManyCameras(usize),
}

/// Per-person state that lives with a track: the activity window (issue 7) goes here. It is made
/// once per pool slot at start-up and told when its person is born and each fused pose.
pub trait PersonSlot {
    /// A new person took this slot: forget the last one.
    fn on_birth(&mut self);
    /// The person's fused pose of this frame set.
    fn on_pose(&mut self, pose: &Pose3D);
    /// What the person is doing, for the safety engine.
    fn activity(&self) -> ActivityEstimate {
        ActivityEstimate::UNKNOWN
    }
}

impl PersonSlot for () {
    fn on_birth(&mut self) {}
    fn on_pose(&mut self, _: &Pose3D) {}
}

/// Where a doubt is in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Place {
    /// At a point, m.
    Point([f64; 3]),
    /// Somewhere on a viewing ray (one camera saw it): origin and unit direction, m.
    Ray {
        /// The camera centre.
        origin_m: [f64; 3],
        /// Unit direction.
        direction: [f64; 3],
    },
    /// Unknown (treat as near).
    Unknown,
}

/// What the tracker could not account for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DoubtKind {
    /// A 2D person no track explains and no other camera confirms.
    Unassociated {
        /// The camera.
        camera: u8,
    },
    /// A person seen by >= 2 cameras, not yet seen long enough to be born.
    Unconfirmed {
        /// The first camera of the group.
        camera: u8,
    },
    /// A person to be born while every track of the pool is in use.
    PoolFull,
    /// The 2D stage found more persons than it reports in this camera.
    Overflow {
        /// The camera.
        camera: u8,
    },
    /// A track's median jumped farther than a body moves: it was ended.
    Jump {
        /// The track's id.
        track_id: u32,
    },
}

/// One doubt of a frame set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Doubt {
    /// What.
    pub kind: DoubtKind,
    /// Where.
    pub place: Place,
}

/// Most doubts a report holds; past it `doubts_overflowed` is set.
pub const MAX_DOUBTS: usize = 32;

/// What one frame set did.
#[derive(Debug, Clone, Default)]
pub struct FrameReport {
    /// The frame set's time, monotonic ns.
    pub timestamp_ns: u64,
    /// Doubts, for the guard.
    pub doubts: heapless::Vec<Doubt, MAX_DOUBTS>,
    /// More doubts than fit (treat as a doubt of unknown place).
    pub doubts_overflowed: bool,
    /// Tracks born.
    pub births: u32,
    /// Tracks ended for not being seen.
    pub deaths: u32,
    /// Camera views left out as ambiguous.
    pub ambiguous_views: u32,
}

impl FrameReport {
    fn doubt(&mut self, kind: DoubtKind, place: Place) {
        if self.doubts.push(Doubt { kind, place }).is_err() {
            self.doubts_overflowed = true;
        }
    }
}

/// One pool slot.
#[derive(Debug, Clone)]
pub struct Track<S> {
    filter: ParticleFilter,
    live: bool,
    id: u32,
    last_seen_ns: u64,
    /// The median of the last estimate and when.
    median: Option<([f64; 3], u64)>,
    velocity_m_s: [f64; 3],
    estimate: Pose3D,
    /// This frame set's view per camera (index into that camera's persons).
    views: [Option<u8>; MAX_CAMERAS],
    slot: S,
}

impl<S> Track<S> {
    /// The track's id (stable while the person is tracked; never reused).
    pub fn id(&self) -> u32 {
        self.id
    }
    /// Whether the slot holds a person.
    pub fn is_live(&self) -> bool {
        self.live
    }
    /// The fused pose after the last frame set.
    pub fn pose(&self) -> &Pose3D {
        &self.estimate
    }
    /// The per-person state (activity window).
    pub fn slot(&self) -> &S {
        &self.slot
    }
    /// The per-person state, mutable.
    pub fn slot_mut(&mut self) -> &mut S {
        &mut self.slot
    }
    /// Which of rig camera `camera`'s 2D persons (index into its list) fed this track in the last
    /// frame set, if any.
    pub fn view(&self, camera: usize) -> Option<u8> {
        self.views.get(camera).copied().flatten()
    }
    /// Camera views this track took in the last frame set.
    pub fn views_used(&self) -> usize {
        self.views.iter().flatten().count()
    }
}

/// A group of 2D persons across cameras believed to be one person not yet tracked.
#[derive(Debug, Clone)]
struct Group {
    members: heapless::Vec<(u8, u8), MAX_MEMBER_VIEWS>,
    joints: Positions,
    median: [f64; 3],
}

#[derive(Debug, Clone, Copy)]
struct Candidate {
    median: [f64; 3],
    frames: u32,
    seen: bool,
}

/// Left and right joint pairs (DESIGN.md order) swapped.
pub fn mirror_pose(p: &Pose2D) -> Pose2D {
    let mut m = *p;
    for (l, r) in [(1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14)] {
        m.swap(l, r);
    }
    m
}

/// What became of one 2D person in this frame set.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fate {
    Free,
    Track(u8),
    Explained,
    Grouped,
}

/// The multi-person tracker.
#[derive(Debug, Clone)]
pub struct Tracker<S = ()> {
    cfg: TrackerConfig,
    rig: Rig,
    tracks: heapless::Vec<Track<S>, MAX_TRACKS>,
    candidates: heapless::Vec<Candidate, MAX_TRACKS>,
    next_id: u32,
    report: FrameReport,
    fates: [[Fate; MAX_PERSONS_PER_CAMERA]; MAX_CAMERAS],
    /// The person's left and right are swapped against its track (a 2D model's front/back
    /// confusion): the track is fed the mirrored pose.
    mirrored: [[bool; MAX_PERSONS_PER_CAMERA]; MAX_CAMERAS],
    predicted: [Positions; MAX_TRACKS],
}

fn check(name: &'static str, value: f64, ok: bool, range: &'static str) -> Result<(), TrackerError> {
    if ok { Ok(()) } else { Err(TrackerError::Setting { name, value, range }) }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn positions(p: &Pose3D) -> Positions {
    p.joints.map(|j| j.map(|j| j.position_m))
}

impl<S: PersonSlot> Tracker<S> {
    /// A tracker for `rig` with `cfg.max_tracks` filters of settings `fusion` (each track's filter
    /// gets its own seed), and one `make_slot()` per track. All memory is taken here.
    pub fn new(
        rig: &Rig,
        cfg: TrackerConfig,
        fusion: FusionConfig,
        mut make_slot: impl FnMut() -> S,
    ) -> Result<Self, TrackerError> {
        let pos = |v: f64| v > 0.0 && v.is_finite();
        check("max_tracks", cfg.max_tracks as f64, (1..=MAX_TRACKS).contains(&cfg.max_tracks), "1..=8")?;
        check("birth_frames", cfg.birth_frames as f64, (1..=100).contains(&cfg.birth_frames), "1..=100")?;
        check("death_after_ms", cfg.death_after_ms, pos(cfg.death_after_ms), "> 0")?;
        check("max_speed_m_s", cfg.max_speed_m_s, pos(cfg.max_speed_m_s), "> 0")?;
        check("birth_match_m", cfg.birth_match_m, pos(cfg.birth_match_m), "> 0")?;
        check("same_person_m", cfg.same_person_m, pos(cfg.same_person_m), "> 0")?;
        check("max_fit", cfg.max_fit, pos(cfg.max_fit), "> 0")?;
        check("jump_margin_m", cfg.jump_margin_m, cfg.jump_margin_m >= 0.0, ">= 0")?;
        let a = &cfg.association;
        check("association.gate", a.gate, pos(a.gate), "> 0")?;
        check("association.ambiguity_ratio", a.ambiguity_ratio, (0.0..=1.0).contains(&a.ambiguity_ratio), "0..=1")?;
        check("association.min_agreeing_joints", a.min_agreeing_joints as f64, a.min_agreeing_joints >= 2, ">= 2")?;
        if rig.cameras.len() > MAX_CAMERAS {
            return Err(TrackerError::TooManyCameras(rig.cameras.len()));
        }
        let mut tracks = heapless::Vec::new();
        for k in 0..cfg.max_tracks {
            let f = FusionConfig { seed: fusion.seed.wrapping_add(0x9E37 * (k as u64 + 1)), ..fusion };
            let t = Track {
                filter: ParticleFilter::new(rig, f),
                live: false,
                id: 0,
                last_seen_ns: 0,
                median: None,
                velocity_m_s: [0.0; 3],
                estimate: Pose3D::empty(0),
                views: [None; MAX_CAMERAS],
                slot: make_slot(),
            };
            if tracks.push(t).is_err() {
                break;
            }
        }
        Ok(Tracker {
            cfg,
            rig: rig.clone(),
            tracks,
            candidates: heapless::Vec::new(),
            next_id: 1,
            report: FrameReport::default(),
            fates: [[Fate::Free; MAX_PERSONS_PER_CAMERA]; MAX_CAMERAS],
            mirrored: [[false; MAX_PERSONS_PER_CAMERA]; MAX_CAMERAS],
            predicted: [[None; NUM_JOINTS]; MAX_TRACKS],
        })
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// Cameras of the rig (the length of the frame [`Tracker::update`] takes).
    pub fn rig_cameras(&self) -> usize {
        self.rig.cameras.len()
    }

    /// Every pool slot, live or not.
    pub fn tracks(&self) -> &[Track<S>] {
        &self.tracks
    }

    /// Mutable pool slots (to feed each person's activity window).
    pub fn tracks_mut(&mut self) -> &mut [Track<S>] {
        &mut self.tracks
    }

    /// The live tracks' ids, poses and activities for the safety engine.
    pub fn persons(&self, out: &mut heapless::Vec<PersonInput, MAX_TRACKS>) {
        out.clear();
        for t in self.tracks.iter().filter(|t| t.live) {
            let _ = out.push(PersonInput { id: t.id, pose: t.estimate, activity: t.slot.activity() });
        }
    }

    /// The last frame set's report.
    pub fn report(&self) -> &FrameReport {
        &self.report
    }

    /// Takes one frame set: `frame[c]` holds rig camera `c`'s persons (missing cameras: fewer
    /// entries). Allocates nothing.
    pub fn update(&mut self, frame: &[CameraPersons]) -> &FrameReport {
        let cams = frame.len().min(self.rig.cameras.len());
        let now = frame[..cams].iter().map(|c| c.timestamp_ns).max().unwrap_or(0);
        self.report.timestamp_ns = now;
        self.report.doubts.clear();
        self.report.doubts_overflowed = false;
        self.report.births = 0;
        self.report.deaths = 0;
        self.report.ambiguous_views = 0;
        for (c, cp) in frame[..cams].iter().enumerate() {
            self.mirrored[c] = [false; MAX_PERSONS_PER_CAMERA];
            for (d, fate) in self.fates[c].iter_mut().enumerate() {
                let usable = cp
                    .persons
                    .get(d)
                    .is_some_and(|p| usable_joints(p, &self.cfg.association) >= self.cfg.association.min_joints);
                *fate = if usable { Fate::Free } else { Fate::Explained };
            }
            if cp.dropped > 0 {
                self.report.doubt(DoubtKind::Overflow { camera: c as u8 }, Place::Unknown);
            }
        }
        self.predict(now);
        for (c, cp) in frame[..cams].iter().enumerate() {
            self.match_camera(c, cp);
        }
        self.group_and_birth(frame, cams, now);
        self.report_unassociated(frame, cams);
        self.feed(frame, cams, now);
        &self.report
    }

    fn predict(&mut self, now: u64) {
        for (k, t) in self.tracks.iter_mut().enumerate() {
            t.views = [None; MAX_CAMERAS];
            self.predicted[k] = [None; NUM_JOINTS];
            if !t.live {
                continue;
            }
            let dt = t.median.map(|(_, at)| now.saturating_sub(at) as f64 * 1e-9).unwrap_or(0.0);
            let shift = t.velocity_m_s.map(|v| v * dt);
            self.predicted[k] =
                positions(&t.estimate).map(|p| p.map(|p| [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]]));
        }
    }

    /// Greedy matching of one camera's persons to the live tracks, leaving out ambiguous pairs.
    fn match_camera(&mut self, c: usize, cp: &CameraPersons) {
        let a = self.cfg.association;
        let camera = &self.rig.cameras[c];
        // cost[t][d]; INFINITY where not comparable or over the gate.
        let mut cost = [[f64::INFINITY; MAX_PERSONS_PER_CAMERA]; MAX_TRACKS];
        let mut mirror = [[false; MAX_PERSONS_PER_CAMERA]; MAX_TRACKS];
        let mut pairs: heapless::Vec<(f64, u8, u8), { MAX_TRACKS * MAX_PERSONS_PER_CAMERA }> = heapless::Vec::new();
        for (t, track) in self.tracks.iter().enumerate() {
            if !track.live {
                continue;
            }
            for (d, p) in cp.persons.iter().enumerate() {
                if self.fates[c][d] != Fate::Free {
                    continue;
                }
                // The pose as given, or left/right swapped if that fits the track better.
                let straight = reprojection_cost(camera, &self.predicted[t], p, &a);
                let swapped = reprojection_cost(camera, &self.predicted[t], &mirror_pose(p), &a);
                let (best, m) = match (straight, swapped) {
                    (Some(x), Some(y)) if y < x => (Some(y), true),
                    (None, Some(y)) => (Some(y), true),
                    (x, _) => (x, false),
                };
                if let Some(x) = best.filter(|x| *x <= a.gate) {
                    cost[t][d] = x;
                    mirror[t][d] = m;
                    let _ = pairs.push((x, t as u8, d as u8));
                }
            }
        }
        pairs.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
        let mut track_done = [false; MAX_TRACKS];
        for &(x, t, d) in &pairs {
            let (t, d) = (t as usize, d as usize);
            if track_done[t] || self.fates[c][d] != Fate::Free {
                continue;
            }
            // The second best alternative for this person (another track) and for this track
            // (another person), among those still open.
            let other_track =
                (0..MAX_TRACKS).filter(|&u| u != t && !track_done[u]).map(|u| cost[u][d]).fold(f64::INFINITY, f64::min);
            let other_person = (0..cp.persons.len())
                .filter(|&e| e != d && self.fates[c][e] == Fate::Free)
                .map(|e| cost[t][e])
                .fold(f64::INFINITY, f64::min);
            if x > a.ambiguity_ratio * other_track.min(other_person) {
                // Too close to call: neither the person nor the track uses this view, and the
                // person counts as explained (a track is right there).
                self.fates[c][d] = Fate::Explained;
                track_done[t] = true;
                self.report.ambiguous_views += 1;
                continue;
            }
            self.fates[c][d] = Fate::Track(t as u8);
            self.mirrored[c][d] = mirror[t][d];
            self.tracks[t].views[c] = Some(d as u8);
            track_done[t] = true;
        }
    }

    /// Groups the persons no track explains across cameras; gives groups to tracks that lost those
    /// views, or makes them candidates and births.
    fn group_and_birth(&mut self, frame: &[CameraPersons], cams: usize, now: u64) {
        let a = self.cfg.association;
        self.candidates.iter_mut().for_each(|c| c.seen = false);
        loop {
            // The best agreeing pair of free persons in two cameras.
            let mut best: Option<(f64, usize, usize, usize, usize, Positions)> = None;
            for ca in 0..cams {
                for cb in ca + 1..cams {
                    for (da, pa) in frame[ca].persons.iter().enumerate() {
                        if self.fates[ca][da] != Fate::Free {
                            continue;
                        }
                        for (db, pb) in frame[cb].persons.iter().enumerate() {
                            if self.fates[cb][db] != Fate::Free {
                                continue;
                            }
                            let Some(fit) = triangulate_pair(&self.rig.cameras[ca], pa, &self.rig.cameras[cb], pb, &a)
                            else {
                                continue;
                            };
                            // Prefer pairs that agree on more joints, then more tightly.
                            let score = fit.reprojection_px - 2.0 * fit.agreeing as f64;
                            if best.as_ref().is_none_or(|b| score < b.0) {
                                best = Some((score, ca, da, cb, db, fit.joints));
                            }
                        }
                    }
                }
            }
            let Some((_, ca, da, cb, db, joints)) = best else { break };
            let mut group = Group { members: heapless::Vec::new(), joints, median: [0.0; 3] };
            let _ = group.members.push((ca as u8, da as u8));
            let _ = group.members.push((cb as u8, db as u8));
            self.fates[ca][da] = Fate::Grouped;
            self.fates[cb][db] = Fate::Grouped;
            // Other cameras: the free person the pair's skeleton reprojects onto best.
            for (c, cp) in frame[..cams].iter().enumerate() {
                if c == ca || c == cb {
                    continue;
                }
                let pick = cp
                    .persons
                    .iter()
                    .enumerate()
                    .filter(|(d, _)| self.fates[c][*d] == Fate::Free)
                    .filter_map(|(d, p)| reprojection_cost(&self.rig.cameras[c], &group.joints, p, &a).map(|x| (x, d)))
                    .filter(|(x, _)| *x <= a.gate)
                    .min_by(|x, y| x.0.total_cmp(&y.0));
                if let Some((_, d)) = pick {
                    self.fates[c][d] = Fate::Grouped;
                    let _ = group.members.push((c as u8, d as u8));
                }
            }
            if group.members.len() > 2 {
                let mut views: heapless::Vec<(usize, &Pose2D), MAX_MEMBER_VIEWS> = heapless::Vec::new();
                for &(c, d) in &group.members {
                    let _ = views.push((c as usize, &frame[c as usize].persons[d as usize]));
                }
                let joints = triangulate_views(&self.rig, &views, &a);
                if joints.iter().flatten().count() >= a.min_agreeing_joints {
                    group.joints = joints;
                }
            }
            let Some(median) = median_point(&group.joints) else { continue };
            group.median = median;
            self.place_group(&group, now);
        }
        self.candidates.retain(|c| c.seen);
    }

    fn place_group(&mut self, group: &Group, now: u64) {
        // A live track right there: the group is that person, seen by cameras whose views the
        // gate kept from the track (a fast turn, a restart). Views from cameras the track already
        // has are duplicates: explained, not used.
        let owner = self
            .tracks
            .iter()
            .enumerate()
            .filter(|(_, t)| t.live)
            .filter_map(|(k, t)| t.median.map(|(m, _)| (k, dist(&m, &group.median))))
            .filter(|(_, d)| *d <= self.cfg.same_person_m)
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .map(|(k, _)| k);
        if let Some(k) = owner {
            for &(c, d) in &group.members {
                if self.tracks[k].views[c as usize].is_none() {
                    self.tracks[k].views[c as usize] = Some(d);
                    self.fates[c as usize][d as usize] = Fate::Track(k as u8);
                } else {
                    self.fates[c as usize][d as usize] = Fate::Explained;
                }
            }
            return;
        }
        let first_camera = group.members[0].0;
        let matched = self
            .candidates
            .iter()
            .enumerate()
            .filter(|(_, c)| !c.seen)
            .map(|(i, c)| (i, dist(&c.median, &group.median)))
            .filter(|(_, d)| *d <= self.cfg.birth_match_m)
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .map(|(i, _)| i);
        let frames = match matched {
            Some(i) => {
                let c = &mut self.candidates[i];
                c.frames += 1;
                c.seen = true;
                c.median = group.median;
                c.frames
            }
            None => {
                let c = Candidate { median: group.median, frames: 1, seen: true };
                if self.candidates.push(c).is_err() {
                    self.report.doubt(DoubtKind::PoolFull, Place::Point(group.median));
                    return;
                }
                1
            }
        };
        if frames < self.cfg.birth_frames {
            self.report.doubt(DoubtKind::Unconfirmed { camera: first_camera }, Place::Point(group.median));
            return;
        }
        let Some(k) = self.tracks.iter().position(|t| !t.live) else {
            self.report.doubt(DoubtKind::PoolFull, Place::Point(group.median));
            return;
        };
        if let Some(i) = matched {
            self.candidates.swap_remove(i);
        }
        let t = &mut self.tracks[k];
        t.filter.reset();
        t.live = true;
        t.id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1).max(1);
        t.last_seen_ns = now;
        t.median = None;
        t.velocity_m_s = [0.0; 3];
        t.estimate = Pose3D::empty(now);
        t.slot.on_birth();
        for &(c, d) in &group.members {
            t.views[c as usize] = Some(d);
            self.fates[c as usize][d as usize] = Fate::Track(k as u8);
        }
        self.report.births += 1;
    }

    fn report_unassociated(&mut self, frame: &[CameraPersons], cams: usize) {
        for (c, cp) in frame[..cams].iter().enumerate() {
            for (d, p) in cp.persons.iter().enumerate() {
                if self.fates[c][d] != Fate::Free {
                    continue;
                }
                let camera = &self.rig.cameras[c];
                let place = centre_px(p, &self.cfg.association)
                    .and_then(|px| camera.unproject(&px))
                    .map(|(o, u)| Place::Ray { origin_m: [o.x, o.y, o.z], direction: [u.x, u.y, u.z] })
                    .unwrap_or(Place::Unknown);
                self.report.doubt(DoubtKind::Unassociated { camera: c as u8 }, place);
            }
        }
    }

    fn feed(&mut self, frame: &[CameraPersons], cams: usize, now: u64) {
        let death_ns = (self.cfg.death_after_ms * 1e6) as u64;
        for t in self.tracks.iter_mut().filter(|t| t.live) {
            let seen = t.views[..cams].iter().any(Option::is_some);
            for (c, cp) in frame[..cams].iter().enumerate() {
                let view = t.views[c].and_then(|d| cp.persons.get(d as usize).map(|p| (d, p)));
                let pose = match view {
                    Some((d, p)) if self.mirrored[c][d as usize] => mirror_pose(p),
                    Some((_, p)) => *p,
                    None => EMPTY_POSE2D,
                };
                t.filter.update(c, cp.timestamp_ns, &pose);
            }
            if seen {
                t.last_seen_ns = now;
            }
            t.estimate = t.filter.estimate();
            let median = median_point(&positions(&t.estimate));
            if now.saturating_sub(t.last_seen_ns) > death_ns || median.is_none() {
                t.live = false;
                self.report.deaths += 1;
                continue;
            }
            let Some(m) = median else { continue };
            let jumped = t.median.is_some_and(|(prev, at)| {
                let dt = now.saturating_sub(at) as f64 * 1e-9;
                dist(&m, &prev) > self.cfg.max_speed_m_s * dt + self.cfg.jump_margin_m
            });
            // The filter refuses views far from the body (it holds the person where they were
            // until its joints time out); views that all disagree with it are as gross an error.
            let est = positions(&t.estimate);
            let (mut given, mut misfit) = (0, 0);
            for (c, cp) in frame[..cams].iter().enumerate() {
                let Some(d) = t.views[c] else { continue };
                let Some(p) = cp.persons.get(d as usize) else { continue };
                let p = if self.mirrored[c][d as usize] { mirror_pose(p) } else { *p };
                if let Some(x) = reprojection_cost(&self.rig.cameras[c], &est, &p, &self.cfg.association) {
                    given += 1;
                    misfit += usize::from(x > self.cfg.max_fit);
                }
            }
            if jumped || (given >= 2 && 2 * misfit > given) {
                // Its identity cannot be trusted: end it; the person is born again from
                // consistent views. Reported where its views put the person.
                let mut views: heapless::Vec<(usize, &Pose2D), MAX_MEMBER_VIEWS> = heapless::Vec::new();
                for (c, cp) in frame[..cams].iter().enumerate() {
                    if let Some(p) = t.views[c].and_then(|d| cp.persons.get(d as usize)) {
                        let _ = views.push((c, p));
                    }
                }
                let place = median_point(&triangulate_views(&self.rig, &views, &self.cfg.association))
                    .map(Place::Point)
                    .unwrap_or(Place::Point(m));
                t.live = false;
                if self.report.doubts.push(Doubt { kind: DoubtKind::Jump { track_id: t.id }, place }).is_err() {
                    self.report.doubts_overflowed = true;
                }
                continue;
            }
            if let Some((prev, at)) = t.median {
                let dt = now.saturating_sub(at) as f64 * 1e-9;
                if dt > 1e-4 {
                    let v = [(m[0] - prev[0]) / dt, (m[1] - prev[1]) / dt, (m[2] - prev[2]) / dt];
                    t.velocity_m_s = std::array::from_fn(|k| 0.5 * t.velocity_m_s[k] + 0.5 * v[k]);
                }
            }
            t.median = Some((m, now));
            t.slot.on_pose(&t.estimate);
        }
    }
}
