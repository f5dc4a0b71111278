//! The measurement filter: an extended Kalman filter on the ship's kinematics that turns
//! noisy, held and dropped instrument readings into the smooth state the controller
//! learns from and acts on.
//!
//! Why: on real instruments (GNSS σ 1 m at 1 Hz, gyro σ 0.1°) a controller that acts on
//! raw readings moves the rudder with the noise (on `dp-disturbed` the ARMA keeper's
//! rudder reversals grow from 46 to about 570). DP systems control on an observer's
//! estimate instead (Fossen's DP observers); this one uses the kinematics alone, so it
//! needs nothing of the plant's equations of motion:
//!
//! ```text
//! state s = (x, y, ψ, u, v, r, c_x, c_y)           non-dimensional, per control step dt
//! x' = x + dt·(u·cosψ − v·sinψ + c_x)               c = ground drift (the current),
//! y' = y + dt·(u·sinψ + v·cosψ + c_y)               a slow random walk
//! ψ' = ψ + dt·r,   u' = u,  v' = v,  r' = r           random walks (process noise)
//! ```
//!
//! Each reading updates its own state (scalar sequential updates, no matrix inverse) with
//! the noise the vessel's instrument table states; a reading identical to the previous
//! one is a held value (no new fix) and is not used again. Everything is statically
//! sized: one step costs a few hundred flops and allocates nothing.
//!
//! [`Observed`] wraps any [`StationKeeper`] so `arma`, `exact` and `pid` can all see the
//! same estimate. Not wired into a keeper by default yet: measured on noisy instruments it
//! trades rudder activity against hold accuracy rather than curing it (docs/tuning.md §7).

use nalgebra::{SMatrix, SVector};
use shared::scenario::Sensors;
use shared::Units;

use crate::decomposition::Decomposition;
use crate::station::{is_finite, Decision, Observation, StationKeeper};

const N: usize = 8;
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
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessNoise {
    /// Position and heading (model error of the kinematics).
    pub pose: f64,
    /// Speeds u, v (the ship's accelerations).
    pub speed: f64,
    /// Yaw rate.
    pub yaw_rate: f64,
    /// Ground drift (how fast the current may change).
    pub drift: f64,
}

impl Default for ProcessNoise {
    fn default() -> Self {
        Self {
            pose: 1e-5,
            speed: 2e-3,
            yaw_rate: 2e-3,
            drift: 1e-4,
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
    last: Option<[f64; 6]>,
    inputs: Option<Decomposition>,
    last_applied: [f64; 2],
}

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
        ]);
        Self {
            noise,
            q: q.component_mul(&q),
            dt,
            s: Vec8::zeros(),
            p: Mat8::zeros(),
            last: None,
            inputs: None,
            last_applied: [0.0; 2],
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

    /// One step: predict over `dt`, then update with the readings `y`. Returns the
    /// filtered outputs. Exact outputs (no noise stated) pass through unchanged.
    pub fn step(&mut self, y: &[f64; 6], applied: [f64; 2]) -> [f64; 6] {
        let du = [
            applied[0] - self.last_applied[0],
            applied[1] - self.last_applied[1],
        ];
        self.last_applied = applied;
        let Some(last) = self.last else {
            // First reading: start at it, with the instruments' uncertainty.
            for (i, v) in y.iter().enumerate() {
                self.s[i] = *v;
                let sd = self.noise.sigma[i].unwrap_or(0.0);
                self.p[(i, i)] = sd * sd;
            }
            self.p[(6, 6)] = 0.01;
            self.p[(7, 7)] = 0.01;
            self.last = Some(*y);
            return self.output(y);
        };
        self.predict(du);
        for i in 0..6 {
            match self.noise.sigma[i] {
                // An exact output is a perfect measurement.
                None => self.update(i, y[i], 0.0),
                // A held reading is not a new measurement.
                Some(sd) if y[i] != last[i] => self.update(i, y[i], sd * sd),
                Some(_) => {}
            }
        }
        self.last = Some(*y);
        self.output(y)
    }

    fn output(&self, y: &[f64; 6]) -> [f64; 6] {
        let mut out = self.estimate();
        for (i, o) in out.iter_mut().enumerate() {
            if self.noise.sigma[i].is_none() {
                *o = y[i];
            }
        }
        out
    }

    fn predict(&mut self, du: [f64; 2]) {
        let dt = self.dt;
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
        let mut f = Mat8::identity();
        f[(0, 2)] = dt * (-u * sn - v * cs);
        f[(0, 3)] = dt * cs;
        f[(0, 4)] = -dt * sn;
        f[(0, 6)] = dt;
        f[(1, 2)] = dt * (u * cs - v * sn);
        f[(1, 3)] = dt * sn;
        f[(1, 4)] = dt * cs;
        f[(1, 7)] = dt;
        f[(2, 5)] = dt;
        self.s[0] += dt * (u * cs - v * sn + self.s[6]);
        self.s[1] += dt * (u * sn + v * cs + self.s[7]);
        self.s[2] += dt * self.s[5];
        self.p = f * self.p * f.transpose() + Mat8::from_diagonal(&self.q);
    }

    /// Scalar update of state `i` with measurement `z` of variance `r`.
    fn update(&mut self, i: usize, z: f64, r: f64) {
        let innov_var = self.p[(i, i)] + r;
        if innov_var.is_nan() || innov_var <= 0.0 || !z.is_finite() {
            if r == 0.0 && z.is_finite() {
                self.s[i] = z;
            }
            return;
        }
        let k: Vec8 = self.p.column(i) / innov_var;
        self.s += k * (z - self.s[i]);
        let row = self.p.row(i).into_owned();
        self.p -= k * row;
        // Keep P symmetric against round-off.
        self.p = (self.p + self.p.transpose()) * 0.5;
    }
}

/// A station keeper that acts on the observer's estimate instead of the raw readings.
pub struct Observed<K> {
    inner: K,
    observer: Observer,
}

impl<K: StationKeeper> Observed<K> {
    /// Wraps `inner` behind `observer`.
    pub fn new(inner: K, observer: Observer) -> Self {
        Self { inner, observer }
    }

    /// The filter.
    pub fn observer(&self) -> &Observer {
        &self.observer
    }
}

impl<K: StationKeeper> StationKeeper for Observed<K> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn step(&mut self, obs: &Observation) -> Decision {
        if !is_finite(obs) {
            // The inner keeper rejects and counts it; never filter a NaN in.
            return self.inner.step(obs);
        }
        let filtered = Observation {
            y: self.observer.step(&obs.y, obs.applied),
            ..*obs
        };
        self.inner.step(&filtered)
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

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
            let e = obs.step(&z, [0.0; 2]);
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
            if k % 25 == 0 {
                last_fix = [y[0], y[1]];
            }
            (y[0], y[1]) = (last_fix[0], last_fix[1]);
            e = obs.step(&y, [0.0; 2]);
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
            let e = obs.step(&y, [0.0; 2]);
            assert_eq!(e[2], y[2]);
        }
        let units = Units {
            length_m: 160.93,
            speed_mps: 7.7175,
        };
        assert!(MeasurementNoise::from_sensors(&Sensors::default(), units).is_none());
    }
}
