//! The appliance's BlazePose 2D stage on real frames: the first frame of each bundled demo video
//! placed where the capture threads put it (`Shared::cameras[c].latest`), one frame set, and the
//! stage must find the participant in every camera; a camera not in the set gets no pose. Needs
//! the models and libonnxruntime from `scripts/provision-models` (CI runs it first).

use std::path::Path;

use hal::video::VideoSource;
use hrc_guard::appliance::frameset::{FrameSet, Member};
use hrc_guard::appliance::shared::Shared;
use hrc_guard::appliance::stage::{BlazePose, Pose2dStage};
use hrc_guard::pose2d::runtime::Pose2dConfig;
use hrc_guard::safety::MAX_CAMERAS;
use hrc_guard::skeleton::{EMPTY_POSE2D, Pose2D};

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
    let mut out: [Pose2D; MAX_CAMERAS] = [EMPTY_POSE2D; MAX_CAMERAS];
    stage.detect(&set, &shared, &mut out);
    for (c, n) in names.iter().enumerate() {
        let found = out[c].iter().flatten().filter(|k| k.confidence > 0.5).count();
        assert!(found >= 10, "{n}: {found} joints");
        for k in out[c].iter().flatten() {
            assert!(k.x_px >= 0.0 && k.x_px < w as f64 && k.y_px >= 0.0 && k.y_px < h as f64, "{n}: {k:?}");
        }
    }
    // A camera missing from the set gets no pose.
    set.members[1] = None;
    stage.detect(&set, &shared, &mut out);
    assert!(out[1].iter().all(Option::is_none));
    assert!(out[0].iter().flatten().count() >= 10);
}
