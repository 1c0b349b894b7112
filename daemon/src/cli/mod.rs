//! The command line: one subcommand per job. Every subcommand with `--json` prints exactly one
//! JSON document on stdout; logs go to stderr. Errors are reported once, at this edge, with
//! their chain of causes.

mod activity;
pub mod calibrate;
mod config_cmd;
mod demo;
mod eval;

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
    /// Field calibration: intrinsics, extrinsics, verify, import, export.
    Calibrate(calibrate::CalibrateArgs),
    /// Check a config file.
    #[command(subcommand)]
    Config(config_cmd::ConfigCommand),
    /// The main job on the bundled real 4-camera recording: fusion into 3D, a summary and an HTML report.
    Demo(demo::DemoArgs),
    /// Measure the fusion methods (simulated on ground truth, or on a real recording).
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// Train the activity model from labelled recordings (placed in the virtual lab, fused).
    Train(activity::TrainArgs),
}

/// Runs the binary; the exit code is 0 on success, 1 on an error, 2 on a usage error.
pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let filter = std::env::var("HRC_GUARD_LOG").unwrap_or_else(|_| cli.log.clone());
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
        Command::Eval(c) => eval::run(c),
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
