//! The command line: one subcommand per job. Every subcommand with `--json` prints exactly one
//! JSON document on stdout; logs go to stderr. Errors are reported once, at this edge, with
//! their chain of causes.

mod activity;
pub mod calibrate;
mod can_monitor;
mod config_cmd;
mod demo;
pub mod detect;
pub mod detect_multi;
mod eval;
mod measure;
mod record;
mod run;

use clap::{Parser, Subcommand};

/// hrc-guard: multi-camera human pose fusion and safety monitoring for human-robot collaboration.
/// An additional protective layer, not a certified safety device.
#[derive(Debug, Parser)]
#[command(name = "hrc-guard", version, about, long_about = None)]
pub struct Cli {
    /// Log filter (tracing's EnvFilter syntax); also read from HRC_GUARD_LOG.
    #[arg(long, global = true, default_value = "info")]
    pub log: String,
    /// The job.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Field calibration: intrinsics, extrinsics, refine, verify, import, export.
    Calibrate(calibrate::CalibrateArgs),
    /// Check a config file.
    #[command(subcommand)]
    Config(config_cmd::ConfigCommand),
    /// The main job on the bundled real 4-camera recording: fusion into 3D, a summary and an HTML report.
    Demo(demo::DemoArgs),
    /// 2D pose (BlazePose) on a video or an image folder, per frame.
    Detect(detect::DetectArgs),
    /// Measure the fusion methods (simulated on ground truth, or on a real recording).
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// The daemon on the box: cameras, pipeline, safety engine, GPIO/CAN outputs, supervisor.
    Run(run::RunArgs),
    /// Receive and validate the CAN safety stream (CRC, inverted copy, counter, timeout).
    CanMonitor(can_monitor::CanMonitorArgs),
    /// Write synchronized frame sets (frames and 2D detections) to disk for replay and training.
    Record(record::RecordArgs),
    /// Inject a fault and time the outputs' way to STOP (virtual-hardware tests, commissioning).
    MeasureReaction(measure::MeasureArgs),
    /// Watch a dynamic (square-wave) output for a while: its rate and longest gap between edges.
    MeasureWave(measure::WaveArgs),
    /// Combine activity models trained on the same data into one (their probabilities averaged).
    Ensemble(activity::EnsembleArgs),
    /// Train the activity model from labelled recordings (placed in the virtual lab, fused).
    #[cfg(feature = "train")]
    Train(activity::TrainArgs),
}

/// Runs the binary; the exit code is 0 on success, 1 on an error, 2 on a usage error.
pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let mut filter = std::env::var("HRC_GUARD_LOG").unwrap_or_else(|_| cli.log.clone());
    if !filter.contains("ort") {
        // ONNX Runtime logs every session's set-up at info; its warnings are what matters.
        filter.push_str(",ort=warn");
    }
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_new(&filter)
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Command::Calibrate(a) => calibrate::run(a),
        Command::Config(c) => config_cmd::run(c),
        Command::Demo(a) => demo::run(a),
        Command::Detect(a) => detect::run(a),
        Command::Eval(c) => eval::run(c),
        Command::Run(a) => run::run(a),
        Command::CanMonitor(a) => can_monitor::run(a),
        Command::MeasureReaction(a) => measure::run(a),
        Command::MeasureWave(a) => measure::run_wave(a),
        Command::Record(a) => record::run(a),
        Command::Ensemble(a) => activity::run_ensemble(a),
        #[cfg(feature = "train")]
        Command::Train(a) => activity::run_train(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
