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

use crate::cost::{
    phi_moves, quadratic_model, AffinePrediction, CostWeights, Target, PSI, R, U, V, X, Y,
};
use crate::estimator::EstimatorConfig;
use crate::guidance::{Aim, Guidance, HeadingMode};
use crate::observer::ObserverConfig;
use crate::optimiser::{minimise, minimise_quadratic_l1_moves, ActuatorLimits, Search};
use crate::predictor::{LagState, Predictor, PredictorConfig, PredictorError, Rejection};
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
    /// correlated with the state, are never exploited by the optimiser. Over a horizon
    /// N > 1: free response rolled out with the command held, plus the forced response of
    /// the held change from the sensitivities, carried forward by rigid-body kinematics
    /// (see [`forced_kinematic`]).
    Decomposition,
    /// As `Decomposition`, but over a horizon the held change is carried forward by the
    /// network's own autoregressive weights (see [`forced_shadow`]). Kept for comparison:
    /// the network's propagation of the change varies from step to step and couples the
    /// rudder into the surge speed, and the rudder chatters (docs/tuning.md).
    Shadow,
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
    /// Steps each candidate is held for while the ship is more than `far_distance` from
    /// the station (0 = always `horizon`; a `horizon` above it wins). A one-step cost sees a sideways push (a
    /// current that turns) only one step ahead, after the ship has been carried off; a
    /// few steps see it while the turn into the new current is still cheap. At the
    /// station the one-step cost holds tighter with fewer rudder reversals. Off by
    /// default (measured trade-off in the default's comment).
    pub far_horizon: usize,
    /// Distance from the station (L) beyond which `far_horizon` applies.
    pub far_distance: f64,
    /// Use the output decomposition (eq. 20).
    pub decomposition: bool,
    /// Source of the candidate command's effect on the prediction.
    pub input_response: InputResponse,
    /// Control step (non-dimensional time), for the kinematics of the forced response
    /// over a horizon; must equal the sensitivities' `dt_nd`.
    pub dt: f64,
    /// The current estimator that sets the cost's u1 (and v1) each step.
    pub estimator: EstimatorConfig,
    /// The DP observer in front of the keeper (`[observer]`).
    pub observer: ObserverConfig,
}

impl Default for ArmaConfig {
    fn default() -> Self {
        Self {
            predictor: PredictorConfig::default(),
            weights: CostWeights::default(),
            limits: ActuatorLimits::default(),
            // The cost is a quadratic in the command (decomposition input response): its
            // box-constrained minimum in closed form, 2 cost evaluations
            // (docs/performance.md). Newton (4 iterations) where it is not.
            search: Search::Exact,
            horizon: 1,
            // Off: 5 beyond 0.2 L met the current-turn excursion goal (1.13 → 0.69 L)
            // but switching at the boundary cost current-change 0.042 → 0.149 L and
            // dp-calm 0.0055 → 0.0103 L (docs/observer.md).
            far_horizon: 0,
            far_distance: 0.2,
            decomposition: true,
            input_response: InputResponse::Decomposition,
            dt: shared::config::DEFAULT_DT_ND,
            estimator: EstimatorConfig::default(),
            observer: ObserverConfig::default(),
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
    guidance: Guidance,
    last_aim: Option<Aim>,
    /// The observation of the last step, if it optimised (`None` after any other step):
    /// what [`StationKeeper::rehearse`] runs the step on again, with `last_aim`.
    rehearsal: Option<Observation>,
    /// Rehearsals that ran the step again (see [`Arma::rehearsals`]).
    rehearsals: u64,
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
        let guidance = Guidance::new(target, HeadingMode::Fixed, cfg.estimator, cfg.dt);
        Ok(Self {
            cfg,
            predictor,
            guidance,
            last_aim: None,
            rehearsal: None,
            rehearsals: 0,
        })
    }

    /// The same controller with the target heading chosen by `mode`.
    pub fn with_heading_mode(mut self, mode: HeadingMode) -> Self {
        self.guidance = Guidance::new(
            *self.guidance.station(),
            mode,
            self.cfg.estimator,
            self.cfg.dt,
        );
        self
    }

    /// The guidance (target heading in use, current estimate).
    pub fn guidance(&self) -> &Guidance {
        &self.guidance
    }

    /// What the last optimising step aimed at (`None` before the first).
    pub fn last_aim(&self) -> Option<&Aim> {
        self.last_aim.as_ref()
    }

    /// Rehearsals ([`StationKeeper::rehearse`]) that ran the last step again: one per
    /// call after a step that optimised, none after any other step.
    pub fn rehearsals(&self) -> u64 {
        self.rehearsals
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

/// Ratio of the one-step response to an input held at a changed value for a whole step
/// to the measured response to a ramp to that value over the step (first order in dt: a
/// ramp delivers on average half the change).
pub const HELD_OVER_RAMP: f64 = 2.0;

/// The N-step prediction of eq. 20 generalised to a horizon, for a candidate change
/// `Δu = u − prev` held for `n` steps: `Y(k+n) ≈ free + forced[0]·Δδ + forced[1]·ΔX°`.
///
/// `free` is the network rolled out `n` steps with the previous command held, so the
/// network only ever sees the inputs it was trained around and its input weights are
/// never exploited. `forced` is the response to the change, from the known one-step
/// sensitivities ([`forced_kinematic`] or [`forced_shadow`]).
#[allow(clippy::too_many_arguments)]
fn free_and_forced(
    predictor: &Predictor,
    d: &Decomposition,
    limits: &ActuatorLimits,
    lag0: LagState,
    prev: [f64; 2],
    n: usize,
    how: InputResponse,
    dt: f64,
) -> ([f64; 6], [[f64; 6]; 2]) {
    let mut lag = lag0;
    let mut free = [lag0.latest_output(); MAX_HORIZON + 1];
    let n = n.min(MAX_HORIZON);
    for f in free.iter_mut().skip(1).take(n) {
        *f = predictor.rollout_step(&mut lag, prev);
    }
    let forced = match how {
        InputResponse::Shadow => forced_shadow(predictor, d, limits, lag0, prev, n, &free[n]),
        _ => forced_kinematic(d, &free[..=n], dt),
    };
    (free[n], forced)
}

/// Longest horizon the controller plans over (steps).
pub const MAX_HORIZON: usize = 200;

/// Forced response of a unit input change held for `free.len() − 1` steps, linearised
/// about the free trajectory `free[0..=n]`, from the one-step sensitivities and
/// rigid-body kinematics only (no hydrodynamics, nothing of the plant's equations):
///
/// * step 1: the measured one-step response to the ramp, `S` (ground frame at ψ0);
/// * each later step: the input is held `Δu` away from what the free response assumes,
///   so the speeds (u, v, r) grow by `HELD_OVER_RAMP·S` per step (undamped: a short
///   horizon is assumed);
/// * heading integrates the yaw-rate change, `δψ += dt·(δr_{k−1} + δr_k)/2`;
/// * position integrates the change of the ground velocity `R(ψ)·(u, v)`,
///   `δ(ẋ, ẏ) = R(ψ)·(δu, δv) + R'(ψ)·(u, v)·δψ`, trapezoidal over the step.
pub fn forced_kinematic(d: &Decomposition, free: &[[f64; 6]], dt: f64) -> [[f64; 6]; 2] {
    let mut out = [[0.0; 6]; 2];
    let Some(first) = free.first() else {
        return out;
    };
    let cols = [d.rudder, d.thrust];
    for (i, s) in cols.iter().enumerate() {
        let mut du = [0.0; 2];
        du[i] = 1.0;
        let mut p = d.linear_response(first[PSI], du);
        let ground_vel = |f: &[f64; 6], p: &[f64; 6]| {
            let (sn, cs) = f[PSI].sin_cos();
            let (u, v) = (f[U], f[V]);
            [
                cs * p[U] - sn * p[V] + (-u * sn - v * cs) * p[PSI],
                sn * p[U] + cs * p[V] + (u * cs - v * sn) * p[PSI],
            ]
        };
        for k in 2..free.len() {
            let before = p;
            for l in [U, V, R] {
                p[l] += HELD_OVER_RAMP * s[l];
            }
            p[PSI] += 0.5 * dt * (before[R] + p[R]);
            let (g0, g1) = (ground_vel(&free[k - 1], &before), ground_vel(&free[k], &p));
            p[X] += 0.5 * dt * (g0[0] + g1[0]);
            p[Y] += 0.5 * dt * (g0[1] + g1[1]);
        }
        out[i] = p;
    }
    out
}

/// Forced response by a "shadow" rollout: the change is injected every step into a
/// rollout whose network still sees the held command (first step `S·Δu`, later steps
/// `HELD_OVER_RAMP·S·Δu`) and the network's autoregressive weights carry it forward.
/// Each column is the shadow rollout minus the free one for a probe of one rate-limit
/// step, divided by the probe.
fn forced_shadow(
    predictor: &Predictor,
    d: &Decomposition,
    limits: &ActuatorLimits,
    lag0: LagState,
    prev: [f64; 2],
    n: usize,
    free: &[f64; 6],
) -> [[f64; 6]; 2] {
    let probes = [limits.max_rudder_step, limits.max_thrust_step];
    let mut forced = [[0.0; 6]; 2];
    for (i, &h) in probes.iter().enumerate() {
        let h = if h > 0.0 && h.is_finite() { h } else { 1e-3 };
        let mut du = [0.0; 2];
        du[i] = h;
        let mut lag = lag0;
        let mut y = lag0.latest_output();
        for k in 0..n {
            let psi_k = lag.latest_output()[PSI];
            y = predictor.rollout_step(&mut lag, prev);
            let gain = if k == 0 { 1.0 } else { HELD_OVER_RAMP };
            let lin = d.linear_response(psi_k, du);
            for (l, v) in lin.iter().enumerate() {
                y[l] += gain * v;
                lag.y[0][l] += gain * v;
            }
        }
        for l in 0..6 {
            forced[i][l] = (y[l] - free[l]) / h;
        }
    }
    forced
}

impl StationKeeper for Arma {
    fn name(&self) -> &'static str {
        "arma"
    }

    fn reset(&mut self) {
        self.predictor.reset();
        self.guidance.reset();
        self.last_aim = None;
        self.rehearsal = None;
    }

    fn rehearse(&mut self) {
        let (Some(obs), Some(aim)) = (self.rehearsal, self.last_aim) else {
            return;
        };
        // The window is the one the last step trained on, so this training computes the
        // same model bit for bit (and the same prediction cache); what follows writes
        // nothing.
        if self.predictor.train().is_ok() {
            std::hint::black_box(self.plan(&obs, obs.applied, &aim));
            self.rehearsals += 1;
        }
    }

    fn step(&mut self, obs: &Observation) -> Decision {
        let prev = obs.applied;
        self.rehearsal = None;
        if !is_finite(obs) {
            return Decision::hold(prev, Mode::Hold, rejection::NON_FINITE);
        }
        self.guidance.observe(&obs.y);
        // The prediction cache is refreshed once, by the training (or below where there
        // is none): after every step it describes the latest sample.
        if let Err(r) = self.predictor.push_deferred(prev, obs.y) {
            return Decision::hold(prev, Mode::Hold, rejection_code(&r));
        }
        if !self.predictor.is_ready() {
            self.predictor.refresh();
            return Decision::hold(prev, Mode::WarmingUp, rejection::NONE);
        }
        // Instrumentation at the stage boundaries only: four clock reads per step
        // (train | predict | optimise), none inside the optimiser's cost.
        let t0 = std::time::Instant::now();
        if self.predictor.train().is_err() {
            self.predictor.refresh();
            return Decision::hold(prev, Mode::Hold, rejection::TRAINING_FAILED);
        }
        let t1 = std::time::Instant::now();
        let aim = self.guidance.aim(&self.cfg.weights, &obs.y);
        self.last_aim = Some(aim);
        let (sol, t2) = self.plan(obs, prev, &aim);
        let t3 = std::time::Instant::now();
        self.rehearsal = Some(*obs);
        Decision {
            u: sol.u,
            mode: Mode::Auto,
            evaluations: sol.evaluations,
            rejection: rejection::NONE,
            train_ns: (t1 - t0).as_nanos() as u64,
            predict_ns: (t2 - t1).as_nanos() as u64,
            optimise_ns: (t3 - t2).as_nanos() as u64,
        }
    }
}

impl Arma {
    /// The predict and optimise stages of a step whose network is trained and whose aim
    /// is `aim`: the command from `prev` for observation `obs`, and the instant the
    /// prediction was ready (the stage boundary). Reads the keeper, writes nothing.
    fn plan(
        &self,
        obs: &Observation,
        prev: [f64; 2],
        aim: &Aim,
    ) -> (crate::optimiser::Solution, std::time::Instant) {
        let (w, target, psi_d) = (aim.weights, aim.target, aim.psi_d);
        // Predict stage: with the decomposition the prediction is affine in the candidate's
        // change, `free + forced·Δu`, and everything the predictor contributes is computed
        // here, once per step.
        let horizon = self.horizon_at(&obs.y);
        let affine = self.affine_prediction(obs, prev, horizon);
        let t2 = std::time::Instant::now();
        let predictor = &self.predictor;
        // The lag state only for the one case that rolls the network out.
        let lag0 = if affine.is_none() {
            self.rollout_lag(horizon)
        } else {
            None
        };
        let cost = |u: [f64; 2]| {
            let du = [u[0] - prev[0], u[1] - prev[1]];
            let pred = match (affine, lag0) {
                (Some(a), _) => a.at(du),
                (None, Some(mut lag)) if horizon > 1 => {
                    let mut y = predictor.rollout_step(&mut lag, u);
                    for _ in 1..horizon {
                        y = predictor.rollout_step(&mut lag, u);
                    }
                    y
                }
                (None, _) => predictor.predict(u),
            };
            phi_moves(&w, &target, psi_d, &pred, du)
        };
        let sol = match (self.cfg.search, affine) {
            (Search::Exact, Some(a)) => {
                let q = quadratic_model(&w, &target, psi_d, &a);
                minimise_quadratic_l1_moves(&self.cfg.limits, prev, &q, [w.c4, w.c5], cost)
            }
            (search, _) => minimise(&self.cfg.limits, search, prev, cost),
        };
        (sol, t2)
    }

    /// The prediction as an affine function of the candidate's change `Δu = u − prev`,
    /// when the input response makes it one (`Decomposition`, `Shadow`): at horizon 1
    /// the network's free response `predict(prev)` plus the ground-frame sensitivities
    /// (eq. 20); over a horizon the rolled-out free response plus the forced response.
    /// `None` for `InputResponse::Network`, whose prediction depends on the candidate
    /// through the network.
    /// The horizon for a step at outputs `y`: [`ArmaConfig::far_horizon`] beyond
    /// [`ArmaConfig::far_distance`] of the station, else [`ArmaConfig::horizon`].
    pub fn horizon_at(&self, y: &[f64; 6]) -> usize {
        let st = self.guidance.station();
        if self.cfg.far_horizon > 0 && (y[0] - st.x).hypot(y[1] - st.y) > self.cfg.far_distance {
            self.cfg.far_horizon.max(self.cfg.horizon).min(MAX_HORIZON)
        } else {
            self.cfg.horizon.max(1)
        }
    }

    /// The network's lag state where a horizon of `horizon` steps rolls it out; `None`
    /// for one step, which needs none (and is not worth reading).
    fn rollout_lag(&self, horizon: usize) -> Option<LagState> {
        if horizon > 1 {
            self.predictor.lag_state()
        } else {
            None
        }
    }

    fn affine_prediction(
        &self,
        obs: &Observation,
        prev: [f64; 2],
        horizon: usize,
    ) -> Option<AffinePrediction> {
        if self.cfg.input_response == InputResponse::Network {
            return None;
        }
        let predictor = &self.predictor;
        match (
            horizon,
            self.rollout_lag(horizon),
            predictor.decomposition(),
        ) {
            (n, Some(lag), Some(d)) if n > 1 => {
                let (free, forced) = free_and_forced(
                    predictor,
                    d,
                    &self.cfg.limits,
                    lag,
                    prev,
                    n,
                    self.cfg.input_response,
                    self.cfg.dt,
                );
                Some(AffinePrediction { free, forced })
            }
            (1, _, _) | (_, None, _) => {
                let free = predictor.predict(prev);
                let forced = match predictor.decomposition() {
                    Some(d) => {
                        let (r, t) = d.ground_frame(obs.y[2]);
                        [r, t]
                    }
                    None => [[0.0; 6]; 2],
                };
                Some(AffinePrediction { free, forced })
            }
            // Over a horizon without the decomposition the forced response is unknown:
            // roll the network out for each candidate.
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::intermediate_heading;
    use crate::guidance::look_ahead;
    use crate::optimiser::minimise_quadratic;

    fn obs(k: usize, applied: [f64; 2]) -> Observation {
        let t = k as f64 * 0.04;
        Observation {
            t,
            y: [t * 0.01, 0.5, 0.0, 1.0, 0.0, 0.0],
            applied,
            ..Default::default()
        }
    }

    fn arma() -> Arma {
        arma_with(ArmaConfig::default())
    }

    fn arma_with(cfg: ArmaConfig) -> Arma {
        let d = Decomposition {
            rudder: [0.0, -4e-5, 4e-4, 1e-4, -3e-3, 1e-2],
            thrust: [2.7e-4, 0.0, 0.0, 2e-2, 0.0, 0.0],
        };
        Arma::new(
            cfg,
            Some(d),
            Target {
                x: 1.0,
                y: 0.0,
                psi: 0.0,
            },
        )
        .unwrap()
    }

    /// Catches the far horizon applying at the station, not applying away from it, or
    /// shrinking a longer configured horizon.
    #[test]
    fn the_far_horizon_applies_only_away_from_the_station() {
        let mut a = arma();
        a.cfg.far_horizon = 5;
        a.cfg.far_distance = 0.2;
        // The station is (1, 0).
        assert_eq!(a.horizon_at(&[1.1, 0.0, 0.0, 0.0, 0.0, 0.0]), 1);
        assert_eq!(a.horizon_at(&[1.0, 0.3, 0.0, 0.0, 0.0, 0.0]), 5);
        a.cfg.horizon = 8;
        assert_eq!(a.horizon_at(&[1.0, 0.3, 0.0, 0.0, 0.0, 0.0]), 8);
        a.cfg.horizon = 1;
        a.cfg.far_horizon = 0;
        assert_eq!(a.horizon_at(&[1.0, 3.0, 0.0, 0.0, 0.0, 0.0]), 1);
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

    /// Catches a rehearsal that never runs the step again (nothing kept for it), one
    /// that runs after a step that did not optimise (warming up, a rejected sample, a
    /// reset), or one that changes what the next step sees: none before the first
    /// optimising step, one per call after it, none after a rejected sample or a reset;
    /// and the steps after two rehearsals command bit for bit what an unrehearsed twin
    /// commands, with every training method (Gauss–Newton refines from a start the
    /// training must set afresh, not from the weights a swap left behind).
    #[test]
    fn a_rehearsal_runs_only_after_an_optimising_step_and_changes_nothing() {
        for method in [
            crate::TrainingMethod::DualRidge,
            crate::TrainingMethod::PrimalRidge,
            crate::TrainingMethod::GaussNewton,
        ] {
            rehearsals_change_nothing(method);
        }
    }

    fn rehearsals_change_nothing(method: crate::TrainingMethod) {
        let mut cfg = ArmaConfig::default();
        cfg.predictor.method = method;
        let (mut a, mut twin) = (arma_with(cfg.clone()), arma_with(cfg));
        let window = a.predictor().config().window_len();
        let mut u = [0.0, 0.0];
        for k in 0..window + 20 {
            a.rehearse();
            a.rehearse();
            let (d, e) = (a.step(&obs(k, u)), twin.step(&obs(k, u)));
            assert_eq!(
                d.u.map(f64::to_bits),
                e.u.map(f64::to_bits),
                "{method:?} step {k}"
            );
            assert_eq!(d.mode, e.mode, "{method:?} step {k}");
            u = d.u;
        }
        // Rehearsed before steps window-1 … window+19 that followed an optimising step.
        let optimised_before = 20;
        assert_eq!(a.rehearsals(), 2 * optimised_before);
        let mut bad = obs(window + 20, u);
        bad.y[0] = f64::NAN;
        a.step(&bad);
        a.rehearse();
        assert_eq!(a.rehearsals(), 2 * optimised_before);
        a.step(&obs(window + 21, u));
        a.reset();
        a.rehearse();
        assert_eq!(a.rehearsals(), 2 * optimised_before);
    }

    /// Catches a reset that leaves the old source's window, network or current estimate
    /// in place: after a reset the keeper warms up again from an empty window and its
    /// estimator has seen no fix.
    #[test]
    fn reset_forgets_the_window_and_the_estimate() {
        let mut a = arma();
        let window = a.predictor().config().window_len();
        let mut u = [0.0, 0.0];
        for k in 0..window + 5 {
            u = a.step(&obs(k, u)).u;
        }
        assert!(a.predictor().is_ready() && a.guidance().estimator().fixes() > 0);
        a.reset();
        assert!(!a.predictor().is_ready() && !a.predictor().is_trained());
        assert_eq!(a.guidance().estimator().fixes(), 0);
        assert_eq!(a.step(&obs(0, u)).mode, Mode::WarmingUp);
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
    fn forced_response_of_a_held_change_grows_and_integrates() {
        let d = Decomposition {
            rudder: [0.0, -4e-5, 4e-4, 1e-4, -3e-3, 3e-2],
            thrust: [2.7e-4, 0.0, 0.0, 2e-2, 0.0, 0.0],
        };
        let dt = 0.04;
        // One step: exactly the measured sensitivities.
        let at = [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]];
        let f1 = forced_kinematic(&d, &at, dt);
        assert_eq!(f1[0], d.linear_response(0.0, [1.0, 0.0]));
        assert_eq!(f1[1], d.linear_response(0.0, [0.0, 1.0]));
        // N steps along a straight free trajectory: speeds grow by 2·S per held step,
        // heading integrates the yaw rate, the cross-track position the heading.
        let n = 10;
        let free = vec![[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]; n + 1];
        let f = forced_kinematic(&d, &free, dt);
        let r_n = (2 * n - 1) as f64 * d.rudder[5];
        assert!((f[0][5] - r_n).abs() < 1e-15, "{:?}", f[0]);
        assert!((f[1][3] - (2 * n - 1) as f64 * d.thrust[3]).abs() < 1e-15);
        // r_k = (2k − 1)·S_r, so ψ = S_ψ + dt·Σ_{k=2..n} (r_{k−1} + r_k)/2 = S_ψ + dt·S_r·n(n − 1).
        let psi = d.rudder[2] + dt * d.rudder[5] * (n * (n - 1)) as f64;
        assert!((f[0][2] - psi).abs() < 1e-12, "{} vs {psi}", f[0][2]);
        assert!(
            f[0][1] > 0.0,
            "starboard rudder moves the ship to starboard (+y)"
        );
        assert!(f[1][0] > f1[1][0] * n as f64, "thrust moves the ship ahead");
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

    /// A toy ship (first-order yaw and sway, explicit Euler) driven by `u`, one step.
    fn toy_ship(s: &mut [f64; 6], u: [f64; 2], dt: f64, k: usize) {
        let [_, _, psi, uu, v, r] = *s;
        let gust = 0.002 * (0.013 * k as f64).sin();
        let ds = [
            uu * psi.cos() - v * psi.sin(),
            uu * psi.sin() + v * psi.cos(),
            r,
            4.0 * u[1] + 0.1 * (1.0 - uu) - 0.3 * r * r,
            (-v - 0.3 * r + 0.05 * u[0]) / 0.5 + gust,
            (uu * uu * u[0] - uu * r - 2.0 * r * r * r) / 1.5,
        ];
        for i in 0..6 {
            s[i] += dt * ds[i];
        }
    }

    /// On real predictor states (the on-line trained network of a closed loop on a toy
    /// ship, away from the target so that the rate limits bind at times and not at
    /// others), the exact search's command is the controller's command, and neither
    /// Newton (12 iterations) nor a dense 61×61 grid + 2 refinements finds a lower cost
    /// of eq. 21 than it. Catches a quadratic model that is not the cost (a wrong weight,
    /// sign or sensitivity column in `quadratic_model`) and a controller that does not
    /// use the exact answer.
    #[test]
    fn exact_search_is_optimal_on_real_predictor_states() {
        let mut a = arma();
        let station = Target {
            x: 3.0,
            y: 0.8,
            psi: 0.3,
        };
        a.guidance = Guidance::new(station, HeadingMode::Fixed, a.cfg.estimator, a.cfg.dt);
        assert_eq!(a.cfg.search, Search::Exact);
        let dt = a.cfg.dt;
        let mut ship = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        let mut u = [0.0, 0.0];
        let (mut checked, mut interior, mut on_edge) = (0, 0, 0);
        for k in 0..600 {
            let o = Observation {
                t: k as f64 * dt,
                y: ship,
                applied: u,
                ..Default::default()
            };
            let d = a.step(&o);
            if d.mode == Mode::Auto {
                let aim = *a.last_aim().expect("aim");
                let (w, target, psi_d) = (aim.weights, aim.target, aim.psi_d);
                assert_eq!(
                    psi_d,
                    intermediate_heading(
                        &station,
                        ship[0],
                        ship[1],
                        look_ahead(&w, &station, &ship)
                    )
                );
                let aff = a
                    .affine_prediction(&o, u, a.horizon_at(&o.y))
                    .expect("affine");
                let cost = |c: [f64; 2]| {
                    let du = [c[0] - u[0], c[1] - u[1]];
                    phi_moves(&w, &target, psi_d, &aff.at(du), du)
                };
                let q = quadratic_model(&w, &target, psi_d, &aff);
                let e = minimise_quadratic(&a.cfg.limits, u, &q, cost);
                assert_eq!(e.u, d.u, "step {k}: the controller uses the exact answer");
                let n = minimise(&a.cfg.limits, Search::Newton { iterations: 12 }, u, cost);
                let g = minimise(
                    &a.cfg.limits,
                    Search::Grid {
                        n: 61,
                        refinements: 2,
                    },
                    u,
                    cost,
                );
                let tol = 1e-12 * (1.0 + e.cost.abs());
                assert!(e.cost <= n.cost + tol, "step {k}: exact {e:?} newton {n:?}");
                assert!(e.cost <= g.cost + tol, "step {k}: exact {e:?} grid {g:?}");
                // And they find (nearly) the same command.
                let b = a.cfg.limits.feasible_box(u);
                for (i, bi) in b.iter().enumerate() {
                    let span = bi.1 - bi.0;
                    assert!(
                        (e.u[i] - g.u[i]).abs() <= 0.02 * span + 1e-15,
                        "step {k}: {e:?} {g:?}"
                    );
                }
                let at_bound = |i: usize| e.u[i] == b[i].0 || e.u[i] == b[i].1;
                if at_bound(0) || at_bound(1) {
                    on_edge += 1;
                }
                if !at_bound(0) || !at_bound(1) {
                    interior += 1;
                }
                checked += 1;
            }
            u = d.u;
            toy_ship(&mut ship, u, dt, k);
        }
        assert!(checked > 500, "{checked}");
        // Both kinds of optimum occur: a coordinate strictly inside its range, one at a bound.
        assert!(
            interior > 20 && on_edge > 20,
            "interior {interior}, edge {on_edge}"
        );
    }
}
