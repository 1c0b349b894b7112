//! The activity stage allocates nothing per frame: a counting global allocator watches the int8
//! classifier take 300 fused poses (window filling, classification every frame, missing joints)
//! once it is built from the shipped model.

mod counting_alloc;

use counting_alloc::counted;

use hrc_guard::activity::{ActivityClassifier, ModelFile};
use hrc_guard::skeleton::{Joint3D, Pose3D};

const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/models/activity-3d.postcard");

fn pose(i: usize) -> Pose3D {
    let mut p = Pose3D::empty(i as u64 * 33_333_333);
    let t = i as f64 / 30.0;
    for (j, slot) in p.joints.iter_mut().enumerate() {
        if (i + j) % 11 == 0 {
            continue; // a missing joint now and then
        }
        *slot = Some(Joint3D {
            position_m: [2.0 + 0.5 * t + 0.02 * j as f64, 2.0 + 0.05 * j as f64, 0.1 * j as f64],
            covariance_m2: [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-4]],
            confidence: 0.9,
        });
    }
    p
}

#[test]
fn classifying_allocates_nothing_after_start_up() {
    let model = ModelFile::load(std::path::Path::new(MODEL)).expect("the shipped model loads");
    let mut c = ActivityClassifier::new(&model, 30.0, 1);
    let poses: Vec<Pose3D> = (0..300).collect::<Vec<_>>().into_iter().map(pose).collect();
    let mut answers = 0;
    let ((), n) = counted(|| {
        for p in &poses {
            if c.push(p).is_some() {
                answers += 1;
            }
        }
        let _ = c.estimate();
    });
    assert_eq!(answers, 201, "every frame once the window is full");
    assert_eq!(n, 0, "{n} allocations in the activity hot path");
}
