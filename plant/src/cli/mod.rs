//! The `plant` command line: one subcommand per module.
//!
//! Exit codes: 0 success, 2 bad input (arguments, vessel file), 1 other failures.

pub mod identify;
pub mod maneuver;
pub mod run;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

use shared::{ConfigError, VesselConfig};

/// Top-level arguments.
#[derive(Debug, Parser)]
#[command(
    name = "plant",
    version,
    about = "Mariner-class ship simulation and plant process"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
// Parsed once at start-up: the size of the run variant (its flattened real-time and
// pacing flags) costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Standard manoeuvring trials (turning circle, zigzag).
    #[command(subcommand)]
    Maneuver(maneuver::Maneuver),
    /// Run the plant process (simulated vessel) on an iceoryx2 instance.
    Run(run::RunArgs),
    /// Measure the one-step rudder and thrust sensitivities (vessel file format).
    Identify(identify::IdentifyArgs),
}

/// Options shared by commands that simulate the vessel.
#[derive(Debug, Clone, clap::Args)]
pub struct VesselArgs {
    /// Vessel file (TOML); the built-in Mariner if omitted.
    #[arg(long, value_name = "FILE")]
    pub vessel: Option<PathBuf>,
}

impl VesselArgs {
    /// Loads the vessel file or the built-in Mariner.
    pub fn load(&self) -> Result<VesselConfig, ConfigError> {
        match &self.vessel {
            Some(p) => VesselConfig::load(p),
            None => Ok(VesselConfig::mariner()),
        }
    }
}

pub use shared::cli::CliError;

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Maneuver(m) => maneuver::run(m),
        Command::Identify(a) => identify::run(a),
        Command::Run(a) => run::run(a),
    }
}
