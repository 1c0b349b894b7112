//! The appliance's BlazePose 2D stage on real frames: the first frames of two bundled demo videos
//! placed where the capture threads put them (`Shared::cameras[c].latest`), frame sets, and the
//! stage must find every person: on cam01 the participant and the bystander at the back (Pose2Sim's
//! own OpenPose run sees both, and so does `detect --max-persons`), on cam02 the participant (the
//! bystander there is found on later frames: see `pose2d_multi.rs`); a camera not in the set gets
//! nobody. With `max_persons = 1` the second person on cam01 is counted as dropped (the tracker's
//! overflow doubt). Needs the models and libonnxruntime from `scripts/provision-models`.

use std::path::Path;

use hal::video::VideoSource;
use hrc_guard::appliance::frameset::{FrameSet, Member};
use hrc_guard::appliance::shared::Shared;
use hrc_guard::appliance::stage::{BlazePose, Pose2dStage};
use hrc_guard::pose2d::runtime::Pose2dConfig;
use hrc_guard::safety::MAX_CAMERAS;
use hrc_guard::tracking::CameraPersons;

#[test]
fn blazepose_stage_finds_the_participant_in_live_frames() {
    let videos = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/pose2sim-demo/videos");
    // cam01 and cam02 decode 1080 wide; one capture size per appliance.
    let names = ["cam01", "cam02"];
    let first = VideoSource::open(&videos.join("cam01.mp4")).unwrap();
    let (w, h) = (first.info().width, first.info().height);
    let cams: Vec<(String, String)> = names.iter().map(|n| (n.to_string(), format!("/dev/{n}"))).collect();
    let shared = Shared::new(&cams, w, h);
    for (c, n) in names.iter().enumerate() {
        let mut v = VideoSource::open(&videos.join(format!("{n}.mp4"))).unwrap();
        let mut latest = shared.cameras[c].latest.lock().unwrap();
        assert!(v.read_into(&mut latest).unwrap(), "{n}: no frame");
    }
    let mut stage = BlazePose::load(&Pose2dConfig::default(), names.len(), w, h)
        .expect("models provisioned (scripts/provision-models)");
    assert!(stage.present());
    let member = |slot| Some(Member { timestamp_ns: 1_000_000, slot });
    let mut set = FrameSet { reference_ns: 1_000_000, members: [None; MAX_CAMERAS], count: 2, skew_ns: 0 };
    set.members[0] = member(0);
    set.members[1] = member(0);
    let mut out: [CameraPersons; MAX_CAMERAS] = std::array::from_fn(|_| CameraPersons::empty(0));
    stage.detect(&set, &shared, &mut out);
    for (c, n) in names.iter().enumerate() {
        assert_eq!(out[c].timestamp_ns, 1_000_000, "{n}: stamped with the member's time");
        assert_eq!(out[c].dropped, 0, "{n}");
        // Joints in image pixels (the model may place a joint of a body at the edge a little
        // outside the frame, as it was trained to).
        let (mx, my) = (0.05 * w as f64, 0.05 * h as f64);
        for p in &out[c].persons {
            for k in p.iter().flatten() {
                assert!(k.x_px > -mx && k.x_px < w as f64 + mx && k.y_px > -my && k.y_px < h as f64 + my, "{n}: {k:?}");
            }
        }
        // The participant: most of the body confident.
        let best = out[c].persons.iter().map(|p| p.iter().flatten().filter(|k| k.confidence > 0.5).count()).max();
        assert!(best >= Some(10), "{n}: participant joints {best:?}");
    }
    assert_eq!(out[0].persons.len(), 2, "cam01: participant and bystander");
    let nose_x: Vec<f64> = out[0].persons.iter().filter_map(|p| p[0].map(|k| k.x_px)).collect();
    assert!(nose_x.len() == 2 && (nose_x[0] - nose_x[1]).abs() > 100.0, "cam01: two different people {nose_x:?}");
    // A camera missing from the set gets nobody.
    set.members[1] = None;
    stage.detect(&set, &shared, &mut out);
    assert!(out[1].persons.is_empty());
    assert_eq!(out[0].persons.len(), 2);

    // At most one person per camera: the bystander is counted, not reported.
    let one = Pose2dConfig { max_persons: 1, ..Pose2dConfig::default() };
    let mut stage = BlazePose::load(&one, names.len(), w, h).unwrap();
    set.members[1] = member(0);
    stage.detect(&set, &shared, &mut out);
    assert_eq!((out[0].persons.len(), out[0].dropped), (1, 1), "cam01 with max_persons = 1");
}

#[test]
fn the_pipelines_urgent_hint_reaches_the_workers_and_lifts_the_cap_for_those_persons() {
    let videos = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/pose2sim-demo/videos");
    let mut v = VideoSource::open(&videos.join("cam01.mp4")).unwrap();
    let (w, h) = (v.info().width, v.info().height);
    let shared = Shared::new(&[("cam01".to_string(), "/dev/cam01".to_string())], w, h);
    assert!(v.read_into(&mut shared.cameras[0].latest.lock().unwrap()).unwrap());
    // One landmark run per frame on tracked persons; cam01 shows two people.
    let cfg = Pose2dConfig { max_landmark_runs: 1, ..Pose2dConfig::default() };
    let mut stage = BlazePose::load(&cfg, 1, w, h).expect("models provisioned (scripts/provision-models)");
    let mut set = FrameSet { reference_ns: 1, members: [None; MAX_CAMERAS], count: 1, skew_ns: 0 };
    let mut out: [CameraPersons; MAX_CAMERAS] = std::array::from_fn(|_| CameraPersons::empty(0));
    let mut step = |stage: &mut BlazePose, k: u64| {
        set.reference_ns = k;
        set.members[0] = Some(Member { timestamp_ns: k, slot: 0 });
        stage.detect(&set, &shared, &mut out);
        (out[0].persons.len(), out[0].dropped)
    };
    assert_eq!(step(&mut stage, 1), (2, 0), "both new on the first frame");
    // Newcomers run on every frame at first (so that the tracker can confirm them).
    for k in 2..=hrc_guard::pose2d::multi::NEW_SLOT_FRAMES {
        assert_eq!(step(&mut stage, k), (2, 0), "frame {k}: both still new");
    }
    assert_eq!(step(&mut stage, 10), (1, 0), "cap 1: one deferred, not dropped");
    assert_eq!(step(&mut stage, 11), (1, 0));
    // The pipeline says the reported person is near the robot: it and the other run (the other
    // alone is within the cap).
    stage.set_urgent(0, &[true]);
    assert_eq!(step(&mut stage, 12), (2, 0), "urgent person over the cap");
    stage.set_urgent(0, &[false, false]);
    assert_eq!(step(&mut stage, 13), (1, 0), "hint withdrawn: the cap again");
}
