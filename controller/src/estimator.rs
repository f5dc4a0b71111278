//! On-line estimate of the current from the controller's own measurements: the ground
//! drift that the speed through the water does not explain.
//!
//! Paper eq. 21 pulls the speed through the water toward an assumed u1 = 1 (the current
//! of the paper's one case); any other current leaves a standing offset. A DP system
//! never knows the current, so this module estimates it from what the controller already
//! measures: the ground position (GNSS), the heading and the speed log through the water.
//! The kinematics alone relate them (no plant equation is used):
//!
//! ```text
//! d(x, y)/dt = R(ψ)·(u, v) + c          c = the current over ground (U0)
//! ```
//!
//! A two-state Kalman filter per ground axis, `(p, c)`, integrates the measured water
//! velocity `R(ψ)·(u, v)` (trapezoidal over the step) plus the estimated current, and
//! corrects both with each *new* position fix (a fix identical to the previous one is a
//! held reading, e.g. a GNSS dropout, and is not used again). Both axes share one
//! covariance (same model, same noise), so a step is a handful of flops and allocates
//! nothing. The current is modelled as a random walk: [`EstimatorConfig::drift_rate`]
//! sets how fast it may change and so the filter's bandwidth (≈ 1.5 rad per L/U0 with
//! the defaults and 1 m fixes: a current change is followed within ~3 L/U0).
//!
//! What the cost needs from it ([`CurrentEstimate::holding_water_speed`]) is the speed
//! through the water that makes the speed over ground zero at a heading, which replaces
//! the paper's u1 = 1; the weathervane guidance ([`crate::guidance`]) takes the heading
//! into it. The PID's feed-forward can use the same [`CurrentEstimate`].

use serde::{Deserialize, Serialize};

use crate::cost::{wrap_pi, PSI, U, V, X, Y};

/// The estimated current (non-dimensional).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CurrentEstimate {
    /// Speed of the water over ground (fraction of U0).
    pub speed: f64,
    /// Direction the water flows toward (rad; 0 = +x, π/2 = +y), as the scenario's
    /// `[current] direction_deg`.
    pub direction: f64,
}

impl CurrentEstimate {
    /// The current of a ground velocity `(c_x, c_y)` (U0).
    pub fn from_velocity(c: [f64; 2]) -> Self {
        Self {
            speed: c[0].hypot(c[1]),
            direction: c[1].atan2(c[0]),
        }
    }

    /// The current's ground velocity `(c_x, c_y)` (U0).
    pub fn velocity(&self) -> [f64; 2] {
        let (s, c) = self.direction.sin_cos();
        [self.speed * c, self.speed * s]
    }

    /// The speed through the water `(u, v)` (surge, sway; U0) that holds the ship still
    /// over ground at heading `psi`: minus the current in the ship's frame.
    pub fn holding_water_speed(&self, psi: f64) -> (f64, f64) {
        let [cx, cy] = self.velocity();
        let (s, c) = psi.sin_cos();
        (-(cx * c + cy * s), -(-cx * s + cy * c))
    }

    /// The heading into the current (the direction it comes from), in (−π, π].
    pub fn heading_into(&self) -> f64 {
        wrap_pi(self.direction + std::f64::consts::PI)
    }
}

/// Noise model of the estimator (non-dimensional; per unit of non-dimensional time where
/// it is a rate).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Standard deviation of a position fix (L). 0.006 L ≈ 1 m on the Mariner.
    pub position_sigma: f64,
    /// Intensity of the error of the integrated water velocity (speed log and heading
    /// noise, U0 per √(L/U0)).
    pub speed_noise: f64,
    /// How fast the current may change: random-walk intensity (U0 per √(L/U0)). Larger
    /// follows a change faster and passes more fix noise into the estimate.
    pub drift_rate: f64,
    /// Initial uncertainty of the current (U0): the filter starts at no current.
    pub initial_sigma: f64,
}

impl Default for EstimatorConfig {
    /// Tuned for 1 m fixes at about one per control step (docs/tuning.md §8).
    fn default() -> Self {
        Self {
            position_sigma: 0.006,
            speed_noise: 0.0015,
            drift_rate: 0.003,
            initial_sigma: 1.0,
        }
    }
}

/// The current estimator of the module docs.
#[derive(Debug, Clone)]
pub struct CurrentEstimator {
    cfg: EstimatorConfig,
    dt: f64,
    /// Estimated ground position (L), both axes.
    p: [f64; 2],
    /// Estimated current (U0), both axes.
    c: [f64; 2],
    /// Shared covariance of (p, c): `[[ppp, ppc], [ppc, pcc]]`.
    cov: [[f64; 2]; 2],
    last_fix: Option<[f64; 2]>,
    last_water: [f64; 2],
    fixes: u64,
}

impl CurrentEstimator {
    /// Back to the state of [`Self::new`] with the same settings.
    pub fn reset(&mut self) {
        *self = Self::new(self.cfg, self.dt);
    }

    /// An estimator for control step `dt` (L/U0), not yet started.
    pub fn new(cfg: EstimatorConfig, dt: f64) -> Self {
        Self {
            cfg,
            dt,
            p: [0.0; 2],
            c: [0.0; 2],
            cov: [[0.0; 2]; 2],
            last_fix: None,
            last_water: [0.0; 2],
            fixes: 0,
        }
    }

    /// Its configuration.
    pub fn config(&self) -> &EstimatorConfig {
        &self.cfg
    }

    /// The estimate so far (no current before the first fixes).
    pub fn estimate(&self) -> CurrentEstimate {
        CurrentEstimate::from_velocity(self.c)
    }

    /// Standard deviation of the current estimate on each axis (U0).
    pub fn sigma(&self) -> f64 {
        self.cov[1][1].max(0.0).sqrt()
    }

    /// Position fixes used so far.
    pub fn fixes(&self) -> u64 {
        self.fixes
    }

    /// One control step with the observed outputs `(x, y, ψ, u, v, r)`; non-finite
    /// readings are skipped. Returns the estimate.
    pub fn update(&mut self, y: &[f64; 6]) -> CurrentEstimate {
        if !y.iter().all(|v| v.is_finite()) {
            return self.estimate();
        }
        let (s, c) = y[PSI].sin_cos();
        let water = [y[U] * c - y[V] * s, y[U] * s + y[V] * c];
        let fix = [y[X], y[Y]];
        let Some(last) = self.last_fix else {
            self.p = fix;
            self.last_water = water;
            self.last_fix = Some(fix);
            let (sp, sc) = (self.cfg.position_sigma, self.cfg.initial_sigma);
            self.cov = [[sp * sp, 0.0], [0.0, sc * sc]];
            self.fixes = 1;
            return self.estimate();
        };
        // Predict: p += dt·(mean water velocity over the step + c).
        let dt = self.dt;
        for ((p, c), (w0, w1)) in self
            .p
            .iter_mut()
            .zip(self.c)
            .zip(self.last_water.into_iter().zip(water))
        {
            *p += dt * (0.5 * (w0 + w1) + c);
        }
        self.last_water = water;
        let [[a, b], [_, d]] = self.cov;
        let qp = self.cfg.speed_noise * self.cfg.speed_noise * dt;
        let qc = self.cfg.drift_rate * self.cfg.drift_rate * dt;
        // F = [[1, dt], [0, 1]]: F·P·Fᵀ + Q.
        let a1 = a + 2.0 * dt * b + dt * dt * d + qp;
        let b1 = b + dt * d;
        let d1 = d + qc;
        self.cov = [[a1, b1], [b1, d1]];
        // Update with a new fix only (a held reading is not a measurement).
        if fix != last {
            let r = self.cfg.position_sigma * self.cfg.position_sigma;
            let sv = a1 + r;
            if sv > 0.0 && sv.is_finite() {
                let (k0, k1) = (a1 / sv, b1 / sv);
                for ((p, c), z) in self.p.iter_mut().zip(self.c.iter_mut()).zip(fix) {
                    let e = z - *p;
                    *p += k0 * e;
                    *c += k1 * e;
                }
                self.cov = [
                    [(1.0 - k0) * a1, (1.0 - k0) * b1],
                    [(1.0 - k0) * b1, d1 - k1 * b1],
                ];
                self.fixes += 1;
            }
            self.last_fix = Some(fix);
        }
        self.estimate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn holding_speed_is_minus_the_current_in_the_ship_frame() {
        // The paper's current: U0 toward −x. Heading 0: u1 = 1, v1 = 0.
        let c = CurrentEstimate::from_velocity([-1.0, 0.0]);
        let (u, v) = c.holding_water_speed(0.0);
        assert!((u - 1.0).abs() < 1e-12 && v.abs() < 1e-12, "{u} {v}");
        assert!((c.heading_into() - 0.0).abs() < 1e-12);
        // Current toward +y, ship heading +y: it must steam astern at the current speed.
        let c = CurrentEstimate::from_velocity([0.0, 0.5]);
        let (u, v) = c.holding_water_speed(PI / 2.0);
        assert!((u + 0.5).abs() < 1e-12 && v.abs() < 1e-12, "{u} {v}");
        // Heading 0 in that current: sway to port (−y) at 0.5.
        let (u, v) = c.holding_water_speed(0.0);
        assert!(u.abs() < 1e-12 && (v + 0.5).abs() < 1e-12, "{u} {v}");
        assert!((c.heading_into() + PI / 2.0).abs() < 1e-12);
        let back = CurrentEstimate::from_velocity(c.velocity());
        assert!((back.speed - 0.5).abs() < 1e-12 && (back.direction - PI / 2.0).abs() < 1e-12);
    }

    /// A ship turning slowly at 0.2 U0 through the water in a current that turns and
    /// weakens at t = 20, with 1 m-class fixes on a held-every-other-step schedule.
    /// `(t, estimated current, true current)` per step.
    type Track = Vec<(f64, [f64; 2], [f64; 2])>;

    fn run(noise: bool) -> (CurrentEstimator, Track) {
        use rand::SeedableRng;
        use rand_chacha::ChaCha8Rng;
        use rand_distr::{Distribution, StandardNormal};
        let dt = 0.04;
        let mut est = CurrentEstimator::new(EstimatorConfig::default(), dt);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut x, mut y, mut psi) = (0.0f64, 0.0f64, 0.3f64);
        let (u, v, r) = (0.2, 0.01, 0.02);
        let mut fix = [0.0; 2];
        let mut out = Vec::new();
        for k in 0..1500 {
            let t = k as f64 * dt;
            let cur = if t < 20.0 { [-0.9, 0.1] } else { [-0.6, -0.3] };
            let mut g = || -> f64 {
                if noise {
                    StandardNormal.sample(&mut rng)
                } else {
                    0.0
                }
            };
            if k % 2 == 0 {
                fix = [x + 0.006 * g(), y + 0.006 * g()];
            }
            let obs = [fix[0], fix[1], psi + 0.0017 * g(), u + 0.006 * g(), v, r];
            let e = est.update(&obs);
            out.push((t, e.velocity(), cur));
            // Exact kinematics over the step (small r: midpoint heading).
            let pm = psi + 0.5 * dt * r;
            x += dt * (u * pm.cos() - v * pm.sin() + cur[0]);
            y += dt * (u * pm.sin() + v * pm.cos() + cur[1]);
            psi += dt * r;
        }
        (est, out)
    }

    /// Catches an estimator that does not find the current (wrong sign of the water
    /// velocity, wrong rotation, a gain that does not converge), that never follows a
    /// change of it, or that uses held fixes as new ones (which drags the estimate toward
    /// zero drift): after a change of current it is back within 0.01 U0 (noise-free) and
    /// 0.03 U0 (1 m fixes, noisy log and gyro) within 6 L/U0.
    #[test]
    fn converges_to_the_current_and_follows_a_change() {
        for (noise, tol) in [(false, 0.01), (true, 0.03)] {
            let (est, out) = run(noise);
            for &(t, e, c) in &out {
                let settled = (8.0..20.0).contains(&t) || t > 26.0;
                if settled {
                    let err = (e[0] - c[0]).hypot(e[1] - c[1]);
                    assert!(err < tol, "noise {noise} t {t}: {e:?} vs {c:?}");
                }
            }
            assert!(est.fixes() > 700 && est.fixes() < 760, "{}", est.fixes());
        }
    }

    /// Catches a non-finite reading poisoning the estimate.
    #[test]
    fn non_finite_readings_are_skipped() {
        let mut est = CurrentEstimator::new(EstimatorConfig::default(), 0.04);
        est.update(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        let e = est.update(&[f64::NAN, 0.0, 0.0, 1.0, 0.0, 0.0]);
        assert!(e.speed.is_finite());
        let e = est.update(&[-0.0, 0.001, 0.0, 1.0, 0.0, 0.0]);
        assert!(e.speed.is_finite() && est.sigma().is_finite());
    }
}
