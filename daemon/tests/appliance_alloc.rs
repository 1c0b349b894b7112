//! The appliance's hot path allocates nothing after start-up: a counting global allocator watches
//! the pipeline's cycle (frame events -> frame-set assembler -> recorded 2D stage -> particle
//! filter -> safety engine -> wire message -> published decision -> incident ring, frames copied
//! in) and the output encoding (the CAN message and its inverted copy) on real data (the demo
//! videos' pixels and the trial's recorded detections, see `appliance_common`), in steady RUN and
//! in steady STOP after a camera unplug, and the incident hand-off on a STOP. Transitions log a
//! text (they allocate, by design: they are rare) and are not counted.

mod appliance_common;
mod counting_alloc;

use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;

use appliance_common::{FPS, NAMES, rig};
use counting_alloc::counted;
use hal::can::{Reason, WireState, codec};
use hal::clock::kernel_monotonic_ns;
use hrc_guard::appliance::frameset::{FrameSet, Member};
use hrc_guard::appliance::incident::{IncidentRecorder, IncidentSettings};
use hrc_guard::appliance::recording::{CameraInfo, Manifest};
use hrc_guard::appliance::shared::{Shared, stop_message};
use hrc_guard::safety::MAX_CAMERAS;
use hrc_guard::tracking::CameraPersons;

#[test]
fn the_counter_sees_an_allocation() {
    let (v, n) = counted(|| vec![1u8; 64]);
    assert_eq!(v.len(), 64);
    assert!(n >= 1);
}

/// One pipeline cycle plus what the output thread does with its decision, counted.
fn cycle_counted(r: &mut appliance_common::Rig, unplugged: Option<usize>) -> usize {
    let shared = Arc::clone(&r.shared);
    let mut n = 0;
    r.tick_with(unplugged, |run| {
        let (ok, k) = counted(|| {
            let ok = run.step();
            let msg = shared.decision.load();
            let normal = msg.encode(0x1A0);
            let copy = codec::invert(&normal);
            shared.output.store(&msg);
            ok && copy[0] == !normal[0]
        });
        assert!(ok);
        n = k;
    });
    n
}

/// Steady RUN, then cam02 unplugged and steady STOP: no allocation in either, with `r`'s people.
fn no_allocation_in_run_and_stop(mut r: appliance_common::Rig, persons: u64) {
    r.reach_run();
    // Warm-up: the ring fills once round, the filter settles.
    for _ in 0..20 {
        r.tick(None);
    }
    let mut run_allocs = Vec::new();
    for _ in 0..30 {
        run_allocs.push(cycle_counted(&mut r, None));
        assert_eq!(r.shared.decision.load().state, WireState::Run, "steady RUN: {:?}", r.run.decision());
    }
    assert_eq!(run_allocs.iter().sum::<usize>(), 0, "allocations per RUN cycle: {run_allocs:?}");
    assert_eq!(r.shared.persons.load(Relaxed), persons, "persons tracked");

    // Unplug cam02; the transition to STOP logs (allocates) and is not counted.
    while r.shared.decision.load().state != WireState::Stop {
        r.tick(Some(1));
    }
    for _ in 0..5 {
        r.tick(Some(1));
    }
    let mut stop_allocs = Vec::new();
    for _ in 0..20 {
        stop_allocs.push(cycle_counted(&mut r, Some(1)));
    }
    let d = r.shared.decision.load();
    assert_eq!((d.state, d.reason), (WireState::Stop, Reason::CameraFault));
    assert_eq!(stop_allocs.iter().sum::<usize>(), 0, "allocations per STOP cycle: {stop_allocs:?}");
    assert!(r.shared.sets.load(Relaxed) > 50);
}

#[test]
fn the_pipeline_cycle_and_output_encoding_allocate_nothing_in_run_and_in_stop() {
    let _serial = appliance_common::serial();
    let tmp = tempfile::tempdir().unwrap();
    no_allocation_in_run_and_stop(rig(tmp.path().join("incidents")), 1);
}

#[test]
fn with_two_people_tracked_the_cycle_allocates_nothing_either() {
    let _serial = appliance_common::serial();
    // OpenPose's raw detections: the participant and, in cam01 and cam02, a bystander.
    let tmp = tempfile::tempdir().unwrap();
    let r = appliance_common::rig_with(tmp.path().join("incidents"), "pose", appliance_common::guest_safety(), 4);
    no_allocation_in_run_and_stop(r, 2);
}

#[test]
fn the_incident_ring_and_its_hand_off_allocate_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let cams: Vec<(String, String)> = NAMES.iter().map(|n| (n.to_string(), format!("/dev/{n}"))).collect();
    let shared = Arc::new(Shared::new(&cams, 64, 48));
    let infos: Vec<CameraInfo> =
        cams.iter().map(|(n, d)| CameraInfo { name: n.clone(), device: d.clone(), width: 64, height: 48 }).collect();
    let settings = IncidentSettings { dir: tmp.path().join("inc"), seconds: 1.0, frames: true };
    let mut rec = IncidentRecorder::start(
        &settings,
        Manifest::new("incident", FPS, true, "recorded", infos),
        Arc::clone(&shared),
    )
    .unwrap();
    // Two persons in every camera: the ring copies them without allocating.
    let mut poses: [CameraPersons; MAX_CAMERAS] = std::array::from_fn(|_| CameraPersons::empty(0));
    let body: hrc_guard::skeleton::Pose2D = std::array::from_fn(|j| {
        Some(hrc_guard::skeleton::Keypoint2D { x_px: 10.0 + j as f64, y_px: 20.0, confidence: 0.9 })
    });
    for p in &mut poses {
        p.push(body);
        p.push(body);
    }
    let mut run = stop_message(Reason::None);
    run.state = WireState::Run;
    let stop = stop_message(Reason::CameraFault);
    let set = |i: u64| {
        let mut members = [None; MAX_CAMERAS];
        for m in members.iter_mut().take(NAMES.len()) {
            *m = Some(Member { timestamp_ns: i * 66_000_000, slot: i as u32 });
        }
        FrameSet { reference_ns: i * 66_000_000, members, count: NAMES.len(), skew_ns: 0 }
    };
    let ((), n) = counted(|| {
        for i in 0..40 {
            rec.record(&set(i), &poses, &run, &shared);
            rec.observe(&run, kernel_monotonic_ns(), &shared);
        }
        // The STOP: the full ring goes to the writer, the spare takes over.
        rec.record(&set(40), &poses, &stop, &shared);
        rec.observe(&stop, kernel_monotonic_ns(), &shared);
    });
    assert_eq!(n, 0, "allocations in 41 ring pushes and a hand-off");
    assert_eq!(rec.held(), 0, "the spare ring is active");
    let t0 = std::time::Instant::now();
    while shared.incidents_written.load(Relaxed) == 0 {
        assert!(t0.elapsed().as_secs() < 20, "incident not written");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}
