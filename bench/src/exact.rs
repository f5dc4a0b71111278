//! The `exact` baseline: the product's optimiser fed by the plant's own equations of
//! motion instead of the learned predictor (the paper's validation step, §3). It lives in
//! the bench because only the bench may link the plant.

use controller::cost::{phi, CostWeights, Target};
use controller::estimator::EstimatorConfig;
use controller::guidance::{Guidance, HeadingMode};
use controller::optimiser::{minimise, ActuatorLimits, Search};
use controller::station::{is_finite, Decision, Observation, StationKeeper};
use plant::integrator::{FixedMethod, Integration};
use plant::simulator::Simulator;
use plant::Inputs;
use shared::sample::{rejection, Mode};
use shared::Units;

use crate::sim::{nd_outputs, si_state};

/// One classic RK4 step per plant step: the fixed-step option of `bench sweep
/// --exact-step rk4` (4 derivative evaluations per step against the plant's 4 RKF45
/// sub-steps of 6 each).
pub const RK4_AT_PLANT_STEP: Integration = Integration::Fixed {
    substeps: 1,
    method: FixedMethod::Rk4,
};

/// `exact` for scenario `sc` as [`crate::keepers::build`] makes it (guidance, estimator,
/// the DP observer in front), integrating its candidates with `integration`.
pub fn keeper_with_integration(
    sc: &shared::Scenario,
    vessel: &shared::VesselConfig,
    tuning: crate::keepers::Tuning,
    integration: Integration,
) -> Result<Box<dyn StationKeeper>, shared::ConfigError> {
    let arma = controller::arma::ArmaConfig::default();
    let limits = ActuatorLimits::default();
    let inner = Exact::new(
        crate::sim::scenario_simulator(sc, vessel)?,
        sc.scenario.dt,
        limits,
        tuning.search,
        tuning.weights,
        controller::cli::target_of(sc),
        tuning.horizon,
    )
    .with_integration(integration)
    .with_guidance(controller::cli::heading_mode_of(sc), arma.estimator);
    Ok(Box::new(controller::cli::observed(
        inner,
        &arma.observer,
        limits,
        sc,
        vessel,
    )))
}

/// Exact-model receding-horizon controller.
pub struct Exact {
    scratch: Simulator,
    units: Units,
    dt_s: f64,
    limits: ActuatorLimits,
    search: Search,
    weights: CostWeights,
    horizon: usize,
    dt_nd: f64,
    guidance: Guidance,
}

impl Exact {
    /// `model_sim` carries the model and environment (its state is overwritten each step).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model_sim: Simulator,
        dt_nd: f64,
        limits: ActuatorLimits,
        search: Search,
        weights: CostWeights,
        target: Target,
        horizon: usize,
    ) -> Self {
        let units = model_sim.model.units();
        Self {
            scratch: model_sim,
            units,
            dt_s: units.time_to_si(dt_nd),
            limits,
            search,
            weights,
            horizon: horizon.max(1),
            dt_nd,
            guidance: Guidance::new(
                target,
                HeadingMode::Fixed,
                EstimatorConfig::default(),
                dt_nd,
            ),
        }
    }

    /// The same controller integrating its candidates with `integration` instead of the
    /// plant's own (e.g. [`RK4_AT_PLANT_STEP`]: faster, the model then differs from the
    /// plant by RK4's truncation error).
    pub fn with_integration(mut self, integration: Integration) -> Self {
        self.scratch.integration = integration;
        self
    }

    /// The same controller with the target heading chosen by `mode` and the current
    /// estimated by `estimator` (the same as the ARMA keeper's, so the comparison is fair:
    /// the model knows the plant, the cost does not know the current).
    pub fn with_guidance(mut self, mode: HeadingMode, estimator: EstimatorConfig) -> Self {
        let station = *self.guidance.station();
        self.guidance = Guidance::new(station, mode, estimator, self.dt_nd);
        self
    }
}

impl StationKeeper for Exact {
    fn name(&self) -> &'static str {
        "exact"
    }

    fn reset(&mut self) {
        self.guidance.reset();
    }

    fn step(&mut self, obs: &Observation) -> Decision {
        if !is_finite(obs) {
            return Decision::hold(obs.applied, Mode::Hold, rejection::NON_FINITE);
        }
        let t0 = std::time::Instant::now();
        let s0 = si_state(self.units, &obs.y);
        let t_s = self.units.time_to_si(obs.t);
        let prev = obs.applied;
        self.guidance.observe(&obs.y);
        let aim = self.guidance.aim(&self.weights, &obs.y);
        let psi_d = aim.psi_d;
        let (scratch, units, dt_s, horizon) =
            (&mut self.scratch, self.units, self.dt_s, self.horizon);
        let (w, target) = (aim.weights, aim.target);
        let sol = minimise(&self.limits, self.search, prev, |u| {
            scratch.state = s0;
            scratch.t_s = t_s;
            scratch.inputs = Inputs {
                rudder: prev[0],
                thrust: prev[1],
            };
            let next = Inputs {
                rudder: u[0],
                thrust: u[1],
            };
            for _ in 0..horizon {
                if scratch.step(next, dt_s).is_err() {
                    return f64::INFINITY;
                }
            }
            phi(
                &w,
                &target,
                psi_d,
                &nd_outputs(units, &scratch.state),
                u[0] - prev[0],
            )
        });
        let ns = t0.elapsed().as_nanos() as u64;
        Decision {
            u: sol.u,
            mode: Mode::Auto,
            evaluations: sol.evaluations,
            rejection: rejection::NONE,
            train_ns: 0,
            predict_ns: ns,
            optimise_ns: ns,
        }
    }
}
