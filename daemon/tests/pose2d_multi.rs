//! The multi-person 2D stage on the bundled Pose2Sim demo videos with the real BlazePose models:
//! cam01 shows the participant and a bystander at the back of the room; OpenPose's raw detections
//! of the same frames (`data/pose2sim-demo/pose/`) are the reference for where each of them is.
//! Also: persons over `max_persons` are counted as dropped, reach the tracker as an overflow and
//! stop the robot; `detect --max-persons --openpose-out` writes files that `eval fusion` tracks.
//! The capped schedule (`max_landmark_runs`) on three people (cam01 with cam02's bystander pasted
//! in, as in the benchmark): everyone reported in turn, nobody dropped or duplicated, the run count
//! bounded, the cameras staggered, urgent persons on every frame, and no cap = every person on
//! every frame.

mod safety_common;

use std::path::{Path, PathBuf};

use calibration::RigSource;
use hal::video::VideoSource;
use hrc_guard::fusion::FusionConfig;
use hrc_guard::io::openpose;
use hrc_guard::pose2d::multi::{NEW_SLOT_FRAMES, frame_cap, max_wait_frames};
use hrc_guard::pose2d::{MultiPoseEstimator, Person, Pose2dConfig};
use hrc_guard::safety::{DecisionInput, Fault, State};
use hrc_guard::tracking::{CameraPersons, DoubtKind, Tracker, TrackerConfig, doubt_fault};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pose2sim-demo");

fn video(cam: &str) -> PathBuf {
    Path::new(DATA).join("videos").join(format!("{cam}.mp4"))
}

fn estimator(max_persons: usize) -> MultiPoseEstimator {
    capped(max_persons, 0, 0)
}

fn capped(max_persons: usize, max_landmark_runs: usize, camera: usize) -> MultiPoseEstimator {
    let cfg = Pose2dConfig { max_persons, max_landmark_runs, ..Pose2dConfig::default() };
    MultiPoseEstimator::for_camera(&cfg, camera).expect("models and libonnxruntime (run scripts/provision-models)")
}

/// Median pixel distance over the joints both report (BlazePose confidence >= 0.3).
fn median_px(p: &Person, q: &hrc_guard::skeleton::Pose2D) -> Option<f64> {
    let mut d: Vec<f64> = p
        .joints
        .iter()
        .zip(q)
        .filter_map(|(a, b)| {
            let b = b.as_ref()?;
            (a.confidence >= 0.3).then(|| (a.x_px - b.x_px).hypot(a.y_px - b.y_px))
        })
        .collect();
    if d.len() < 8 {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(d[d.len() / 2])
}

#[test]
fn cam01_reports_participant_and_bystander_apart_where_openpose_sees_them() {
    let op = openpose::read_camera(&Path::new(DATA).join("pose/cam01_json"), None).unwrap();
    let mut src = VideoSource::open(&video("cam01")).unwrap();
    let mut frame = src.new_frame();
    let mut est = estimator(4);
    for i in 0..12 {
        assert!(src.read_into(&mut frame).unwrap());
        let persons = est.estimate(&frame).unwrap();
        assert!(persons.len() >= 2, "frame {i}: {} persons", persons.len());
        let reference = &op.frames[i].people;
        assert_eq!(reference.len(), 2, "OpenPose sees the participant and the bystander");
        // Each OpenPose person has its own BlazePose person within 30 px (median over joints).
        let mut matched = Vec::new();
        for q in reference {
            let best = persons
                .iter()
                .enumerate()
                .filter_map(|(k, p)| median_px(p, q).map(|d| (k, d)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("a person to compare");
            assert!(best.1 < 30.0, "frame {i}: OpenPose person {q:?} is {:.1} px from the nearest", best.1);
            matched.push(best.0);
        }
        assert_ne!(matched[0], matched[1], "frame {i}: the bystander was merged into the participant");
    }
    let c = est.counters();
    // Detector on the first frame and the periodic one (frame 10): the rest is ROI tracking.
    assert_eq!(c.frames, 12);
    assert!(c.landmark_runs < 12 * 4, "{c:?}");
}

#[test]
fn persons_over_the_maximum_are_dropped_counted_and_stop_the_robot() {
    let mut src = VideoSource::open(&video("cam01")).unwrap();
    let mut frame = src.new_frame();
    assert!(src.read_into(&mut frame).unwrap());
    let mut est = estimator(1);
    assert_eq!(est.estimate(&frame).unwrap().len(), 1);
    assert!(est.dropped() >= 1, "the bystander is over the maximum of 1: counted");
    assert_eq!(est.counters().dropped, est.dropped() as u64);

    let rig = RigSource::parse(&format!("pose2sim:{DATA}/calibration/Calib_qualisys.toml")).unwrap().load().unwrap();
    let cam = rig.index_of_loose("cam01").unwrap();
    let mut frames: Vec<CameraPersons> = (0..rig.cameras.len()).map(|_| CameraPersons::empty(0)).collect();
    est.write_into(1, &mut frames[cam]);
    assert_eq!(frames[cam].persons.len(), 1);
    assert!(frames[cam].dropped >= 1);
    let mut tracker = Tracker::new(&rig, TrackerConfig::default(), FusionConfig::default(), || ()).unwrap();
    let report = tracker.update(&frames).clone();
    assert!(report.doubts.iter().any(|d| d.kind == DoubtKind::Overflow { camera: cam as u8 }), "{report:?}");

    let mut rig = safety_common::Rig::start(safety_common::config(""));
    let fault = doubt_fault(rig.engine.config(), &report);
    assert_eq!(fault, Some(Fault::TooManyPersons));
    rig.t_ns += safety_common::FRAME_NS;
    for c in rig.health.cameras.iter_mut().take(4) {
        c.last_frame_ns = rig.t_ns;
    }
    let input = DecisionInput {
        timestamp_ns: rig.t_ns,
        persons: &[],
        health: &rig.health,
        robot: rig.robot,
        manual_reset: false,
    };
    assert_eq!(rig.engine.decide_with(&input, fault).state, State::Stop);

    // Nobody over the maximum: nothing dropped.
    let mut est = estimator(4);
    est.estimate(&frame).unwrap();
    assert_eq!(est.dropped(), 0);
}

fn hrc(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_hrc-guard")).args(args).output().unwrap()
}

#[test]
fn bad_max_persons_is_an_error_naming_it() {
    for n in ["0", "9"] {
        let out = hrc(&["detect", "--video", video("cam01").to_str().unwrap(), "--max-persons", n, "--json"]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("max_persons") && err.contains("1..=8"), "{err}");
    }
    let v = video("cam01");
    let out =
        hrc(&["detect", "--video", v.to_str().unwrap(), "--max-persons", "4", "--max-landmark-runs", "9", "--json"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("max_landmark_runs = 9") && err.contains("0 = no cap"), "{err}");
}

#[test]
fn detect_writes_openpose_files_that_eval_fusion_tracks() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("pose");
    for cam in ["cam01", "cam02", "cam03", "cam04"] {
        let out = hrc(&[
            "detect",
            "--video",
            video(cam).to_str().unwrap(),
            "--max-persons",
            "4",
            "--max-frames",
            "30",
            "--openpose-out",
            out_dir.to_str().unwrap(),
            "--json",
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(doc["frames"].as_array().unwrap().len(), 30);
        let by_count: Vec<u64> =
            doc["frames_by_person_count"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
        let with_two_or_more: u64 = by_count.iter().skip(2).sum();
        // cam01 and cam02 see the bystander; cam03 and cam04 see the participant alone. At the
        // default cap of 2 one of the two waits on the detector's periodic turns (frames 5, 10,
        // 15, 20, 25 of 30).
        if cam == "cam01" || cam == "cam02" {
            assert!(with_two_or_more >= 23, "{cam}: {by_count:?}");
        } else {
            assert!(by_count[1] >= 28, "{cam}: {by_count:?}");
        }
    }
    let cam01 = openpose::read_camera(&out_dir.join("cam01_json"), None).unwrap();
    assert_eq!(cam01.skeleton, openpose::OpenPoseSkeleton::Body25B);
    assert_eq!(cam01.frames.len(), 30);
    assert!(cam01.frames.iter().filter(|f| f.people.len() >= 2).count() >= 23);

    let out = hrc(&[
        "eval",
        "fusion",
        "--rig",
        &format!("pose2sim:{DATA}/calibration/Calib_qualisys.toml"),
        "--detections",
        &format!("openpose:{}", out_dir.display()),
        "--reference",
        &format!("trc:{DATA}/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc"),
        "--hide-identities",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let m = &doc["multi_person"];
    // The participant: one track from the second frame set on, within 80 mm of Pose2Sim's
    // reconstruction (BlazePose's joints are not OpenPose's: the single-person demo is ~43 mm off).
    let tracks = m["tracks"].as_array().unwrap();
    let part: Vec<_> = tracks.iter().filter(|t| t["ref_distance_median_mm"].as_f64().unwrap() < 80.0).collect();
    assert_eq!(part.len(), 1, "{m}");
    assert!(part[0]["frames"].as_u64().unwrap() >= 29, "{m}");
    // The bystander, seen by cam01 and cam02, is at most one more track, metres away.
    assert!(tracks.len() <= 2, "{m}");
    assert!(tracks.iter().all(|t| t["id"] == part[0]["id"] || t["ref_distance_median_mm"].as_f64().unwrap() > 1000.0));
}

fn decoded(cam: &str, n: usize) -> Vec<hal::frame::Frame> {
    let mut src = VideoSource::open(&video(cam)).unwrap();
    let mut out = Vec::with_capacity(n);
    let mut f = src.new_frame();
    while out.len() < n && src.read_into(&mut f).unwrap() {
        out.push(f.clone());
    }
    out
}

/// Three people: cam01 (participant and bystander) with cam02's bystander (x 720..880, y 430..930
/// px) pasted onto cam01's empty right-hand wall at x 900, frame by frame (as the benchmark does:
/// no bundled video shows three people steadily).
fn three_people(n: usize) -> Vec<hal::frame::Frame> {
    let (mut a, b) = (decoded("cam01", n), decoded("cam02", n));
    for (fa, fb) in a.iter_mut().zip(&b) {
        let (wa, wb) = (fa.width as usize * 3, fb.width as usize * 3);
        for y in 430..930 {
            fa.rgb[y * wa + 900 * 3..y * wa + 1060 * 3].copy_from_slice(&fb.rgb[y * wb + 720 * 3..y * wb + 880 * 3]);
        }
    }
    a
}

/// Median joint distance between two persons over the joints both are confident of, px.
fn median_between(p: &Person, q: &Person) -> f64 {
    let mut d: Vec<f64> = p
        .joints
        .iter()
        .zip(&q.joints)
        .filter(|(a, b)| a.confidence >= 0.3 && b.confidence >= 0.3)
        .map(|(a, b)| (a.x_px - b.x_px).hypot(a.y_px - b.y_px))
        .collect();
    if d.len() < 6 {
        return f64::INFINITY;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// Which reference person (the uncapped estimator's, same frame) each person is: the nearest,
/// within 30 px; panics naming the frame otherwise.
fn identify(persons: &[Person], reference: &[Person], frame: usize) -> Vec<usize> {
    persons
        .iter()
        .map(|p| {
            let (k, d) = reference
                .iter()
                .enumerate()
                .map(|(k, q)| (k, median_between(p, q)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("a reference person");
            assert!(d < 30.0, "frame {frame}: a person {d:.1} px from every uncapped one");
            k
        })
        .collect()
}

const SCHEDULE_FRAMES: usize = 24;

/// The uncapped estimator on one frame: its persons, and what the detector's finds cost (landmark
/// runs on them, merges: a tile can show half a body, whose skeleton is merged into the person).
struct Uncapped {
    persons: Vec<Person>,
    find_runs: u64,
    merged: u64,
}

/// The uncapped estimator per frame (every tracked person run on every frame), after checking
/// that it tracks the three people throughout.
fn uncapped(frames: &[hal::frame::Frame]) -> Vec<Uncapped> {
    let mut est = capped(4, 0, 0);
    let mut out = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        let tracked = est.tracked();
        let c0 = est.counters();
        let persons = est.estimate(f).unwrap().to_vec();
        let c = est.counters();
        assert_eq!(persons.len(), 3, "frame {i}: the three people, uncapped");
        assert_eq!(c.tracked_runs - c0.tracked_runs, tracked as u64, "frame {i}: no cap runs every tracked ROI");
        assert_eq!((est.deferred(), c.lost), (0, 0));
        let find_runs = (c.landmark_runs - c0.landmark_runs) - (c.tracked_runs - c0.tracked_runs);
        out.push(Uncapped { persons, find_runs, merged: c.merged - c0.merged });
    }
    assert_eq!(est.counters().deferred, 0);
    out
}

#[test]
fn a_cap_reports_everyone_in_turn_without_dropping_or_duplicating_anyone() {
    let frames = three_people(SCHEDULE_FRAMES);
    let reference = uncapped(&frames);
    // A cap the three people never reach, even on the detector's turn (one run fewer), changes
    // nothing: the same persons, bit for bit.
    let mut est = capped(4, 4, 0);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(est.estimate(f).unwrap(), &reference[i].persons[..], "frame {i}: cap 4 with 3 people");
    }
    assert_eq!(est.counters().deferred, 0);

    for cap in [1usize, 2] {
        let every = max_wait_frames(3, cap) + 1; // each person reported at least every `every` frames
        let mut est = capped(4, cap, 0);
        let mut detector_turns = 0usize;
        let mut last_seen = [0usize; 3];
        let mut first_serials = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            let c0 = est.counters();
            let persons = est.estimate(f).unwrap().to_vec();
            let c = est.counters();
            let serials = est.serials().to_vec();
            let runs = c.tracked_runs - c0.tracked_runs;
            if i == 0 {
                // Everyone is new on the first frame: their first runs are the detector's finds.
                assert_eq!(persons.len(), 3, "cap {cap}: frame 0");
                first_serials = serials.clone();
            } else if (i as u64) < NEW_SLOT_FRAMES {
                // Newcomers run on every frame over the cap, so that the tracker can confirm them.
                assert_eq!((runs, persons.len()), (3, 3), "cap {cap}, frame {i}: newcomers");
            } else {
                // On the detector's periodic turn (every 5th frame, camera 0 here) a cap of 2 leaves
                // one run fewer: the frame's model runs stay within the cap.
                let turn = c.detector_runs > c0.detector_runs;
                detector_turns += turn as usize;
                let cap_now = frame_cap(cap, turn) as u64;
                assert!(runs <= cap_now, "cap {cap}, frame {i}: {runs} runs on tracked persons, detector turn {turn}");
                assert_eq!(runs as usize, persons.len(), "cap {cap}, frame {i}: every run reported");
                assert_eq!(c.deferred - c0.deferred, 3 - runs, "cap {cap}, frame {i}: the others deferred");
                // A deferred person found by the detector is known (no landmark run, or merged):
                // the detector's finds cost no more than without the cap.
                let (finds, merged) = (c.landmark_runs - c0.landmark_runs - runs, c.merged - c0.merged);
                let r = &reference[i];
                assert!(finds <= r.find_runs, "cap {cap}, frame {i}: {finds} runs on finds, uncapped {}", r.find_runs);
                assert!(merged <= r.merged, "cap {cap}, frame {i}: {merged} merged, uncapped {}", r.merged);
            }
            // Nobody dropped or lost because of the deferral; no newcomer for a deferred person
            // (the serials are the first frame's), nobody twice.
            assert_eq!(est.tracked(), 3, "cap {cap}, frame {i}: all three still tracked");
            assert_eq!((est.dropped(), c.dropped, c.lost), (0, 0, 0), "cap {cap}, frame {i}: {c:?}");
            assert!(serials.iter().all(|s| first_serials.contains(s)), "cap {cap}, frame {i}: {serials:?}");
            let ids = identify(&persons, &reference[i].persons, i);
            let mut unique = ids.clone();
            unique.sort();
            unique.dedup();
            assert_eq!(unique.len(), ids.len(), "cap {cap}, frame {i}: a person reported twice {ids:?}");
            for k in ids {
                last_seen[k] = i;
            }
            for (k, &seen) in last_seen.iter().enumerate() {
                assert!(i - seen < every, "cap {cap}, frame {i}: person {k} last reported on frame {seen}");
            }
        }
        let capped_frames = SCHEDULE_FRAMES - NEW_SLOT_FRAMES as usize;
        let fewer = detector_turns * (cap - frame_cap(cap, true));
        assert!(detector_turns >= 3, "cap {cap}: {detector_turns} detector turns");
        assert_eq!(est.counters().deferred, (capped_frames * (3 - cap) + fewer) as u64, "cap {cap}");
    }
}

#[test]
fn cameras_stagger_whom_they_defer_so_everyone_has_views_on_every_set() {
    let frames = three_people(SCHEDULE_FRAMES);
    let reference = uncapped(&frames);
    // Four cameras showing the same frames, cap 2 of 3: each camera defers one person per frame.
    let mut cams: Vec<MultiPoseEstimator> = (0..4).map(|c| capped(4, 2, c)).collect();
    let mut turns = 0;
    for (i, f) in frames.iter().enumerate() {
        let mut views = [0usize; 3];
        let mut detector_runs = 0;
        for est in cams.iter_mut() {
            let d0 = est.counters().detector_runs;
            let persons = est.estimate(f).unwrap().to_vec();
            detector_runs += est.counters().detector_runs - d0;
            for k in identify(&persons, &reference[i].persons, i) {
                views[k] += 1;
            }
        }
        // Without the stagger every camera would defer the same person: 0 views of them. On the
        // detector's periodic turn (all four cameras, nobody lost here) each runs one person
        // fewer, 4 runs for 3 people: everyone still has a view.
        let turn = i > 0 && detector_runs > 0;
        turns += turn as usize;
        let least = if turn { 1 } else { 2 };
        assert!(views.iter().all(|&v| v >= least), "frame {i}: views per person {views:?}, detector turn {turn}");
    }
    assert!(turns >= 3, "{turns} detector turns");
}

#[test]
fn an_urgent_person_is_run_on_every_frame_over_the_cap() {
    let frames = three_people(SCHEDULE_FRAMES);
    let reference = uncapped(&frames);
    let mut est = capped(4, 1, 0);
    let mut last_seen = [0usize; 3];
    let mut urgent_id = None;
    for (i, f) in frames.iter().enumerate() {
        let c0 = est.counters();
        let persons = est.estimate(f).unwrap().to_vec();
        let c = est.counters();
        let ids = identify(&persons, &reference[i].persons, i);
        if i as u64 >= NEW_SLOT_FRAMES {
            let (runs, urgent_runs) = (c.tracked_runs - c0.tracked_runs, c.urgent_runs - c0.urgent_runs);
            assert_eq!(urgent_runs, 1, "frame {i}: the urgent person");
            assert!(runs <= 1 + urgent_runs, "frame {i}: {runs} runs, cap 1 + {urgent_runs} urgent");
            let u = urgent_id.unwrap();
            assert!(ids.contains(&u), "frame {i}: the urgent person {u} not reported ({ids:?})");
        }
        for &k in &ids {
            last_seen[k] = i;
        }
        // The other two share the cap: each at least every 2 frames.
        for (k, &seen) in last_seen.iter().enumerate() {
            assert!(i - seen < 2, "frame {i}: person {k} last reported on frame {seen}");
        }
        // The pipeline's hint: the person reported first on frame 0 is near the robot from now on.
        let u = *urgent_id.get_or_insert(ids[0]);
        let hint: Vec<bool> = ids.iter().map(|&k| k == u).collect();
        est.set_urgent(&hint);
        assert_eq!(est.tracked(), 3, "frame {i}");
    }
}
