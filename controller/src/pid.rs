//! A conventional station-keeping PID, the baseline the paper claims to beat.
//!
//! Heading: the same line-of-sight guidance as eq. (22) gives the desired heading, and a
//! PID on the heading error (derivative on the measured yaw rate) drives the rudder.
//! Surge: a PID on the along-track offset from the target (derivative from the change of
//! that offset per step, since the current is unknown) drives the thrust. Both outputs
//! are clamped into the same feasible box as the optimiser's, with conditional
//! integration against wind-up.

use serde::{Deserialize, Serialize};
use shared::sample::{rejection, Mode};

use crate::cost::{intermediate_heading, wrap_pi, Target, PSI, R, X, Y};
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
}

impl Default for PidGains {
    fn default() -> Self {
        Self {
            kp_psi: 2.0,
            kd_psi: 4.0,
            ki_psi: 0.05,
            kp_x: 0.05,
            kd_x: 0.3,
            ki_x: 0.002,
            x_ahead: 4.0,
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
        }
    }
}

impl StationKeeper for Pid {
    fn name(&self) -> &'static str {
        "pid"
    }

    fn step(&mut self, obs: &Observation) -> Decision {
        if !is_finite(obs) {
            return Decision::hold(obs.applied, Mode::Hold, rejection::NON_FINITE);
        }
        let g = &self.gains;
        let y = &obs.y;
        let psi_d = intermediate_heading(&self.target, y[X], y[Y], g.x_ahead);
        let e_psi = wrap_pi(psi_d - y[PSI]);
        let (along, _) = self.target.offsets(y[X], y[Y]);
        let along_rate = self.last_along.map_or(0.0, |a| (along - a) / self.dt);
        self.last_along = Some(along);
        let b = self.limits.feasible_box(obs.applied);
        let rudder_raw = g.kp_psi * e_psi - g.kd_psi * y[R] + g.ki_psi * self.int_psi;
        let thrust_raw = -g.kp_x * along - g.kd_x * along_rate - g.ki_x * self.int_x;
        let rudder = rudder_raw.clamp(b[0].0, b[0].1);
        let thrust = thrust_raw.clamp(b[1].0, b[1].1);
        // Conditional integration: only while the output is not held at a limit.
        if rudder == rudder_raw {
            self.int_psi += e_psi * self.dt;
        }
        if thrust == thrust_raw {
            self.int_x += along * self.dt;
        }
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

    #[test]
    fn non_finite_observation_holds_and_is_flagged() {
        let mut p = pid();
        let d = p.step(&obs(f64::NAN, 0.0, 0.0, [0.02, 0.0]));
        assert_eq!(d.u, [0.02, 0.0]);
        assert_eq!(d.rejection, rejection::NON_FINITE);
    }
}
