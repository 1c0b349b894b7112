//! Activity recognition on the shared real recordings (UTKinect, MSR Action3D, Bandai BVH) when
//! they are present (each test says so and passes vacuously when they are absent) and bad input.
//! Training is tested in `activity_train.rs` (feature `train`).

use std::path::{Path, PathBuf};

use hrc_guard::activity::WINDOW;
use hrc_guard::activity::dataset::{self, Sequence, Source};
use hrc_guard::activity::features::NUM_FEATURES;
use hrc_guard::io::motion::{Floor, MotionClip, lowest_foot};
use hrc_guard::io::{bvh, msr_action3d, utkinect};
use hrc_guard::skeleton::{NUM_JOINTS, Positions};

fn shared(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/datasets").join(name);
    let alt = Path::new("/work/shared/datasets").join(name);
    [p, alt].into_iter().find(|p| p.is_dir()).or_else(|| {
        eprintln!("shared dataset {name} absent: test skipped");
        None
    })
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Share of frames whose skeleton is a real (not mirrored) person: left - right points along
/// up x forward, with the toes giving forward.
fn right_handed_share(clips: &[MotionClip]) -> f64 {
    let (mut ok, mut n) = (0.0f64, 0.0f64);
    for f in clips.iter().flat_map(|c| &c.frames) {
        let (Some(ls), Some(rs), Some(la), Some(lt), Some(ra), Some(rt)) = (f[1], f[2], f[11], f[13], f[12], f[14])
        else {
            continue;
        };
        let fwd = [lt[0] - la[0] + rt[0] - ra[0], lt[1] - la[1] + rt[1] - ra[1]];
        if fwd[0].hypot(fwd[1]) < 0.05 {
            continue;
        }
        let left = [-fwd[1], fwd[0]]; // up x forward, horizontal
        let s = sub(ls, rs);
        n += 1.0;
        if s[0] * left[0] + s[1] * left[1] > 0.0 {
            ok += 1.0;
        }
    }
    ok / n.max(1.0)
}

fn heights_ok(clips: &[MotionClip]) {
    // Z up, metres, grounded: in most frames the head is well above the ankle and below 2.3 m
    // (bending clips dip, and Kinect loses a foot now and then).
    for c in clips {
        let (mut up, mut n) = (0, 0);
        for f in &c.frames {
            if let (Some(nose), Some(ankle)) = (f[0], f[11]) {
                n += 1;
                if nose[2] - ankle[2] > 0.3 && nose[2] < 2.3 {
                    up += 1;
                }
            }
        }
        assert!(up * 2 > n, "{}: upright in {up} of {n} frames", c.source);
    }
}

#[test]
fn utkinect_importer_on_the_real_set() {
    let Some(dir) = shared("utkinect") else { return };
    let l = utkinect::read_dir(&dir).unwrap();
    // The label file lists s09 and s10, whose joints files this copy lacks: skipped, named; and
    // s03_e01's push range (2556-3622) holds its throw (3226-3282): skipped as a labelling error.
    let (bad_range, rest): (Vec<&String>, Vec<&String>) = l.skipped.iter().partition(|s| s.contains("holds all of"));
    assert!(rest.iter().all(|s| s.contains("s09") || s.contains("s10")), "{:?}", l.skipped);
    assert_eq!(bad_range.len(), 1, "{bad_range:?}");
    assert!(bad_range[0].contains("s03_e01:push") && bad_range[0].contains("`throw`"), "{bad_range:?}");
    assert!(!l.clips.iter().any(|c| c.source.starts_with("utkinect:s03_e01:push")));
    // Its one NaN range parses as unusable (it belongs to an absent sequence here).
    let text = std::fs::read_to_string(dir.join("actionLabel.txt")).unwrap();
    let labels = utkinect::parse_labels(&dir.join("actionLabel.txt"), &text).unwrap();
    let nan: Vec<_> =
        labels.iter().flat_map(|(s, a)| a.iter().filter(|r| r.1.is_none()).map(move |r| (s, &r.0))).collect();
    assert_eq!(nan.len(), 1, "{nan:?}");
    assert_eq!(nan[0].1, "carry");
    assert!(l.clips.len() >= 150, "{} clips", l.clips.len());
    assert!(l.clips.iter().all(|c| c.fps == 30.0 && !c.frames.is_empty()));
    heights_ok(&l.clips);
    let share = right_handed_share(&l.clips);
    assert!(share > 0.8, "UTKinect skeletons mirrored? {share}");
    // Every sequence's floor: the sensor tilted by a few degrees, few joints under the floor.
    for seq in 1..=8 {
        for e in 1..=2 {
            let path = dir.join(format!("joints_s{seq:02}_e{e:02}.txt"));
            let (_, mut frames) = utkinect::parse_joints(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
            let floor = Floor::fit(&frames).unwrap();
            let joints: usize = frames.iter().map(|f| f.iter().flatten().count()).sum();
            let dropped = floor.apply(&mut frames);
            eprintln!(
                "{}: tilt {:.1} deg, floor {:?}, {dropped} of {joints} joints under it",
                path.display(),
                floor.tilt_deg(),
                floor
            );
            assert!(floor.tilt_deg() < 12.0 && dropped * 100 < joints, "{}", path.display());
        }
    }
    // s03_e01's pick-up, whose hidden left foot Kinect put 0.45 m under the floor: grounded on its
    // standing frames now (a 5th-percentile shift lifted it 0.4 m off the floor).
    let pick = l.clips.iter().find(|c| c.source.starts_with("utkinect:s03_e01:pickUp")).unwrap();
    let mut lows: Vec<f64> = pick.frames.iter().filter_map(|f| lowest_foot(f).map(|p| p[2])).collect();
    lows.sort_by(f64::total_cmp);
    assert!(lows[lows.len() / 2].abs() < 0.08, "median lowest foot {}", lows[lows.len() / 2]);
}

#[test]
fn msr_importer_resamples_15_to_30_hz_and_keeps_sides() {
    let Some(dir) = shared("msr-action3d") else { return };
    let clips = msr_action3d::read_dir(&dir).unwrap();
    assert_eq!(clips.len(), 69);
    let raw = std::fs::read_to_string(dir.join("a03_s01_e01_skeleton3D.txt")).unwrap();
    let raw_frames = raw.lines().count() / 20;
    let c = clips.iter().find(|c| c.source == "msr:a03_s01_e01").unwrap();
    assert_eq!(c.label, "hammer");
    assert_eq!(c.frames.len(), 2 * raw_frames - 1);
    heights_ok(&clips);
    let share = right_handed_share(&clips);
    assert!(share > 0.8, "MSR skeletons mirrored? {share}");
}

#[test]
fn bandai_bvh_is_metres_z_up_and_labelled() {
    let Some(dir) = shared("bandai") else { return };
    let clips = bvh::read_dir(&dir, None).unwrap();
    assert_eq!(clips.len(), 6);
    assert!(clips.iter().any(|c| c.label == "raise-up-both-hands" && c.subject == "bandai:002"));
    heights_ok(&clips);
    let share = right_handed_share(&clips);
    assert!(share > 0.8, "Bandai skeletons mirrored? {share}");
    // Walking covers ground; hands-up puts the wrists above the nose at some point.
    let walk = clips.iter().find(|c| c.label == "walk").unwrap();
    let (a, b) = (walk.frames[0][7].unwrap(), walk.frames[walk.frames.len() - 1][7].unwrap());
    assert!(a[0].hypot(a[1]) - b[0].hypot(b[1]) != 0.0 && sub(a, b)[0].hypot(sub(a, b)[1]) > 1.0);
    let up = clips.iter().find(|c| c.label == "raise-up-both-hands").unwrap();
    assert!(up.frames.iter().any(|f| f[5].unwrap()[2] > f[0].unwrap()[2]));
}

#[test]
fn bad_labels_short_clips_and_empty_classes() {
    let tmp = tempfile::tempdir().unwrap();
    let Some(bandai) = shared("bandai") else { return };
    // A BVH in a folder whose name is no label: an error naming both.
    let juggle = tmp.path().join("juggle");
    std::fs::create_dir_all(&juggle).unwrap();
    let src = bandai.join("data/dataset-2_walk_normal_001.bvh");
    std::fs::copy(&src, juggle.join("07_01.bvh")).unwrap();
    let e = dataset::load(&[Source::Bvh(tmp.path().to_owned())], 1, false).unwrap_err().to_string();
    assert!(e.contains("juggle") && e.contains("bvh:07_01"), "{e}");
    // Only walking: every other class is empty (the synthetic ladder comes from the walk).
    std::fs::remove_dir_all(&juggle).unwrap();
    let walking = tmp.path().join("walking");
    std::fs::create_dir_all(&walking).unwrap();
    std::fs::copy(&src, walking.join("07_01.bvh")).unwrap();
    let e = dataset::load(&[Source::Bvh(tmp.path().to_owned())], 1, true).unwrap_err().to_string();
    assert!(e.contains("sitting") && !e.contains("walking") && !e.contains("climbing_ladder"), "{e}");
    let (clips, report) = dataset::load(&[Source::Bvh(tmp.path().to_owned())], 1, false).unwrap();
    assert_eq!(report.clips["walking"], (1, 0));
    assert_eq!(report.clips["climbing_ladder"], (0, 1));
    assert!(clips.iter().any(|c| c.synthetic && c.clip.source.starts_with("synthetic:climbing_ladder")));
}

#[test]
fn short_clips_are_padded_or_refused() {
    let frame: Positions = [Some([0.0, 0.0, 1.0]); NUM_JOINTS];
    let clip = |n: usize| MotionClip {
        source: "t".into(),
        subject: "s".into(),
        label: "walk".into(),
        fps: 30.0,
        frames: vec![frame; n],
    };
    assert!(dataset::pad(clip(dataset::MIN_FRAMES - 1)).unwrap_err().contains("fewer than"));
    assert_eq!(dataset::pad(clip(60)).unwrap().frames.len(), WINDOW);
    assert_eq!(dataset::pad(clip(150)).unwrap().frames.len(), 150);
    // Windows: 100 frames, hop 20.
    let s = Sequence {
        subject: "s".into(),
        source: "t".into(),
        class: 0,
        synthetic: false,
        cameras: 4,
        features: vec![0.0; 180 * NUM_FEATURES],
    };
    assert_eq!(s.window_starts().collect::<Vec<_>>(), vec![0, 20, 40, 60, 80]);
    let s = Sequence { features: vec![0.0; 99 * NUM_FEATURES], ..s };
    assert_eq!(s.window_starts().count(), 0);
}

/// Two classes told apart by a feature's rhythm: a tiny model must learn them, the same way twice.
#[test]
fn eval_activity_cli_json_and_bad_model_file() {
    let bin = env!("CARGO_BIN_EXE_hrc-guard");
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.postcard");
    std::fs::write(&bad, b"HRCACTv\0\x01\0\0\0garbage").unwrap();
    let out = std::process::Command::new(bin)
        .args(["eval", "activity", "--model", bad.to_str().unwrap(), "--data", "msr:/nonexistent", "--json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.postcard") && err.contains("corrupt model file"), "{err}");
    assert!(out.stdout.is_empty());
    // Training variants with the random split would put a variant of a test window in training,
    // and the random split has no validation subjects to refit on.
    if cfg!(feature = "train") {
        for (flags, message) in [
            (&["--augment", "2"][..], "--augment needs --split subject"),
            (&["--refit"][..], "--refit needs --split subject"),
        ] {
            let out = std::process::Command::new(bin)
                .args(["train", "--data", "msr:/nonexistent", "--split", "random", "--out"])
                .arg(tmp.path().join("never.postcard"))
                .args(flags)
                .output()
                .unwrap();
            assert_eq!(out.status.code(), Some(1));
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.contains(message), "{err}");
            assert!(!tmp.path().join("never.postcard").exists());
        }
    }
    let Some(msr) = shared("msr-action3d") else { return };
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/models/activity-3d.postcard");
    let out = std::process::Command::new(bin)
        .args(["eval", "activity", "--model", model.to_str().unwrap()])
        .arg("--data")
        .arg(format!("msr:{}", msr.display()))
        .args(["--cameras", "4", "--json", "--report"])
        .arg(tmp.path())
        .arg("--cache")
        .arg(tmp.path().join("cache"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("exactly one JSON document");
    for key in [
        "classes",
        "accuracy",
        "macro_precision",
        "macro_recall",
        "macro_f1",
        "per_class",
        "confusion",
        "windows",
        "real_windows",
        "accuracy_real",
        "accuracy_synthetic",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["confusion"].as_array().unwrap().len(), 10);
    assert_eq!(v["members"], 3, "the shipped 3D model is an ensemble of three seeds");
    assert!(v["windows"].as_u64().unwrap() > 0);
    // int8 within 1 percentage point of float.
    assert!((v["accuracy"].as_f64().unwrap() - v["accuracy_float"].as_f64().unwrap()).abs() <= 0.01);
    // The real windows' interval holds their accuracy, and the subjects add up to them.
    let real = v["accuracy_real"].as_f64().unwrap();
    let ci: Vec<f64> = v["accuracy_real_ci95"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!(ci[0] <= real && real <= ci[1], "{ci:?} vs {real}");
    let by = v["accuracy_real_by_subject"].as_object().unwrap();
    assert!(!by.is_empty());
    let n: u64 = by.values().map(|s| s["windows"].as_u64().unwrap()).sum();
    assert_eq!(n, v["real_windows"].as_u64().unwrap());
    assert!(tmp.path().join("confusion-4cam.png").is_file() && tmp.path().join("pr-curves-4cam.svg").is_file());
}

#[test]
fn ensemble_cli_combines_like_models_and_refuses_unlike_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/models");
    let (three_d, one_cam) = (models.join("activity-3d.postcard"), models.join("activity-1cam.postcard"));
    let ensemble = |inputs: &[&PathBuf], out: &Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_hrc-guard"))
            .arg("ensemble")
            .args(inputs)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    // A 3D and a one-camera model cannot be averaged: the error names both files, nothing is written.
    let out_bad = tmp.path().join("mixed.postcard");
    let out = ensemble(&[&three_d, &one_cam], &out_bad);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("differs from model 1 in its input"), "{err}");
    assert!(err.contains("activity-1cam.postcard") && err.contains("activity-3d.postcard"), "{err}");
    assert!(!out_bad.exists());
    // One model alone is not an ensemble (a usage error).
    assert_eq!(ensemble(&[&three_d], &out_bad).status.code(), Some(2));
    // Two like models: their members, in order, and the shared test subjects.
    let out_ok = tmp.path().join("six.postcard");
    let out = ensemble(&[&three_d, &three_d], &out_ok);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (a, e) = (
        hrc_guard::activity::ModelFile::load(&three_d).unwrap(),
        hrc_guard::activity::ModelFile::load(&out_ok).unwrap(),
    );
    assert_eq!(e.members.len(), 6);
    assert_eq!(e.members[3], a.members[0]);
    assert_eq!(e.provenance.test_subjects, a.provenance.test_subjects);
    assert!(e.provenance.command.starts_with("hrc-guard ensemble "), "{}", e.provenance.command);
}
