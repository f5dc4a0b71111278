//! Building the controllers the bench can run, by name, for a scenario and vessel.

use controller::arma::ArmaConfig;
use controller::optimiser::ActuatorLimits;
use controller::pid::PidGains;
use controller::station::StationKeeper;
use plant::integrator::Integration;
use shared::{ConfigError, Scenario, VesselConfig};

use crate::exact::{Exact, Knowledge};
pub use crate::tuning::Tuning;

/// The controllers the bench knows.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// ARMA-FLN predictor + optimiser (the product).
    Arma,
    /// The same optimiser on the plant's own equations, with the same information as
    /// `arma`: the observer's state and the estimated current, no true environment.
    Exact,
    /// The same optimiser on the plant's own equations stepping the true environment
    /// (current and its changes, disturbance time series, steady loads): an upper bound.
    Oracle,
    /// Conventional PID on position and heading.
    Pid,
}

impl Kind {
    /// The controller's name as on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Arma => "arma",
            Kind::Exact => Knowledge::Estimated.name(),
            Kind::Oracle => Knowledge::Oracle.name(),
            Kind::Pid => "pid",
        }
    }
}

/// The scenario's target in the controllers' non-dimensional terms.
pub use controller::cli::target_of;

/// Builds controller `kind` for a scenario.
pub fn build(
    kind: Kind,
    sc: &Scenario,
    vessel: &VesselConfig,
    tuning: Tuning,
) -> Result<Box<dyn StationKeeper>, ConfigError> {
    build_with(kind, sc, vessel, tuning, ArmaConfig::default())
}

/// As [`build`], with `arma` as the base of the ARMA controller's configuration (the
/// horizon, weights, search and limits come from `tuning`, the step from the scenario).
pub fn build_with(
    kind: Kind,
    sc: &Scenario,
    vessel: &VesselConfig,
    tuning: Tuning,
    arma: ArmaConfig,
) -> Result<Box<dyn StationKeeper>, ConfigError> {
    build_integrated(kind, sc, vessel, tuning, arma, None)
}

/// As [`build_with`], the model-based keepers (`exact`, `oracle`) integrating their
/// candidates with `integration` (`None`: the plant's own; e.g.
/// [`crate::exact::RK4_AT_PLANT_STEP`]).
pub fn build_integrated(
    kind: Kind,
    sc: &Scenario,
    vessel: &VesselConfig,
    tuning: Tuning,
    arma: ArmaConfig,
    integration: Option<Integration>,
) -> Result<Box<dyn StationKeeper>, ConfigError> {
    let limits = ActuatorLimits::default();
    let model =
        |knowledge| Exact::for_scenario(knowledge, sc, vessel, tuning, arma.estimator, integration);
    let inner: Box<dyn StationKeeper> = match kind {
        Kind::Pid => Box::new(controller::cli::build_pid(
            PidGains::default(),
            limits,
            sc,
            arma.estimator,
        )),
        Kind::Exact => Box::new(model(Knowledge::Estimated)?),
        Kind::Oracle => Box::new(model(Knowledge::Oracle)?),
        Kind::Arma => {
            let cfg = ArmaConfig {
                weights: tuning.weights,
                search: tuning.search,
                horizon: tuning.horizon,
                limits,
                ..arma
            };
            Box::new(controller::cli::build_arma(cfg, sc, vessel)?)
        }
    };
    // Every keeper acts through the same DP observer (controller::observer).
    Ok(Box::new(controller::cli::observed(
        inner,
        &arma.observer,
        limits,
        sc,
        vessel,
    )))
}
