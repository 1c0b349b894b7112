//! `hrc-guard calibrate <sub>`: field calibration from the command line. This file owns argument
//! parsing, progress display and the human/JSON reports; the solvers live in the calibration crate.
//!
//! Every subcommand that changes a rig file reads it whole first, changes it in memory and writes
//! it atomically (temporary file + rename), so a failed run never leaves a half-written rig.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, bail};
use calibration::checkerboard::BoardSpec;
use calibration::image_set::{self, ImageDetection};
use calibration::{Camera, formats};
use nalgebra::Vector3;
use serde_json::json;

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
        #[arg(long)]
        images: PathBuf,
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
}

/// Runs a calibration subcommand.
pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    match args.command {
        CalibrateCommand::Intrinsics { images, board, camera, rig, json } => {
            intrinsics(&images, &board, &camera, &rig, json)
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
fn detect_folder(dir: &Path, board: &BoardSpec) -> anyhow::Result<Vec<ImageDetection>> {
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
    let dets = image_set::detect_all(&files, board, threads(), &|d| {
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
    let dets = detect_folder(images, &board)?;
    let used: Vec<&ImageDetection> = dets.iter().filter(|d| d.corners.is_some()).collect();
    if used.len() < calibration::intrinsics::MIN_VIEWS {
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
