//! Incident records and `hrc-guard record` on real data. The pipeline is fed as the capture
//! threads feed it (see `appliance_common`), the outputs reach RUN; then a camera is unplugged,
//! the engine goes to STOP, and an incident record must appear on disk holding the sets from
//! before the STOP with the very frames that were fed. A second test points the incident folder
//! at an unwritable place: the write fails, is counted, and the decision is the engine's as
//! before. A third runs `hrc-guard record --videos` on the demo videos and reads it back.

mod appliance_common;

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

use appliance_common::{H, NAMES, ROOT, W, rig};
use hal::can::{Reason, WireState};
use hal::clock::kernel_monotonic_ns;
use hal::video::VideoSource;
use hrc_guard::appliance::recording::RecordingReader;

fn wait_for(what: &str, f: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < Duration::from_secs(20), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_stop_leaves_an_incident_record_with_the_frames_from_before_it() {
    let _serial = appliance_common::serial();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("incidents");
    let mut r = rig(dir.clone());
    r.reach_run();
    // Twenty more frames in RUN: more than the ring holds (1 s = 15 sets).
    for _ in 0..20 {
        r.tick(None);
    }
    assert_eq!(r.shared.decision.load().state, WireState::Run, "{:?}", r.run.decision());
    assert_eq!(r.shared.incidents_written.load(Relaxed), 0, "no incident while running");
    let stop_after_seq = r.seq;
    let mut ticks = 0;
    while r.shared.decision.load().state != WireState::Stop {
        r.tick(Some(2));
        ticks += 1;
        assert!(ticks < 30, "unplugging cam03 must stop the robot");
    }
    assert_eq!(r.shared.decision.load().reason, Reason::CameraFault);
    let stop_ns = kernel_monotonic_ns();
    wait_for("the incident record", || r.shared.incidents_written.load(Relaxed) == 1);
    assert_eq!(r.shared.incident_errors.load(Relaxed), 0);
    assert_eq!(r.run.incident().unwrap().held(), 0, "the spare ring took over, empty");

    let entries: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(entries.len(), 1, "one record, no temp left: {entries:?}");
    let name = entries[0].file_name().unwrap().to_string_lossy().into_owned();
    assert!(name.starts_with("incident-") && name.ends_with("-camera_fault"), "{name}");
    let rec = RecordingReader::open(&entries[0]).unwrap();
    let m = rec.manifest();
    assert_eq!(m.kind, "incident");
    assert_eq!(m.incident.as_ref().unwrap().reason, "camera_fault");
    assert_eq!(m.sets, Some(15), "the ring is full: the last second before the STOP");
    let sets = rec.read_all().unwrap();
    assert_eq!(sets.len(), 15);
    let mut frames_checked = 0;
    for w in sets.windows(2) {
        assert!(w[0].header.reference_ns < w[1].header.reference_ns, "oldest first, in order");
    }
    for s in &sets {
        assert!(s.header.reference_ns <= stop_ns);
        for (c, (m, f)) in s.header.members.iter().zip(&s.frames).enumerate() {
            let Some(m) = m else { continue };
            let persons = m.persons.as_ref().expect("the stage's detections are kept");
            assert_eq!(persons.len(), 1, "cam{c}: the recorded participant");
            assert!(persons[0].iter().flatten().count() >= 5, "cam{c}: a recorded pose");
            let f = f.as_ref().expect("a member's frame is kept");
            assert_eq!((f.width, f.height), (W, H));
            let fed = r.fed.get(&(c, f.sequence)).expect("a frame that was fed");
            assert!(fed == &f.rgb, "cam{c} seq {}: the pixels fed", f.sequence);
            frames_checked += 1;
        }
    }
    assert!(frames_checked >= 15 * 3, "{frames_checked} frames compared");
    let states: Vec<u8> = sets.iter().map(|s| s.header.state.unwrap()).collect();
    assert!(states[..10].iter().all(|&s| s == WireState::Run as u8), "RUN before the unplug: {states:?}");
    assert_eq!(*states.last().unwrap(), WireState::Stop as u8, "ends at the STOP: {states:?}");
    let last_seq = sets.last().unwrap().frames.iter().flatten().map(|f| f.sequence).max().unwrap();
    assert!(last_seq >= stop_after_seq, "includes the frames up to the STOP");
    assert!(sets[0].frames.iter().flatten().all(|f| f.sequence + 15 >= last_seq), "only the last second");
}

#[test]
fn a_failed_incident_write_is_counted_and_changes_no_decision() {
    let _serial = appliance_common::serial();
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("not-a-dir");
    std::fs::write(&file, b"x").unwrap();
    let mut r = rig(file.join("incidents"));
    r.reach_run();
    for _ in 0..5 {
        r.tick(None);
    }
    while r.shared.decision.load().state != WireState::Stop {
        r.tick(Some(0));
    }
    wait_for("the failed write to be counted", || r.shared.incident_errors.load(Relaxed) == 1);
    assert_eq!(r.shared.incidents_written.load(Relaxed), 0);
    // The pipeline goes on deciding, and the decision is the engine's own.
    for _ in 0..5 {
        r.tick(Some(0));
    }
    let d = r.shared.decision.load();
    assert_eq!((d.state, d.reason), (WireState::Stop, Reason::CameraFault));
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
}

fn record_config(dir: &Path) -> PathBuf {
    let root = Path::new(ROOT).canonicalize().unwrap();
    let cfg = dir.join("appliance.toml");
    let text = format!(
        "safety = \"{r}/tests/vm/guest/safety.toml\"\n[capture]\nwidth = 320\nheight = 180\nfps = 15\n\
         format = \"yuyv\"\nframe_set_tolerance_ms = 40.0\n[pose2d]\nstage = \"recorded\"\n\
         detections = \"{r}/data/pose2sim-demo/pose-associated\"\n\
         calibration = \"{r}/data/pose2sim-demo/calibration/Calib_qualisys.toml\"\n",
        r = root.display()
    );
    std::fs::write(&cfg, text).unwrap();
    cfg
}

#[test]
fn record_writes_the_videos_frame_sets_and_reads_back_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = record_config(tmp.path());
    let out = tmp.path().join("rec");
    let videos = Path::new(ROOT).join("data/pose2sim-demo/videos");
    let bin = env!("CARGO_BIN_EXE_hrc-guard");
    let run = |out: &Path| {
        std::process::Command::new(bin)
            .arg("record")
            .arg(&cfg)
            .arg("--videos")
            .arg(&videos)
            .arg("--out")
            .arg(out)
            .args(["--max-sets", "4", "--segment-sets", "3", "--json"])
            .output()
            .unwrap()
    };
    let o = run(&out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON document on stdout");
    assert_eq!(doc["sets"], 4);
    assert_eq!(doc["detections"], true);

    let rec = RecordingReader::open(&out).unwrap();
    assert_eq!(rec.segments().len(), 2, "3 + 1 sets");
    assert!(rec.incomplete().is_empty());
    let m = rec.manifest();
    assert_eq!((m.kind.as_str(), m.sets, m.stage.as_str()), ("record", Some(4), "recorded"));
    assert_eq!(m.cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(), NAMES);
    let sets = rec.read_all().unwrap();
    assert_eq!(sets.len(), 4);
    for (c, name) in NAMES.iter().enumerate() {
        let mut v = VideoSource::open(&videos.join(format!("{name}.mp4"))).unwrap();
        let mut f = v.new_frame();
        for (i, s) in sets.iter().enumerate() {
            assert!(v.read_into(&mut f).unwrap());
            let got = s.frames[c].as_ref().unwrap_or_else(|| panic!("{name} set {i}: no frame"));
            assert!(got.rgb == f.rgb, "{name} set {i}: the video's frame {i}, byte for byte");
            assert_eq!(got.timestamp_ns, f.timestamp_ns);
            let member = s.header.members[c].as_ref().unwrap();
            let persons = member.persons.as_ref().unwrap();
            assert!(persons.iter().any(|p| p.iter().flatten().count() >= 5), "{name} set {i}: detections");
        }
    }
    for w in sets.windows(2) {
        assert!(w[1].header.reference_ns > w[0].header.reference_ns);
    }

    // A recording is never overwritten; an unwritable place is a clear error, exit code 1.
    let again = run(&out);
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("not empty"));
    std::fs::write(tmp.path().join("file"), b"x").unwrap();
    let bad = run(&tmp.path().join("file/rec"));
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("file/rec") && err.contains("create directory"), "{err}");
}
