//! The model-based baselines: the product's optimiser fed by the plant's own equations
//! of motion instead of the learned predictor (the paper's validation step, §3). They
//! live in the bench because only the bench may link the plant.
//!
//! Two of them, differing only in what the model knows of the environment
//! ([`Knowledge`]):
//!
//! * `exact` ([`Knowledge::Estimated`]): the same information as `arma` — the DP
//!   observer's state and the guidance's current estimate (made from the observer's
//!   state, the one `arma`'s cost uses) — and the plant model for prediction. No
//!   disturbance time series, no steady loads, no scheduled current change: what a
//!   model-based DP controller with a perfect ship model could know.
//! * `oracle` ([`Knowledge::Oracle`]): the model steps the true environment — the
//!   scenario's current including its scheduled changes, the exact disturbance time
//!   series and the steady loads. An upper bound, not a baseline any ship could run.

use controller::cost::{phi_moves, CostWeights, Target};
use controller::estimator::EstimatorConfig;
use controller::guidance::{Guidance, HeadingMode};
use controller::optimiser::{minimise, ActuatorLimits, Search};
use controller::station::{is_finite, Decision, Observation, StationKeeper};
use plant::environment::Environment;
use plant::integrator::{FixedMethod, Integration};
use plant::simulator::Simulator;
use plant::Inputs;
use shared::sample::{rejection, Mode};
use shared::Units;

use crate::state::{nd_outputs, si_state};
use crate::tuning::Tuning;

/// One classic RK4 step per plant step: the fixed-step option of `bench sweep
/// --exact-step rk4` (4 derivative evaluations per step against the plant's 4 RKF45
/// sub-steps of 6 each).
pub const RK4_AT_PLANT_STEP: Integration = Integration::Fixed {
    substeps: 1,
    method: FixedMethod::Rk4,
};

/// What the model of an [`Exact`] controller knows of the environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Knowledge {
    /// `exact`: the current is the guidance's estimate, set into the model each step;
    /// no disturbances, no steady loads.
    Estimated,
    /// `oracle`: the scenario's true environment (current and its changes,
    /// disturbance harmonics, steady loads).
    Oracle,
}

impl Knowledge {
    /// The controller's name in reports and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Knowledge::Estimated => "exact",
            Knowledge::Oracle => "oracle",
        }
    }
}

/// Model-based receding-horizon controller (`exact` or `oracle`).
pub struct Exact {
    scratch: Simulator,
    knowledge: Knowledge,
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
    /// The controller of `knowledge` for scenario `sc` on `vessel`, fixed or weathervane
    /// as the scenario says, its current estimated by `estimator` (the same as the ARMA
    /// keeper's, so the comparison is fair: the model knows the ship, the cost does not
    /// know the current). `integration`: how the candidates are integrated (`None`: the
    /// plant's own).
    pub fn for_scenario(
        knowledge: Knowledge,
        sc: &shared::Scenario,
        vessel: &shared::VesselConfig,
        tuning: Tuning,
        estimator: EstimatorConfig,
        integration: Option<Integration>,
    ) -> Result<Self, shared::ConfigError> {
        let mut k = Self::new(
            Simulator::for_scenario(sc, vessel)?,
            knowledge,
            sc.scenario.dt,
            ActuatorLimits::default(),
            tuning.search,
            tuning.weights,
            controller::cli::target_of(sc),
            tuning.horizon,
        )
        .with_guidance(controller::cli::heading_mode_of(sc), estimator);
        if let Some(i) = integration {
            k.scratch.integration = i;
        }
        Ok(k)
    }

    /// `model_sim` carries the model and, for [`Knowledge::Oracle`], the environment
    /// (its state is overwritten each step; with [`Knowledge::Estimated`] its current is
    /// overwritten by the estimate each step and its other loads are never used).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model_sim: Simulator,
        knowledge: Knowledge,
        dt_nd: f64,
        limits: ActuatorLimits,
        search: Search,
        weights: CostWeights,
        target: Target,
        horizon: usize,
    ) -> Self {
        let units = model_sim.model.units();
        let mut scratch = model_sim;
        if knowledge == Knowledge::Estimated {
            scratch.env = Environment::calm();
        }
        Self {
            scratch,
            knowledge,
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

    /// The same controller with the target heading chosen by `mode` and the current
    /// estimated by `estimator`.
    pub fn with_guidance(mut self, mode: HeadingMode, estimator: EstimatorConfig) -> Self {
        let station = *self.guidance.station();
        self.guidance = Guidance::new(station, mode, estimator, self.dt_nd);
        self
    }

    /// The model's current (m/s, ground frame) at time `t_s`: what the candidates are
    /// integrated in.
    pub fn model_current(&self, t_s: f64) -> [f64; 2] {
        self.scratch.env.current_at(t_s)
    }
}

impl StationKeeper for Exact {
    fn name(&self) -> &'static str {
        self.knowledge.name()
    }

    fn reset(&mut self) {
        self.guidance.reset();
        if self.knowledge == Knowledge::Estimated {
            self.scratch.env.current_mps = [0.0; 2];
        }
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
        if self.knowledge == Knowledge::Estimated {
            let c = aim.current.velocity();
            self.scratch.env.current_mps =
                [self.units.speed_to_si(c[0]), self.units.speed_to_si(c[1])];
        }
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
            phi_moves(
                &w,
                &target,
                psi_d,
                &nd_outputs(units, &scratch.state),
                [u[0] - prev[0], u[1] - prev[1]],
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

#[cfg(test)]
mod tests {
    use super::*;
    use controller::cost::CostWeights;
    use shared::scenario::{ConstantForce, CurrentChange};
    use shared::{Scenario, VesselConfig};

    /// The commands of `knowledge` for scenario `sc` on one fixed observation sequence
    /// (a ship drifting slowly past the station).
    fn commands(knowledge: Knowledge, sc: &Scenario) -> Vec<[f64; 2]> {
        let v = VesselConfig::mariner();
        let tuning = Tuning {
            horizon: 3,
            weights: CostWeights::default(),
            search: Search::default(),
        };
        let est = EstimatorConfig::default();
        let mut k = Exact::for_scenario(knowledge, sc, &v, tuning, est, None).unwrap();
        let mut applied = [0.0; 2];
        (0..40)
            .map(|i| {
                let t = 20.0 + 0.04 * i as f64;
                let d = k.step(&Observation {
                    t,
                    y: [4.9 + 0.002 * i as f64, 0.05, 0.02, 0.9, 0.01, 0.0],
                    applied,
                    ..Default::default()
                });
                applied = d.u;
                d.u
            })
            .collect()
    }

    /// Catches `exact` reading the true environment (it must know only what `arma`
    /// knows) and `oracle` not reading it: on the same observations, two scenarios that
    /// differ only in their current, its scheduled change, the disturbance harmonics and
    /// a steady load give `exact` bit-identical commands and `oracle` different ones.
    #[test]
    fn exact_knows_no_true_environment_and_the_oracle_does() {
        let a = Scenario::builtin("dp-disturbed").unwrap();
        let mut b = a.clone();
        b.disturbance.clear();
        b.current.speed = 0.6;
        b.current.direction_deg = 40.0;
        b.current_change.push(CurrentChange {
            t: 20.5,
            speed: 1.2,
            direction_deg: -30.0,
        });
        b.force.push(ConstantForce {
            fx: 1e-4,
            fy: 3e-4,
            mz: -1e-4,
        });
        assert_eq!(
            commands(Knowledge::Estimated, &a),
            commands(Knowledge::Estimated, &b)
        );
        assert_ne!(
            commands(Knowledge::Oracle, &a),
            commands(Knowledge::Oracle, &b)
        );
    }

    /// Catches the estimated current not reaching `exact`'s model (it would then
    /// predict in still water whatever the ship measures): a ship making 1 U0 ahead
    /// through the water along +x while its fixes stay at x = 0 and move toward −y at
    /// 0.5 U0 is in a current of (−1, −0.5) U0; the model's current is that estimate
    /// within 0.05 U0; the `oracle`'s is the scenario's.
    #[test]
    fn the_estimated_current_is_the_models_current() {
        let sc = Scenario::builtin("dp-calm").unwrap();
        let v = VesselConfig::mariner();
        let units = v.units();
        let tuning = Tuning {
            horizon: 1,
            weights: CostWeights::default(),
            search: Search::default(),
        };
        let est = EstimatorConfig::default();
        let mut k = Exact::for_scenario(Knowledge::Estimated, &sc, &v, tuning, est, None).unwrap();
        for i in 0..800 {
            k.step(&Observation {
                t: 0.04 * i as f64,
                y: [0.0, -0.04 * 0.5 * i as f64, 0.0, 1.0, 0.0, 0.0],
                ..Default::default()
            });
        }
        let c = k.model_current(0.0);
        let c = [units.speed_to_nd(c[0]), units.speed_to_nd(c[1])];
        assert!(
            (c[0] + 1.0).abs() < 0.05 && (c[1] + 0.5).abs() < 0.05,
            "{c:?}"
        );
        let oracle = Exact::for_scenario(Knowledge::Oracle, &sc, &v, tuning, est, None).unwrap();
        let truth = plant::environment::Environment::from_scenario(&sc, units).current_at(0.0);
        assert_eq!(oracle.model_current(0.0), truth);
    }
}
