//! The `bench` command line: one subcommand per module.
//!
//! Exit codes: 0 success, 2 bad input (arguments, scenario or vessel file), 1 failures.
//!
//! `bench plant`, `bench controller`, `bench logger` and `bench ipc-echo` are the
//! processes the launcher starts: hidden from `bench --help`, still callable by hand.

pub mod capability;
pub mod capability_merge;
pub mod capability_report;
pub mod core;
pub mod export;
pub mod ipc;
pub mod logger;
pub mod monitor;
pub mod paper;
pub mod repeat;
pub mod report;
pub mod run;
pub mod shard_args;
pub mod sim;
pub mod sweep;
pub mod sweep_merge;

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
    Run(crate::run::spec::RunSpec),
    /// Deterministic in-process closed-loop run of one scenario and controller.
    Sim(sim::SimArgs),
    /// A grid of station-keeping scenarios in parallel: hold, settling, E per controller.
    Sweep(sweep::SweepArgs),
    /// Largest current held per direction within a footprint, over seeds: polar plot.
    Capability(capability::CapabilityArgs),
    /// The paper's predictor experiments: error table, sweep, figures.
    Paper(paper::PaperArgs),
    /// The logger process: writes an instance's samples to a run log (launcher use).
    #[command(hide = true)]
    Logger(logger::LoggerArgs),
    /// Watch a running instance live: plan view, misses by cause, percentiles, faults.
    Monitor(monitor::MonitorArgs),
    /// The same `bench run` N times: median and min–max of its timing figures.
    Repeat(repeat::RepeatArgs),
    /// Report of a run directory: latencies, deadline misses by cause, quality, plots.
    Report(report::ReportArgs),
    /// Export a run log as CSV files (state, command, timing, tick) and its run descriptions.
    Export(export::ExportArgs),
    /// The controller core in process: stage percentiles, allocations, arithmetic floor.
    ///
    /// With `--rt-priority` the measuring thread runs SCHED_FIFO at that priority, pinned
    /// to CPU 0, as the controller process does.
    Core(core::CoreArgs),
    /// State → command round trips: iceoryx2 (busy, event), UDP, Unix datagram socket.
    ///
    /// With `--rt-priority` both sides run SCHED_FIFO at that priority, pinned to CPUs 0
    /// and 1.
    Ipc(ipc::IpcArgs),
    /// The echo peer of `bench ipc` (launcher use).
    #[command(name = "ipc-echo", hide = true)]
    IpcEcho(ipc::EchoArgs),
    /// The plant process (same command line as the `plant` binary; launcher use).
    #[command(hide = true)]
    Plant(run::PassThrough),
    /// The controller process (same command line as the `controller` binary).
    #[command(hide = true)]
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
        Command::Capability(a) => capability::run(a),
        Command::Paper(a) => paper::run(a),
        Command::Logger(a) => logger::run(a),
        Command::Monitor(a) => monitor::run(a),
        Command::Repeat(a) => repeat::run(a),
        Command::Report(a) => report::run(a),
        Command::Export(a) => export::run(a),
        Command::Core(a) => core::run(a),
        Command::Ipc(a) => ipc::run(a),
        Command::IpcEcho(a) => ipc::echo(a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Catches an internal subcommand (the processes the launcher starts) showing up in
    /// `bench --help`, or one that no longer parses once hidden.
    #[test]
    fn internal_subcommands_are_hidden_but_still_parse() {
        let help = Cli::command().render_help().to_string();
        let listed: Vec<&str> = help
            .lines()
            .skip_while(|l| !l.starts_with("Commands:"))
            .skip(1)
            .take_while(|l| l.starts_with("  "))
            .filter_map(|l| l.split_whitespace().next())
            .collect();
        for shown in ["run", "report", "export", "sim"] {
            assert!(listed.contains(&shown), "{shown} missing: {help}");
        }
        for hidden in ["plant", "controller", "logger", "ipc-echo"] {
            assert!(!listed.contains(&hidden), "{hidden} listed: {help}");
        }
        for args in [
            &["bench", "logger", "--instance", "x"][..],
            &["bench", "plant", "run", "--steps", "1"],
            &["bench", "controller", "run"],
        ] {
            assert!(Cli::try_parse_from(args).is_ok(), "{args:?}");
        }
    }
}
