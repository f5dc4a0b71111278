//! The run specification: everything a `bench run` is told (scenario, rate, controller,
//! real-time settings, supervision), as plain data. The CLI fills it; [`super::plan`]
//! turns it into processes. It lives here, not in `cli`, so that the run machinery does
//! not depend on the command line.

use clap::Args;
use std::path::PathBuf;

/// Which controller the controller process runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RunController {
    /// ARMA-FLN predictor + optimiser.
    Arma,
    /// Conventional PID.
    Pid,
}

/// What a `bench run` is to do: the plain specification the run plan is built from
/// ([`super::plan::RunPlan::from_spec`]). The command line fills it (`bench run`
/// flattens it), a program may build it directly.
#[derive(Debug, Args)]
pub struct RunSpec {
    /// Built-in scenario name (dp-calm, dp-disturbed) or a scenario file.
    #[arg(long, default_value = "dp-disturbed")]
    pub scenario: String,
    /// Fixed rate (default 200 Hz), real time or lock-step.
    #[command(flatten)]
    pub pacing: shared::rt::PacingArgs,
    /// Wall-clock duration (s); the number of ticks is rate × duration.
    #[arg(long, conflicts_with = "steps", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Number of ticks (default: the scenario's duration / dt).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Controller.
    #[arg(long, value_enum, default_value_t = RunController::Arma)]
    pub controller: RunController,
    /// Horizon of the ARMA controller.
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Deadline as a fraction of the period.
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    pub deadline_fraction: f64,
    /// Vessel file for plant, controller and report; the built-in Mariner if omitted.
    #[arg(long, value_name = "FILE")]
    pub vessel: Option<PathBuf>,
    /// Output directory (run log, report, plots).
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Instance name (default: unique per run).
    #[arg(long)]
    pub instance: Option<String>,
    /// Pin the plant to this CPU.
    #[arg(long)]
    pub cpu_plant: Option<usize>,
    /// Pin the controller to this CPU.
    #[arg(long)]
    pub cpu_controller: Option<usize>,
    /// Priority, memory locking and busy-polling, for plant and controller alike.
    #[command(flatten)]
    pub rt: shared::rt::RtKnobs,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Run through the NMEA sensor bridge: the plant becomes a simulated vessel that
    /// speaks NMEA (UDP loopback, ports chosen at run time) and `sensor-bridge run`
    /// takes its place on the tick loop. Hold figures are on the vessel's true position.
    #[arg(long)]
    pub bridge: bool,
    /// Restart a crashed controller or logger (back-off doubling from
    /// --restart-backoff-ms up to 2 s, at most --max-restarts each); each restart is
    /// recorded in faults.jsonl and listed in the report's faults.
    #[arg(long)]
    pub restart_on_crash: bool,
    /// First restart delay (ms), with --restart-on-crash.
    #[arg(long, default_value_t = 100, requires = "restart_on_crash")]
    pub restart_backoff_ms: u64,
    /// Restarts allowed per process, with --restart-on-crash.
    #[arg(long, default_value_t = 5, requires = "restart_on_crash")]
    pub max_restarts: u32,
    /// Hang limit (ms): a process whose heartbeat has not advanced for this long is
    /// hung (a fault; killed and restarted with --restart-on-crash, except the plant).
    /// Default: 5 tick periods, at least 100 ms. The logger's is
    /// --logger-hang-timeout-ms.
    #[arg(long, value_name = "MS")]
    pub hang_timeout_ms: Option<u64>,
    /// Hang limit of the logger (ms). It never touches control, and a loaded machine
    /// stalls its file writes beyond 100 ms, so by default it is the run's hang limit
    /// but at least 1000 ms.
    #[arg(long, value_name = "MS")]
    pub logger_hang_timeout_ms: Option<u64>,
    /// Position alarm limit (ship lengths from the station): a run whose ship goes
    /// further has a `position_lost` fault and fails (exit 1).
    #[arg(long, value_name = "L", default_value_t = crate::analysis::alarms::POSITION_ALARM_L,
          allow_negative_numbers = true)]
    pub position_alarm_l: f64,
    /// Heading warning limit (degrees from the reference heading): an excursion beyond
    /// it, once on heading, is a `heading_warning` alarm.
    #[arg(long, value_name = "DEG", default_value_t = crate::analysis::alarms::HEADING_WARNING_DEG,
          allow_negative_numbers = true)]
    pub heading_warning_deg: f64,
    /// Heading alarm limit (degrees from the reference heading): an excursion beyond it,
    /// once on heading, is a `heading_alarm` alarm.
    #[arg(long, value_name = "DEG", default_value_t = crate::analysis::alarms::HEADING_ALARM_DEG,
          allow_negative_numbers = true)]
    pub heading_alarm_deg: f64,
}
