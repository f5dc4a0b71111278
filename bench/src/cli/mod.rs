//! The `bench` command line: one subcommand per module.
//!
//! Exit codes: 0 success, 2 bad input (arguments, scenario or vessel file), 1 failures.

pub mod paper;
pub mod sim;

use clap::{Parser, Subcommand};

/// Top-level arguments.
#[derive(Debug, Parser)]
#[command(
    name = "bench",
    version,
    about = "DP test bench: closed-loop runs, baselines, paper experiments"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Deterministic in-process closed-loop run of one scenario and controller.
    Sim(sim::SimArgs),
    /// The paper's predictor experiments: error table, sweep, figures.
    Paper(paper::PaperArgs),
}

/// A command failure, classified for the exit code.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad input: exit code 2.
    #[error("{0}")]
    BadInput(String),
    /// Anything else: exit code 1.
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::BadInput(_) => 2,
            CliError::Failed(_) => 1,
        }
    }
}

impl From<shared::ConfigError> for CliError {
    fn from(e: shared::ConfigError) -> Self {
        CliError::BadInput(e.to_string())
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Sim(a) => sim::run(a),
        Command::Paper(a) => paper::run(a),
    }
}
