//! The tracker's doubts against the robot: a person the box cannot account for (seen by one
//! camera only, not yet confirmed, beyond the pool, past the 2D stage's list, or a track that
//! jumped) is a stop reason when they may be near the robot — within the same distance of the
//! robot's reach envelope at which a low-confidence pose stops it (`faults.low_confidence_within_m`).
//! A person seen by one camera is somewhere on a ray: near when any point of the ray within
//! [`RAY_RANGE_M`] is near. A doubt of unknown place is near.
//!
//! The same distance tells the 2D stage whom not to make wait: [`urgent_persons`] marks the 2D
//! persons that fed a track near the robot, or no track, which the stage then runs on every frame
//! whatever its cap on landmark runs.

use crate::safety::config::REACH_ZONE;
use crate::safety::{Fault, SafetyConfig};

use super::tracker::{DoubtKind, FrameReport, Place, Track};
use crate::skeleton::Pose3D;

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

/// Distance of a fused pose to the robot's reach envelope, m: its nearest joint's; 0 (near) for a
/// pose with no joint, as for a doubt of unknown place.
pub fn pose_distance_to_reach_m(cfg: &SafetyConfig, pose: &Pose3D) -> f64 {
    let d = pose
        .joints
        .iter()
        .flatten()
        .map(|j| distance_to_reach_m(cfg, &Place::Point(j.position_m)))
        .fold(f64::INFINITY, f64::min);
    if d.is_finite() { d } else { 0.0 }
}

/// For rig camera `camera`: `out[i]` is set when that camera's 2D person `i` of the last frame set
/// fed a live track within `faults.low_confidence_within_m` of the reach envelope (the distance at
/// which a doubt stops the robot), or fed no live track at all (a person not yet confirmed, seen by
/// this camera alone, or left out as ambiguous: the tracker needs it in consecutive sets to
/// account for it, and near the robot it is a STOP until then); cleared for persons that fed a
/// track farther away. `out` holds the camera's persons, in the order of its list. Allocates
/// nothing.
pub fn urgent_persons<S>(cfg: &SafetyConfig, tracks: &[Track<S>], camera: usize, out: &mut [bool]) {
    out.fill(true);
    let near_m = cfg.faults.low_confidence_within_m;
    for t in tracks.iter().filter(|t| t.is_live()) {
        let Some(i) = t.view(camera) else { continue };
        if let Some(o) = out.get_mut(i as usize) {
            *o = pose_distance_to_reach_m(cfg, t.pose()) <= near_m;
        }
    }
}
