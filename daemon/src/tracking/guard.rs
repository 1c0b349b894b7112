//! The tracker's doubts against the robot: a person the box cannot account for (seen by one
//! camera only, not yet confirmed, beyond the pool, past the 2D stage's list, or a track that
//! jumped) is a stop reason when they may be near the robot — within the same distance of the
//! robot's reach envelope at which a low-confidence pose stops it (`faults.low_confidence_within_m`).
//! A person seen by one camera is somewhere on a ray: near when any point of the ray within
//! [`RAY_RANGE_M`] is near. A doubt of unknown place is near.
//!
//! Whom the 2D stage must not make wait ([`urgent_persons`]): the 2D persons that fed no track,
//! and those whose track the engine could put in WARN or STOP before their next landmark run
//! under the stage's cap ([`is_urgent`]: the engine's own margin, [`crate::safety::Proximity`],
//! within [`urgency_band_m`]), or whose confidence is near the low-confidence fault while near the
//! robot. The stage runs those on every frame.

use crate::safety::config::REACH_ZONE;
use crate::safety::{Fault, Proximity, SafetyConfig};

use super::tracker::{DoubtKind, FrameReport, Place, Track};

/// How far along a single camera's ray a person may stand, m (beyond any indoor or site rig).
pub const RAY_RANGE_M: f64 = 30.0;

/// Sampling step along a ray, m (the distance is exact to half of it).
const RAY_STEP_M: f64 = 0.05;

/// Distance of a place to the robot's reach envelope, m (0 for an unknown place).
pub fn distance_to_reach_m(cfg: &SafetyConfig, place: &Place) -> f64 {
    let Some(reach) = cfg.zones.get(REACH_ZONE) else { return 0.0 };
    match *place {
        Place::Point(p) => reach.shape.distance(p).0,
        Place::Ray { origin_m, direction } => {
            let mut best = f64::INFINITY;
            let steps = (RAY_RANGE_M / RAY_STEP_M) as usize;
            for i in 0..=steps {
                let s = i as f64 * RAY_STEP_M;
                let p =
                    [origin_m[0] + s * direction[0], origin_m[1] + s * direction[1], origin_m[2] + s * direction[2]];
                best = best.min(reach.shape.distance(p).0);
            }
            best
        }
        Place::Unknown => 0.0,
    }
}

/// The fault, if any, that the frame set's doubts make: the first doubt near the robot.
pub fn doubt_fault(cfg: &SafetyConfig, report: &FrameReport) -> Option<Fault> {
    if report.doubts_overflowed {
        return Some(Fault::TooManyPersons);
    }
    let near_m = cfg.faults.low_confidence_within_m;
    report.doubts.iter().find(|d| distance_to_reach_m(cfg, &d.place) <= near_m).map(|d| match d.kind {
        DoubtKind::Unassociated { camera } | DoubtKind::Unconfirmed { camera } => Fault::UnassociatedPerson { camera },
        DoubtKind::PoolFull | DoubtKind::Overflow { .. } => Fault::TooManyPersons,
        DoubtKind::Jump { track_id } => Fault::TrackJump { person_id: track_id },
    })
}

/// A tracked person's confidence this close above `faults.min_pose_confidence` keeps them urgent
/// while within `faults.low_confidence_within_m` of the reach envelope: a view fewer could take
/// them under it, which is a STOP.
pub const CONFIDENCE_BAND: f64 = 0.1;

/// How far beyond a WARN or STOP condition a tracked person must be to wait for a landmark run,
/// m: the hysteresis, plus the way they can cover at the approach speed (the larger of
/// `separation.v_h_mps` and `v_h_near_mps`) while their views are stale, `stale_s`: the longest
/// a person can go unreported in a camera under the 2D stage's cap, plus one set (the margin is
/// re-assessed once a set).
pub fn urgency_band_m(cfg: &SafetyConfig, stale_s: f64) -> f64 {
    let s = &cfg.separation;
    s.hysteresis_m + s.v_h_mps.max(s.v_h_near_mps) * stale_s
}

/// Whether a tracked person at `p` (the engine's [`crate::safety::Engine::proximity`]) must be
/// looked at on every frame: within `band_m` of a WARN or STOP condition, near the robot with a
/// confidence within [`CONFIDENCE_BAND`] of the low-confidence fault, or of unknown place (a live
/// track with no joint: as a doubt of unknown place, near).
pub fn is_urgent(cfg: &SafetyConfig, p: &Proximity, band_m: f64) -> bool {
    let f = &cfg.faults;
    p.margin_m <= band_m
        || !p.reach_m.is_finite()
        || (p.reach_m <= f.low_confidence_within_m && p.confidence < f.min_pose_confidence + CONFIDENCE_BAND)
}

/// For rig camera `camera`: `out[i]` is set when that camera's 2D person `i` of the last frame set
/// fed a live track marked in `urgent_track` (by index into `tracks`, from [`is_urgent`]), or fed
/// no live track at all (a person not yet confirmed, seen by this camera alone, or left out as
/// ambiguous: the tracker needs it in consecutive sets to account for it, and near the robot it is
/// a STOP until then); cleared for persons that fed another track. `out` holds the camera's
/// persons, in the order of its list. Allocates nothing.
pub fn urgent_persons<S>(tracks: &[Track<S>], urgent_track: &[bool], camera: usize, out: &mut [bool]) {
    out.fill(true);
    for (t, &u) in tracks.iter().zip(urgent_track).filter(|(t, _)| t.is_live()) {
        let Some(i) = t.view(camera) else { continue };
        if let Some(o) = out.get_mut(i as usize) {
            *o = u;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> SafetyConfig {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../systemd/hrc-guard.toml");
        SafetyConfig::load(std::path::Path::new(path)).unwrap()
    }

    #[test]
    fn the_band_is_the_hysteresis_plus_the_way_covered_while_views_are_stale() {
        let cfg = shipped();
        assert_eq!(urgency_band_m(&cfg, 0.0), cfg.separation.hysteresis_m);
        // 2.0 m/s (v_h_near_mps, the larger) for 3 sets of 100 ms.
        assert!((urgency_band_m(&cfg, 0.3) - (cfg.separation.hysteresis_m + 0.6)).abs() < 1e-12);
    }

    #[test]
    fn a_person_waits_only_beyond_the_band_and_clear_of_the_low_confidence_fault() {
        let cfg = shipped();
        let (min_conf, near_m) = (cfg.faults.min_pose_confidence, cfg.faults.low_confidence_within_m);
        let p = |margin_m: f64, reach_m: f64, confidence: f64| Proximity { margin_m, reach_m, confidence };
        assert!(is_urgent(&cfg, &p(-0.2, 0.0, 0.9), 0.7), "in WARN or STOP");
        assert!(is_urgent(&cfg, &p(0.7, 2.0, 0.9), 0.7), "at the band's edge");
        assert!(!is_urgent(&cfg, &p(0.71, 2.0, 0.9), 0.7), "beyond it, confident, within low_confidence_within_m");
        assert!(is_urgent(&cfg, &p(1.5, near_m, min_conf + CONFIDENCE_BAND - 0.01), 0.7), "near the confidence fault");
        assert!(!is_urgent(&cfg, &p(1.5, near_m + 0.01, 0.0), 0.7), "unconfident but farther than the fault looks");
        assert!(is_urgent(&cfg, &p(f64::INFINITY, f64::INFINITY, 0.0), 0.7), "a pose with no joint: place unknown");
    }
}
