//! The DP observer: an extended Kalman filter on the ship's kinematics between the
//! instruments and the control law. It turns what was measured — any subset of GNSS
//! position, gyro heading, rate of turn and speed log, each at its own rate, noisy,
//! held or dropped — into the full state the keepers need, and dead-reckons through a
//! reference dropout for a bounded time.
//!
//! Why: a real ship measures position and heading, often nothing else; the velocities
//! are estimated, never assumed measured (Fossen, *Handbook of Marine Craft
//! Hydrodynamics and Motion Control*, ch. 13: DP observers). This one uses the
//! kinematics and the vessel's known one-step input response (the sensitivities of the
//! vessel file, eq. 20) only, so it needs nothing of the plant's equations of motion:
//!
//! ```text
//! state s = (x, y, ψ, u, v, r, c_x, c_y, b_r)      non-dimensional, per control step dt
//! x' = x + dt·(u·cosψ − v·sinψ + c_x)               c = ground drift (the current),
//! y' = y + dt·(u·sinψ + v·cosψ + c_y)               a slow random walk
//! ψ' = ψ + dt·r,   u' = u,  v' = v,  r' = r           random walks (process noise)
//! r' = r + 2·S_r·δ + b_r                             instead, while no rate-of-turn
//!                                                    sensor measures r (yaw model)
//! ```
//!
//! plus, on every line, the one-step response to the step's input change (S·Δu). The
//! yaw model: a held rudder δ accelerates the yaw by [`crate::arma::HELD_OVER_RAMP`] ×
//! the one-step ramp response S_r per step, against the yaw-acceleration bias b_r (a
//! slow random walk: the neutral rudder and any steady yaw moment). With a rate-of-turn
//! sensor b_r is never coupled and the filter is the eight-state one bit for bit.
//!
//! The state says per quantity what was measured this step
//! ([`Observation::measured`]); each measured quantity updates its own state (scalar
//! sequential updates, no matrix inverse) with the noise the scenario's instrument
//! table states (exact instruments: a perfect measurement). A quantity that is missing
//! (no instrument) or held (no new reading) is never used as a measurement: it comes
//! from the prediction. Without a speed log, the speed through the water and the drift
//! are separable only as far as the ship turns (the drift is fixed over ground, the
//! speed turns with the ship); at a steady heading the drift's prior and slow random walk
//! keep it near zero, so `u, v` are then the ship's velocity over ground in its own
//! frame and the keepers' holding speed (minus the estimated current) is zero over
//! ground: consistent, and the keepers act on ground speed.
//!
//! [`Observed`] wraps any [`StationKeeper`] so `arma`, `exact` and `pid` all see the same
//! estimate. In [`ObserverMode::Fill`] (the default) a quantity measured this step reaches
//! the keeper as measured, and only missing and held ones come from the estimate; in
//! [`ObserverMode::Filter`] every noisy quantity comes from the estimate
//! (docs/observer.md has the measurements behind the default). When the position or
//! heading reading is older than [`ObserverConfig::dead_reckoning_limit`] the wrapper
//! stops dead-reckoning: it commands the safe orders with
//! [`rejection::REFERENCE_LOST`] until a reference returns.
//!
//! Everything is statically sized: one step costs a few hundred flops and allocates
//! nothing.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};
use shared::sample::{rejection, Mode};
use shared::scenario::Sensors;
use shared::Units;

use crate::decomposition::Decomposition;
use crate::optimiser::ActuatorLimits;
use crate::station::{is_finite, Decision, Observation, StationKeeper};

const N: usize = 9;
type Vec8 = SVector<f64, N>;
type Mat8 = SMatrix<f64, N, N>;

/// Measurement standard deviations (non-dimensional) of the six measured outputs
/// `(x, y, ψ, u, v, r)`; `None` for an exact (unfiltered) one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasurementNoise {
    /// Per output, as in [`Observation::y`].
    pub sigma: [Option<f64>; 6],
}

impl MeasurementNoise {
    /// Every output exact: what a state source without a stated noise gets.
    pub const EXACT: Self = Self { sigma: [None; 6] };

    /// The noise of a scenario's instrument table, in the controller's units (`EXACT`
    /// without a table). An absent instrument has no noise: it is never read.
    pub fn of_scenario(s: Option<&Sensors>, units: Units) -> Self {
        s.and_then(|s| Self::from_sensors(s, units))
            .unwrap_or(Self::EXACT)
    }

    /// The noise of a scenario's instrument table, in the controller's units; `None` when
    /// every instrument is exact (nothing to filter).
    pub fn from_sensors(s: &Sensors, units: Units) -> Option<Self> {
        if s.is_exact() {
            return None;
        }
        let pos = s.gnss.map(|g| units.length_to_nd(g.sigma_m));
        let log = s.log.map(|l| units.speed_to_nd(l.sigma_mps));
        Some(Self {
            sigma: [
                pos,
                pos,
                s.heading.map(|h| h.sigma_deg.to_radians()),
                log,
                log,
                s.rot
                    .map(|r| units.yaw_rate_to_nd(r.sigma_deg_s.to_radians())),
            ],
        })
    }
}

/// Process noise (standard deviation per step, non-dimensional) of the filter's model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessNoise {
    /// Position and heading (model error of the kinematics).
    pub pose: f64,
    /// Speeds u, v (the ship's accelerations).
    pub speed: f64,
    /// Yaw rate.
    pub yaw_rate: f64,
    /// Yaw rate while no rate-of-turn sensor measures it: the rate then comes from the
    /// heading and the yaw model, and the random walk must follow what the model misses
    /// quickly or its lag destabilises the heading loop (2e-3 without the yaw model made
    /// the ship yaw ±8° and end 2.5 L off). 2e-2 was picked without the yaw model on
    /// held-out GNSS + gyro cases as the smallest value within 30 % of the best hold;
    /// with the yaw model 1e-2 (with `yaw_bias` 1e-3) kept the hold and cut the rudder
    /// reversals by a third (docs/observer.md, "GNSS + gyro").
    pub yaw_rate_unmeasured: f64,
    /// Ground drift (how fast the current may change).
    pub drift: f64,
    /// Yaw-acceleration bias (per step, per step) of the yaw model used while no
    /// rate-of-turn sensor measures the yaw rate: how fast the neutral rudder and the
    /// steady yaw moment may change.
    pub yaw_bias: f64,
}

impl Default for ProcessNoise {
    fn default() -> Self {
        Self {
            pose: 1e-5,
            speed: 2e-3,
            yaw_rate: 2e-3,
            yaw_rate_unmeasured: 1e-2,
            drift: 1e-4,
            yaw_bias: 1e-3,
        }
    }
}

/// The extended Kalman filter of the module docs.
#[derive(Debug, Clone)]
pub struct Observer {
    noise: MeasurementNoise,
    q: Vec8,
    dt: f64,
    s: Vec8,
    p: Mat8,
    started: bool,
    inputs: Option<Decomposition>,
    last_applied: [f64; 2],
    /// Yaw-rate process variance per step without a rate-of-turn reading.
    q_r_unmeasured: f64,
    /// The CPU has AVX2 and FMA: [`Observer::step`] runs its AVX2 build.
    wide: bool,
}

/// Initial variance (non-dimensional²) of a quantity with no reading at the start.
const UNKNOWN_VARIANCE: f64 = 1.0;

/// Initial variance of the yaw-acceleration bias (per step)²: a neutral rudder of up to
/// ~10° times the held rudder's yaw acceleration (~0.06 per rad per step).
const YAW_BIAS_INITIAL_VARIANCE: f64 = 1e-4;

impl Observer {
    /// A filter for control step `dt` (non-dimensional), not yet initialised.
    pub fn new(noise: MeasurementNoise, process: ProcessNoise, dt: f64) -> Self {
        let q = Vec8::from_column_slice(&[
            process.pose,
            process.pose,
            process.pose,
            process.speed,
            process.speed,
            process.yaw_rate,
            process.drift,
            process.drift,
            process.yaw_bias,
        ]);
        Self {
            noise,
            q: q.component_mul(&q),
            dt,
            s: Vec8::zeros(),
            p: Mat8::zeros(),
            started: false,
            inputs: None,
            last_applied: [0.0; 2],
            q_r_unmeasured: process.yaw_rate_unmeasured * process.yaw_rate_unmeasured,
            wide: crate::predictor::Path::detect() != crate::predictor::Path::Scalar,
        }
    }

    /// Uses the vessel's known one-step input response in the prediction, so a rudder or
    /// thrust change moves the estimate at once instead of after the readings catch up.
    pub fn with_inputs(mut self, d: Decomposition) -> Self {
        self.inputs = Some(d);
        self
    }

    /// The current estimate of `(x, y, ψ, u, v, r)`.
    pub fn estimate(&self) -> [f64; 6] {
        [
            self.s[0], self.s[1], self.s[2], self.s[3], self.s[4], self.s[5],
        ]
    }

    /// The estimated ground drift `(c_x, c_y)` (the current's velocity over ground).
    pub fn drift(&self) -> [f64; 2] {
        [self.s[6], self.s[7]]
    }

    /// Forgets everything (a new state source).
    pub fn reset(&mut self) {
        self.s = Vec8::zeros();
        self.p = Mat8::zeros();
        self.started = false;
        self.last_applied = [0.0; 2];
    }

    /// One step: predict over `dt`, then update with what `obs` measured this step.
    /// Returns the estimate of `(x, y, ψ, u, v, r)`.
    pub fn step(&mut self, obs: &Observation) -> [f64; 6] {
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            // SAFETY: `wide` is set only after AVX2 and FMA were detected.
            return unsafe { self.step_avx2(obs) };
        }
        self.step_body(obs)
    }

    /// [`Observer::step`] compiled for AVX2 + FMA: the matrix arithmetic may widen to
    /// 256-bit vectors; Rust fuses and reorders nothing by itself, so every value is bit
    /// for bit the baseline build's (`the_avx2_build_of_the_observer_is_bit_identical`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn step_avx2(&mut self, obs: &Observation) -> [f64; 6] {
        self.step_body(obs)
    }

    #[inline(always)]
    fn step_body(&mut self, obs: &Observation) -> [f64; 6] {
        let applied = obs.applied;
        let before = self.last_applied;
        let du = [applied[0] - before[0], applied[1] - before[1]];
        self.last_applied = applied;
        if !self.started {
            // First observation: start at what it has, with the instruments'
            // uncertainty; what it lacks starts at 0, unknown.
            for i in 0..6 {
                let (v, var) = if obs.has(i) {
                    let sd = self.noise.sigma[i].unwrap_or(0.0);
                    (obs.y[i], sd * sd)
                } else {
                    (0.0, UNKNOWN_VARIANCE)
                };
                self.s[i] = v;
                self.p[(i, i)] = var;
            }
            self.p[(6, 6)] = 0.01;
            self.p[(7, 7)] = 0.01;
            self.p[(8, 8)] = YAW_BIAS_INITIAL_VARIANCE;
            self.started = true;
            return self.estimate();
        }
        self.predict(du, before[0], obs.has(5));
        let mut updated = false;
        for i in 0..6 {
            if !obs.measured(i) {
                continue; // missing or held: not a measurement
            }
            let var = self.noise.sigma[i].map_or(0.0, |sd| sd * sd);
            updated |= self.update(i, obs.y[i], var);
        }
        if updated {
            // Keep P symmetric against round-off (once per step, after the updates).
            self.p = (self.p + self.p.transpose()) * 0.5;
        }
        for i in 0..6 {
            if obs.measured(i) && self.noise.sigma[i].is_none() {
                self.s[i] = obs.y[i]; // exact: bit for bit, not within round-off
            }
        }
        self.estimate()
    }

    #[inline(always)]
    fn predict(&mut self, du: [f64; 2], rudder_before: f64, rate_measured: bool) {
        let dt = self.dt;
        // Without a rate-of-turn sensor the yaw rate follows the yaw model: the held
        // rudder accelerates the yaw (HELD_OVER_RAMP × the one-step ramp response per
        // step) against a slowly varying bias (the neutral rudder, a steady moment).
        let yaw_model = match (&self.inputs, rate_measured) {
            (Some(d), false) => {
                self.s[5] += crate::arma::HELD_OVER_RAMP * d.rudder[5] * rudder_before + self.s[8];
                true
            }
            _ => false,
        };
        if let Some(d) = &self.inputs {
            let (sn, cs) = self.s[2].sin_cos();
            let e = |i: usize| d.rudder[i] * du[0] + d.thrust[i] * du[1];
            self.s[0] += e(0) * cs - e(1) * sn;
            self.s[1] += e(0) * sn + e(1) * cs;
            for i in 2..6 {
                self.s[i] += e(i);
            }
        }
        let (psi, u, v) = (self.s[2], self.s[3], self.s[4]);
        let (sn, cs) = psi.sin_cos();
        let f = Jacobian {
            x: [dt * (-u * sn - v * cs), dt * cs, -dt * sn],
            y: [dt * (u * cs - v * sn), dt * sn, dt * cs],
            dt,
            yaw_bias: yaw_model,
        };
        self.s[0] += dt * (u * cs - v * sn + self.s[6]);
        self.s[1] += dt * (u * sn + v * cs + self.s[7]);
        self.s[2] += dt * self.s[5];
        let mut q = self.q;
        if !rate_measured {
            q[5] = self.q_r_unmeasured;
        }
        if !yaw_model {
            q[8] = 0.0;
        }

        f.propagate(&mut self.p, &q);
    }

    /// Scalar update of state `i` with measurement `z` of variance `r`; true if `P`
    /// changed (the caller symmetrises it once after the step's updates).
    #[inline(always)]
    fn update(&mut self, i: usize, z: f64, r: f64) -> bool {
        let innov_var = self.p[(i, i)] + r;
        if innov_var.is_nan() || innov_var <= 0.0 || !z.is_finite() {
            if r == 0.0 && z.is_finite() {
                self.s[i] = z;
            }
            return false;
        }
        let k: Vec8 = self.p.column(i) / innov_var;
        self.s += k * (z - self.s[i]);
        let row = self.p.row(i).into_owned();
        self.p -= k * row;
        true
    }
}

/// The prediction's Jacobian `F = I + E`: the identity plus the nine entries the
/// kinematics couple — rows x and y on ψ, u, v (and the drift: `dt` at columns 6 and
/// 7), row ψ on r (`dt`). Kept as its entries so that `P ← F P Fᵀ + Q` touches only the
/// three rows and columns that change (≈ 150 flops instead of the dense 2 × 512).
struct Jacobian {
    /// Row x at columns ψ, u, v.
    x: [f64; 3],
    /// Row y at columns ψ, u, v.
    y: [f64; 3],
    /// Row x at column 6, row y at column 7, row ψ at column 5.
    dt: f64,
    /// Row r at column 8 (1): the yaw model's bias.
    yaw_bias: bool,
}

impl Jacobian {
    /// `P ← F P Fᵀ + diag(q)`, in place: first the rows (`A = F P`), then the columns
    /// (`A Fᵀ`), each from the values before it.
    #[inline(always)]
    fn propagate(&self, p: &mut Mat8, q: &Vec8) {
        let ([x2, x3, x4], [y2, y3, y4], dt) = (self.x, self.y, self.dt);
        for c in 0..N {
            let (p2, p3, p4) = (p[(2, c)], p[(3, c)], p[(4, c)]);
            p[(0, c)] += x2 * p2 + x3 * p3 + x4 * p4 + dt * p[(6, c)];
            p[(1, c)] += y2 * p2 + y3 * p3 + y4 * p4 + dt * p[(7, c)];
            p[(2, c)] += dt * p[(5, c)];
            if self.yaw_bias {
                p[(5, c)] += p[(8, c)];
            }
        }
        for r in 0..N {
            let (a2, a3, a4) = (p[(r, 2)], p[(r, 3)], p[(r, 4)]);
            p[(r, 0)] += x2 * a2 + x3 * a3 + x4 * a4 + dt * p[(r, 6)];
            p[(r, 1)] += y2 * a2 + y3 * a3 + y4 * a4 + dt * p[(r, 7)];
            p[(r, 2)] += dt * p[(r, 5)];
            if self.yaw_bias {
                p[(r, 5)] += p[(r, 8)];
            }
        }
        for i in 0..N {
            p[(i, i)] += q[i];
        }
    }

    /// The dense `F` (tests compare the propagation with `F P Fᵀ + Q`).
    #[cfg(test)]
    fn dense(&self) -> Mat8 {
        let mut f = Mat8::identity();
        (f[(0, 2)], f[(0, 3)], f[(0, 4)], f[(0, 6)]) = (self.x[0], self.x[1], self.x[2], self.dt);
        (f[(1, 2)], f[(1, 3)], f[(1, 4)], f[(1, 7)]) = (self.y[0], self.y[1], self.y[2], self.dt);
        f[(2, 5)] = self.dt;
        if self.yaw_bias {
            f[(5, 8)] = 1.0;
        }
        f
    }
}

/// Which quantities the keeper receives from the estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ObserverMode {
    /// Measured quantities reach the keeper as measured; missing and held ones come
    /// from the estimate (dead reckoning through dropouts).
    #[default]
    Fill,
    /// Every noisy quantity comes from the estimate (exact ones as measured).
    Filter,
}

/// The observer's settings (`[observer]` of a controller file).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObserverConfig {
    /// Which quantities come from the estimate.
    pub mode: ObserverMode,
    /// Process noise of the filter's model.
    pub process: ProcessNoise,
    /// How long (s, in the source's time) the observer may dead-reckon without a
    /// position or heading reading before the reference counts as lost.
    pub dead_reckoning_limit_s: f64,
}

/// Default [`ObserverConfig::dead_reckoning_limit_s`]: 60 s. A kinematic dead
/// reckoning at station (speeds of a few cm/s, estimated from the last minutes) drifts
/// by metres, not ship lengths, in that time; beyond it the estimate is a guess.
pub const DEFAULT_DEAD_RECKONING_LIMIT_S: f64 = 60.0;

impl Default for ObserverConfig {
    fn default() -> Self {
        Self {
            mode: ObserverMode::Fill,
            process: ProcessNoise::default(),
            dead_reckoning_limit_s: DEFAULT_DEAD_RECKONING_LIMIT_S,
        }
    }
}

/// A station keeper that acts on the observer's estimate instead of the raw readings.
pub struct Observed<K> {
    inner: K,
    observer: Observer,
    noise: MeasurementNoise,
    mode: ObserverMode,
    /// Dead-reckoning limit (L/U0).
    limit: f64,
    limits: ActuatorLimits,
    lost_steps: u64,
    /// The estimate of `(x, y, ψ)` when each was last measured.
    at_fix: [Option<f64>; 3],
    /// The last finite observation the filter stepped on (for [`StationKeeper::rehearse`]).
    last: Option<Observation>,
}

impl<K: StationKeeper> Observed<K> {
    /// Wraps `inner` behind `observer`, in `mode`, dead-reckoning for at most `limit`
    /// (L/U0); the safe orders move within `limits`.
    pub fn new(
        inner: K,
        observer: Observer,
        mode: ObserverMode,
        limit: f64,
        limits: ActuatorLimits,
    ) -> Self {
        Self {
            inner,
            noise: observer.noise,
            observer,
            mode,
            limit,
            limits,
            lost_steps: 0,
            at_fix: [None; 3],
            last: None,
        }
    }

    /// The filter.
    pub fn observer(&self) -> &Observer {
        &self.observer
    }

    /// The wrapped keeper.
    pub fn inner(&self) -> &K {
        &self.inner
    }

    /// Steps on which the reference was lost (the safe orders were commanded).
    pub fn lost_steps(&self) -> u64 {
        self.lost_steps
    }

    /// The observation the keeper sees: what `obs` measured, the rest from `est`.
    ///
    /// In `Fill` mode a held position or heading is dead-reckoned from the reading it
    /// holds: the held reading plus the estimate's motion since that reading
    /// (`z + x̂ − x̂_fix`), so the keeper's position stays continuous with the raw fixes
    /// around it. (Swapping the raw fix for the filter's estimate during a dropout made
    /// the noisy hold worse: `dp-disturbed-noisy` worst seed 0.037 → 0.046 L.)
    fn merged(&mut self, obs: &Observation, est: &[f64; 6]) -> Observation {
        let mut y = obs.y;
        for (i, yi) in y.iter_mut().enumerate() {
            let pose = i < 3;
            if pose && obs.measured(i) {
                self.at_fix[i] = Some(est[i]);
            }
            match self.mode {
                ObserverMode::Fill if obs.measured(i) => {}
                ObserverMode::Fill => {
                    match (pose, obs.has(i), self.at_fix.get(i).copied().flatten()) {
                        (true, true, Some(fix)) => *yi += est[i] - fix,
                        _ => *yi = est[i],
                    }
                }
                ObserverMode::Filter => {
                    if !obs.measured(i) || self.noise.sigma[i].is_some() {
                        *yi = est[i];
                    }
                }
            }
        }
        Observation {
            y,
            // The keeper sees a complete state.
            missing: 0,
            held: 0,
            ..*obs
        }
    }

    /// The safe orders: rudder amidships and no thrust increase, approached within the
    /// rate limits from the command in force.
    fn safe(&self, applied: [f64; 2]) -> [f64; 2] {
        let l = &self.limits;
        let toward = |from: f64, rate: f64| from - from.clamp(-rate, rate);
        [
            toward(applied[0], l.max_rudder_step),
            toward(applied[1], l.max_thrust_step),
        ]
    }
}

impl<K: StationKeeper> StationKeeper for Observed<K> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn reset(&mut self) {
        self.observer.reset();
        self.inner.reset();
        self.at_fix = [None; 3];
        self.last = None;
    }

    fn rehearse(&mut self) {
        // The filter's step on a copy (a plain value, no heap): the live estimate stays.
        if let Some(obs) = self.last {
            let mut o = self.observer.clone();
            std::hint::black_box(o.step(&obs));
        }
        self.inner.rehearse()
    }

    fn step(&mut self, obs: &Observation) -> Decision {
        if !is_finite(obs) {
            // The inner keeper rejects and counts it; never filter a NaN in.
            self.last = None;
            return self.inner.step(obs);
        }
        let est = self.observer.step(obs);
        self.last = Some(*obs);
        let reference_missing = !obs.has(0) || !obs.has(2);
        let too_old = |i: usize, age: f64| !obs.measured(i) && age > self.limit;
        if reference_missing || too_old(0, obs.age[0]) || too_old(2, obs.age[1]) {
            self.lost_steps += 1;
            return Decision::hold(
                self.safe(obs.applied),
                Mode::Safe,
                rejection::REFERENCE_LOST,
            );
        }
        let seen = self.merged(obs, &est);
        self.inner.step(&seen)
    }
}

impl StationKeeper for Box<dyn StationKeeper> {
    fn name(&self) -> &'static str {
        self.as_ref().name()
    }

    fn step(&mut self, obs: &Observation) -> Decision {
        self.as_mut().step(obs)
    }

    fn reset(&mut self) {
        self.as_mut().reset()
    }

    fn rehearse(&mut self) {
        self.as_mut().rehearse()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};
    use shared::sample::quantity;

    /// Catches a wrong index or a stale value in the sparse covariance propagation:
    /// it must equal the dense `F P Fᵀ + Q` (to round-off) for a random symmetric `P`
    /// and a Jacobian with every coupling non-zero.
    #[test]
    fn the_sparse_propagation_is_the_dense_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
        for yaw_bias in [false, true] {
            let a = Mat8::from_fn(|_, _| g());
            let p0 = a * a.transpose();
            let f = Jacobian {
                x: [g(), g(), g()],
                y: [g(), g(), g()],
                dt: 0.3,
                yaw_bias,
            };
            let q = Vec8::from_fn(|_, _| g().abs());
            let want = f.dense() * p0 * f.dense().transpose() + Mat8::from_diagonal(&q);
            let mut got = p0;
            f.propagate(&mut got, &q);
            let err = (got - want).abs().max();
            assert!(
                err <= 1e-12 * want.abs().max(),
                "yaw bias {yaw_bias}: max error {err}"
            );
        }
    }

    /// The Mariner's one-step input response in the controller's units.
    fn mariner_inputs() -> Decomposition {
        let v = shared::VesselConfig::mariner();
        crate::arma::decomposition_from(v.sensitivity.as_ref().unwrap(), v.units())
    }

    /// Catches a yaw model that is missing, of the wrong sign or scale, or whose bias
    /// does not converge: a ship at rest yawing under a swinging rudder about a neutral
    /// rudder of 3° (truth stepped by the model itself: the held rudder's yaw
    /// acceleration, HELD_OVER_RAMP × the one-step ramp response per step, about the
    /// neutral rudder), seen by GNSS and gyro only. The bias estimate, averaged over the
    /// last 2000 steps, converges to the neutral rudder's (within 10 %; measured 0.04 %;
    /// without the model it stays 0), and the yaw-rate estimate's RMS error is under a
    /// tenth of the yaw rate's amplitude (measured 0.011 against 0.64).
    #[test]
    fn without_a_rate_of_turn_sensor_the_yaw_model_finds_the_rudder_and_its_bias() {
        let (dt, d) = (0.04, mariner_inputs());
        let k_r = crate::arma::HELD_OVER_RAMP * d.rudder[5];
        let neutral = 3f64.to_radians();
        let b_true = -k_r * neutral;
        let n = noise();
        let run = || {
            let mut obs =
                Observer::new(gnss_and_gyro_only(true), ProcessNoise::default(), dt).with_inputs(d);
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let (mut psi, mut r, mut rudder_before) = (0.0, 0.0, neutral);
            let (mut err2, mut amp, mut m, mut bias) = (0.0, 0.0f64, 0, 0.0);
            for k in 0..4000 {
                let rudder = neutral + 0.1 * (0.5 * k as f64 * dt).sin();
                if k > 0 {
                    r += k_r * rudder_before + b_true + d.rudder[5] * (rudder - rudder_before);
                    psi += d.rudder[2] * (rudder - rudder_before) + dt * r;
                }
                rudder_before = rudder;
                let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
                let y = [
                    g() * n.sigma[0].unwrap(),
                    g() * n.sigma[1].unwrap(),
                    psi + g() * n.sigma[2].unwrap(),
                    0.0,
                    0.0,
                    0.0,
                ];
                let e = obs.step(&Observation {
                    t: k as f64 * dt,
                    y,
                    applied: [rudder, 0.0],
                    missing: quantity::YAW_RATE | quantity::SURGE | quantity::SWAY,
                    ..Default::default()
                });
                if k > 2000 {
                    bias += obs.s[8];
                    err2 += (e[5] - r).powi(2);
                    amp = amp.max(r.abs());
                    m += 1;
                }
            }
            ((err2 / m as f64).sqrt(), amp, bias / m as f64)
        };
        let (err, amp, bias) = run();
        assert!(
            (bias - b_true).abs() < 0.1 * b_true.abs(),
            "bias {bias} vs {b_true}"
        );
        assert!(err < 0.1 * amp, "yaw-rate error {err}, amplitude {amp}");
    }

    fn noise() -> MeasurementNoise {
        MeasurementNoise::from_sensors(
            &Sensors::reference_noise(),
            Units {
                length_m: 160.93,
                speed_mps: 7.7175,
            },
        )
        .unwrap()
    }

    /// The true track: a ship at 0.1 U0 through the water, heading 0.2 rad, in a drift
    /// of (−0.05, 0.02) U0, turning slowly.
    fn truth(k: usize, dt: f64) -> ([f64; 6], [f64; 2]) {
        let t = k as f64 * dt;
        let r = 0.01;
        let psi = 0.2 + r * t;
        let (u, v) = (0.1, 0.0);
        let c = [-0.05, 0.02];
        // Integrate the kinematics exactly for constant r.
        let x = (u / r) * (psi.sin() - 0.2f64.sin()) + c[0] * t;
        let y = -(u / r) * (psi.cos() - 0.2f64.cos()) + c[1] * t;
        ([x, y, psi, u, v, r], c)
    }

    /// Catches a filter that does not filter (its error as large as the readings'), that
    /// lags the true track (a bias), or that cannot find the drift: on readings with the
    /// reference noise its position error is several times below the GNSS noise and the
    /// drift estimate converges to the true current.
    #[test]
    fn the_filter_beats_the_raw_readings_and_finds_the_drift() {
        let n = noise();
        let dt = 0.04;
        let mut obs = Observer::new(n, ProcessNoise::default(), dt);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut raw2, mut est2, mut m) = (0.0, 0.0, 0);
        for k in 0..3000 {
            let (y, _) = truth(k, dt);
            let mut z = y;
            for (i, zi) in z.iter_mut().enumerate() {
                let g: f64 = StandardNormal.sample(&mut rng);
                *zi += g * n.sigma[i].unwrap();
            }
            let e = obs.step(&Observation {
                y: z,
                ..Default::default()
            });
            if k > 500 {
                raw2 += (z[0] - y[0]).powi(2) + (z[1] - y[1]).powi(2);
                est2 += (e[0] - y[0]).powi(2) + (e[1] - y[1]).powi(2);
                m += 1;
            }
        }
        let (raw, est) = ((raw2 / m as f64).sqrt(), (est2 / m as f64).sqrt());
        assert!(est < raw / 3.0, "estimate {est} vs raw {raw}");
        let c = obs.drift();
        assert!(
            (c[0] + 0.05).abs() < 0.01 && (c[1] - 0.02).abs() < 0.01,
            "{c:?}"
        );
    }

    /// Catches held readings (no new fix) treated as fresh measurements: repeating a
    /// stale fix for many steps must not pin the estimate to it while the ship moves.
    #[test]
    fn held_readings_are_not_measurements() {
        let dt = 0.04;
        let mut obs = Observer::new(noise(), ProcessNoise::default(), dt);
        let mut last_fix = [0.0; 2];
        let mut e = [0.0; 6];
        for k in 0..400 {
            let (mut y, _) = truth(k, dt);
            // A fix every 25 steps only; in between the instrument holds the last one.
            let fresh = k % 25 == 0;
            if fresh {
                last_fix = [y[0], y[1]];
            }
            (y[0], y[1]) = (last_fix[0], last_fix[1]);
            e = obs.step(&Observation {
                y,
                held: if fresh { 0 } else { quantity::POSITION },
                ..Default::default()
            });
        }
        let (y, _) = truth(399, dt);
        let held_err = ((last_fix[0] - y[0]).powi(2) + (last_fix[1] - y[1]).powi(2)).sqrt();
        let est_err = ((e[0] - y[0]).powi(2) + (e[1] - y[1]).powi(2)).sqrt();
        assert!(est_err < held_err / 3.0, "est {est_err} held {held_err}");
    }

    /// Catches the filter touching outputs whose instruments are exact.
    #[test]
    fn exact_outputs_pass_through() {
        let mut n = noise();
        n.sigma[2] = None;
        let mut obs = Observer::new(n, ProcessNoise::default(), 0.04);
        for k in 0..50 {
            let (y, _) = truth(k, 0.04);
            let e = obs.step(&Observation {
                y,
                ..Default::default()
            });
            assert_eq!(e[2], y[2]);
        }
        let units = Units {
            length_m: 160.93,
            speed_mps: 7.7175,
        };
        assert!(MeasurementNoise::from_sensors(&Sensors::default(), units).is_none());
    }

    /// A keeper that records what it was shown and counts its rehearsals.
    struct Spy(Vec<Observation>, std::rc::Rc<std::cell::Cell<u64>>);
    impl StationKeeper for Spy {
        fn name(&self) -> &'static str {
            "spy"
        }
        fn step(&mut self, obs: &Observation) -> Decision {
            self.0.push(*obs);
            Decision::hold(obs.applied, Mode::Auto, rejection::NONE)
        }
        fn rehearse(&mut self) {
            self.1.set(self.1.get() + 1);
        }
    }

    /// Catches a wrapper on the controller's keeper stack (the observer's, the boxed
    /// keeper the process holds) that does not pass the pre-spin's rehearsal through
    /// (the inner keeper's step would never be rehearsed), and an observer rehearsal
    /// that steps the live filter instead of a copy: after rehearsals between the steps
    /// of a noisy run the estimate is bit for bit an unrehearsed twin's, and the inner
    /// keeper was shown the same observations.
    #[test]
    fn the_rehearsal_reaches_the_inner_keeper_and_leaves_the_filter_as_it_was() {
        let count = std::rc::Rc::new(std::cell::Cell::new(0));
        let wrap = |c: &std::rc::Rc<std::cell::Cell<u64>>| {
            let obs = Observer::new(gnss_and_gyro_only(true), ProcessNoise::default(), 0.04);
            Observed::new(
                Spy(Vec::new(), c.clone()),
                obs,
                ObserverMode::Fill,
                1.0,
                ActuatorLimits::default(),
            )
        };
        let (mut w, mut twin) = (wrap(&count), wrap(&Default::default()));
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for k in 0..200 {
            let (y, applied) = truth(k, 0.04);
            let mut o = Observation {
                y,
                applied,
                ..Default::default()
            };
            for v in o.y.iter_mut().take(3) {
                let n: f64 = StandardNormal.sample(&mut rng);
                *v += 1e-3 * n;
            }
            w.rehearse();
            w.step(&o);
            twin.step(&o);
            let (a, b) = (w.observer().estimate(), twin.observer().estimate());
            assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "step {k}");
        }
        assert_eq!(w.inner().0, twin.inner().0);
        assert_eq!(count.get(), 200);
        let mut boxed: Box<dyn StationKeeper> = Box::new(w);
        boxed.rehearse();
        assert_eq!(count.get(), 201);
    }

    fn gnss_and_gyro_only(noisy: bool) -> MeasurementNoise {
        let mut n = noise();
        if !noisy {
            n.sigma = [None; 6];
        }
        n.sigma[3] = None;
        n.sigma[4] = None;
        n.sigma[5] = None;
        n
    }

    /// Catches an absent instrument being read: with the rate of turn and the log
    /// missing, garbage in their fields (what no source may send, but a bug could)
    /// changes nothing the keeper sees, and the keeper gets a complete state whose
    /// yaw rate and speeds are estimated from position and heading alone: the yaw rate
    /// within 10 % of the truth on average, the velocity over ground within 0.01 U0.
    #[test]
    fn absent_instruments_are_never_read_and_are_estimated() {
        let dt = 0.04;
        let run = |garbage: f64| {
            let obs = Observer::new(gnss_and_gyro_only(true), ProcessNoise::default(), dt);
            let mut w = Observed::new(
                Spy(Vec::new(), Default::default()),
                obs,
                ObserverMode::Fill,
                100.0,
                ActuatorLimits::default(),
            );
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            for k in 0..2000 {
                let (mut y, _) = truth(k, dt);
                for (yi, sd) in y.iter_mut().zip(noise().sigma).take(3) {
                    let g: f64 = StandardNormal.sample(&mut rng);
                    *yi += g * sd.unwrap();
                }
                y[3] = garbage;
                y[4] = -garbage;
                y[5] = garbage;
                w.step(&Observation {
                    t: k as f64 * dt,
                    y,
                    missing: quantity::YAW_RATE | quantity::SURGE | quantity::SWAY,
                    ..Default::default()
                });
            }
            (w.inner.0, w.observer.drift())
        };
        let (clean, drift) = run(0.0);
        let (dirty, _) = run(1e6);
        assert_eq!(clean, dirty, "a missing field was read");
        let last = clean.last().unwrap();
        assert_eq!((last.missing, last.held), (0, 0));
        let (y, c) = truth(1999, dt);
        // The yaw rate from the heading alone is noisy step by step (its random walk is
        // fast without a rate-of-turn sensor): judged over the last 1000 steps.
        let tail = &clean[1000..];
        let r_mean = tail.iter().map(|o| o.y[5]).sum::<f64>() / tail.len() as f64;
        assert!(
            (r_mean - y[5]).abs() < 0.1 * y[5].abs(),
            "r {r_mean} vs {}",
            y[5]
        );
        // Without a log the split of the ground velocity into speed through the water
        // and drift is only as good as the turning makes it observable; their sum, the
        // velocity over ground, must be right.
        let ground = |u: f64, v: f64, psi: f64, c: [f64; 2]| {
            let (sn, cs) = psi.sin_cos();
            [u * cs - v * sn + c[0], u * sn + v * cs + c[1]]
        };
        let truth_g = ground(y[3], y[4], y[2], c);
        let est_g = ground(last.y[3], last.y[4], last.y[2], drift);
        let err = (est_g[0] - truth_g[0]).hypot(est_g[1] - truth_g[1]);
        assert!(err < 0.01, "ground velocity {est_g:?} vs {truth_g:?}");
    }

    /// Catches dead reckoning that is unbounded in time (the keeper keeps acting on a
    /// guess) or that gives up at once: with the position held (GNSS lost) the keeper is
    /// shown the dead-reckoned position, within 0.01 L of the truth, until the fix is
    /// older than the limit; from then on the wrapper commands the safe orders, moving
    /// toward zero within the rate limits, with `REFERENCE_LOST`, and counts the steps;
    /// a new fix hands control back.
    #[test]
    fn dead_reckoning_is_bounded_then_flags() {
        let dt = 0.04;
        let limit = 1.0; // L/U0: 25 steps
        let obs = Observer::new(gnss_and_gyro_only(false), ProcessNoise::default(), dt);
        let lim = ActuatorLimits::default();
        let mut w = Observed::new(
            Spy(Vec::new(), Default::default()),
            obs,
            ObserverMode::Fill,
            limit,
            lim,
        );
        let mut fix = [0.0; 2];
        let applied = [0.3, 0.04];
        let mut decisions = Vec::new();
        for k in 0..200 {
            let (mut y, _) = truth(k, dt);
            let lost = (100..160).contains(&k);
            if !lost {
                fix = [y[0], y[1]];
            }
            let age = if lost { (k - 99) as f64 * dt } else { 0.0 };
            (y[0], y[1]) = (fix[0], fix[1]);
            decisions.push(w.step(&Observation {
                t: k as f64 * dt,
                y,
                applied,
                missing: quantity::YAW_RATE | quantity::SURGE | quantity::SWAY,
                held: if lost { quantity::POSITION } else { 0 },
                age: [age, 0.0],
            }));
        }
        for (k, d) in decisions.iter().enumerate() {
            let age = if (100..160).contains(&k) {
                (k - 99) as f64 * dt
            } else {
                0.0
            };
            if age > limit {
                assert_eq!(
                    (d.mode, d.rejection),
                    (Mode::Safe, rejection::REFERENCE_LOST),
                    "step {k}"
                );
                assert!((d.u[0] - (applied[0] - lim.max_rudder_step)).abs() < 1e-12);
                assert!((d.u[1] - (applied[1] - lim.max_thrust_step)).abs() < 1e-12);
            } else {
                assert_eq!(d.mode, Mode::Auto, "step {k}");
            }
        }
        assert_eq!(
            w.lost_steps(),
            decisions.iter().filter(|d| d.mode == Mode::Safe).count() as u64
        );
        assert!(w.lost_steps() > 0);
        // The dead-reckoned positions the keeper saw during the outage.
        let seen = &w.inner.0;
        for o in seen
            .iter()
            .filter(|o| (100.0 * dt..125.0 * dt).contains(&o.t))
        {
            let k = (o.t / dt).round() as usize;
            let (y, _) = truth(k, dt);
            let err = (o.y[0] - y[0]).hypot(o.y[1] - y[1]);
            assert!(err < 0.01, "step {k}: dead-reckoning error {err} L");
        }
    }

    /// Catches a reset that keeps the old source's estimate.
    #[test]
    fn reset_forgets_the_estimate() {
        let mut obs = Observer::new(noise(), ProcessNoise::default(), 0.04);
        for k in 0..100 {
            let (y, _) = truth(k, 0.04);
            obs.step(&Observation {
                y,
                ..Default::default()
            });
        }
        obs.reset();
        let y = [5.0, 6.0, 0.5, 0.2, 0.0, 0.0];
        assert_eq!(
            obs.step(&Observation {
                y,
                ..Default::default()
            }),
            y
        );
    }

    /// The AVX2 build of the filter step (`step_avx2`: the same source compiled with
    /// 256-bit vectors) gives bit for bit the baseline build's estimate and covariance,
    /// step after step, with and without a rate-of-turn reading, with the yaw model and
    /// through a dropout: the closed-loop figures do not depend on the build. Catches a
    /// widened loop that reorders a sum or fuses a multiply-add, and a dispatch that
    /// steps anything else.
    #[test]
    fn the_avx2_build_of_the_observer_is_bit_identical() {
        let (dt, d) = (0.04, mariner_inputs());
        for rate in [true, false] {
            let make = || {
                Observer::new(gnss_and_gyro_only(true), ProcessNoise::default(), dt).with_inputs(d)
            };
            let (mut wide, mut base) = (make(), make());
            base.wide = false;
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            for k in 0..600 {
                let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
                let y = [
                    0.01 * g(),
                    0.01 * g(),
                    0.3 + 0.002 * g(),
                    1.0 + 0.001 * g(),
                    0.001 * g(),
                    0.001 * g(),
                ];
                let mut missing = quantity::SURGE | quantity::SWAY;
                if !rate {
                    missing |= quantity::YAW_RATE;
                }
                if (200..260).contains(&k) {
                    missing |= quantity::POSITION;
                }
                let o = Observation {
                    t: k as f64 * dt,
                    y,
                    applied: [0.05 * (0.1 * k as f64).sin(), 0.01],
                    missing,
                    ..Default::default()
                };
                let (a, b) = (wide.step(&o), base.step_body(&o));
                assert_eq!(
                    a.map(f64::to_bits),
                    b.map(f64::to_bits),
                    "estimate, step {k}"
                );
                let bits = |m: &Mat8| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&wide.p), bits(&base.p), "covariance, step {k}");
            }
            #[cfg(target_arch = "x86_64")]
            assert_eq!(
                wide.wide,
                crate::predictor::Path::detect() != crate::predictor::Path::Scalar
            );
        }
    }
}
