//! Pictures of a checkerboard as a calibrated camera would take them: ray-traced through the full
//! camera model (distortion included), anti-aliased by supersampling. For testing the board
//! pipeline end to end (detection, corner order, PnP, adjustment) where the true poses must be
//! known, and for showing a technician what a good board photo looks like.

use nalgebra::{Point2, Point3, Rotation3, Unit, Vector3};

use crate::Camera;
use crate::checkerboard::BoardSpec;
use crate::gray::GrayImage;
use crate::pnp::Pose;

/// Gray levels of the picture.
const BACKGROUND: f32 = 120.0;
const DARK: f32 = 30.0;
const LIGHT: f32 = 225.0;

/// The board's value at board coordinates (metres, z = 0): the squares, a white margin of one
/// square around them, and nothing (`None`) beyond.
fn board_value(spec: &BoardSpec, x: f64, y: f64) -> Option<f32> {
    let s = spec.square_m;
    let (i, j) = ((x / s).floor() as i64, (y / s).floor() as i64);
    let (cols, rows) = (spec.cols as i64, spec.rows as i64);
    if i < -2 || j < -2 || i > cols || j > rows {
        return None;
    }
    if i < -1 || j < -1 || i >= cols || j >= rows {
        return Some(LIGHT);
    }
    // The square between corners 0, 1, cols, cols + 1 (i = j = 0) is dark.
    Some(if (i + j).rem_euclid(2) == 0 { DARK } else { LIGHT })
}

/// The picture `camera` takes of the board at `board_to_world` (its printed face is the board
/// frame's -z side, as OpenCV's object points assume). `None` when the camera sees the board's
/// back or not at all.
pub fn render_board(camera: &Camera, board_to_world: &Pose, spec: &BoardSpec, supersample: usize) -> Option<GrayImage> {
    let (w, h) = (camera.width_px as usize, camera.height_px as usize);
    let normal = board_to_world.rotation * Vector3::z();
    let origin = Point3::from(board_to_world.translation_m);
    if (camera.centre_world() - origin).dot(&normal) >= 0.0 {
        return None;
    }
    // Only pixels near the board's outline are traced.
    let s = spec.square_m;
    let outline = [
        (-2.0, -2.0),
        (spec.cols as f64 + 1.0, -2.0),
        (-2.0, spec.rows as f64 + 1.0),
        (spec.cols as f64 + 1.0, spec.rows as f64 + 1.0),
    ];
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for (bx, by) in outline {
        let p = board_to_world.rotation * Vector3::new(bx * s, by * s, 0.0) + board_to_world.translation_m;
        let q: Point2<f64> = camera.project(&Point3::from(p))?;
        (x0, y0, x1, y1) = (x0.min(q.x), y0.min(q.y), x1.max(q.x), y1.max(q.y));
    }
    let clamp = |v: f64, hi: usize| (v.max(0.0) as usize).min(hi);
    let (x0, x1, y0, y1) = (clamp(x0 - 20.0, w), clamp(x1 + 20.0, w), clamp(y0 - 20.0, h), clamp(y1 + 20.0, h));
    if x0 >= x1 || y0 >= y1 {
        return None;
    }
    let mut img = GrayImage { width: w, height: h, data: vec![BACKGROUND; w * h] };
    let inv = board_to_world.rotation.inverse();
    let n = supersample.max(1);
    let mut any = false;
    for y in y0..y1 {
        for x in x0..x1 {
            let mut sum = 0.0;
            for sy in 0..n {
                for sx in 0..n {
                    let px = Point2::new(
                        x as f64 + (sx as f64 + 0.5) / n as f64 - 0.5,
                        y as f64 + (sy as f64 + 0.5) / n as f64 - 0.5,
                    );
                    let v = camera.unproject(&px).and_then(|(o, d)| {
                        let denom = d.dot(&normal);
                        if denom.abs() < 1e-12 {
                            return None;
                        }
                        let t = (origin - o).dot(&normal) / denom;
                        if t <= 0.0 {
                            return None;
                        }
                        let b = inv * (o + d * t - origin);
                        board_value(spec, b.x, b.y)
                    });
                    any |= v.is_some();
                    sum += v.unwrap_or(BACKGROUND);
                }
            }
            img.data[y * w + x] = sum / (n * n) as f32;
        }
    }
    any.then_some(img)
}

/// Board poses (board->world) around `centre_m` facing each neighbouring pair of cameras in turn
/// (cameras in the order they stand around the scene), each straight, turned and tilted a little:
/// what a technician walking a board round the rig would capture, three moments per pair.
pub fn board_tour(cameras: &[Camera], centre_m: Vector3<f64>, spec: &BoardSpec) -> Vec<Pose> {
    let centre = centre_m;
    let c: Vec<Vector3<f64>> = cameras.iter().map(|c| c.centre_world().coords).collect();
    let n = c.len();
    let pairs: Vec<(usize, usize)> = (0..n).map(|i| (i, (i + 1) % n)).collect();
    let mut out = Vec::new();
    let variants: [(f64, f64, f64); 3] = [(0.0, 0.0, 0.0), (25.0, 10.0, 0.25), (-20.0, -12.0, -0.25)];
    for &(a, b) in &pairs {
        for (spin_deg, tilt_deg, shift) in variants {
            let at = centre + Vector3::new(shift, -shift, 0.5 * shift);
            let face = ((c[a] + c[b]) / 2.0 - at).normalize();
            let z = -face;
            let x = Vector3::z().cross(&z).normalize();
            let y = z.cross(&x);
            let base = Rotation3::from_basis_unchecked(&[x, y, z]);
            let turn = Rotation3::from_axis_angle(&Unit::new_normalize(z), spin_deg.to_radians())
                * Rotation3::from_axis_angle(&Unit::new_normalize(x), tilt_deg.to_radians());
            let rotation = turn * base;
            let half = Vector3::new((spec.cols - 1) as f64, (spec.rows - 1) as f64, 0.0) * spec.square_m / 2.0;
            out.push(Pose { rotation, translation_m: at - rotation * half });
        }
    }
    out
}
