//! Several people through `run`'s pipeline: the four bundled demo videos fed as the capture
//! threads feed them, with OpenPose's raw detections of the trial (`data/pose2sim-demo/pose`:
//! besides the participant, cam01 and cam02 see a bystander at the back, whom Pose2Sim's own
//! association drops), the multi-person tracker and the safety engine, as in `hrc-guard run`.
//!
//! The point of it: with the robot placed beside the bystander, a box that guards only the
//! participant (`pose-associated`) runs the robot, and ours stops it, naming the bystander.
//! And the pipeline tells the 2D stage which of each camera's persons fed a track the engine could
//! soon put in WARN or STOP, or no track (they are run on every frame whatever the stage's cap on
//! landmark runs).

mod appliance_common;

use appliance_common::{NAMES, Rig, guest_safety, rig_with, rig_with_stage};
use calibration::RigSource;
use hal::can::{Reason, WireState};
use hrc_guard::appliance::frameset::FrameSet;
use hrc_guard::appliance::shared::Shared;
use hrc_guard::appliance::stage::{Pose2dStage, Recorded};
use hrc_guard::safety::{Cause, Fault, MAX_CAMERAS, SafetyConfig};
use hrc_guard::tracking::CameraPersons;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::{Arc, Mutex};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// The live tracks after `n` frame periods: (id, cameras used, mean joint position).
fn settle(r: &mut Rig, n: usize) -> Vec<(u32, usize, [f64; 3])> {
    for _ in 0..n {
        r.tick(None);
    }
    r.run
        .tracker()
        .unwrap()
        .tracks()
        .iter()
        .filter(|t| t.is_live())
        .map(|t| {
            let pts: Vec<[f64; 3]> = t.pose().joints.iter().flatten().map(|j| j.position_m).collect();
            let m = std::array::from_fn(|k| pts.iter().map(|q| q[k]).sum::<f64>() / pts.len() as f64);
            (t.id(), t.views_used(), m)
        })
        .collect()
}

fn dist_xy(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The guest's safety config with the robot's base at `base` (x, y).
fn robot_at(base: [f64; 2]) -> SafetyConfig {
    let text = std::fs::read_to_string(format!("{ROOT}/tests/vm/guest/safety.toml")).unwrap();
    let moved = text.replace("base_m = [20.0, 0.0, 0.0]", &format!("base_m = [{}, {}, 0.0]", base[0], base[1]));
    assert_ne!(moved, text, "the guest config's robot line changed: update this test");
    SafetyConfig::from_toml_str(&moved, "robot_at").unwrap()
}

#[test]
fn the_participant_and_the_bystander_are_both_tracked_and_the_robot_runs_when_both_are_far() {
    let _serial = appliance_common::serial();
    let tmp = tempfile::tempdir().unwrap();
    let mut r = rig_with(tmp.path().join("inc"), "pose", guest_safety(), 4);
    let tracks = settle(&mut r, 30);
    assert_eq!(tracks.len(), 2, "participant and bystander: {tracks:?}");
    let participant = tracks.iter().find(|t| t.1 >= 3).expect("the participant, seen by 3-4 cameras");
    let bystander = tracks.iter().find(|t| t.0 != participant.0).unwrap();
    assert_eq!(bystander.1, 2, "the bystander: seen by cam01 and cam02 only");
    let apart = dist_xy(participant.2, bystander.2);
    assert!((2.5..4.5).contains(&apart), "the bystander stands ~3.4 m behind: {apart:.2} m");
    assert_eq!(r.shared.persons.load(Relaxed), 2);
    assert_eq!(r.shared.decision.load().state, WireState::Run, "robot 20 m away");
    // The pipeline's part of T_r runs from the previous set's capture (the sets come a frame
    // period apart here): an event just after one capture is first seen in the next set.
    let s_p = r.run.decision().unwrap().s_p;
    let cfg = guest_safety();
    let pipeline_ms = s_p.t_r_s * 1e3 - cfg.separation.output_latency_ms - cfg.robot.reaction_ms;
    let period_ms = 1e3 / f64::from(appliance_common::FPS);
    assert!(pipeline_ms >= period_ms - 1.0, "pipeline latency {pipeline_ms:.1} ms, sets {period_ms:.1} ms apart");
    assert!(pipeline_ms < 10.0 * period_ms, "pipeline latency {pipeline_ms:.1} ms");
    // Identities hold frame to frame.
    let later = settle(&mut r, 20);
    let ids = |t: &[(u32, usize, [f64; 3])]| t.iter().map(|t| t.0).collect::<Vec<_>>();
    assert_eq!(ids(&later), ids(&tracks), "no identity switch, no new track");
}

#[test]
fn a_robot_beside_the_bystander_stops_for_the_bystander_not_for_the_participant() {
    let _serial = appliance_common::serial();
    // Where the bystander stands (measured by the test above's tracks, ~[-4.4, 0.4]).
    let tmp = tempfile::tempdir().unwrap();
    let mut probe = rig_with(tmp.path().join("p"), "pose", guest_safety(), 4);
    let tracks = settle(&mut probe, 30);
    let bystander = *tracks.iter().find(|t| t.1 == 2).expect("bystander track");
    let base = [bystander.2[0], bystander.2[1]];

    // The participant alone (Pose2Sim's associated detections): 3.4 m from the robot's base, 2.3 m
    // from its reach, about at S_p (~1.8 m with the sets 67 ms apart) + the 0.5 m warn band: the
    // robot keeps moving (RUN or WARN, not STOP).
    let mut one = rig_with(tmp.path().join("a"), "pose-associated", robot_at(base), 4);
    settle(&mut one, 40);
    assert_ne!(one.shared.decision.load().state, WireState::Stop, "participant only: beyond S_p");

    // Everyone: the bystander is in the robot's reach: STOP, and the cause names their track.
    let mut all = rig_with(tmp.path().join("b"), "pose", robot_at(base), 4);
    let tracks = settle(&mut all, 40);
    let d = all.shared.decision.load();
    assert_eq!(d.state, WireState::Stop);
    let bystander_id = tracks.iter().find(|t| t.1 == 2).expect("bystander track").0;
    let cause = all.run.decision().unwrap().cause;
    let person = match cause {
        Some(Cause::Separation { person_id, .. } | Cause::Zone { person_id, .. }) => person_id,
        other => panic!("expected a separation stop, got {other:?}"),
    };
    assert_eq!(person, bystander_id, "the reason names the bystander");

    // One track only: the participant takes it (seen first by more cameras); the bystander is a
    // person the box cannot account for, near the robot: STOP (too_many_persons), not ignored.
    let mut full = rig_with(tmp.path().join("c"), "pose", robot_at(base), 1);
    let tracks = settle(&mut full, 40);
    assert_eq!(tracks.len(), 1);
    let d = full.shared.decision.load();
    assert_eq!((d.state, d.reason), (WireState::Stop, Reason::OtherFault), "{tracks:?}");
    assert_eq!(full.run.decision().unwrap().cause, Some(Cause::Fault(Fault::TooManyPersons)));
}

/// Per appliance camera, the last urgent hint the pipeline gave the 2D stage, and whether any hint
/// so far had a person marked.
type Hints = Arc<Mutex<([Option<Vec<bool>>; MAX_CAMERAS], bool)>>;

/// The replaying stage, keeping the pipeline's hints (allocates: a test probe, not the product).
struct Watched {
    inner: Recorded,
    hints: Hints,
}

impl Pose2dStage for Watched {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn present(&self) -> bool {
        self.inner.present()
    }
    fn detect(&mut self, set: &FrameSet, shared: &Shared, out: &mut [CameraPersons; MAX_CAMERAS]) {
        self.inner.detect(set, shared, out)
    }
    fn set_urgent(&mut self, camera: usize, urgent: &[bool]) {
        let mut h = self.hints.lock().unwrap();
        h.0[camera] = Some(urgent.to_vec());
        h.1 |= urgent.contains(&true);
    }
}

fn watched_rig(dir: &std::path::Path, safety: SafetyConfig) -> (Rig, Hints) {
    let hints: Hints = Arc::default();
    let h = Arc::clone(&hints);
    let r = rig_with_stage(dir.to_owned(), "pose", safety, 4, move |inner| Box::new(Watched { inner, hints: h }));
    (r, hints)
}

#[test]
fn the_2d_stage_is_told_which_persons_the_engine_could_soon_stop_for() {
    let _serial = appliance_common::serial();
    let tmp = tempfile::tempdir().unwrap();
    // Robot 20 m away: before their tracks are born the persons are urgent (not accounted for);
    // once both are tracked nobody is, and every camera gets its hint, one entry per person.
    let (mut far, hints) = watched_rig(&tmp.path().join("far"), guest_safety());
    settle(&mut far, 30);
    {
        let h = hints.lock().unwrap();
        assert!(h.1, "persons not yet tracked are urgent");
        for c in 0..NAMES.len() {
            let hint = h.0[c].as_ref().expect("a hint");
            assert!(!hint.is_empty() && !hint.contains(&true), "camera {c}: nobody near a robot 20 m away {hint:?}");
        }
    }

    // The robot beside the bystander, with the shipped `low_confidence_within_m = 3.0`. Urgency
    // follows the engine's own margin, so it depends on the robot: the bystander (in the reach)
    // is urgent in the two cameras that see them either way; the participant, ~2.4 m from the
    // reach (within the 3 m at which a doubt would stop the robot, which is what made them urgent
    // before), is urgent beside a 1 m/s robot (S_p ~1.6 m + the 0.5 m warn band leave less than
    // the band) and not beside a 0.25 m/s one that stops in 100 ms (S_p ~0.8 m).
    let tmp2 = tempfile::tempdir().unwrap();
    let mut probe = rig_with(tmp2.path().join("p"), "pose", guest_safety(), 4);
    let bystander = *settle(&mut probe, 30).iter().find(|t| t.1 == 2).expect("bystander track");
    let rig = RigSource::parse(&format!("pose2sim:{ROOT}/data/pose2sim-demo/calibration/Calib_qualisys.toml"))
        .unwrap()
        .load()
        .unwrap();
    for slow in [false, true] {
        let text = std::fs::read_to_string(format!("{ROOT}/tests/vm/guest/safety.toml")).unwrap();
        let mut near = text
            .replace("base_m = [20.0, 0.0, 0.0]", &format!("base_m = [{}, {}, 0.0]", bystander.2[0], bystander.2[1]));
        if slow {
            near = near
                .replace("max_speed_mps = 1.0", "max_speed_mps = 0.25")
                .replace("stop_time_ms = 300", "stop_time_ms = 100");
        }
        assert!(
            near.contains("low_confidence_within_m = 3.0")
                && !near.contains("[20.0, 0.0")
                && (!slow || near.contains("max_speed_mps = 0.25") && near.contains("stop_time_ms = 100")),
            "the guest config changed"
        );
        let (mut r, hints) =
            watched_rig(&tmp2.path().join(format!("near{slow}")), SafetyConfig::from_toml_str(&near, "near").unwrap());
        settle(&mut r, 30);
        let tracker = r.run.tracker().unwrap();
        let live: Vec<_> = tracker.tracks().iter().filter(|t| t.is_live()).collect();
        let by = live.iter().find(|t| t.views_used() == 2).expect("bystander track");
        let part = live.iter().find(|t| t.views_used() >= 3).expect("participant track");
        // The participant's nearest joint to the reach cylinder (radius 1 m about the base).
        let reach = part
            .pose()
            .joints
            .iter()
            .flatten()
            .map(|j| dist_xy(j.position_m, [bystander.2[0], bystander.2[1], 0.0]) - 1.0)
            .fold(f64::INFINITY, f64::min);
        assert!((1.5..3.0).contains(&reach), "participant {reach:.2} m from the reach: within low_confidence_within_m");
        let h = hints.lock().unwrap();
        for (c, name) in NAMES.iter().enumerate() {
            let hint = h.0[c].as_ref().expect("a hint");
            let marked: Vec<usize> = (0..hint.len()).filter(|&i| hint[i]).collect();
            let cam = rig.index_of_loose(name).unwrap();
            let mut expect: Vec<usize> = by.view(cam).into_iter().map(usize::from).collect();
            if !slow {
                expect.extend(part.view(cam).map(usize::from));
            }
            expect.sort();
            assert_eq!(marked, expect, "{name}, slow robot {slow}: urgent persons ({hint:?})");
        }
    }
}
