//! Building the controllers the bench can run, by name, for a scenario and vessel.

use controller::arma::ArmaConfig;
use controller::cost::CostWeights;
use controller::optimiser::{ActuatorLimits, Search};
use controller::pid::PidGains;
use controller::station::StationKeeper;
use shared::{ConfigError, Scenario, VesselConfig};

use crate::exact::Exact;
use crate::sim::scenario_simulator;

/// The controllers the bench knows.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// ARMA-FLN predictor + optimiser (the product).
    Arma,
    /// The same optimiser on the plant's own equations (the paper's validation).
    Exact,
    /// Conventional PID on position and heading.
    Pid,
}

/// Settings shared by the optimising controllers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuning {
    /// Steps each candidate is held for.
    pub horizon: usize,
    /// Cost weights.
    pub weights: CostWeights,
    /// Search method.
    pub search: Search,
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
    let limits = ActuatorLimits::default();
    let target = target_of(sc);
    let inner: Box<dyn StationKeeper> = match kind {
        Kind::Pid => Box::new(controller::cli::build_pid(
            PidGains::default(),
            limits,
            sc,
            arma.estimator,
        )),
        Kind::Exact => Box::new(
            Exact::new(
                scenario_simulator(sc, vessel)?,
                sc.scenario.dt,
                limits,
                tuning.search,
                tuning.weights,
                target,
                tuning.horizon,
            )
            .with_guidance(controller::cli::heading_mode_of(sc), arma.estimator),
        ),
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
