//! The plant process: the Mariner simulator ([`SimSource`]) on the tick loop
//! ([`crate::tick`], the timing model in `docs/tick-loop.md`) over the instance's iceoryx2 ports.
//!
//! The schedule, the deadline (`due + deadline_fraction·P`), the tick-0 handshake, the
//! command wait, hold/safe, skipped periods and the tick records are the tick loop's;
//! this module only wires the simulator, the real clock and the IPC together.

use std::time::Duration;

use shared::describe::PacingDescription;
use shared::ipc::IpcError;
use shared::{Scenario, VesselConfig};

use crate::inject::{InjectingPort, Plan};
use crate::source::{SimSource, StateSource};
use crate::tick::{self, IpcPorts, MonotonicClock, TickError, TickSettings};

pub use crate::tick::{Pacing, TickSummary as PlantSummary};

/// Plant process settings.
#[derive(Debug, Clone)]
pub struct PlantSettings {
    /// Instance name.
    pub instance: String,
    /// Pacing.
    pub pacing: Pacing,
    /// Deadline offset from the due time, as a fraction of the period.
    pub deadline_fraction: f64,
    /// Ticks to run (tick 0 included).
    pub steps: u64,
    /// Consecutive misses after which the safe command is applied.
    pub safe_after: u32,
    /// The safe command (rudder rad, thrust).
    pub safe_command: [f64; 2],
    /// How long tick 0 waits for the controller (and lock-step ticks for a command).
    pub startup_timeout: Duration,
    /// Busy-poll for the command instead of waiting on the event.
    pub busy_poll: bool,
    /// Wake this long (ns) before each due time and spin until it (0: off).
    pub pre_spin_ns: u64,
    /// Print a progress line to stderr.
    pub progress: bool,
    /// Bad states to publish, for tests only (`--inject-bad`, see [`crate::inject`]).
    pub inject_bad: Option<Plan>,
}

impl PlantSettings {
    /// The clock and deadline of these settings for a run description: `mode` (`rate`,
    /// `realtime`, `lockstep`) and the ticks planned (0: until stopped).
    pub fn pacing_description(&self, mode: &str, steps_planned: u64) -> PacingDescription {
        let period_ns = match self.pacing {
            Pacing::Period(p) => p,
            Pacing::LockStep => 0,
        };
        PacingDescription {
            mode: mode.into(),
            period_ns,
            deadline_fraction: self.deadline_fraction,
            deadline_ns: (period_ns as f64 * self.deadline_fraction) as u64,
            steps_planned,
            safe_after: self.safe_after,
        }
    }
}

/// Plant process failures.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// IPC could not be set up (or a state could not be published).
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// Bad configuration.
    #[error(transparent)]
    Config(#[from] shared::ConfigError),
    /// The source failed (the simulation diverged, the bridge's link failed).
    #[error("source failed at tick {tick}: {message}")]
    Sim {
        /// Tick.
        tick: u64,
        /// Why.
        message: String,
    },
    /// The controller never answered tick 0.
    #[error("no controller answered on instance {0:?} within the startup timeout")]
    NoController(String),
    /// Stopped (SIGINT/SIGTERM) before any controller answered tick 0.
    #[error("stopped on instance {0:?} before any controller answered tick 0")]
    StoppedBeforeStart(String),
}

/// Runs the plant for `sc` until `settings.steps` ticks have run (or a stop signal);
/// with `record_truth` also returns the true state of every tick (the published ones
/// are the instruments' when the scenario has `[sensors]`).
pub fn run(
    sc: &Scenario,
    vessel: &VesselConfig,
    settings: &PlantSettings,
    record_truth: bool,
) -> Result<(PlantSummary, Vec<crate::nmea_vessel::TruthRow>), PlantError> {
    let mut source = SimSource::measured_for_scenario(sc, vessel)?;
    if record_truth {
        let ticks = usize::try_from(settings.steps.saturating_add(1)).unwrap_or(usize::MAX);
        source = source.record_truth(ticks.min(MAX_TRUTH_TICKS));
    }
    let s = run_source(&mut source, settings, shared::rt::stop::requested)?;
    Ok((s, source.take_truth()))
}

/// The most ticks whose truth a plant keeps for `--truth-out` (~90 MB; a longer run's
/// later ticks are not in the truth file).
pub const MAX_TRUTH_TICKS: usize = 1_000_000;

/// Runs any state source (the simulator, the NMEA bridge) on the tick loop over the
/// instance's iceoryx2 ports until `settings.steps` ticks have run or `stop` says so.
pub fn run_source(
    source: &mut dyn StateSource,
    settings: &PlantSettings,
    stop: fn() -> bool,
) -> Result<PlantSummary, PlantError> {
    let mut ports = IpcPorts::open(&settings.instance)?;
    let ts = TickSettings {
        pacing: settings.pacing,
        deadline_fraction: settings.deadline_fraction,
        steps: settings.steps,
        safe_after: settings.safe_after,
        safe_command: settings.safe_command,
        startup_timeout_ns: u64::try_from(settings.startup_timeout.as_nanos()).unwrap_or(u64::MAX),
        busy_poll: settings.busy_poll,
        pre_spin_ns: settings.pre_spin_ns,
        progress: settings.progress,
        stop,
    };
    let r = match &settings.inject_bad {
        Some(plan) => {
            let mut port = InjectingPort::new(&mut ports, plan.clone());
            tick::run(&mut *source, &MonotonicClock, &mut port, &ts)
        }
        None => tick::run(&mut *source, &MonotonicClock, &mut ports, &ts),
    };
    if r.is_err() && settings.progress {
        // End the progress line, so that the error is a line of its own.
        shared::errln!();
    }
    r.map_err(|e| match e {
        TickError::Ipc(e) => PlantError::Ipc(e),
        TickError::Source { tick, source } => PlantError::Sim {
            tick,
            message: source.to_string(),
        },
        TickError::NoController => PlantError::NoController(settings.instance.clone()),
        TickError::StoppedBeforeStart => PlantError::StoppedBeforeStart(settings.instance.clone()),
    })
}
