//! The `sensor-bridge` command line: one subcommand per module.
//!
//! * `decode FILE [--json] [--datum LAT,LON] [--accept-missing-checksum]`: the offline
//!   decoder ([`decode`]).

pub mod decode;

use clap::{Parser, Subcommand};
use shared::cli::CliError;

/// NMEA 0183 sensor bridge.
#[derive(Debug, Parser)]
#[command(name = "sensor-bridge", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Decode an NMEA file offline: one record per accepted sentence, then a summary.
    Decode(decode::DecodeArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Decode(a) => decode::run(a),
    }
}
