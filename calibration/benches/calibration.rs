//! Benchmarks of the intrinsics pipeline's two costs: board detection on a real 1088x1920 photo
//! (tests/fixtures), and the Zhang + Levenberg–Marquardt solve on seven synthetic views.

use calibration::camera::project_point;
use calibration::checkerboard::{BoardSpec, DetectOptions, detect};
use calibration::{Distortion, GrayImage, Intrinsics};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Point2, Rotation3, Vector3};

fn bench(c: &mut Criterion) {
    let board = BoardSpec::parse("checkerboard:4x7:60mm").unwrap();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cam01_03_int.jpg");
    let img = GrayImage::load(&path).unwrap();
    c.bench_function("detect 4x7 board, 1088x1920 photo", |b| {
        b.iter(|| detect(&img, &board, &DetectOptions::default()).unwrap())
    });
    c.bench_function("decode 1088x1920 JPEG to gray", |b| b.iter(|| GrayImage::load(&path).unwrap()));

    let k = Intrinsics { fx: 1674.0, fy: 1674.0, cx: 563.0, cy: 933.0 };
    let d = Distortion { k1: -0.044, k2: 0.045, p1: 0.0, p2: 0.001, k3: 0.4 };
    let object = board.object_points();
    let views: Vec<Vec<Point2<f64>>> = (0..7)
        .map(|v| {
            let a = v as f64;
            let r = Rotation3::from_scaled_axis(Vector3::new(0.4 * (a * 1.3).sin(), 0.4 * (a * 0.7).cos(), 0.3 * a));
            let t = Vector3::new(-0.1, -0.2, 1.2 + 0.05 * a);
            object.iter().map(|x| project_point(&k, &d, &r, &t, x).unwrap()).collect()
        })
        .collect();
    c.bench_function("calibrate intrinsics, 7 views x 28 corners", |b| {
        b.iter(|| calibration::intrinsics::calibrate(&object, &views, (1088, 1920)).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
