//! The `controller` command line: `controller run`, the controller process.
//!
//! `--inject-stall-us X --inject-every N` is a fault-injection knob for tests only: it
//! makes every N-th step of the core burn X µs of CPU (see [`crate::tick`]).
//!
//! Exit codes: 0 success, 2 bad input (arguments, scenario, vessel, config or limits
//! file, an instance already served by a controller or by processes of another build),
//! 1 other failures (including IPC failures during the run).

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::time::Duration;

use crate::arma::{decomposition_from, Arma, ArmaConfig};
use crate::cost::{CostWeights, Target};
use crate::estimator::EstimatorConfig;
use crate::guidance::HeadingMode;
use crate::observer::{MeasurementNoise, Observed, Observer, ObserverConfig};
use crate::optimiser::ActuatorLimits;
use crate::pid::{Pid, PidGains};
use crate::process::{self, ControllerSettings};
use crate::station::StationKeeper;
use crate::tick::Inject;
use crate::validate::Limits;
use shared::config::check_range;
use shared::{ConfigError, Scenario, VesselConfig};

/// Top-level arguments.
#[derive(Debug, Parser)]
#[command(
    name = "controller",
    version,
    about = "DP controller process (ARMA-FLN predictor + optimiser)"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the controller process on an iceoryx2 instance.
    Run(RunArgs),
}

/// Which controller runs in the process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// ARMA-FLN predictor + optimiser.
    Arma,
    /// Conventional PID.
    Pid,
}

/// `controller run` arguments.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Instance name (services dp/<instance>/...).
    #[arg(long, default_value = shared::service::DEFAULT_INSTANCE)]
    pub instance: String,
    /// Scenario (for the target and the step): built-in name or file.
    #[arg(long, default_value = "dp-disturbed")]
    pub scenario: String,
    /// Vessel file (for the sensitivities); the built-in Mariner if omitted.
    #[arg(long, value_name = "FILE")]
    pub vessel: Option<PathBuf>,
    /// ARMA controller configuration (TOML, keys of `ArmaConfig`); defaults if omitted.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Controller.
    #[arg(long, value_enum, default_value_t = Kind::Arma)]
    pub controller: Kind,
    /// Override the horizon of the ARMA configuration.
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Plausibility limits of received states (TOML, keys of `validate::Limits`, any
    /// subset); defaults derived from the vessel and the scenario's step if omitted.
    #[arg(long, value_name = "FILE")]
    pub input_limits: Option<PathBuf>,
    /// Stop after this many seconds without a state.
    #[arg(long, default_value_t = 30.0)]
    pub idle_timeout: f64,
    /// After this many ms without a state, report the plant lost (stderr and the
    /// summary's `plant_lost`) and wait for a plant to publish again.
    #[arg(long, default_value_t = 1000.0)]
    pub plant_timeout_ms: f64,
    /// CPU, priority, memory locking, busy-polling (for states), report.
    #[command(flatten)]
    pub rt: shared::rt::RtArgs,
    /// FAULT INJECTION FOR TESTS: busy-spin this many µs of CPU time inside the core on
    /// every N-th answered state (see --inject-every), so those steps really overrun.
    #[arg(
        long,
        value_name = "US",
        requires = "inject_every",
        help_heading = "Fault injection (tests only)"
    )]
    pub inject_stall_us: Option<f64>,
    /// FAULT INJECTION FOR TESTS: the N of --inject-stall-us (the N-th, 2N-th, … answered
    /// state, counting from 1).
    #[arg(
        long,
        value_name = "N",
        requires = "inject_stall_us",
        help_heading = "Fault injection (tests only)"
    )]
    pub inject_every: Option<u64>,
}

pub use shared::cli::CliError;

/// Reads an ARMA configuration file.
pub fn load_config(path: &std::path::Path) -> Result<ArmaConfig, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let origin = path.display().to_string();
    let cfg: ArmaConfig =
        toml::from_str(&text).map_err(|e| shared::config::parse_error(&text, &origin, &e))?;
    cfg.predictor.validate().map_err(|e| ConfigError::Invalid {
        field: "predictor".into(),
        reason: e.to_string(),
    })?;
    check_range("horizon", cfg.horizon as f64, 1.0, 200.0, false)?;
    check_range("far_horizon", cfg.far_horizon as f64, 0.0, 200.0, false)?;
    check_range("far_distance (L)", cfg.far_distance, 0.0, 1e4, false)?;
    Ok(cfg)
}

/// The scenario's target in non-dimensional terms.
pub fn target_of(sc: &Scenario) -> Target {
    Target {
        x: sc.target.x,
        y: sc.target.y,
        psi: sc.target.psi_deg.to_radians(),
    }
}

/// How the scenario's target heading is chosen (`[target] psi`).
pub fn heading_mode_of(sc: &Scenario) -> HeadingMode {
    if sc.target.is_weathervane() {
        HeadingMode::Weathervane
    } else {
        HeadingMode::Fixed
    }
}

/// Builds the PID baseline for a scenario: `gains` within `limits`, with the same
/// current estimator (`estimator`, normally `arma`'s) and heading rule (fixed or
/// weathervane) as `arma`. `bench sim`, `bench sweep` and `controller run --controller
/// pid` all build it here.
pub fn build_pid(
    gains: PidGains,
    limits: ActuatorLimits,
    sc: &Scenario,
    estimator: EstimatorConfig,
) -> Pid {
    Pid::new(gains, limits, target_of(sc), sc.scenario.dt)
        .with_guidance(heading_mode_of(sc), estimator)
}

/// Builds the ARMA station keeper for a scenario and vessel from `cfg`.
pub fn build_arma(
    cfg: ArmaConfig,
    sc: &Scenario,
    vessel: &VesselConfig,
) -> Result<Arma, ConfigError> {
    let sens = vessel
        .sensitivity
        .as_ref()
        .ok_or_else(|| ConfigError::Invalid {
            field: "sensitivity".into(),
            reason: "the vessel file has no [sensitivity] table: run `plant identify`".into(),
        })?;
    if (sens.dt_nd - sc.scenario.dt).abs() > 1e-12 {
        return Err(ConfigError::Invalid {
            field: "sensitivity.dt_nd".into(),
            reason: format!(
                "measured over {} but the scenario steps {}: run `plant identify --dt {}`",
                sens.dt_nd, sc.scenario.dt, sc.scenario.dt
            ),
        });
    }
    let d = decomposition_from(sens, vessel.units());
    Arma::new(cfg, Some(d), target_of(sc))
        .map(|a| a.with_heading_mode(heading_mode_of(sc)))
        .map_err(|e| ConfigError::Invalid {
            field: "controller".into(),
            reason: e.to_string(),
        })
}

/// `inner` behind the DP observer of `cfg`, for a scenario and vessel: the noise of the
/// scenario's `[sensors]` (exact without), the vessel's one-step input response in the
/// prediction, the dead-reckoning limit in the controller's time unit. Every keeper the
/// bench and the controller process run is built through here, so all of them see the
/// same estimate and none ever reads a quantity the state says is missing.
pub fn observed<K: StationKeeper>(
    inner: K,
    cfg: &ObserverConfig,
    limits: ActuatorLimits,
    sc: &Scenario,
    vessel: &VesselConfig,
) -> Observed<K> {
    let limit = vessel.units().time_to_nd(cfg.dead_reckoning_limit_s);
    Observed::new(
        inner,
        observer_for(cfg, sc, vessel),
        cfg.mode,
        limit,
        limits,
    )
}

/// The DP observer for a scenario's instruments and a vessel's sensitivities (the one
/// [`observed`] puts in front of a keeper; `bench core` times it on its own).
pub fn observer_for(cfg: &ObserverConfig, sc: &Scenario, vessel: &VesselConfig) -> Observer {
    let units = vessel.units();
    let noise = MeasurementNoise::of_scenario(sc.sensors.as_ref(), units);
    let observer = Observer::new(noise, cfg.process, sc.scenario.dt);
    match &vessel.sensitivity {
        Some(s) => observer.with_inputs(decomposition_from(s, units)),
        None => observer,
    }
}

/// Runs `controller run`.
pub fn run_process(a: RunArgs) -> Result<(), CliError> {
    shared::service::validate_instance(&a.instance)
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    let sc = Scenario::resolve(&a.scenario)?;
    let vessel = match &a.vessel {
        Some(p) => VesselConfig::load(p)?,
        None => VesselConfig::mariner(),
    };
    let mut cfg = match &a.config {
        Some(p) => load_config(p)?,
        // The defaults, with the rudder-move cost for noisy instruments where the
        // scenario's `[sensors]` add noise (as `bench sim` and `bench sweep` do).
        None => ArmaConfig {
            weights: CostWeights::for_scenario(&sc),
            ..ArmaConfig::default()
        },
    };
    if let Some(h) = a.horizon {
        check_range("--horizon", h as f64, 1.0, 200.0, false)?;
        cfg.horizon = h;
    }
    check_range("--idle-timeout (s)", a.idle_timeout, 0.0, 86_400.0, true)?;
    check_range(
        "--plant-timeout-ms",
        a.plant_timeout_ms,
        0.0,
        86_400_000.0,
        true,
    )?;
    a.rt.check()?;
    let base_limits = Limits::for_vessel(vessel.units(), sc.scenario.dt);
    let limits = match &a.input_limits {
        Some(p) => Limits::load(p, base_limits)?,
        None => base_limits,
    };
    let inject = match (a.inject_stall_us, a.inject_every) {
        (Some(us), Some(n)) => {
            check_range("--inject-stall-us", us, 0.0, 10_000_000.0, true)?;
            check_range("--inject-every", n as f64, 1.0, 1e12, false)?;
            Some(Inject {
                stall_ns: (us * 1e3) as u64,
                every: n,
            })
        }
        _ => None,
    };
    let cfg_desc = serde_json::json!({
        "horizon": cfg.horizon,
        "config_file": a.config.as_ref().map(|p| p.display().to_string()),
        "busy_poll": a.rt.knobs.busy_poll,
        "idle_timeout_s": a.idle_timeout,
        "inject": inject.map(|i| serde_json::json!({"stall_ns": i.stall_ns, "every": i.every})),
    });
    let obs_cfg = cfg.observer;
    let act = cfg.limits;
    let mut keeper: Box<dyn StationKeeper> = match a.controller {
        Kind::Arma => Box::new(observed(
            build_arma(cfg, &sc, &vessel)?,
            &obs_cfg,
            act,
            &sc,
            &vessel,
        )),
        Kind::Pid => Box::new(observed(
            build_pid(PidGains::default(), cfg.limits, &sc, cfg.estimator),
            &obs_cfg,
            act,
            &sc,
            &vessel,
        )),
    };
    shared::rt::stop::install();
    let rt = a.rt.apply("controller");
    // The pre-spin's wait ends at the spin's start: Linux's default 50 µs timer slack
    // would shorten the spin by up to that much.
    if let Err(e) = shared::rt::set_timer_slack_ns(1) {
        shared::errln!("warning: timer slack not reduced: {e}");
    }
    a.rt.write_report(&rt)
        .map_err(|e| CliError::Failed(e.to_string()))?;
    // What this controller runs, for the logger's header (kept published while it runs).
    let _described =
        shared::describe::publish_or_warn(&description(&a, &sc, &vessel, &cfg_desc, rt));
    let settings = ControllerSettings {
        instance: a.instance,
        busy_poll: a.rt.knobs.busy_poll,
        pre_spin_ns: a.rt.knobs.pre_spin_ns(),
        idle_timeout: Duration::from_secs_f64(a.idle_timeout),
        plant_timeout: Duration::from_secs_f64(a.plant_timeout_ms / 1000.0),
        inject,
        limits,
    };
    // Exit 2 only when the instance is the problem (busy, another build on it); an IPC
    // failure mid-run is a runtime failure, exit 1.
    let s = process::run(keeper.as_mut(), vessel.units(), &settings).map_err(CliError::from)?;
    shared::outln!("{}", serde_json::to_string(&s).unwrap_or_default());
    Ok(())
}

/// The controller's run description: name, settings, vessel, real-time settings as
/// applied.
fn description(
    a: &RunArgs,
    sc: &Scenario,
    vessel: &VesselConfig,
    settings: &serde_json::Value,
    rt: shared::rt::RtReport,
) -> shared::describe::RunDescription {
    use shared::describe::{Role, RunDescription};
    let mut d = RunDescription::new(Role::Controller, &a.instance);
    d.controller = match a.controller {
        Kind::Arma => "arma",
        Kind::Pid => "pid",
    }
    .into();
    d.scenario_toml = sc.to_toml_string();
    d.vessel_toml = vessel.to_toml_string();
    d.settings = settings.clone();
    d.realtime = rt;
    d
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Run(a) => run_process(a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::scenario::TargetHeading;

    /// Catches a PID built without the shared guidance (as `controller run --controller
    /// pid` once was): it would neither estimate the current nor weathervane, so the
    /// multi-process PID would differ from the one `bench sim` and the README measure.
    #[test]
    fn the_pid_gets_the_scenarios_heading_rule_and_the_current_estimate() {
        let mut sc = Scenario::resolve("dp-disturbed").expect("built-in scenario");
        let fixed = build_pid(
            PidGains::default(),
            ActuatorLimits::default(),
            &sc,
            EstimatorConfig::default(),
        );
        assert_eq!(fixed.guidance().map(|g| g.mode()), Some(HeadingMode::Fixed));
        sc.target.psi = Some(TargetHeading::Weathervane);
        let vane = build_pid(
            PidGains::default(),
            ActuatorLimits::default(),
            &sc,
            EstimatorConfig::default(),
        );
        assert_eq!(
            vane.guidance().map(|g| g.mode()),
            Some(HeadingMode::Weathervane)
        );
    }

    /// Catches `controller run` losing the noisy-instrument weights that `bench sim`
    /// applies: C4, C5 and the heading weight for noise are on exactly when the
    /// scenario's instruments add noise, the defaults otherwise; without a rate-of-turn
    /// sensor the yaw-rate weight for it replaces the heading weight; without a speed
    /// log the thrust-move weight for it replaces C5 (with or without a rate of turn).
    #[test]
    fn noisy_instruments_turn_the_rudder_move_cost_on() {
        let sc = Scenario::resolve("dp-disturbed").expect("built-in scenario");
        assert_eq!(CostWeights::for_scenario(&sc), CostWeights::default());
        let mut noisy = sc.clone();
        noisy.sensors = Some(shared::scenario::Sensors::reference_noise());
        let w = CostWeights::for_scenario(&noisy);
        assert_eq!(
            (w.c4, w.c5, w.cpsi),
            (
                crate::cost::NOISY_INSTRUMENTS_C4,
                crate::cost::NOISY_INSTRUMENTS_C5,
                crate::cost::NOISY_INSTRUMENTS_CPSI
            )
        );
        let mut gnss_gyro = noisy.clone();
        if let Some(s) = gnss_gyro.sensors.as_mut() {
            s.absent = shared::scenario::Absent(
                shared::scenario::instrument::ROT | shared::scenario::instrument::LOG,
            );
        }
        let w = CostWeights::for_scenario(&gnss_gyro);
        assert_eq!(
            (w.c2, w.c4, w.c5, w.cpsi),
            (
                crate::cost::UNMEASURED_YAW_RATE_C2,
                crate::cost::NOISY_INSTRUMENTS_C4,
                crate::cost::UNMEASURED_SPEED_C5,
                crate::cost::UNMEASURED_YAW_RATE_CPSI
            )
        );
        let mut no_log = noisy.clone();
        if let Some(s) = no_log.sensors.as_mut() {
            s.absent = shared::scenario::Absent(shared::scenario::instrument::LOG);
        }
        let w = CostWeights::for_scenario(&no_log);
        assert_eq!(
            (w.c2, w.c5, w.cpsi),
            (
                CostWeights::default().c2,
                crate::cost::UNMEASURED_SPEED_C5,
                crate::cost::NOISY_INSTRUMENTS_CPSI
            )
        );
        let mut exact = sc;
        exact.sensors = Some(shared::scenario::Sensors::default());
        assert_eq!(CostWeights::for_scenario(&exact), CostWeights::default());
    }
}
