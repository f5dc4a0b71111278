//! The `sensor-bridge` command line: one subcommand per module.
//!
//! * `decode FILE [--json] [--datum LAT,LON] [--accept-missing-checksum]`: the offline
//!   decoder ([`decode`]).
//! * `monitor --nmea-in URL [--replay-speed X] [--datum LAT,LON] [--rate-hz F]
//!   [--duration-s S]`: the live input half, printing the state per tick ([`monitor`]).

pub mod decode;
pub mod monitor;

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
    /// Read NMEA live (UDP, TCP or a file replay) and print the assembled state per tick.
    Monitor(monitor::MonitorArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Decode(a) => decode::run(a),
        Command::Monitor(a) => monitor::run(a),
    }
}
