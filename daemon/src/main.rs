//! The `hrc-guard` binary. For now only `calibrate` (the lead merges this with the full CLI).

use clap::Parser as _;

/// hrc-guard: multi-camera safety box beside a construction robot.
#[derive(Debug, clap::Parser)]
#[command(name = "hrc-guard", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Field calibration: intrinsics, extrinsics, verify, import, export.
    Calibrate(hrc_guard::calibrate_cli::CalibrateArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Calibrate(args) => hrc_guard::calibrate_cli::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
