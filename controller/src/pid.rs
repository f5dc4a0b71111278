//! A conventional station-keeping PID, the baseline the paper claims to beat, given
//! what a DP engineer would give it.
//!
//! Heading: the line-of-sight guidance of eq. (22) gives the desired heading, and a PID
//! on the heading error (derivative on the measured yaw rate) drives the rudder.
//! Surge: a PID on the along-track offset from the target (derivative from the change of
//! that offset per step, low-pass filtered, since the ground speed is not measured)
//! drives the thrust, plus a feed-forward of the estimated current: the thrust that holds
//! the speed through the water equal to the current's component against the bow
//! ([`Pid::set_current_estimate`], an input, so any estimator can feed it).
//!
//! Anti-windup: each integral is clamped so that its own contribution alone stays inside
//! the actuator's range, and it integrates only while the unclamped output is inside the
//! range or the error drives the output back into it (conditional integration against
//! the absolute limits, not the per-step rate limit: a rate-limited output is a
//! transient, a saturated one is not).

use serde::{Deserialize, Serialize};
use shared::sample::{rejection, Mode};

use crate::cost::{intermediate_heading, wrap_pi, Target, PSI, R, X, Y};
use crate::estimator::EstimatorConfig;
use crate::guidance::{Guidance, HeadingMode, WEATHERVANE_MIN_SIGMA};
use crate::optimiser::ActuatorLimits;
use crate::station::{is_finite, Decision, Observation, StationKeeper};

/// PID gains (non-dimensional units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidGains {
    /// Rudder per rad of heading error.
    pub kp_psi: f64,
    /// Rudder per unit of non-dimensional yaw rate (damping).
    pub kd_psi: f64,
    /// Rudder per rad·(L/U0) of integrated heading error.
    pub ki_psi: f64,
    /// Thrust per L of along-track offset.
    pub kp_x: f64,
    /// Thrust per unit of along-track speed over ground (fraction of U0).
    pub kd_x: f64,
    /// Thrust per L·(L/U0) of integrated along-track offset.
    pub ki_x: f64,
    /// Look-ahead of the line-of-sight guidance (L).
    pub x_ahead: f64,
    /// Time constant of the along-track rate's low-pass filter (L/U0; 0 = none).
    pub tf_x: f64,
    /// Feed-forward: thrust per U0 of (current against the bow − 1), the steady thrust
    /// that makes the speed through the water equal the current (0 = off).
    pub kff_x: f64,
}

impl Default for PidGains {
    /// Tuned by `bench sweep --grid sweeps/pid-tuning.toml --tune-pid 20` (a coordinate
    /// search on scenarios the PID is not judged on; docs/tuning.md, "PID baseline"),
    /// rounded to three figures.
    fn default() -> Self {
        Self {
            kp_psi: 4.76,
            kd_psi: 16.0,
            ki_psi: 0.0149,
            kp_x: 0.476,
            kd_x: 1.2,
            ki_x: 0.304,
            x_ahead: 11.3,
            tf_x: 0.42,
            kff_x: 0.0,
        }
    }
}

/// The PID station keeper.
#[derive(Debug, Clone)]
pub struct Pid {
    gains: PidGains,
    limits: ActuatorLimits,
    target: Target,
    dt: f64,
    int_psi: f64,
    int_x: f64,
    last_along: Option<f64>,
    along_rate: f64,
    current: Option<[f64; 2]>,
    guidance: Option<Guidance>,
}

impl Pid {
    /// A PID for `target` with control step `dt` (L/U0).
    pub fn new(gains: PidGains, limits: ActuatorLimits, target: Target, dt: f64) -> Self {
        Self {
            gains,
            limits,
            target,
            dt,
            int_psi: 0.0,
            int_x: 0.0,
            last_along: None,
            along_rate: 0.0,
            current: None,
            guidance: None,
        }
    }

    /// The same PID with its own [`Guidance`] (the estimator `arma` and `exact` use):
    /// each step it updates the current estimate from the observation, feeds it to the
    /// feed-forward once the estimate's σ is below [`WEATHERVANE_MIN_SIGMA`], and with
    /// [`HeadingMode::Weathervane`] aims at the heading into it.
    pub fn with_guidance(mut self, mode: HeadingMode, estimator: EstimatorConfig) -> Self {
        self.guidance = Some(Guidance::new(self.target, mode, estimator, self.dt));
        self
    }

    /// Its guidance (current estimate and heading rule), if it has one.
    pub fn guidance(&self) -> Option<&Guidance> {
        self.guidance.as_ref()
    }

    /// The gains in use.
    pub fn gains(&self) -> &PidGains {
        &self.gains
    }

    /// Sets the estimated current (ground frame, fraction of U0, the velocity the water
    /// moves with) the feed-forward uses from the next step on; `None` switches the
    /// feed-forward off. Non-finite estimates are ignored (feed-forward off).
    pub fn set_current_estimate(&mut self, current: Option<[f64; 2]>) {
        self.current = current.filter(|c| c.iter().all(|v| v.is_finite()));
    }

    /// The feed-forward thrust for heading `psi`.
    fn feedforward(&self, psi: f64) -> f64 {
        match self.current {
            // The current's component against the bow (U0): what the speed through the
            // water must be for the ground speed along the heading to be zero.
            Some([cx, cy]) => {
                let against = -(cx * psi.cos() + cy * psi.sin());
                self.gains.kff_x * (against - 1.0)
            }
            None => 0.0,
        }
    }
}

/// Conditional integration against the absolute limit `lim`: integrate `e` unless the
/// unclamped output `raw` is beyond the limit and `e` (through a gain of sign `sign`)
/// would drive it further out; then clamp the integral's own contribution `ki·int`
/// inside ±lim.
fn integrate(int: &mut f64, e: f64, dt: f64, raw: f64, lim: f64, ki: f64, sign: f64) {
    let pushes_out = (raw > lim && sign * e > 0.0) || (raw < -lim && sign * e < 0.0);
    if !pushes_out {
        *int += e * dt;
    }
    if ki > 0.0 {
        let cap = lim / ki;
        *int = int.clamp(-cap, cap);
    }
}

impl StationKeeper for Pid {
    fn name(&self) -> &'static str {
        "pid"
    }

    fn reset(&mut self) {
        self.int_psi = 0.0;
        self.int_x = 0.0;
        self.last_along = None;
        self.along_rate = 0.0;
        self.current = None;
        if let Some(g) = self.guidance.as_mut() {
            g.reset();
        }
    }

    fn step(&mut self, obs: &Observation) -> Decision {
        if !is_finite(obs) {
            return Decision::hold(obs.applied, Mode::Hold, rejection::NON_FINITE);
        }
        let g = self.gains;
        let y = &obs.y;
        let mut target = self.target;
        if let Some(gd) = self.guidance.as_mut() {
            gd.observe(y);
            target.psi = gd.target_heading();
            let est = gd.estimator();
            if est.sigma() < WEATHERVANE_MIN_SIGMA {
                self.current = Some(est.estimate().velocity());
            }
        }
        let psi_d = intermediate_heading(&target, y[X], y[Y], g.x_ahead);
        let e_psi = wrap_pi(psi_d - y[PSI]);
        let (along, _) = target.offsets(y[X], y[Y]);
        let raw_rate = self.last_along.map_or(0.0, |a| (along - a) / self.dt);
        let alpha = self.dt / (g.tf_x.max(0.0) + self.dt);
        self.along_rate += alpha * (raw_rate - self.along_rate);
        self.last_along = Some(along);
        let b = self.limits.feasible_box(obs.applied);
        let rudder_raw = g.kp_psi * e_psi - g.kd_psi * y[R] + g.ki_psi * self.int_psi;
        let thrust_raw = self.feedforward(y[PSI])
            - g.kp_x * along
            - g.kd_x * self.along_rate
            - g.ki_x * self.int_x;
        let rudder = rudder_raw.clamp(b[0].0, b[0].1);
        let thrust = thrust_raw.clamp(b[1].0, b[1].1);
        integrate(
            &mut self.int_psi,
            e_psi,
            self.dt,
            rudder_raw,
            self.limits.max_rudder,
            g.ki_psi,
            1.0,
        );
        integrate(
            &mut self.int_x,
            along,
            self.dt,
            thrust_raw,
            self.limits.max_thrust,
            g.ki_x,
            -1.0,
        );
        Decision::hold([rudder, thrust], Mode::Auto, rejection::NONE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pid() -> Pid {
        Pid::new(
            PidGains::default(),
            ActuatorLimits::default(),
            Target {
                x: 5.0,
                y: 0.0,
                psi: 0.0,
            },
            0.04,
        )
    }

    fn obs(x: f64, y: f64, psi: f64, applied: [f64; 2]) -> Observation {
        Observation {
            t: 0.0,
            y: [x, y, psi, 1.0, 0.0, 0.0],
            applied,
            ..Default::default()
        }
    }

    #[test]
    fn steers_toward_the_line_and_pushes_toward_the_target() {
        let mut p = pid();
        // Ship to starboard of the line (y > 0), behind the target: port rudder, more thrust.
        let d = p.step(&obs(0.0, 4.0, 0.0, [0.0, 0.0]));
        assert!(d.u[0] < 0.0 && d.u[1] > 0.0, "{d:?}");
        // Ahead of the target: less thrust.
        let mut p = pid();
        let d = p.step(&obs(7.0, 0.0, 0.0, [0.0, 0.0]));
        assert!(d.u[1] < 0.0, "{d:?}");
    }

    #[test]
    fn output_respects_the_rate_limits() {
        let mut p = pid();
        let l = ActuatorLimits::default();
        let d = p.step(&obs(0.0, 40.0, 1.0, [0.1, 0.01]));
        assert!(l.is_feasible([0.1, 0.01], d.u), "{d:?}");
    }

    /// Catches integral wind-up: 2000 steps (80 L/U0) far behind the target with the
    /// thrust saturated must not grow the integral's contribution past the thrust limit,
    /// so that once the ship is at the target the thrust leaves the limit within the
    /// time the rate limit needs (a wound-up integral would hold it there for hundreds of
    /// steps).
    #[test]
    fn integral_does_not_wind_up_while_saturated() {
        let gains = PidGains {
            ki_x: 0.01,
            ..PidGains::default()
        };
        let l = ActuatorLimits::default();
        let mut p = Pid::new(gains, l, pid().target, 0.04);
        let mut u = [0.0, 0.0];
        for _ in 0..2000 {
            u = p.step(&obs(-20.0, 0.0, 0.0, u)).u;
        }
        assert_eq!(u[1], l.max_thrust);
        assert!(
            gains.ki_x * p.int_x.abs() <= l.max_thrust + 1e-15,
            "{}",
            p.int_x
        );
        // At the target (along offset 0): the thrust must come off the limit within
        // 2·max/step + a few steps.
        let n = (2.0 * l.max_thrust / l.max_thrust_step) as usize + 5;
        let mut left = false;
        for _ in 0..n {
            u = p.step(&obs(5.0, 0.0, 0.0, u)).u;
            left |= u[1] < l.max_thrust;
        }
        assert!(left, "thrust still saturated: {u:?}");
    }

    /// Catches a feed-forward with the wrong sign or that is not an input: a current
    /// estimate of 0.85 U0 from ahead must ask for less thrust (the ship must go slower
    /// through the water than at U0), 1.0 U0 for none, and no estimate for none.
    #[test]
    fn current_feedforward_sets_the_steady_thrust() {
        let gains = PidGains {
            kff_x: 0.1,
            kp_x: 0.0,
            kd_x: 0.0,
            ki_x: 0.0,
            ..PidGains::default()
        };
        let settle = |est: Option<[f64; 2]>| {
            let mut p = Pid::new(gains, ActuatorLimits::default(), pid().target, 0.04);
            p.set_current_estimate(est);
            let mut u = [0.0, 0.0];
            for _ in 0..20 {
                u = p.step(&obs(5.0, 0.0, 0.0, u)).u;
            }
            u[1]
        };
        assert!((settle(Some([-0.85, 0.0])) - 0.1 * (0.85 - 1.0)).abs() < 1e-12);
        assert!(settle(Some([-1.0, 0.0])).abs() < 1e-12);
        assert_eq!(settle(None), 0.0);
        assert_eq!(settle(Some([f64::NAN, 0.0])), 0.0);
    }

    #[test]
    fn non_finite_observation_holds_and_is_flagged() {
        let mut p = pid();
        let d = p.step(&obs(f64::NAN, 0.0, 0.0, [0.02, 0.0]));
        assert_eq!(d.u, [0.02, 0.0]);
        assert_eq!(d.rejection, rejection::NON_FINITE);
    }
}
