//! The fusion hot path allocates nothing after start-up: a counting global allocator watches the
//! particle filter fuse real-geometry frame sets (Panoptic rig, simulated detections with noise,
//! dropout and outliers, so every branch — init, weighting, resampling, re-initialisation, loss —
//! runs) and must see zero allocations on this thread once the filter is built; likewise the
//! multi-person tracker (association, births, deaths and every track's filter).

mod counting_alloc;

use calibration::RigSource;
use hrc_guard::fusion::{Fusion, FusionConfig, ParticleFilter};
use hrc_guard::io::panoptic_gt;
use hrc_guard::sim::{SimConfig, Simulator};
use hrc_guard::skeleton::{EMPTY_POSE2D, Pose2D};
use hrc_guard::tracking::{CameraPersons, Tracker, TrackerConfig};

use counting_alloc::counted;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/panoptic-band1");

#[test]
fn the_counter_sees_an_allocation() {
    let (v, n) = counted(|| vec![1u8; 64]);
    assert_eq!(v.len(), 64);
    assert!(n >= 1, "the counting allocator must see a Vec allocation");
}

#[test]
fn particle_filter_updates_allocate_nothing_after_start_up() {
    let rig = RigSource::Panoptic(format!("{DATA}/calibration_160906_band1_hd.json").into()).load().unwrap();
    let rig = rig.select(&["00_03", "00_06", "00_12", "00_23"]).unwrap();
    let frames = panoptic_gt::read_dir(format!("{DATA}/hdPose3d_stage1_coco19").as_ref()).unwrap();
    let mut sim = Simulator::new(SimConfig { noise_px: 3.0, dropout: 0.3, outliers: 0.15, seed: 9 });
    // Frame sets prepared up front; a gap of empty frames makes joints get lost and restart.
    let mut sets: Vec<(u64, Vec<Pose2D>)> = Vec::new();
    for (i, f) in frames.iter().chain(frames.iter().rev()).enumerate() {
        let t = i as u64 * 33_366_700;
        let truth = &f.bodies[0].1;
        let views = if (18..36).contains(&i) {
            vec![EMPTY_POSE2D; 4]
        } else {
            rig.cameras.iter().map(|c| sim.detect(c, truth)).collect()
        };
        sets.push((t, views));
    }
    let mut pf = ParticleFilter::new(&rig, FusionConfig::default());
    // Warm-up: the first frame set starts every joint.
    for (cam, pose) in sets[0].1.iter().enumerate() {
        pf.update(cam, sets[0].0, pose);
    }
    let (estimates, allocations) = counted(|| {
        let (mut joints, mut lost_frames) = (0, 0);
        for (t, views) in &sets[1..] {
            for (cam, pose) in views.iter().enumerate() {
                pf.update(cam, *t, pose);
            }
            let n = pf.estimate().joints.iter().filter(|j| j.is_some()).count();
            joints += n;
            lost_frames += usize::from(n == 0);
        }
        (joints, lost_frames)
    });
    assert!(estimates.0 > 100, "the filter must actually track ({} joint estimates)", estimates.0);
    assert!(estimates.1 > 0, "the gap must make the joints lost, so restarts are exercised too");
    assert_eq!(allocations, 0, "the fusion hot path allocated {allocations} times");
}

#[test]
fn multi_person_tracking_allocates_nothing_after_start_up() {
    let rig = RigSource::Panoptic(format!("{DATA}/calibration_160906_band1_hd.json").into()).load().unwrap();
    let rig = rig.select(&["00_03", "00_06", "00_12", "00_23"]).unwrap();
    let frames = panoptic_gt::read_dir(format!("{DATA}/hdPose3d_stage1_coco19").as_ref()).unwrap();
    let mut sim = Simulator::new(SimConfig { noise_px: 3.0, dropout: 0.2, outliers: 0.05, seed: 4 });
    // All three people in every camera, listed in reverse; a gap of empty frame sets ends every
    // track, and the people are born again after it: births, deaths, association and fusion all
    // run inside the counted section.
    let mut sets: Vec<Vec<CameraPersons>> = Vec::new();
    let looped = frames.iter().chain(frames.iter().rev()).chain(frames.iter()).chain(frames.iter().rev());
    for (i, f) in looped.enumerate() {
        let t = i as u64 * 33_366_700;
        let mut set: Vec<CameraPersons> = (0..rig.cameras.len()).map(|_| CameraPersons::empty(t)).collect();
        if !(20..60).contains(&i) {
            for (_, truth) in f.bodies.iter().rev() {
                for (c, cam) in rig.cameras.iter().enumerate() {
                    set[c].push(sim.detect(cam, truth));
                }
            }
        }
        sets.push(set);
    }
    let mut tracker = Tracker::new(&rig, TrackerConfig::default(), FusionConfig::default(), || ()).unwrap();
    tracker.update(&sets[0]);
    let (counts, allocations) = counted(|| {
        let (mut births, mut deaths, mut track_frames) = (0, 0, 0);
        for set in &sets[1..] {
            let r = tracker.update(set);
            births += r.births;
            deaths += r.deaths;
            track_frames += tracker.tracks().iter().filter(|t| t.is_live()).count();
        }
        (births, deaths, track_frames)
    });
    assert!(counts.0 >= 6, "people must be born before and after the gap: {counts:?}");
    assert!(counts.1 >= 3, "the gap must end the tracks: {counts:?}");
    assert!(counts.2 > 100, "{counts:?}");
    assert_eq!(allocations, 0, "the tracking hot path allocated {allocations} times");
}
