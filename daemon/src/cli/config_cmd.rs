//! `hrc-guard config check <file>`: validates a config file the way the daemon does at start-up,
//! for technicians; errors name the file, the key and the problem.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

/// `config` subcommands.
#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// Validate a config file and print what it configures.
    Check {
        /// The TOML config file (the documented default is systemd/hrc-guard.toml).
        file: PathBuf,
    },
}

/// Runs a `config` subcommand.
pub fn run(cmd: ConfigCommand) -> Result<()> {
    match cmd {
        ConfigCommand::Check { file } => {
            print!("{}", crate::safety::config_check(&file)?);
            Ok(())
        }
    }
}
