//! Multi-person tracking end to end on a synthetic four-camera rig (simulated detections of people
//! the test places): crossing people keep their identities, a person seen by two cameras of four is
//! tracked, one seen by a single camera creates no track but stops the robot when its ray passes
//! near it, births need two consistent frame sets, deaths come after the configured time, a full
//! pool and a 2D list overflow are faults near the robot, a track that teleports is ended and
//! reported, and the safety decision over several tracks is the most restrictive, naming the person.
//! Then the targets on the bundled real data (Panoptic ground truth, Pose2Sim detections).

mod safety_common;

use calibration::{Camera, Distortion, Intrinsics, Rig, RigSource};
use hrc_guard::eval::multi_person;
use hrc_guard::fusion::FusionConfig;
use hrc_guard::io::{openpose, panoptic_gt, trc};
use hrc_guard::safety::{Cause, DecisionInput, Fault, PersonInput, SafetyConfig, State};
use hrc_guard::sim::{SimConfig, Simulator};
use hrc_guard::skeleton::{NUM_JOINTS, Positions};
use hrc_guard::tracking::{
    CameraPersons, DoubtKind, FrameReport, MAX_TRACKS, Place, Tracker, TrackerConfig, doubt_fault, guard,
};
use nalgebra::{Matrix3, Rotation3, Vector3};

const FRAME_NS: u64 = 33_333_333;

/// Four cameras on a 6 m circle, 2.5 m up, looking at (0, 0, 1).
fn rig() -> Rig {
    let cameras = (0..4)
        .map(|k| {
            let a = std::f64::consts::FRAC_PI_2 * k as f64 + 0.3;
            let c = Vector3::new(6.0 * a.cos(), 6.0 * a.sin(), 2.5);
            let f = (Vector3::new(0.0, 0.0, 1.0) - c).normalize();
            let r = f.cross(&Vector3::z()).normalize();
            let d = f.cross(&r);
            let rot = Rotation3::from_matrix(&Matrix3::from_rows(&[r.transpose(), d.transpose(), f.transpose()]));
            Camera::new(
                format!("c{}", k + 1),
                (1280, 720),
                Intrinsics { fx: 800.0, fy: 800.0, cx: 640.0, cy: 360.0 },
                Distortion::default(),
                rot.scaled_axis(),
                -(rot * c),
            )
        })
        .collect();
    Rig { cameras }
}

/// An upright person standing at (x, y).
fn body(x: f64, y: f64) -> Positions {
    safety_common::BODY.map(|o| Some([x + o[0], y + o[1], o[2]]))
}

struct Scene {
    rig: Rig,
    sim: Simulator,
    frame: Vec<CameraPersons>,
    t_ns: u64,
}

impl Scene {
    fn new() -> Scene {
        let rig = rig();
        let frame = (0..rig.cameras.len()).map(|_| CameraPersons::empty(0)).collect();
        Scene {
            rig,
            sim: Simulator::new(SimConfig { noise_px: 2.0, dropout: 0.1, outliers: 0.0, seed: 5 }),
            frame,
            t_ns: 0,
        }
    }

    fn tracker(&self, cfg: TrackerConfig) -> Tracker {
        Tracker::new(&self.rig, cfg, FusionConfig::default(), || ()).unwrap()
    }

    /// The next frame set: each person seen by the listed cameras (in reverse order of listing in
    /// every camera, so the order says nothing).
    fn step(&mut self, tracker: &mut Tracker, people: &[(Positions, &[usize])]) -> FrameReport {
        self.t_ns += FRAME_NS;
        for f in &mut self.frame {
            f.reset(self.t_ns);
        }
        for (p, cams) in people.iter().rev() {
            for &c in *cams {
                let d = self.sim.detect(&self.rig.cameras[c], p);
                self.frame[c].push(d);
            }
        }
        tracker.update(&self.frame).clone()
    }
}

const ALL: &[usize] = &[0, 1, 2, 3];

fn live(t: &Tracker) -> Vec<(u32, [f64; 3])> {
    t.tracks()
        .iter()
        .filter(|t| t.is_live())
        .map(|t| {
            let js: Vec<[f64; 3]> = t.pose().joints.iter().flatten().map(|j| j.position_m).collect();
            let n = js.len() as f64;
            (t.id(), [0, 1, 2].map(|k| js.iter().map(|p| p[k]).sum::<f64>() / n))
        })
        .collect()
}

fn centre(p: &Positions) -> [f64; 3] {
    [0, 1, 2].map(|k| p.iter().flatten().map(|x| x[k]).sum::<f64>() / NUM_JOINTS as f64)
}

fn near(a: [f64; 3], b: [f64; 3], m: f64) -> bool {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt() <= m
}

/// The test safety config (robot at the origin, reach 1 m) with the robot moved to `base`.
fn safety_at(base: [f64; 3]) -> SafetyConfig {
    let text = safety_common::config_text("")
        .replace("base_m = [0.0, 0.0, 0.0]", &format!("base_m = [{}, {}, {}]", base[0], base[1], base[2]));
    SafetyConfig::from_toml_str(&text, "test").unwrap()
}

#[test]
fn crossing_people_keep_their_identities() {
    let mut s = Scene::new();
    let mut tr = s.tracker(TrackerConfig::default());
    let mut ids: [Option<u32>; 2] = [None, None];
    for i in 0..60 {
        let x = -2.0 + 4.0 * i as f64 / 59.0;
        let (a, b) = (body(x, 0.3), body(-x, -0.3));
        s.step(&mut tr, &[(a, ALL), (b, ALL)]);
        if i < 2 {
            continue;
        }
        let l = live(&tr);
        assert_eq!(l.len(), 2, "frame {i}: {l:?}");
        for (k, p) in [a, b].iter().enumerate() {
            let (id, _) =
                *l.iter().find(|(_, c)| near(*c, centre(p), 0.1)).unwrap_or_else(|| panic!("frame {i}: {k} untracked"));
            assert_eq!(*ids[k].get_or_insert(id), id, "frame {i}: person {k} changed identity");
        }
    }
}

#[test]
fn two_cameras_make_a_track_one_camera_a_doubt_on_its_ray() {
    let mut s = Scene::new();
    let mut tr = s.tracker(TrackerConfig::default());
    let (p1, p2) = (body(-1.0, 1.0), body(1.5, -1.0));
    let mut report = FrameReport::default();
    for _ in 0..5 {
        report = s.step(&mut tr, &[(p1, &[0, 1]), (p2, &[2])]);
    }
    let l = live(&tr);
    assert_eq!(l.len(), 1, "{l:?}");
    assert!(near(l[0].1, centre(&p1), 0.1), "{l:?}");
    let d = report.doubts.iter().find(|d| d.kind == DoubtKind::Unassociated { camera: 2 }).expect("doubt for camera 2");
    let Place::Ray { origin_m, direction } = d.place else { panic!("{d:?}") };
    // The ray passes through the person.
    let c = Vector3::from(centre(&p2)) - Vector3::from(origin_m);
    assert!((c - Vector3::from(direction) * c.dot(&Vector3::from(direction))).norm() < 0.3);
    // Near the robot it stops; with the robot 10 m behind the camera it does not.
    let cfg = safety_at([1.5, -1.0, 0.0]);
    assert_eq!(doubt_fault(&cfg, &report), Some(Fault::UnassociatedPerson { camera: 2 }));
    let behind = Vector3::from(origin_m) - Vector3::from(direction) * 10.0;
    let cfg = safety_at([behind.x, behind.y, 0.0]);
    assert!(guard::distance_to_reach_m(&cfg, &d.place) > 5.0);
    assert_eq!(doubt_fault(&cfg, &report), None);
}

#[test]
fn birth_needs_two_frame_sets_and_death_follows_the_configured_time() {
    let mut s = Scene::new();
    let cfg = TrackerConfig { death_after_ms: 200.0, ..TrackerConfig::default() };
    let mut tr = s.tracker(cfg);
    let p = body(0.5, 0.5);
    let r = s.step(&mut tr, &[(p, ALL)]);
    assert!(live(&tr).is_empty());
    assert!(r.doubts.iter().any(|d| matches!(d.kind, DoubtKind::Unconfirmed { .. })), "{r:?}");
    assert!(matches!(doubt_fault(&safety_at([0.0; 3]), &r), Some(Fault::UnassociatedPerson { .. })), "{r:?}");
    let r = s.step(&mut tr, &[(p, ALL)]);
    assert_eq!(r.births, 1);
    assert_eq!(live(&tr).len(), 1);
    // Gone from every camera: alive for the configured 200 ms, then ended.
    let mut ended_after = None;
    for k in 1..20 {
        let r = s.step(&mut tr, &[]);
        if r.deaths > 0 {
            ended_after = Some(k);
            break;
        }
    }
    let k = ended_after.expect("the track must end");
    assert!((6..=8).contains(&k), "ended after {k} frames (200 ms is 6 frames)");
}

#[test]
fn more_people_than_the_pool_is_a_fault_near_the_robot() {
    let mut s = Scene::new();
    let mut tr = s.tracker(TrackerConfig { max_tracks: 2, ..TrackerConfig::default() });
    let people = [(body(-1.5, 0.0), ALL), (body(0.0, 1.5), ALL), (body(1.5, -1.0), ALL)];
    let mut r = FrameReport::default();
    for _ in 0..4 {
        r = s.step(&mut tr, &people);
    }
    assert_eq!(live(&tr).len(), 2);
    let full = r.doubts.iter().find(|d| d.kind == DoubtKind::PoolFull).expect("pool full");
    let Place::Point(p) = full.place else { panic!() };
    assert_eq!(doubt_fault(&safety_at(p), &r), Some(Fault::TooManyPersons));
    assert_eq!(doubt_fault(&safety_at([40.0, 40.0, 0.0]), &r), None, "far from the robot it is no fault");
}

#[test]
fn a_two_d_list_overflow_is_a_fault() {
    let mut s = Scene::new();
    let mut tr = s.tracker(TrackerConfig::default());
    s.frame[1].reset(1);
    for _ in 0..hrc_guard::tracking::MAX_PERSONS_PER_CAMERA + 2 {
        s.frame[1].push(hrc_guard::skeleton::EMPTY_POSE2D);
    }
    assert_eq!(s.frame[1].dropped, 2);
    let r = tr.update(&s.frame).clone();
    assert!(r.doubts.iter().any(|d| d.kind == DoubtKind::Overflow { camera: 1 }));
    assert_eq!(doubt_fault(&safety_at([40.0, 40.0, 0.0]), &r), Some(Fault::TooManyPersons), "unknown place: near");
}

#[test]
fn a_track_that_teleports_is_ended_reported_and_reborn() {
    let mut s = Scene::new();
    // A gate so wide that any person is given to the track: a gross association error waiting.
    let mut cfg = TrackerConfig::default();
    cfg.association.gate = 100.0;
    let mut tr = s.tracker(cfg);
    for _ in 0..4 {
        s.step(&mut tr, &[(body(-1.0, 0.0), ALL)]);
    }
    let first = live(&tr)[0].0;
    // The person is elsewhere from now on, and the wide gate hands those views to the track.
    let mut jump = None;
    for k in 0..4 {
        let r = s.step(&mut tr, &[(body(2.0, 1.0), ALL)]);
        if let Some(d) = r.doubts.iter().find(|d| matches!(d.kind, DoubtKind::Jump { .. })) {
            jump = Some((k, *d, r.clone()));
            break;
        }
    }
    let (k, d, r) = jump.expect("the jump must be caught");
    assert_eq!(k, 0, "caught on the frame it happened");
    assert_eq!(d.kind, DoubtKind::Jump { track_id: first });
    assert!(!live(&tr).iter().any(|t| t.0 == first), "the track is ended");
    assert_eq!(doubt_fault(&safety_at([2.0, 1.0, 0.0]), &r), Some(Fault::TrackJump { person_id: first }));
    for _ in 0..3 {
        s.step(&mut tr, &[(body(2.0, 1.0), ALL)]);
    }
    let l = live(&tr);
    assert_eq!(l.len(), 1);
    assert!(l[0].0 != first && near(l[0].1, centre(&body(2.0, 1.0)), 0.1), "{l:?}");
}

#[test]
fn bad_tracker_settings_are_errors_naming_the_setting() {
    let r = rig();
    let err = Tracker::new(
        &r,
        TrackerConfig { max_tracks: MAX_TRACKS + 1, ..Default::default() },
        FusionConfig::default(),
        || (),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("max_tracks"), "{err}");
    let err = Tracker::new(
        &r,
        TrackerConfig { death_after_ms: f64::NAN, ..Default::default() },
        FusionConfig::default(),
        || (),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("death_after_ms"), "{err}");
}

#[test]
fn the_decision_over_tracks_is_the_most_restrictive_and_names_the_person() {
    let mut s = Scene::new();
    let mut tr = s.tracker(TrackerConfig::default());
    let mut engine = safety_common::Rig::start(safety_common::config(""));
    let far = body(-4.5, 0.0);
    let mut persons = heapless::Vec::<PersonInput, MAX_TRACKS>::new();
    let decide = |tr: &Tracker,
                  r: &FrameReport,
                  engine: &mut safety_common::Rig,
                  persons: &mut heapless::Vec<PersonInput, MAX_TRACKS>| {
        tr.persons(persons);
        // The engine's clock runs on from its start-up; the poses are of this instant.
        engine.t_ns += FRAME_NS;
        for c in engine.health.cameras.iter_mut().take(4) {
            c.last_frame_ns = engine.t_ns;
        }
        for p in persons.iter_mut() {
            p.pose.timestamp_ns = engine.t_ns;
        }
        let input = DecisionInput {
            timestamp_ns: engine.t_ns,
            persons,
            health: &engine.health,
            robot: engine.robot,
            manual_reset: false,
        };
        engine.engine.decide_with(&input, doubt_fault(engine.engine.config(), r))
    };
    // Both far: the robot runs.
    let mut last = None;
    for _ in 0..20 {
        let r = s.step(&mut tr, &[(far, ALL), (body(4.0, 1.5), ALL)]);
        last = Some(decide(&tr, &r, &mut engine, &mut persons));
    }
    assert_eq!(last.unwrap().state, State::Run, "{last:?}");
    // The second walks up to the robot: STOP, and the reason is that person's track.
    let mut d = None;
    for i in 0..40 {
        let k = i as f64 / 39.0;
        let r = s.step(&mut tr, &[(far, ALL), (body(4.0 - 3.0 * k, 1.5 - 1.3 * k), ALL)]);
        d = Some(decide(&tr, &r, &mut engine, &mut persons));
    }
    let d = d.unwrap();
    let l = live(&tr);
    assert_eq!(l.len(), 2, "{l:?}");
    let near_id = l.iter().find(|t| t.1[0].hypot(t.1[1]) < 2.0).map(|t| t.0).unwrap();
    assert_eq!(d.state, State::Stop);
    assert!(matches!(d.cause, Some(Cause::Separation { person_id, .. }) if person_id == near_id), "{:?}", d.cause);
}

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data");

#[test]
fn panoptic_three_people_hidden_identities_meet_the_targets() {
    let rig =
        RigSource::Panoptic(format!("{DATA}/panoptic-band1/calibration_160906_band1_hd.json").into()).load().unwrap();
    let rig = rig.select(&["00_03", "00_06", "00_12", "00_23"]).unwrap();
    let frames = panoptic_gt::read_dir(format!("{DATA}/panoptic-band1/hdPose3d_stage1_coco19").as_ref()).unwrap();
    let bar = indicatif::ProgressBar::hidden();
    let doubts = hrc_guard::eval::gt_check::implausible_joints(&frames);
    for seed in 1..=3 {
        let sim = SimConfig { noise_px: 3.0, dropout: 0.2, outliers: 0.0, seed };
        let fusion = FusionConfig { seed, ..FusionConfig::default() };
        let single = hrc_guard::eval::simulated::run(&rig, &frames, sim, &fusion, &doubts, &bar);
        let single_mm = hrc_guard::eval::mean(&single[0].1.errors_mm);
        let m =
            multi_person::run_simulated(&rig, &frames, sim, &fusion, &TrackerConfig::default(), &doubts, &bar).unwrap();
        let multi_mm = hrc_guard::eval::mean(&m.errors_mm);
        assert_eq!(m.missed_after_warm_up, 0, "seed {seed}: {m:?}");
        assert_eq!(m.identity_switches, 0, "seed {seed}");
        assert_eq!(m.false_tracks, 0, "seed {seed}");
        assert_eq!(m.tracks_created, 3, "seed {seed}");
        assert!(multi_mm <= 1.2 * single_mm, "seed {seed}: {multi_mm} mm vs single-person {single_mm} mm");
    }
}

fn pose2sim(cameras: &[&str]) -> multi_person::RealRun {
    let rig = RigSource::parse(&format!("pose2sim:{DATA}/pose2sim-demo/calibration/Calib_qualisys.toml"))
        .unwrap()
        .load()
        .unwrap();
    let mut cams = openpose::read_cameras(format!("{DATA}/pose2sim-demo/pose").as_ref(), None).unwrap();
    cams.retain(|c| cameras.contains(&c.name.as_str()));
    let aligned: Vec<(usize, &openpose::OpenPoseCamera)> =
        cams.iter().map(|c| (rig.index_of_loose(&c.name).unwrap(), c)).collect();
    multi_person::run_real(&rig, &aligned, 60.0, &FusionConfig::default(), &TrackerConfig::default()).unwrap()
}

fn reference() -> Vec<Positions> {
    let path = format!("{DATA}/pose2sim-demo/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc");
    let (p, axes) = trc::parse_spec(&format!("trc:{path}")).unwrap();
    trc::read(&p, axes).unwrap().frames.into_iter().map(|f| f.2).collect()
}

#[test]
fn pose2sim_raw_detections_track_the_participant_as_one_person() {
    let run = pose2sim(&["cam01", "cam02", "cam03", "cam04"]);
    let d = run.distances_to_mm(&reference());
    // The participant: one track, from the second frame on, where Pose2Sim puts them.
    let part: Vec<_> = d.iter().filter(|x| x.1 < 60.0).collect();
    assert_eq!(part.len(), 1, "{d:?}");
    let life = run.tracks.iter().find(|t| t.id == part[0].0).unwrap();
    assert!(life.first_frame <= 1 && life.frames == run.frames - life.first_frame, "{life:?}");
    // The only other track is the bystander whom cam01 and cam02 both see (the same woman at the
    // back of the room in both videos), metres from the participant; the third person cam01 sees
    // for one frame makes no track.
    assert!(run.tracks.len() <= 2, "{:?}", run.tracks);
    assert!(d.iter().all(|x| x.0 == part[0].0 || x.1 > 1000.0), "{d:?}");
}

#[test]
fn pose2sim_bystander_seen_by_one_camera_creates_no_track() {
    // Without cam02 the bystander is in cam01 only.
    let run = pose2sim(&["cam01", "cam03", "cam04"]);
    assert_eq!(run.tracks.len(), 1, "{:?}", run.tracks);
    assert!(
        run.frames_with_unassociated >= 90,
        "the bystander is a doubt every frame: {}",
        run.frames_with_unassociated
    );
    let d = run.distances_to_mm(&reference());
    assert!(d[0].1 < 60.0, "{d:?}");
}

fn hrc(args: &[&str]) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_hrc-guard")).args(args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON document on stdout")
}

#[test]
fn cli_hide_identities_reports_multi_person_figures() {
    let rig = format!("panoptic:{DATA}/panoptic-band1/calibration_160906_band1_hd.json");
    let gt = format!("panoptic:{DATA}/panoptic-band1/hdPose3d_stage1_coco19");
    let j = hrc(&[
        "eval",
        "fusion",
        "--rig",
        &rig,
        "--gt",
        &gt,
        "--cameras",
        "00_03,00_06,00_12,00_23",
        "--noise-px",
        "3",
        "--dropout",
        "0.2",
        "--seed",
        "2",
        "--hide-identities",
        "--json",
    ]);
    let m = &j["multi_person"];
    assert_eq!(m["identity_switches"], 0);
    assert_eq!(m["missed_track_frames"], 3, "the three people are tracked from the second frame on");
    assert_eq!(m["false_tracks"], 0);
    let single = j["methods"]["particle_filter"]["mpjpe_mean_mm"].as_f64().unwrap();
    assert!(m["mpjpe_mean_mm"].as_f64().unwrap() <= 1.2 * single, "{m}");
    // Real mode: the raw Pose2Sim detections with the peer's reconstruction.
    let rig = format!("pose2sim:{DATA}/pose2sim-demo/calibration/Calib_qualisys.toml");
    let det = format!("openpose:{DATA}/pose2sim-demo/pose");
    let trc = format!("trc:{DATA}/pose2sim-demo/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc");
    let j = hrc(&[
        "eval",
        "fusion",
        "--rig",
        &rig,
        "--detections",
        &det,
        "--reference",
        &trc,
        "--hide-identities",
        "--json",
    ]);
    let m = &j["multi_person"];
    assert_eq!(m["participant_track_frames"], 99, "{m}");
    assert!(m["participant_ref_distance_median_mm"].as_f64().unwrap() < 30.0, "{m}");
    // A bad setting is an error naming it.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_hrc-guard"))
        .args(["eval", "fusion", "--rig", &rig, "--detections", &det, "--hide-identities", "--max-people", "99"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("max_tracks"), "{}", String::from_utf8_lossy(&out.stderr));
}

/// A per-person slot as the activity stage will use it: a window of the person's fused poses.
#[derive(Default)]
struct Window {
    births: u32,
    poses: usize,
}

impl hrc_guard::tracking::PersonSlot for Window {
    fn on_birth(&mut self) {
        self.births += 1;
        self.poses = 0;
    }
    fn on_pose(&mut self, pose: &hrc_guard::skeleton::Pose3D) {
        assert!(pose.joints.iter().any(Option::is_some));
        self.poses += 1;
    }
}

#[test]
fn each_track_feeds_its_own_slot_one_pose_per_frame_set() {
    let mut s = Scene::new();
    let mut tr = Tracker::new(&s.rig, TrackerConfig::default(), FusionConfig::default(), Window::default).unwrap();
    let people = [(body(-1.5, 0.0), ALL), (body(1.5, 0.5), ALL)];
    for _ in 0..10 {
        s.t_ns += FRAME_NS;
        for f in &mut s.frame {
            f.reset(s.t_ns);
        }
        for (p, cams) in &people {
            for &c in *cams {
                let d = s.sim.detect(&s.rig.cameras[c], p);
                s.frame[c].push(d);
            }
        }
        tr.update(&s.frame);
    }
    let slots: Vec<(u32, usize)> =
        tr.tracks().iter().filter(|t| t.is_live()).map(|t| (t.slot().births, t.slot().poses)).collect();
    // Born on the second frame set, then one pose per frame set each.
    assert_eq!(slots, [(1, 9), (1, 9)]);
}

#[test]
fn a_view_with_left_and_right_swapped_still_feeds_its_track() {
    // BlazePose mirrors a person now and then (front/back confusion): on the Pose2Sim demo's cam02,
    // frames 36-77. The track must keep that view rather than leave it unassociated (a STOP doubt).
    use hrc_guard::tracking::association::reprojection_cost;
    use hrc_guard::tracking::tracker::mirror_pose;
    let mut s = Scene::new();
    let mut tr = s.tracker(TrackerConfig::default());
    let mut p = body(0.5, 0.3);
    // Arms out to the sides (a T-pose), so that left and right are far apart in every view.
    for (j, y) in [(3, 0.55), (4, -0.55), (5, 0.85), (6, -0.85)] {
        p[j] = Some([0.5, 0.3 + y, 1.45]);
    }
    for _ in 0..5 {
        s.step(&mut tr, &[(p, ALL)]);
    }
    assert_eq!(live(&tr).len(), 1);
    let a = hrc_guard::tracking::AssociationConfig::default();
    // The camera where the swapped pose fits the body worst: there it is over the gate as given.
    let mut clean = Simulator::new(SimConfig { noise_px: 0.0, dropout: 0.0, outliers: 0.0, seed: 1 });
    let swapped: Vec<f64> = (0..4)
        .map(|c| {
            let d = clean.detect(&s.rig.cameras[c], &p);
            reprojection_cost(&s.rig.cameras[c], &p, &mirror_pose(&d), &a).unwrap_or(0.0)
        })
        .collect();
    let c = (0..4).max_by(|&x, &y| swapped[x].total_cmp(&swapped[y])).unwrap();
    assert!(swapped[c] > a.gate, "camera {c}: the mirrored view is only {} from the body", swapped[c]);
    let id = live(&tr)[0].0;
    for _ in 0..15 {
        s.t_ns += FRAME_NS;
        for (k, f) in s.frame.iter_mut().enumerate() {
            f.reset(s.t_ns);
            let d = s.sim.detect(&s.rig.cameras[k], &p);
            f.push(if k == c { mirror_pose(&d) } else { d });
        }
        let r = tr.update(&s.frame).clone();
        assert!(r.doubts.is_empty(), "{:?}", r.doubts);
    }
    let l = live(&tr);
    assert_eq!(l.len(), 1);
    assert_eq!(l[0].0, id, "same track");
    assert!(near(l[0].1, centre(&p), 0.1), "{l:?}");
}
