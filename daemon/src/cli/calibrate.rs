//! `hrc-guard calibrate <sub>`: field calibration from the command line. This file owns argument
//! parsing, progress display and the human/JSON reports; the solvers live in the calibration crate.
//!
//! Every subcommand that changes a rig file reads it whole first, changes it in memory and writes
//! it atomically (temporary file + rename), so a failed run never leaves a half-written rig.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, bail};
use calibration::bundle::Observation;
use calibration::checkerboard::BoardSpec;
use calibration::image_set::{self, ImageDetection};
use calibration::pnp::Pose;
use calibration::refine::{ErrorStats, RefineOptions, Refinement};
use calibration::scene_points::{parse_csv, place_cameras};
use calibration::{Camera, Rig, formats};
use nalgebra::{Point2, Vector3};
use serde_json::{Value, json};

use crate::eval::real::Recording;
use crate::io::openpose;
use crate::skeleton::NUM_JOINTS;

/// `hrc-guard calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// What to calibrate.
    #[command(subcommand)]
    pub command: CalibrateCommand,
}

/// The calibration subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum CalibrateCommand {
    /// Solve one camera's intrinsics (K, k1 k2 p1 p2 k3) from photos of a checkerboard and write
    /// them into the rig file.
    Intrinsics {
        /// Folder of board photos (.jpg, .jpeg, .png) from this camera, all at one resolution.
        #[arg(long, conflicts_with = "video", required_unless_present = "video")]
        images: Option<PathBuf>,
        /// A video of the board from this camera instead (any format the system's ffmpeg reads);
        /// one frame is taken every --every seconds.
        #[arg(long)]
        video: Option<PathBuf>,
        /// Seconds between the frames taken from --video.
        #[arg(long, default_value_t = 1.0)]
        every: f64,
        /// The board: `checkerboard:<cols>x<rows>:<square>`, counting inner corners, e.g.
        /// `checkerboard:4x7:60mm`.
        #[arg(long)]
        board: String,
        /// The camera's name in the rig.
        #[arg(long)]
        camera: String,
        /// Native rig file to update (created if missing; the camera's pose, if any, is kept).
        #[arg(long)]
        rig: PathBuf,
        /// Print one JSON document on stdout instead of the human report.
        #[arg(long)]
        json: bool,
    },
    /// Place every camera of the rig in the world (the robot's frame), either from surveyed scene
    /// points (--points: PnP per camera, then a joint bundle adjustment) or from a checkerboard seen
    /// by several cameras at once (--board-images with --board: one folder per camera, photos of
    /// one moment sharing a file name; the board of the first camera's first shared photo defines
    /// the world). Intrinsics must be in the rig already.
    Extrinsics {
        /// CSV: `point,x_m,y_m,z_m,<camera>_u,<camera>_v,...`, one row per point; empty x,y,z for
        /// a tie point seen by two or more cameras; empty u,v where a camera does not see it.
        #[arg(long, conflicts_with = "board_images", required_unless_present = "board_images")]
        points: Option<PathBuf>,
        /// Folder with one sub-folder per camera (named as in the rig) of synchronised board photos.
        #[arg(long, requires = "board")]
        board_images: Option<PathBuf>,
        /// The board in the photos, e.g. `checkerboard:4x7:60mm` (one odd and one even count).
        #[arg(long)]
        board: Option<String>,
        /// Native rig file holding the cameras' intrinsics; their poses are updated.
        #[arg(long)]
        rig: PathBuf,
        /// Print one JSON document on stdout instead of the human report.
        #[arg(long)]
        json: bool,
    },
    /// Reprojection report of a calibrated camera on board photos (per image), and a PNG per
    /// camera with detected and reprojected corners; or, with --points, per camera on the
    /// surveyed points.
    Verify {
        /// Native rig file (or pose2sim:/panoptic:/opencv: spec) to verify.
        #[arg(long)]
        rig: String,
        /// Folder of board photos from one camera (with --board and --camera).
        #[arg(long, requires_all = ["board", "camera"])]
        images: Option<PathBuf>,
        /// The board in the photos, e.g. `checkerboard:4x7:60mm`.
        #[arg(long)]
        board: Option<String>,
        /// The camera that took the photos.
        #[arg(long)]
        camera: Option<String>,
        /// Scene-point CSV (as for `extrinsics`) to check every camera's pose against.
        #[arg(long)]
        points: Option<PathBuf>,
        /// Folder for the PNG pictures (created if needed).
        #[arg(long, default_value = "calibration-report")]
        out: PathBuf,
        /// Print one JSON document on stdout instead of the human report.
        #[arg(long)]
        json: bool,
    },
    /// Refine the camera poses (and with --refine-focal the focal lengths) without a board, by a
    /// bundle adjustment on the keypoints of a person walking through the scene seen by two or more
    /// cameras. The first camera's pose and the distance between the first two cameras' centres
    /// are held, so the world frame and its scale stay the rig's.
    Refine {
        /// The rig to start from: a native rig file or a pose2sim:/panoptic:/opencv: spec.
        #[arg(long)]
        rig: String,
        /// 2D keypoints: `openpose:<dir>` with one `<camera>_json` folder per camera (also
        /// `openpose-body25:` / `openpose-body25b:`); the first person of each image is used.
        #[arg(long)]
        detections: String,
        /// Also refine each camera's focal length (fx and fy together, their ratio kept).
        #[arg(long)]
        refine_focal: bool,
        /// Keypoints below this detector confidence are not used.
        #[arg(long, default_value_t = 0.5)]
        min_confidence: f64,
        /// A keypoint is used when its triangulation from the starting rig reprojects within this
        /// many pixels in two or more cameras.
        #[arg(long, default_value_t = RefineOptions::default().max_reproj_px)]
        max_reproj_px: f64,
        /// Native rig file to write (atomically); defaults to --rig when that is a native file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print one JSON document on stdout instead of the human report.
        #[arg(long)]
        json: bool,
    },
    /// Convert a rig from another tool's format into a native rig file.
    Import {
        /// Source: `pose2sim:<Calib.toml>`, `panoptic:<calibration.json>`, `opencv:<file.yml|json>`
        /// or `native:<rig.toml>`.
        #[arg(long)]
        from: String,
        /// Native rig file to write (replaced atomically).
        #[arg(long)]
        rig: PathBuf,
    },
    /// Write a rig in another tool's format.
    Export {
        /// The rig: a native file or any import spec.
        #[arg(long)]
        rig: String,
        /// Destination: `pose2sim:<Calib.toml>`, `opencv:<file.yml|json>` or `native:<rig.toml>`
        /// (Panoptic is import-only).
        #[arg(long)]
        to: String,
    },
}

/// Runs a calibration subcommand.
pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    match args.command {
        CalibrateCommand::Intrinsics { images, video, every, board, camera, rig, json } => match (images, video) {
            (Some(images), None) => intrinsics(&images, &board, &camera, &rig, json),
            (None, Some(video)) => {
                let frames = tempfile::tempdir().context("cannot make a folder for the video's frames")?;
                sample_video(&video, every, frames.path())?;
                intrinsics(frames.path(), &board, &camera, &rig, json)
            }
            _ => bail!("intrinsics: give either --images or --video"),
        },
        CalibrateCommand::Extrinsics { points, board_images, board, rig, json } => {
            match (points, board_images, board) {
                (Some(points), None, _) => extrinsics(&points, &rig, json),
                (None, Some(dir), Some(board)) => extrinsics_board(&dir, &board, &rig, json),
                _ => bail!("extrinsics: give either --points, or --board-images with --board"),
            }
        }
        CalibrateCommand::Verify { rig, images, board, camera, points, out, json } => {
            let rig_spec = rig;
            let rig = load_rig(&rig_spec)?;
            match (images, points) {
                (Some(images), None) => verify_board(
                    &rig,
                    &images,
                    board.as_deref().unwrap_or_default(),
                    camera.as_deref().unwrap_or_default(),
                    &out,
                    json,
                ),
                (None, Some(points)) => verify_points(&rig, &points, json),
                _ => bail!("verify: give either --images (with --board and --camera) or --points"),
            }
        }
        CalibrateCommand::Refine { rig, detections, refine_focal, min_confidence, max_reproj_px, out, json } => {
            let opts = RefineOptions { refine_focal, max_reproj_px, ..RefineOptions::default() };
            refine(&rig, &detections, min_confidence, &opts, out.as_deref(), json)
        }
        CalibrateCommand::Import { from, rig } => {
            let r = load_rig(&from)?;
            formats::native::write(&rig, &r)?;
            eprintln!("{} cameras from {from} written to {}", r.cameras.len(), rig.display());
            Ok(())
        }
        CalibrateCommand::Export { rig, to } => {
            let r = load_rig(&rig)?;
            let (kind, path) = split_spec(&to);
            let path = PathBuf::from(path);
            match kind {
                Some("pose2sim") => formats::pose2sim::write(&path, &r)?,
                Some("opencv") => formats::opencv::write(&path, &r)?,
                Some("native") | None => formats::native::write(&path, &r)?,
                Some("panoptic") => bail!("--to panoptic: Panoptic is import-only; use pose2sim:, opencv: or native:"),
                Some(k) => bail!("--to: unknown format '{k}': use pose2sim:, opencv: or native:"),
            }
            eprintln!("{} cameras written to {}", r.cameras.len(), path.display());
            Ok(())
        }
    }
}

/// `kind:path` or a bare path (kind `None`). A Windows-style or relative path with no known kind
/// prefix is a path.
fn split_spec(spec: &str) -> (Option<&str>, &str) {
    match spec.split_once(':') {
        Some((k, p)) if ["pose2sim", "panoptic", "opencv", "native"].contains(&k) => (Some(k), p),
        Some((k, _)) if !k.contains('/') && k.len() > 1 => (Some(k), spec),
        _ => (None, spec),
    }
}

/// Loads a rig from a native path or a `kind:path` spec, including `opencv:`.
fn load_rig(spec: &str) -> anyhow::Result<calibration::Rig> {
    match split_spec(spec) {
        (Some("opencv"), p) => Ok(formats::opencv::read(Path::new(p))?),
        _ => {
            let src = calibration::RigSource::parse(spec).map_err(anyhow::Error::msg)?;
            Ok(src.load()?)
        }
    }
}

fn parse_board(spec: &str) -> anyhow::Result<BoardSpec> {
    BoardSpec::parse(spec).map_err(|e| anyhow::anyhow!("--board: {e}"))
}

fn threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).min(4)
}

/// Detects the board in every image of a folder, with a progress bar on stderr.
fn detect_folder(
    dir: &Path,
    board: &BoardSpec,
    step: Option<image_set::CornerStep<'_>>,
) -> anyhow::Result<Vec<ImageDetection>> {
    let files = image_set::list_images(dir).map_err(anyhow::Error::msg)?;
    let bar = indicatif::ProgressBar::new(files.len() as u64);
    if std::io::stderr().is_terminal() {
        bar.set_style(
            indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix("detecting board");
    } else {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let dets = image_set::detect_all(&files, board, threads(), step, &|d| {
        bar.set_message(d.file_name());
        bar.inc(1);
    });
    bar.finish_and_clear();
    Ok(dets)
}

fn image_report(dets: &[ImageDetection]) -> String {
    let mut s = String::new();
    for d in dets {
        match &d.reason {
            None => s.push_str(&format!("  {}: board found\n", d.file_name())),
            Some(r) => s.push_str(&format!("  {}: not used: {r}\n", d.file_name())),
        }
    }
    s
}

fn intrinsics(images: &Path, board: &str, name: &str, rig_path: &Path, json_out: bool) -> anyhow::Result<()> {
    let board = parse_board(board)?;
    // Read the rig before any work: a rig that does not parse is reported, never overwritten.
    let mut rig = formats::native::read_or_empty(rig_path).with_context(|| "--rig: the rig file is not updated")?;
    let t0 = Instant::now();
    let dets = detect_folder(images, &board, None)?;
    let used: Vec<&ImageDetection> = dets.iter().filter(|d| d.corners.is_some()).collect();
    if used.len() < calibration::intrinsics::MIN_VIEWS {
        if let Some((cols, rows)) = image_set::suggested_board(&dets) {
            bail!(
                "{}: the photos show a {cols}x{rows} board (inner corners), not {}x{}; the rig file is not \
                 changed. Run again with --board checkerboard:{cols}x{rows}:<square size>. Per image:\n{}",
                images.display(),
                board.cols,
                board.rows,
                image_report(&dets)
            );
        }
        bail!(
            "{}: only {} of {} images show the whole board, at least {} are needed; the rig file is not \
             changed. Per image:\n{}Take more photos with the whole {}x{} board sharp in view, tilted in \
             different directions.",
            images.display(),
            used.len(),
            dets.len(),
            calibration::intrinsics::MIN_VIEWS,
            image_report(&dets),
            board.cols,
            board.rows
        );
    }
    let size = image_set::common_size(&dets).expect("used images have a size");
    let views: Vec<_> = used.iter().map(|d| d.corners.clone().expect("used")).collect();
    let cal = calibration::intrinsics::calibrate(&board.object_points(), &views, size)
        .with_context(|| format!("{}: the rig file is not changed", images.display()))?;
    let elapsed_s = t0.elapsed().as_secs_f64();

    // Keep the camera's pose when it is already in the rig: intrinsics do not move it.
    let (rodrigues, translation) = match rig.camera(name) {
        Some(c) => (c.rodrigues(), c.translation_m),
        None => (Vector3::zeros(), Vector3::zeros()),
    };
    let placed =
        rig.camera(name).is_some_and(|c| c.translation_m != Vector3::zeros() || c.rodrigues() != Vector3::zeros());
    rig.upsert(Camera::new(name, size, cal.intrinsics, cal.distortion, rodrigues, translation));
    formats::native::write(rig_path, &rig)?;

    let mut view_rms = cal.views.iter().map(|v| v.rms_px);
    let mut per_image = Vec::new();
    for d in &dets {
        let rms = if d.corners.is_some() { view_rms.next() } else { None };
        per_image.push((d, rms));
    }
    let i = &cal.intrinsics;
    if json_out {
        let doc = json!({
            "camera": name,
            "fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy,
            "dist": cal.distortion.to_array(),
            "rms_px": cal.rms_px,
            "images_used": used.len(),
            "images_total": dets.len(),
            "image_size_px": [size.0, size.1],
            "board": {"cols": board.cols, "rows": board.rows, "square_m": board.square_m},
            "rig": rig_path.display().to_string(),
            "elapsed_s": elapsed_s,
            "images": per_image.iter().map(|(d, rms)| json!({
                "file": d.file_name(), "found": d.corners.is_some(), "reason": d.reason, "rms_px": rms,
            })).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "camera {name}: {} of {} images used ({}x{} px), {elapsed_s:.1} s",
            used.len(),
            dets.len(),
            size.0,
            size.1
        );
        for (d, rms) in &per_image {
            match (&d.reason, rms) {
                (None, Some(r)) => println!("  {}: board found, reprojection RMS {r:.3} px", d.file_name()),
                (None, None) => println!("  {}: board found", d.file_name()),
                (Some(r), _) => println!("  {}: not used: {r}", d.file_name()),
            }
        }
        let d = cal.distortion.to_array();
        println!("  fx {:.2}  fy {:.2}  cx {:.2}  cy {:.2} px", i.fx, i.fy, i.cx, i.cy);
        println!("  distortion k1 {:.5} k2 {:.5} p1 {:.6} p2 {:.6} k3 {:.5}", d[0], d[1], d[2], d[3], d[4]);
        println!("  RMS reprojection error {:.3} px", cal.rms_px);
        println!("written to {}", rig_path.display());
        if !placed {
            println!("  (the camera is not placed yet: run `hrc-guard calibrate extrinsics`)");
        }
    }
    if cal.rms_px > 1.0 {
        eprintln!(
            "warning: RMS {:.2} px is high for a checkerboard (expect < 0.5 px): check the per-image figures, \
             remove blurred photos and make sure the board is flat",
            cal.rms_px
        );
    }
    Ok(())
}

/// Writes one frame every `every_s` seconds of `video` into `out` as PNGs named by their time
/// (`<video>@<t>s.png`), decoded by the hal's video source (the system's ffmpeg).
fn sample_video(video: &Path, every_s: f64, out: &Path) -> anyhow::Result<()> {
    use hal::video::{VideoError, VideoOptions, VideoSource};
    if !(every_s.is_finite() && every_s > 0.0) {
        bail!("--every {every_s}: give the seconds between frames, a positive number");
    }
    if !video.is_file() {
        bail!("--video {}: no such file", video.display());
    }
    let unreadable = |e: VideoError| match e {
        VideoError::ToolMissing { .. } => anyhow::anyhow!("--video needs ffmpeg: {e} (or give --images)"),
        e => anyhow::anyhow!("--video {}: ffmpeg could not read it: {e}", video.display()),
    };
    let mut src = VideoSource::open_with(video, VideoOptions { sample_every_s: Some(every_s) }).map_err(unreadable)?;
    let stem = video.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let mut frame = src.new_frame();
    let mut k = 0usize;
    while src.read_into(&mut frame).map_err(unreadable)? {
        let path = out.join(format!("{stem}@{:.1}s.png", k as f64 * every_s));
        image::save_buffer(&path, &frame.rgb, frame.width, frame.height, image::ColorType::Rgb8)
            .with_context(|| format!("{}: cannot write the frame", path.display()))?;
        k += 1;
    }
    if k == 0 {
        bail!("--video {}: ffmpeg could not read it: no frame decoded", video.display());
    }
    Ok(())
}

fn read_scene(points: &Path) -> anyhow::Result<calibration::scene_points::SceneCsv> {
    let text = std::fs::read_to_string(points).with_context(|| format!("{}: cannot read", points.display()))?;
    parse_csv(points, &text).map_err(anyhow::Error::msg)
}

/// The rig's index of each CSV camera; an unknown camera is an error that says what to do.
fn rig_indices(
    rig: &calibration::Rig,
    scene: &calibration::scene_points::SceneCsv,
    rig_name: &str,
) -> anyhow::Result<Vec<usize>> {
    scene
        .cameras
        .iter()
        .map(|n| {
            rig.index_of_loose(n).ok_or_else(|| {
                let known: Vec<_> = rig.cameras.iter().map(|c| c.name.as_str()).collect();
                anyhow::anyhow!(
                    "camera '{n}' of the CSV is not in {rig_name} (it has: {}): run `hrc-guard calibrate \
                     intrinsics --camera {n}` first, or rename the CSV's columns",
                    known.join(", ")
                )
            })
        })
        .collect()
}

fn extrinsics(points: &Path, rig_path: &Path, json_out: bool) -> anyhow::Result<()> {
    let mut rig = formats::native::read(rig_path).with_context(|| "--rig: the rig file is not updated")?;
    let scene = read_scene(points)?;
    let idx = rig_indices(&rig, &scene, &rig_path.display().to_string())?;
    let intr: Vec<_> = idx.iter().map(|&i| (rig.cameras[i].intrinsics, rig.cameras[i].distortion)).collect();
    let t0 = Instant::now();
    let placed =
        place_cameras(&scene, &intr).with_context(|| format!("{}: the rig file is not changed", points.display()))?;
    for (&i, p) in idx.iter().zip(&placed.cameras) {
        rig.cameras[i].set_rotation(p.pose.rotation);
        rig.cameras[i].translation_m = p.pose.translation_m;
    }
    formats::native::write(rig_path, &rig)?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    let cams: Vec<_> = idx
        .iter()
        .zip(&placed.cameras)
        .map(|(&i, p)| {
            let c = &rig.cameras[i];
            let centre = c.centre_world();
            json!({
                "camera": c.name, "rms_px": p.rms_px, "surveyed_points": p.surveyed_points, "tie_points": p.tie_points,
                "centre_m": [centre.x, centre.y, centre.z], "rotation_rodrigues": c.rodrigues().as_slice(),
                "translation_m": c.translation_m.as_slice(),
            })
        })
        .collect();
    if json_out {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"rig": rig_path.display().to_string(), "cameras": cams, "elapsed_s": elapsed_s})
            )?
        );
    } else {
        for (c, p) in cams.iter().zip(&placed.cameras) {
            let centre = c["centre_m"].as_array().expect("written above");
            println!(
                "{}: {} surveyed + {} tie points, reprojection RMS {:.2} px, centre at ({:.3}, {:.3}, {:.3}) m",
                c["camera"].as_str().unwrap_or_default(),
                p.surveyed_points,
                p.tie_points,
                p.rms_px,
                centre[0].as_f64().unwrap_or(f64::NAN),
                centre[1].as_f64().unwrap_or(f64::NAN),
                centre[2].as_f64().unwrap_or(f64::NAN)
            );
        }
        println!("written to {}", rig_path.display());
    }
    for (c, p) in cams.iter().zip(&placed.cameras) {
        if p.rms_px > 3.0 {
            eprintln!(
                "warning: camera {}: RMS {:.1} px is high for clicked points: check that every row's pixels are the \
                 point surveyed (run `calibrate verify --points` for per-point errors)",
                c["camera"].as_str().unwrap_or_default(),
                p.rms_px
            );
        }
    }
    Ok(())
}

/// `extrinsics --board-images`: board photos per camera, matched by file name across cameras.
fn extrinsics_board(dir: &Path, board: &str, rig_path: &Path, json_out: bool) -> anyhow::Result<()> {
    let spec = parse_board(board)?;
    calibration::board_rig::check_orientable(&spec).map_err(|e| anyhow::anyhow!("--board {board}: {e}"))?;
    let mut rig = formats::native::read(rig_path).with_context(|| "--rig: the rig file is not updated")?;
    let mut folders: Vec<(usize, PathBuf)> = Vec::new();
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("--board-images {}: cannot read the folder", dir.display()))?;
    for e in entries {
        let path = e?.path();
        if !path.is_dir() {
            continue;
        }
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let Some(i) = rig.index_of_loose(&name) else {
            let known: Vec<&str> = rig.cameras.iter().map(|c| c.name.as_str()).collect();
            bail!(
                "{}: folder '{name}' matches no camera of the rig {} (cameras: {}); name each folder after its camera",
                dir.display(),
                rig_path.display(),
                known.join(", ")
            );
        };
        if let Some((_, other)) = folders.iter().find(|(j, _)| *j == i) {
            bail!(
                "{}: folders '{}' and '{name}' both match camera '{}'",
                dir.display(),
                other.display(),
                rig.cameras[i].name
            );
        }
        folders.push((i, path));
    }
    folders.sort();
    if folders.len() < 2 {
        bail!(
            "{}: {} camera folder(s); a board seen by several cameras needs one folder per camera, at least two",
            dir.display(),
            folders.len()
        );
    }
    // Moments are file stems shared across folders.
    let mut stems: Vec<String> = Vec::new();
    let mut views = Vec::new();
    let mut per_camera = Vec::new();
    for (slot, (i, folder)) in folders.iter().enumerate() {
        // Corners are renumbered by the squares' colours while each photo is still loaded.
        let orient = |img: &calibration::gray::GrayImage, c: Vec<nalgebra::Point2<f64>>| {
            calibration::board_rig::orient_by_colour(img, &spec, &c)
        };
        let dets = detect_folder(folder, &spec, Some(&orient))?;
        let mut found = 0;
        let mut report = Vec::new();
        for d in &dets {
            let stem = d.path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let frame = match stems.iter().position(|s| *s == stem) {
                Some(f) => f,
                None => {
                    stems.push(stem.clone());
                    stems.len() - 1
                }
            };
            let mut reason = d.reason.clone();
            if let Some(corners) = &d.corners {
                views.push(calibration::board_rig::BoardView { camera: slot, frame, corners: corners.clone() });
                found += 1;
            }
            if reason.is_none() && d.corners.is_none() {
                reason = Some("no board".into());
            }
            report.push(json!({"file": d.file_name(), "found": d.corners.is_some(), "reason": reason}));
        }
        per_camera.push((*i, found, dets.len(), report));
    }
    let names: Vec<String> = folders.iter().map(|(i, _)| rig.cameras[*i].name.clone()).collect();
    let cams: Vec<_> = folders.iter().map(|(i, _)| (rig.cameras[*i].intrinsics, rig.cameras[*i].distortion)).collect();
    let t0 = Instant::now();
    let placed = calibration::board_rig::place_from_board(&spec, &names, &cams, &views)
        .with_context(|| format!("{}: the rig file is not changed", dir.display()))?;
    for ((i, _), p) in folders.iter().zip(&placed.cameras) {
        rig.cameras[*i].set_rotation(p.pose.rotation);
        rig.cameras[*i].translation_m = p.pose.translation_m;
    }
    formats::native::write(rig_path, &rig)?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    let reference = format!("{} as seen by {}", stems[placed.reference_frame], names[0]);
    if json_out {
        let cams: Vec<_> = per_camera
            .iter()
            .zip(&placed.cameras)
            .map(|((i, found, total, report), p)| {
                let c = &rig.cameras[*i];
                let centre = c.centre_world();
                json!({"camera": c.name, "rms_px": p.rms_px, "views_used": p.views, "images_found": found,
                       "images_total": total, "images": report, "centre_m": [centre.x, centre.y, centre.z],
                       "rotation_rodrigues": c.rodrigues().as_slice(), "translation_m": c.translation_m.as_slice()})
            })
            .collect();
        let doc = json!({"rig": rig_path.display().to_string(), "world": reference, "rms_px": placed.rms_px,
                         "moments_used": placed.frames_used, "cameras": cams, "elapsed_s": elapsed_s});
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!("world frame: the board in {reference} (origin at its first inner corner, z towards the cameras)");
        for ((i, found, total, _), p) in per_camera.iter().zip(&placed.cameras) {
            let c = &rig.cameras[*i];
            let centre = c.centre_world();
            println!(
                "{}: board in {found} of {total} photos, {} used, reprojection RMS {:.2} px, centre at ({:.3}, {:.3}, {:.3}) m",
                c.name, p.views, p.rms_px, centre.x, centre.y, centre.z
            );
        }
        println!(
            "{} moments used, RMS {:.2} px over all corners; written to {}",
            placed.frames_used,
            placed.rms_px,
            rig_path.display()
        );
    }
    Ok(())
}

fn verify_points(rig: &calibration::Rig, points: &Path, json_out: bool) -> anyhow::Result<()> {
    let scene = read_scene(points)?;
    let idx = rig_indices(rig, &scene, "the rig")?;
    let mut cams = Vec::new();
    for (c, &i) in idx.iter().enumerate() {
        let cam = &rig.cameras[i];
        let mut per_point = Vec::new();
        for o in scene.observations.iter().filter(|o| o.camera == c) {
            let Some(w) = scene.world_m[o.point] else { continue };
            let err = cam.project(&w).map(|q| (q - o.px).norm());
            per_point.push(json!({"point": scene.names[o.point], "error_px": err}));
        }
        let errs: Vec<f64> = per_point.iter().filter_map(|p| p["error_px"].as_f64()).collect();
        let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len().max(1) as f64).sqrt();
        if !json_out {
            println!("{}: {} surveyed points, RMS {rms:.2} px", cam.name, errs.len());
            for p in &per_point {
                match p["error_px"].as_f64() {
                    Some(e) => println!("  {}: {e:.2} px", p["point"].as_str().unwrap_or_default()),
                    None => println!("  {}: behind the camera", p["point"].as_str().unwrap_or_default()),
                }
            }
        }
        cams.push(json!({"camera": cam.name, "rms_px": rms, "points": per_point}));
    }
    if json_out {
        println!("{}", serde_json::to_string_pretty(&json!({"cameras": cams}))?);
    }
    Ok(())
}

fn verify_board(
    rig: &calibration::Rig,
    images: &Path,
    board: &str,
    name: &str,
    out: &Path,
    json_out: bool,
) -> anyhow::Result<()> {
    let board = parse_board(board)?;
    let cam = rig.camera(name).or_else(|| rig.index_of_loose(name).map(|i| &rig.cameras[i])).ok_or_else(|| {
        anyhow::anyhow!("camera '{name}' is not in the rig: run `hrc-guard calibrate intrinsics --camera {name}` first")
    })?;
    let dets = detect_folder(images, &board, None)?;
    let object = board.object_points();
    let mut views = Vec::new();
    let mut per_image = Vec::new();
    let mut all_sq = 0.0;
    let mut n_all = 0usize;
    for d in &dets {
        let Some(corners) = &d.corners else {
            per_image.push(json!({"file": d.file_name(), "found": false, "reason": d.reason}));
            continue;
        };
        if d.size_px != Some((cam.width_px, cam.height_px)) {
            let (w, h) = d.size_px.unwrap_or_default();
            per_image.push(json!({"file": d.file_name(), "found": true, "reason": format!(
                "image is {w}x{h} px, the camera is calibrated for {}x{} px", cam.width_px, cam.height_px)}));
            continue;
        }
        let pose = calibration::pnp::solve_pnp(name, &cam.intrinsics, &cam.distortion, &object, corners)?;
        let reprojected: Vec<_> = object
            .iter()
            .map(|x| {
                calibration::camera::project_point(
                    &cam.intrinsics,
                    &cam.distortion,
                    &pose.rotation,
                    &pose.translation_m,
                    x,
                )
                .unwrap_or(nalgebra::Point2::new(f64::NAN, f64::NAN))
            })
            .collect();
        let errs: Vec<f64> = corners.iter().zip(&reprojected).map(|(a, b)| (a - b).norm()).collect();
        let sq: f64 = errs.iter().map(|e| e * e).sum();
        all_sq += sq;
        n_all += errs.len();
        let rms = (sq / errs.len() as f64).sqrt();
        let max = errs.iter().cloned().fold(0.0, f64::max);
        per_image.push(json!({"file": d.file_name(), "found": true, "reason": null, "rms_px": rms, "max_px": max}));
        views.push(calibration::verify::ViewCorners { detected: corners.clone(), reprojected });
    }
    let rms_px = if n_all > 0 { (all_sq / n_all as f64).sqrt() } else { f64::NAN };
    let mut picture = None;
    if let Some(first) = dets.iter().find(|d| d.corners.is_some()) {
        std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create the folder", out.display()))?;
        let bg = calibration::GrayImage::load(&first.path)?;
        let path = out.join(format!("{name}.png"));
        calibration::verify::save_png(&path, &bg, &views).map_err(anyhow::Error::msg)?;
        picture = Some(path.display().to_string());
    }
    if json_out {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "camera": name, "rms_px": rms_px, "images_used": views.len(), "images_total": dets.len(),
                "images": per_image, "picture": picture,
            }))?
        );
    } else {
        println!(
            "camera {name}: {} of {} images checked, RMS {rms_px:.3} px (the rig's intrinsics, a pose per image)",
            views.len(),
            dets.len()
        );
        for p in &per_image {
            let f = p["file"].as_str().unwrap_or_default();
            match p["rms_px"].as_f64() {
                Some(r) => println!("  {f}: RMS {r:.3} px, max {:.3} px", p["max_px"].as_f64().unwrap_or(f64::NAN)),
                None => println!("  {f}: not used: {}", p["reason"].as_str().unwrap_or_default()),
            }
        }
        if let Some(p) = &picture {
            println!(
                "picture: {p} (green: detected, red: reprojected, yellow: error x{})",
                calibration::verify::ERROR_MAGNIFICATION
            );
        }
    }
    Ok(())
}

/// What `refine` found, before anything is written.
#[derive(Debug, Clone)]
pub struct RefineOutcome {
    /// The starting rig with the refined cameras updated.
    pub rig: Rig,
    /// Rig index of each refined camera, in solve order (rig order; the first two fix the gauge).
    pub cameras: Vec<usize>,
    /// The solver's report; its camera `k` is `rig.cameras[cameras[k]]`.
    pub refinement: Refinement,
    /// Keypoints at or above the confidence threshold, before selection.
    pub keypoints_total: usize,
}

/// The keypoints of a detections source as tie-point observations for the rig's cameras: one tie
/// point per frame and joint, first person per image, confidence at or above `min_confidence`.
/// Returns the rig index of each detections camera (in rig order, the solve order) and the
/// observations, whose `camera` indexes that list.
pub fn keypoint_observations(
    rig: &Rig,
    detections: &str,
    min_confidence: f64,
) -> anyhow::Result<(Vec<usize>, Vec<Observation>)> {
    if !(0.0..=1.0).contains(&min_confidence) {
        bail!("--min-confidence {min_confidence}: give a detector confidence between 0 and 1");
    }
    let (dir, skeleton) = openpose::parse_spec(detections).map_err(anyhow::Error::msg)?;
    let cams = openpose::read_cameras(&dir, skeleton)?;
    let rec = Recording::align(rig, &cams, &dir)?;
    let mut order: Vec<usize> = (0..rec.cameras.len()).collect();
    order.sort_by_key(|&k| rec.cameras[k].0);
    for w in order.windows(2) {
        let (a, b) = (&rec.cameras[w[0]], &rec.cameras[w[1]]);
        if a.0 == b.0 {
            bail!(
                "{}: detection folders '{}' and '{}' both match rig camera '{}'",
                dir.display(),
                a.1,
                b.1,
                rig.cameras[a.0].name
            );
        }
    }
    let mut obs = Vec::new();
    for (f, frame) in rec.poses.iter().enumerate() {
        for (slot, &k) in order.iter().enumerate() {
            for (j, kp) in frame[k].iter().enumerate() {
                if let Some(kp) = kp.filter(|kp| kp.confidence >= min_confidence) {
                    obs.push(Observation {
                        camera: slot,
                        point: f * NUM_JOINTS + j,
                        px: Point2::new(kp.x_px, kp.y_px),
                    });
                }
            }
        }
    }
    Ok((order.iter().map(|&k| rec.cameras[k].0).collect(), obs))
}

/// Refines `rig` on the keypoints of `detections` (see [`keypoint_observations`]); nothing is written.
pub fn refine_rig(
    rig: &Rig,
    detections: &str,
    min_confidence: f64,
    opts: &RefineOptions,
) -> anyhow::Result<RefineOutcome> {
    let (cameras, obs) = keypoint_observations(rig, detections, min_confidence)?;
    let names: Vec<&str> = cameras.iter().map(|&i| rig.cameras[i].name.as_str()).collect();
    let intr: Vec<_> = cameras.iter().map(|&i| (rig.cameras[i].intrinsics, rig.cameras[i].distortion)).collect();
    let poses: Vec<Pose> = cameras
        .iter()
        .map(|&i| Pose { rotation: *rig.cameras[i].rotation(), translation_m: rig.cameras[i].translation_m })
        .collect();
    let refinement = calibration::refine::refine(&names, &intr, &poses, &obs, opts)
        .with_context(|| format!("{detections}: the rig is not changed"))?;
    let mut out = rig.clone();
    for (&i, c) in cameras.iter().zip(&refinement.cameras) {
        let cam = &mut out.cameras[i];
        cam.intrinsics = c.intrinsics;
        cam.set_rotation(c.pose.rotation);
        cam.translation_m = c.pose.translation_m;
    }
    Ok(RefineOutcome { rig: out, cameras, refinement, keypoints_total: obs.len() })
}

fn stats_json(s: &ErrorStats) -> Value {
    json!({"median_px": s.median_px, "mean_px": s.mean_px, "observations": s.count})
}

fn refine(
    rig_spec: &str,
    detections: &str,
    min_confidence: f64,
    opts: &RefineOptions,
    out: Option<&Path>,
    json_out: bool,
) -> anyhow::Result<()> {
    let rig = load_rig(rig_spec).with_context(|| format!("--rig {rig_spec}"))?;
    // Decide where to write before any work, so a run never ends with nowhere to put its result.
    let out_path = match (out, split_spec(rig_spec)) {
        (Some(p), _) => p.to_owned(),
        (None, (None | Some("native"), p)) => PathBuf::from(p),
        (None, (Some(k), _)) => bail!("--rig is a {k}: rig; give --out <rig.toml> for the refined native rig"),
    };
    let t0 = Instant::now();
    let o = refine_rig(&rig, detections, min_confidence, opts)?;
    formats::native::write(&out_path, &o.rig)?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    let r = &o.refinement;
    let cams: Vec<Value> = o
        .cameras
        .iter()
        .zip(&r.cameras)
        .map(|(&i, c)| {
            let before = &rig.cameras[i];
            let after = &o.rig.cameras[i];
            let rel = before.rotation().inverse() * after.rotation();
            json!({
                "camera": before.name,
                "before": stats_json(&c.before),
                "after": stats_json(&c.after),
                "rotation_change_deg": nalgebra::UnitQuaternion::from_rotation_matrix(&rel).angle().to_degrees(),
                "centre_change_m": (after.centre_world() - before.centre_world()).norm(),
                "fx_px": [before.intrinsics.fx, after.intrinsics.fx],
                "fy_px": [before.intrinsics.fy, after.intrinsics.fy],
            })
        })
        .collect();
    // One person walking constrains focal length against depth only weakly (measured on the demo
    // walk: up to 11 %), so a large change is flagged rather than trusted.
    for &i in &o.cameras {
        let ratio = o.rig.cameras[i].intrinsics.fx / rig.cameras[i].intrinsics.fx;
        if (ratio - 1.0).abs() > 0.03 {
            tracing::warn!(
                "camera {}: focal length changed by {:+.1} %; a walk constrains it weakly: check it with \
                 `calibrate intrinsics` on board photos before trusting it",
                rig.cameras[i].name,
                100.0 * (ratio - 1.0)
            );
        }
    }
    let gauge = format!(
        "pose of '{}' held; distance between the centres of '{}' and '{}' held",
        rig.cameras[o.cameras[0]].name, rig.cameras[o.cameras[0]].name, rig.cameras[o.cameras[1]].name
    );
    if json_out {
        let doc = json!({
            "rig": rig_spec, "out": out_path.display().to_string(), "detections": detections,
            "gauge": gauge, "refine_focal": opts.refine_focal, "min_confidence": min_confidence,
            "keypoints_total": o.keypoints_total, "points": r.points, "observations": r.observations.len(),
            "iterations": r.iterations, "before": stats_json(&r.before), "after": stats_json(&r.after),
            "cameras": cams, "elapsed_s": elapsed_s,
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "{} joint-frames seen by 2 or more cameras, {} observations used (of {} keypoints), {} iterations, {elapsed_s:.1} s",
            r.points,
            r.observations.len(),
            o.keypoints_total,
            r.iterations
        );
        println!("gauge: {gauge}");
        println!("reprojection error, median / mean px (before -> after):");
        for (c, j) in r.cameras.iter().zip(&cams) {
            println!(
                "  {}: {:.2} / {:.2} -> {:.2} / {:.2} ({} observations), moved {:.3} deg, {:.1} mm",
                j["camera"].as_str().unwrap_or_default(),
                c.before.median_px,
                c.before.mean_px,
                c.after.median_px,
                c.after.mean_px,
                c.after.count,
                j["rotation_change_deg"].as_f64().unwrap_or(f64::NAN),
                1000.0 * j["centre_change_m"].as_f64().unwrap_or(f64::NAN)
            );
        }
        println!(
            "  all: {:.2} / {:.2} -> {:.2} / {:.2}",
            r.before.median_px, r.before.mean_px, r.after.median_px, r.after.mean_px
        );
        println!("written to {}", out_path.display());
    }
    Ok(())
}
