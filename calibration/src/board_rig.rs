//! Extrinsics from a checkerboard seen by several cameras at once: every camera's pose in one world
//! frame, from synchronised photos of a board moved through the scene.
//!
//! Each (camera, photo) with the board gives the board's pose in that camera by PnP; photos seen by
//! two cameras chain the cameras together, starting from the reference: the first photo the first
//! camera sees, whose board defines the world (origin at its first inner corner, x along its rows, y
//! along its columns, z towards the cameras — lay it flat on the floor at the robot base and z is
//! up). A joint bundle adjustment then refines every camera and every other board pose over all the
//! corners, the board held rigid (its square size is what fixes the scale).
//!
//! Corner identity across cameras matters here, unlike for intrinsics: a board whose two corner
//! counts are one odd and one even is not symmetric under a half turn, and [`orient_by_colour`]
//! numbers its corners from the same physical corner in every view.

use nalgebra::{DVector, Point2, Point3, Rotation3, Vector3};

use crate::camera::project_point;
use crate::checkerboard::BoardSpec;
use crate::error::SolveError;
use crate::gray::GrayImage;
use crate::lm::{LeastSquares, LmOptions, minimize};
use crate::pnp::{Pose, solve_pnp};
use crate::{Distortion, Intrinsics};

/// The board found in one camera's photo of one moment.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardView {
    /// Index of the camera.
    pub camera: usize,
    /// Index of the moment (photos of one moment share it across cameras).
    pub frame: usize,
    /// The inner corners in board order (see [`orient_by_colour`]), px.
    pub corners: Vec<Point2<f64>>,
}

/// Per camera, the solved pose and fit.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardCamera {
    /// World->camera pose after the joint adjustment.
    pub pose: Pose,
    /// Photos of this camera with the board used.
    pub views: usize,
    /// RMS reprojection error of its corners after the adjustment, px.
    pub rms_px: f64,
}

/// The solution.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardPlacement {
    /// Per camera, in input order.
    pub cameras: Vec<BoardCamera>,
    /// The moment whose board defines the world frame.
    pub reference_frame: usize,
    /// Moments used (seen by a placed camera).
    pub frames_used: usize,
    /// RMS reprojection error over every corner, px.
    pub rms_px: f64,
}

/// Whether cameras can agree which corner of this board is first: not when a half turn maps the
/// board onto itself (both inner-corner counts even or both odd). Checked before any photo is read.
pub fn check_orientable(spec: &BoardSpec) -> Result<(), String> {
    if (spec.cols + spec.rows) % 2 == 0 {
        return Err(format!(
            "a {}x{} board looks the same turned half round, so cameras cannot agree which corner is first; \
             use a board with one odd and one even inner-corner count (e.g. 4x7, 6x9)",
            spec.cols, spec.rows
        ));
    }
    Ok(())
}

/// Renumbers detected corners so that corner 0 is the same physical corner in every view: the
/// square between corners 0, 1, `cols` and `cols + 1` is the dark one. Needs a board with one odd
/// and one even corner count (4x7 is; 6x8 is not: a half turn maps it onto itself).
pub fn orient_by_colour(
    img: &GrayImage,
    spec: &BoardSpec,
    corners: &[Point2<f64>],
) -> Result<Vec<Point2<f64>>, String> {
    check_orientable(spec)?;
    let cols = spec.cols;
    let centre = |i: usize| {
        let p =
            (corners[i].coords + corners[i + 1].coords + corners[i + cols].coords + corners[i + cols + 1].coords) / 4.0;
        img.sample(p.x, p.y)
    };
    // The first square and its neighbour along the row have opposite colours.
    let (first, next) = (centre(0), centre(1));
    if first < next { Ok(corners.to_vec()) } else { Ok(corners.iter().rev().copied().collect()) }
}

/// The board-to-camera pose of a view.
fn board_pose(
    names: &[String],
    cams: &[(Intrinsics, Distortion)],
    obj: &[Point3<f64>],
    v: &BoardView,
) -> Result<Pose, SolveError> {
    let (k, d) = &cams[v.camera];
    solve_pnp(&names[v.camera], k, d, obj, &v.corners)
}

fn compose(a: &Pose, b: &Pose) -> Pose {
    // a after b: x -> a.R (b.R x + b.t) + a.t
    Pose { rotation: a.rotation * b.rotation, translation_m: a.rotation * b.translation_m + a.translation_m }
}

fn invert(a: &Pose) -> Pose {
    let r = a.rotation.inverse();
    Pose { rotation: r, translation_m: -(r * a.translation_m) }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum FrameParam {
    /// Seen by no placed camera.
    Unused,
    /// The reference moment: its board defines the world.
    Reference,
    /// Adjusted, at this parameter offset.
    At(usize),
}

struct Problem<'a> {
    cams: &'a [(Intrinsics, Distortion)],
    obj: &'a [Point3<f64>],
    views: &'a [BoardView],
    /// Where each moment's board->world pose comes from.
    frame_offset: Vec<FrameParam>,
    /// The reference board->world pose, held.
    reference: Pose,
    n_residuals: usize,
}

impl LeastSquares for Problem<'_> {
    fn residual_count(&self) -> usize {
        self.n_residuals
    }

    fn residuals(&self, p: &DVector<f64>) -> DVector<f64> {
        let mut r = DVector::zeros(self.n_residuals);
        let mut i = 0;
        for v in self.views {
            let board_to_world = match self.frame_offset[v.frame] {
                FrameParam::Unused => continue,
                FrameParam::Reference => self.reference,
                FrameParam::At(o) => Pose::from_params(&p.as_slice()[o..o + 6]),
            };
            let cam = Pose::from_params(&p.as_slice()[6 * v.camera..6 * v.camera + 6]);
            let board_to_cam = compose(&cam, &board_to_world);
            let (k, d) = &self.cams[v.camera];
            for (x, px) in self.obj.iter().zip(&v.corners) {
                let e = match project_point(k, d, &board_to_cam.rotation, &board_to_cam.translation_m, x) {
                    Some(q) => q - px,
                    None => nalgebra::Vector2::repeat(1e3),
                };
                r[i] = e.x;
                r[i + 1] = e.y;
                i += 2;
            }
        }
        r
    }
}

/// Places every camera from board views (see the module docs). `names[c]` names camera `c` in
/// messages; `cams[c]` holds its intrinsics.
pub fn place_from_board(
    spec: &BoardSpec,
    names: &[String],
    cams: &[(Intrinsics, Distortion)],
    views: &[BoardView],
) -> Result<BoardPlacement, SolveError> {
    let n_cams = cams.len();
    let obj = spec.object_points();
    let n_frames = views.iter().map(|v| v.frame + 1).max().unwrap_or(0);
    let mut rel: Vec<Pose> = Vec::with_capacity(views.len());
    for v in views {
        rel.push(board_pose(names, cams, &obj, v)?);
    }
    // The reference: the first moment camera 0 sees, preferring one another camera sees too.
    let seen_by = |f: usize| views.iter().filter(|v| v.frame == f).count();
    let first_cam = views.iter().enumerate().filter(|(_, v)| v.camera == 0);
    let Some((ref_view, _)) = first_cam.clone().find(|(_, v)| seen_by(v.frame) >= 2).or(first_cam.clone().next())
    else {
        return Err(SolveError::TooFew {
            what: format!("photos in which camera '{}' (the reference) sees the board", names[0]),
            have: 0,
            need: 1,
            advice: "the first camera's board defines the world frame: take photos where it sees the board".into(),
        });
    };
    let reference_frame = views[ref_view].frame;
    // World = the reference board with z turned towards the cameras (a half turn about its x axis
    // when camera 0 sits on the board's -z side, as it does looking at its printed face).
    let cam0_in_board = invert(&rel[ref_view]).translation_m;
    let flip = if cam0_in_board.z < 0.0 {
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    } else {
        Rotation3::identity()
    };
    // world <- board at the reference moment.
    let world_from_ref = Pose { rotation: flip, translation_m: Vector3::zeros() };
    let mut cam_pose: Vec<Option<Pose>> = vec![None; n_cams];
    let mut frame_pose: Vec<Option<Pose>> = vec![None; n_frames]; // world <- board
    frame_pose[reference_frame] = Some(world_from_ref);
    loop {
        let mut changed = false;
        for (v, r) in views.iter().zip(&rel) {
            match (cam_pose[v.camera], frame_pose[v.frame]) {
                (None, Some(wb)) => {
                    cam_pose[v.camera] = Some(compose(r, &invert(&wb)));
                    changed = true;
                }
                (Some(cw), None) => {
                    frame_pose[v.frame] = Some(compose(&invert(&cw), r));
                    changed = true;
                }
                _ => {}
            }
        }
        if !changed {
            break;
        }
    }
    if let Some(c) = cam_pose.iter().position(Option::is_none) {
        let own = views.iter().filter(|v| v.camera == c).count();
        return Err(SolveError::TooFew {
            what: format!(
                "photos in which camera '{}' sees the board together with an already placed camera",
                names[c]
            ),
            have: 0,
            need: 1,
            advice: if own == 0 {
                "it saw the board in no photo: check its folder and that the board is in its view".into()
            } else {
                format!(
                    "it saw the board in {own} photo(s), but no other camera saw the board at those moments: \
                     hold the board where this camera and a neighbour see it at once"
                )
            },
        });
    }
    let mut p0 = Vec::with_capacity(6 * (n_cams + n_frames));
    for c in &cam_pose {
        p0.extend_from_slice(&c.expect("all placed").params());
    }
    let mut frame_offset = vec![FrameParam::Unused; n_frames];
    for (f, fp) in frame_pose.iter().enumerate() {
        if f == reference_frame {
            frame_offset[f] = FrameParam::Reference;
        } else if let Some(fp) = fp {
            frame_offset[f] = FrameParam::At(p0.len());
            p0.extend_from_slice(&fp.params());
        }
    }
    let used: Vec<BoardView> = views.iter().filter(|v| frame_offset[v.frame] != FrameParam::Unused).cloned().collect();
    let n_residuals = used.len() * obj.len() * 2;
    let prob = Problem { cams, obj: &obj, views: &used, frame_offset, reference: world_from_ref, n_residuals };
    let res = minimize(&prob, DVector::from_vec(p0), &LmOptions { max_iterations: 100, ..LmOptions::default() });
    let r = prob.residuals(&res.params);
    let mut sq = vec![(0.0, 0usize); n_cams];
    for (k, v) in used.iter().enumerate() {
        for j in 0..obj.len() {
            let i = 2 * (k * obj.len() + j);
            sq[v.camera].0 += r[i] * r[i] + r[i + 1] * r[i + 1];
            sq[v.camera].1 += 1;
        }
    }
    let cameras = (0..n_cams)
        .map(|c| BoardCamera {
            pose: Pose::from_params(&res.params.as_slice()[6 * c..6 * c + 6]),
            views: used.iter().filter(|v| v.camera == c).count(),
            rms_px: (sq[c].0 / sq[c].1.max(1) as f64).sqrt(),
        })
        .collect();
    let total: (f64, usize) = sq.iter().fold((0.0, 0), |a, s| (a.0 + s.0, a.1 + s.1));
    Ok(BoardPlacement {
        cameras,
        reference_frame,
        frames_used: used.iter().map(|v| v.frame).collect::<std::collections::BTreeSet<_>>().len(),
        rms_px: (total.0 / total.1.max(1) as f64).sqrt(),
    })
}
