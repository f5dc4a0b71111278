//! The product's controller: the on-line trained ARMA functional-link predictor feeding
//! the bounded optimiser (paper §3), with an optional short receding horizon.
//!
//! Each step: offer the new sample to the predictor (a rejected sample means *hold*),
//! train on the window, then minimise Φ (eq. 21) over the feasible box. With horizon
//! N > 1 each candidate command is held for N steps, predicted recursively, and the end
//! state is scored; N = 1 is the paper's one-step cost.
//!
//! After warm-up the step allocates nothing (the predictor preallocates, the optimiser and
//! the lag state live on the stack).

use serde::{Deserialize, Serialize};
use shared::config::Sensitivity;
use shared::sample::{rejection, Mode};
use shared::Units;

use crate::cost::{intermediate_heading, phi, CostWeights, Target};
use crate::optimiser::{minimise, ActuatorLimits, Search};
use crate::predictor::{Predictor, PredictorConfig, PredictorError, Rejection};
use crate::station::{is_finite, Decision, Observation, StationKeeper};
use crate::Decomposition;

/// Where the one-step prediction's dependence on the candidate command comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputResponse {
    /// From the trained network, as in the paper: `predict(u)`.
    Network,
    /// From the vessel's known linear sensitivities (eq. 20) only: the network predicts
    /// the free response with the command held, `predict(prev) + linear(u − prev)`.
    /// The network's input weights, fitted on a closed-loop window where the commands are
    /// correlated with the state, are never exploited by the optimiser. Horizon 1 only;
    /// longer horizons roll the network forward.
    Decomposition,
}

/// Everything the ARMA controller is configured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmaConfig {
    /// The predictor.
    pub predictor: PredictorConfig,
    /// Cost weights.
    pub weights: CostWeights,
    /// Actuator limits.
    pub limits: ActuatorLimits,
    /// Search method and budget.
    pub search: Search,
    /// Steps each candidate is held for (1 = the paper's one-step cost).
    pub horizon: usize,
    /// Use the output decomposition (eq. 20).
    pub decomposition: bool,
    /// Source of the candidate command's effect on the prediction.
    pub input_response: InputResponse,
}

impl Default for ArmaConfig {
    fn default() -> Self {
        Self {
            predictor: PredictorConfig::default(),
            weights: CostWeights::default(),
            limits: ActuatorLimits::default(),
            search: Search::default(),
            horizon: 1,
            decomposition: true,
            input_response: InputResponse::Decomposition,
        }
    }
}

/// The vessel file's SI sensitivities in the predictor's non-dimensional units.
pub fn decomposition_from(s: &Sensitivity, units: Units) -> Decomposition {
    let nd = |c: &[f64; 6]| {
        [
            units.length_to_nd(c[0]),
            units.length_to_nd(c[1]),
            c[2],
            units.speed_to_nd(c[3]),
            units.speed_to_nd(c[4]),
            units.yaw_rate_to_nd(c[5]),
        ]
    };
    Decomposition {
        rudder: nd(&s.rudder),
        thrust: nd(&s.thrust),
    }
}

/// The ARMA-FLN station keeper.
#[derive(Debug, Clone)]
pub struct Arma {
    cfg: ArmaConfig,
    predictor: Predictor,
    target: Target,
}

impl Arma {
    /// A controller for `target`; `decomposition` is required when
    /// `cfg.decomposition` is on.
    pub fn new(
        cfg: ArmaConfig,
        decomposition: Option<Decomposition>,
        target: Target,
    ) -> Result<Self, PredictorError> {
        let d = if cfg.decomposition {
            decomposition
        } else {
            None
        };
        let predictor = Predictor::new(cfg.predictor.clone(), d)?;
        Ok(Self {
            cfg,
            predictor,
            target,
        })
    }

    /// The predictor (for counters and tests).
    pub fn predictor(&self) -> &Predictor {
        &self.predictor
    }
}

fn rejection_code(r: &Rejection) -> u32 {
    match r {
        Rejection::Jump { .. } => rejection::IMPLAUSIBLE_JUMP,
        _ => rejection::NON_FINITE,
    }
}

impl StationKeeper for Arma {
    fn name(&self) -> &'static str {
        "arma"
    }

    fn step(&mut self, obs: &Observation) -> Decision {
        let prev = obs.applied;
        if !is_finite(obs) {
            return Decision::hold(prev, Mode::Hold, rejection::NON_FINITE);
        }
        if let Err(r) = self.predictor.push(prev, obs.y) {
            return Decision::hold(prev, Mode::Hold, rejection_code(&r));
        }
        if !self.predictor.is_ready() {
            return Decision::hold(prev, Mode::WarmingUp, rejection::NONE);
        }
        let t0 = std::time::Instant::now();
        if self.predictor.train().is_err() {
            return Decision::hold(prev, Mode::Hold, rejection::TRAINING_FAILED);
        }
        let t1 = std::time::Instant::now();
        let w = self.cfg.weights;
        let target = self.target;
        let psi_d = intermediate_heading(&target, obs.y[0], obs.y[1], w.x_ahead);
        let predictor = &self.predictor;
        let horizon = self.cfg.horizon.max(1);
        let lag0 = predictor.lag_state();
        let frozen = self.cfg.input_response == InputResponse::Decomposition;
        let mut predict_ns = 0u64;
        let sol = minimise(&self.cfg.limits, self.cfg.search, prev, |u| {
            let tp = std::time::Instant::now();
            let pred = match (horizon, lag0) {
                (1, _) | (_, None) if frozen => {
                    let mut y = predictor.predict(prev);
                    if let Some(d) = predictor.decomposition() {
                        let lin = d.linear_response(obs.y[2], [u[0] - prev[0], u[1] - prev[1]]);
                        for (a, b) in y.iter_mut().zip(lin) {
                            *a += b;
                        }
                    }
                    y
                }
                (1, _) | (_, None) => predictor.predict(u),
                (n, Some(mut lag)) => {
                    let mut y = predictor.rollout_step(&mut lag, u);
                    for _ in 1..n {
                        y = predictor.rollout_step(&mut lag, u);
                    }
                    y
                }
            };
            predict_ns += tp.elapsed().as_nanos() as u64;
            phi(&w, &target, psi_d, &pred, u[0] - prev[0])
        });
        let t2 = std::time::Instant::now();
        Decision {
            u: sol.u,
            mode: Mode::Auto,
            evaluations: sol.evaluations,
            rejection: rejection::NONE,
            train_ns: (t1 - t0).as_nanos() as u64,
            predict_ns,
            optimise_ns: (t2 - t1).as_nanos() as u64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(k: usize, applied: [f64; 2]) -> Observation {
        let t = k as f64 * 0.04;
        Observation {
            t,
            y: [t * 0.01, 0.5, 0.0, 1.0, 0.0, 0.0],
            applied,
        }
    }

    fn arma() -> Arma {
        let d = Decomposition {
            rudder: [0.0, -4e-5, 4e-4, 1e-4, -3e-3, 1e-2],
            thrust: [2.7e-4, 0.0, 0.0, 2e-2, 0.0, 0.0],
        };
        Arma::new(
            ArmaConfig::default(),
            Some(d),
            Target {
                x: 1.0,
                y: 0.0,
                psi: 0.0,
            },
        )
        .unwrap()
    }

    #[test]
    fn warms_up_then_commands_feasibly() {
        let mut a = arma();
        let window = a.predictor().config().window_len();
        let mut u = [0.0, 0.0];
        let l = ActuatorLimits::default();
        for k in 0..window + 10 {
            let d = a.step(&obs(k, u));
            if k + 1 < window {
                assert_eq!(d.mode, Mode::WarmingUp, "step {k}");
                assert_eq!(d.u, u);
            } else {
                assert_eq!(d.mode, Mode::Auto, "step {k}");
                assert!(l.is_feasible(u, d.u));
            }
            u = d.u;
        }
    }

    #[test]
    fn rejected_sample_holds_the_command() {
        let mut a = arma();
        let mut o = obs(0, [0.01, 0.0]);
        o.y[3] = f64::INFINITY;
        let d = a.step(&o);
        assert_eq!(d.mode, Mode::Hold);
        assert_eq!(d.u, [0.01, 0.0]);
        assert_eq!(d.rejection, rejection::NON_FINITE);
    }

    #[test]
    fn sensitivities_convert_to_nondimensional_units() {
        let u = Units::new(160.93, 7.7175);
        let s = Sensitivity {
            dt_nd: 0.04,
            rudder: [160.93, 0.0, 0.5, 7.7175, 0.0, 1.0],
            thrust: [0.0; 6],
        };
        let d = decomposition_from(&s, u);
        assert!((d.rudder[0] - 1.0).abs() < 1e-12 && (d.rudder[3] - 1.0).abs() < 1e-12);
        assert!((d.rudder[2] - 0.5).abs() < 1e-15);
        assert!((d.rudder[5] - u.time_scale_s()).abs() < 1e-9);
    }
}
