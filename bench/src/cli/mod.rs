//! The `bench` command line: one subcommand per module.
//!
//! Exit codes: 0 success, 2 bad input (arguments, scenario or vessel file), 1 failures.

pub mod core;
pub mod export;
pub mod ipc;
pub mod logger;
pub mod paper;
pub mod report;
pub mod run;
pub mod sim;
pub mod sweep;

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
    /// The HIL run: plant, controller and logger as separate processes, then the report.
    Run(run::RunArgs),
    /// Deterministic in-process closed-loop run of one scenario and controller.
    Sim(sim::SimArgs),
    /// A grid of station-keeping scenarios in parallel: hold, settling, E per controller.
    Sweep(sweep::SweepArgs),
    /// The paper's predictor experiments: error table, sweep, figures.
    Paper(paper::PaperArgs),
    /// The logger process: writes an instance's samples to a run log (launcher use).
    Logger(logger::LoggerArgs),
    /// Report of a run directory: latencies, deadline misses by cause, quality, plots.
    Report(report::ReportArgs),
    /// Export a run log as CSV files (state, command, timing, tick).
    Export(export::ExportArgs),
    /// The controller core in process: stage percentiles, allocations, arithmetic floor.
    Core(core::CoreArgs),
    /// State → command round trips: iceoryx2 (busy, event), UDP, Unix datagram socket.
    Ipc(ipc::IpcArgs),
    /// The echo peer of `bench ipc` (launcher use).
    #[command(name = "ipc-echo", hide = true)]
    IpcEcho(ipc::EchoArgs),
    /// The plant process (same command line as the `plant` binary; launcher use).
    Plant(run::PassThrough),
    /// The controller process (same command line as the `controller` binary).
    Controller(run::PassThrough),
    /// The simulated NMEA vessel (the `plant` binary's command line; launcher use).
    #[command(hide = true)]
    Vessel(run::PassThrough),
    /// The sensor bridge (same command line as the `sensor-bridge` binary).
    #[command(name = "sensor-bridge")]
    SensorBridge(run::PassThrough),
}

pub use shared::cli::CliError;

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Run(a) => run::run(a),
        Command::Plant(a) => run::plant(a),
        Command::Controller(a) => run::controller(a),
        Command::Vessel(a) => run::plant(a),
        Command::SensorBridge(a) => run::sensor_bridge(a),
        Command::Sim(a) => sim::run(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Paper(a) => paper::run(a),
        Command::Logger(a) => logger::run(a),
        Command::Report(a) => report::run(a),
        Command::Export(a) => export::run(a),
        Command::Core(a) => core::run(a),
        Command::Ipc(a) => ipc::run(a),
        Command::IpcEcho(a) => ipc::echo(a),
    }
}
