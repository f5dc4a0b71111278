//! The `sensor-bridge` command line: one subcommand per module.
//!
//! * `run`: the bridge on the plant's tick loop, in place of the simulator ([`run`]).
//! * `decode`, `monitor`: the offline decoder and the live input monitor, whose code
//!   lives in the bridge crate (`bridge::cli`).
//!
//! Exit codes: 0 success, 2 bad input (arguments, a file that does not exist, a bad
//! datum, a busy instance), 1 runtime failures.

pub mod run;

use clap::{Parser, Subcommand};
use shared::cli::CliError;

/// NMEA 0183 sensor bridge: NMEA in, `StateSample` out; commands in, ROR/TRC out.
#[derive(Debug, Parser)]
#[command(
    name = "sensor-bridge",
    version,
    about = "NMEA 0183 sensor bridge: NMEA in, StateSample out; commands in, ROR/TRC out"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Replace the plant: publish the vessel's state from NMEA on the tick loop, send
    /// the controller's commands as ROR + TRC.
    Run(Box<run::RunArgs>),
    /// Decode an NMEA file offline: one record per accepted sentence, then a summary.
    Decode(bridge::cli::decode::DecodeArgs),
    /// Read NMEA live (UDP, TCP or a file replay) and print the assembled state per tick.
    Monitor(bridge::cli::monitor::MonitorArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Run(a) => run::run(*a),
        Command::Decode(a) => bridge::cli::decode::run(a),
        Command::Monitor(a) => bridge::cli::monitor::run(a),
    }
}

#[cfg(test)]
mod tests {
    /// Catches the bridge's `--help` opening with the plant crate's description (clap's
    /// `about` defaults to the package's).
    #[test]
    fn the_bridge_describes_itself() {
        use clap::CommandFactory;
        let about = super::Cli::command()
            .get_about()
            .map(|a| a.to_string())
            .unwrap_or_default();
        assert!(
            about.contains("NMEA") && !about.contains("Mariner"),
            "{about}"
        );
    }
}
