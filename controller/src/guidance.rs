//! Guidance: what the cost of eq. 21 aims at each step — the target frame, the
//! intermediate heading of eq. 22, and the speed through the water that holds the ship
//! still in the estimated current (in place of the paper's assumed u1 = 1).
//!
//! The target is a position and a heading mode:
//!
//! * [`HeadingMode::Fixed`]: the scenario's heading; the target line runs through the
//!   target along it, in any direction (eq. 22 in the target's frame).
//! * [`HeadingMode::Weathervane`]: the heading into the estimated current, as DP systems
//!   choose it for a ship without a lateral thruster: only there can rudder and propeller
//!   alone hold the ship still (ground speed zero needs no sway through the water). The
//!   heading follows the estimate through a first-order filter
//!   ([`WEATHERVANE_TIME_CONSTANT`]) once the estimate is certain enough; until then the
//!   ship keeps the heading it started with.
//!
//! [`Guidance`] is shared by `arma` and the `exact` baseline, so both see the same
//! estimate and aim at the same point. It allocates nothing.

use serde::{Deserialize, Serialize};

use crate::cost::{intermediate_heading, wrap_pi, CostWeights, StationIntegrator, Target, PSI};
use crate::estimator::{CurrentEstimate, CurrentEstimator, EstimatorConfig};

/// How the target heading is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingMode {
    /// The target's own heading.
    #[default]
    Fixed,
    /// Into the estimated current.
    Weathervane,
}

/// Time constant (L/U0) with which the weathervane heading follows the estimate.
/// 0.5: after a current change the ship is pushed sideways until it has turned, so the
/// lag costs offset (current-change: 2 → 0.5 cut the hold RMS 0.079 → 0.050 L).
pub const WEATHERVANE_TIME_CONSTANT: f64 = 0.5;

/// The estimate's per-axis standard deviation (U0) below which the weathervane heading
/// follows it, and the least current speed (U0) that defines a direction.
pub const WEATHERVANE_MIN_SIGMA: f64 = 0.05;
/// See [`WEATHERVANE_MIN_SIGMA`].
pub const WEATHERVANE_MIN_SPEED: f64 = 0.05;

/// What the cost aims at in one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aim {
    /// The target (position, possibly moved by the integrator; heading as chosen).
    pub target: Target,
    /// Intermediate heading of eq. 22.
    pub psi_d: f64,
    /// The weights with `u1` and `v1` set to the speed through the water that holds the
    /// ship still over ground at the measured heading in the estimated current.
    pub weights: CostWeights,
    /// The current estimate behind them.
    pub current: CurrentEstimate,
}

/// Target frame, heading choice and current estimate of one station keeper.
#[derive(Debug, Clone)]
pub struct Guidance {
    station: Target,
    mode: HeadingMode,
    estimator: CurrentEstimator,
    heading: Option<f64>,
    load_heading: f64,
    /// The last heading into the estimated current the weathervane filter followed.
    into_last: Option<f64>,
    /// Filtered rate (rad per L/U0) at which that heading turns.
    into_rate: f64,
    /// The lead (L/U0) applied to `into_rate` in the target heading (the weights' `turn_lead`).
    lead: f64,
    integrator: StationIntegrator,
    dt: f64,
    /// How recently the estimated load turned: 1 while it turns faster than
    /// [`TURN_RATE_SCALE`], decaying over [`TURN_MEMORY`] after (see [`CostWeights::cpsi_turn`]).
    turn_activity: f64,
}

/// Time constant (L/U0) of the filter on the rate at which the estimated load direction
/// turns (the signal of [`CostWeights::turn_lead`]).
pub const TURN_RATE_TIME_CONSTANT: f64 = 0.5;

/// Rate (rad per L/U0) at which the estimated load direction counts as turning: the
/// turn activity is `rate² / (rate² + TURN_RATE_SCALE²)` (0.01–0.05 gave the held-out
/// turns within 0.005 L of each other; docs/observer.md).
pub const TURN_RATE_SCALE: f64 = 0.02;

/// How long (L/U0) the turn activity lasts after the estimate stops turning (a linear
/// decay of 1/TURN_MEMORY per L/U0 of the latest peak): the ship is still turning and
/// returning after the estimate has settled (3 / 5 / 10 gave the same held-out turns
/// within 0.006 L). In a steady load it is 0 by the hold, so the stiffer heading loop
/// never touches the capability footprint (docs/observer.md).
pub const TURN_MEMORY: f64 = 5.0;

/// Largest lead (rad) [`CostWeights::turn_lead`] may add to the weathervane heading (20°).
pub const TURN_LEAD_LIMIT: f64 = 0.35;

/// Ground speed (U0) below which the ship counts as still for the load-heading
/// integrator (picked on held-out force cases: 0.005 left offsets of 0.011–0.014 L,
/// 0.05 let a current change wind it up; docs/observer.md).
pub const LOAD_HEADING_STILL: f64 = 0.02;

/// Largest angle (rad) between the heading into the current and the heading into the
/// total load that the load-heading integrator may learn (30°).
pub const LOAD_HEADING_LIMIT: f64 = 0.52;

impl Guidance {
    /// Guidance to `station` (its `psi` is used by [`HeadingMode::Fixed`]) with control
    /// step `dt` (L/U0).
    pub fn new(station: Target, mode: HeadingMode, estimator: EstimatorConfig, dt: f64) -> Self {
        Self {
            station,
            mode,
            estimator: CurrentEstimator::new(estimator, dt),
            heading: None,
            load_heading: 0.0,
            into_last: None,
            into_rate: 0.0,
            lead: 0.0,
            integrator: StationIntegrator::default(),
            dt,
            turn_activity: 0.0,
        }
    }

    /// Forgets the current estimate, the weathervane heading and the integrator (a new
    /// state source); keeps the station, mode and settings.
    pub fn reset(&mut self) {
        self.estimator.reset();
        self.heading = None;
        self.load_heading = 0.0;
        self.into_last = None;
        self.into_rate = 0.0;
        self.turn_activity = 0.0;
        self.integrator = StationIntegrator::default();
    }

    /// The station as configured.
    pub fn station(&self) -> &Target {
        &self.station
    }

    /// The heading mode.
    pub fn mode(&self) -> HeadingMode {
        self.mode
    }

    /// The current estimator.
    pub fn estimator(&self) -> &CurrentEstimator {
        &self.estimator
    }

    /// The target heading in use (rad): the fixed one, or the weathervane heading (into
    /// the current, turned by the learnt [`load_heading`](Self::load_heading)).
    pub fn target_heading(&self) -> f64 {
        match self.mode {
            HeadingMode::Fixed => self.station.psi,
            HeadingMode::Weathervane => match self.heading {
                Some(h) => wrap_pi(
                    h + self.load_heading
                        + (self.lead * self.into_rate).clamp(-TURN_LEAD_LIMIT, TURN_LEAD_LIMIT),
                ),
                None => self.station.psi,
            },
        }
    }

    /// The angle (rad) between the heading into the current and the heading into the
    /// total load, learnt under weathervane from the cross-track error at the station.
    ///
    /// A rudder-and-propeller ship holds still against a steady side force or yaw moment
    /// only at an angle β to the current: the sway through the water the current then
    /// gives (`v1`, exact kinematics at any heading) makes the hydrodynamic force that
    /// balances the load. With the heading into the current alone, eq. 22 reaches that
    /// angle only through a standing cross-track offset e = X_ahead·tan β (0.05 L for a
    /// 3e-4 side force). The integrator `β += −kb·e·dt`, active within `ki_zone` of the
    /// station once the weathervane heading is set, moves the reference heading until e
    /// is zero: the steady load's third axis (sway force and yaw moment together),
    /// estimated in the one quantity the controller can act on. Bounded by
    /// [`LOAD_HEADING_LIMIT`]; 0 in [`HeadingMode::Fixed`] (a fixed heading cannot
    /// turn into the load).
    pub fn load_heading(&self) -> f64 {
        self.load_heading
    }

    /// Updates the estimate with the observed outputs only (a step that does not
    /// optimise, e.g. while the predictor warms up, still measures the drift).
    pub fn observe(&mut self, y: &[f64; 6]) {
        self.estimator.update(y);
        if self.mode == HeadingMode::Weathervane {
            let start = *self.heading.get_or_insert(y[PSI]);
            let e = self.estimator.estimate();
            if self.estimator.sigma() < WEATHERVANE_MIN_SIGMA && e.speed > WEATHERVANE_MIN_SPEED {
                let into = e.heading_into();
                let a = (self.dt / WEATHERVANE_TIME_CONSTANT).min(1.0);
                self.heading = Some(wrap_pi(start + a * wrap_pi(into - start)));
                if let Some(last) = self.into_last {
                    let raw = wrap_pi(into - last) / self.dt;
                    let ar = (self.dt / TURN_RATE_TIME_CONSTANT).min(1.0);
                    self.into_rate += ar * (raw - self.into_rate);
                }
                let r2 = self.into_rate * self.into_rate;
                let now = r2 / (r2 + TURN_RATE_SCALE * TURN_RATE_SCALE);
                let decay = (1.0 - self.dt / TURN_MEMORY).max(0.0);
                self.turn_activity = now.max(self.turn_activity * decay);
                self.into_last = Some(into);
            }
        }
    }

    /// The aim for the step whose observation `y` has just been [`observe`](Self::observe)d.
    pub fn aim(&mut self, w: &CostWeights, y: &[f64; 6]) -> Aim {
        self.lead = if self.mode == HeadingMode::Weathervane {
            w.turn_lead
        } else {
            0.0
        };
        if self.mode == HeadingMode::Weathervane && self.heading.is_some() && w.kb > 0.0 {
            let line = Target {
                psi: self.target_heading(),
                ..self.station
            };
            let (along, cross) = line.offsets(y[0], y[1]);
            // Only while the ship is still over ground: a ship being pushed off (a new
            // current the estimate has not caught, a gust) is a transient, not a steady
            // load, and integrating it winds the heading up for 1/(kb·X_ahead) L/U0.
            let c = self.estimator.estimate().velocity();
            let (s, co) = y[PSI].sin_cos();
            let ground = [co * y[3] - s * y[4] + c[0], s * y[3] + co * y[4] + c[1]];
            let still = ground[0].hypot(ground[1]) < LOAD_HEADING_STILL;
            if still && along.hypot(cross) < w.ki_zone {
                self.load_heading = (self.load_heading - w.kb * cross * self.dt)
                    .clamp(-LOAD_HEADING_LIMIT, LOAD_HEADING_LIMIT);
            }
        }
        let station = Target {
            psi: self.target_heading(),
            ..self.station
        };
        let target = self.integrator.update(w, &station, y[0], y[1], self.dt);
        let psi_d = intermediate_heading(&target, y[0], y[1], look_ahead(w, &target, y));
        let current = self.estimator.estimate();
        // At the target heading: the speed the ship must hold once there. (At the
        // measured heading the sway reference follows every heading error and loosens
        // the paper cases' hold: 0.016 / 0.019 L against 0.011 / 0.015; docs/tuning.md §8.)
        let (u1, v1) = current.holding_water_speed(target.psi);
        let cpsi = w.cpsi + self.turn_weight(w, &current, target.psi, y[PSI]);
        Aim {
            target,
            psi_d,
            weights: CostWeights { u1, v1, cpsi, ..*w },
            current,
        }
    }

    /// The extra heading weight of [`CostWeights::cpsi_turn`] at heading `psi` with the
    /// reference heading `psi_t` in the estimated `current`: 0 in [`HeadingMode::Fixed`].
    fn turn_weight(&self, w: &CostWeights, current: &CurrentEstimate, psi_t: f64, psi: f64) -> f64 {
        if self.mode != HeadingMode::Weathervane || w.cpsi_turn <= 0.0 {
            return 0.0;
        }
        let d = current.speed * wrap_pi(psi_t - psi).sin().abs();
        let (d2, h2) = (d * d, w.turn_drift * w.turn_drift);
        if d2 + h2 > 0.0 {
            self.turn_activity * w.cpsi_turn * d2 / (d2 + h2)
        } else {
            0.0
        }
    }
}

/// The look-ahead of eq. 22 at the ship's position `y`: `x_ahead` far from the station
/// (a gentle approach that does not overshoot the target line), shrinking linearly to
/// `x_ahead_near` at the station over the last `near_zone` L, so a sideways offset near
/// the station is corrected in a few L/U0 instead of `x_ahead`/U (a rudder-only ship
/// corrects a lateral offset only by turning across the current).
pub fn look_ahead(w: &CostWeights, target: &Target, y: &[f64; 6]) -> f64 {
    let near = w.x_ahead_near.min(w.x_ahead);
    if w.near_zone <= 0.0 {
        return w.x_ahead;
    }
    let dist = (y[0] - target.x).hypot(y[1] - target.y);
    near + (w.x_ahead - near) * (dist / w.near_zone).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn still_ship(psi: f64) -> [f64; 6] {
        [0.0, 0.0, psi, 0.0, 0.0, 0.0]
    }

    /// Catches a weathervane heading that points with the current instead of into it,
    /// that never leaves the start heading, or that jumps instead of turning smoothly.
    #[test]
    fn weathervane_turns_into_the_estimated_current() {
        let t = Target {
            x: 0.0,
            y: 0.0,
            psi: 0.0,
        };
        let mut g = Guidance::new(
            t,
            HeadingMode::Weathervane,
            EstimatorConfig::default(),
            0.04,
        );
        // A ship at rest through the water drifting with a current toward −y (from +y):
        // into it is +90°.
        let x = 0.0;
        let mut y = 0.0;
        // It starts at the ship's heading.
        let mut last = 0.3;
        for k in 0..800 {
            let mut obs = still_ship(0.3);
            obs[0] = x;
            obs[1] = y;
            g.observe(&obs);
            let h = g.target_heading();
            assert!(wrap_pi(h - last).abs() < 0.15, "step {k}: {last} → {h}");
            last = h;
            y -= 0.04 * 0.5;
        }
        assert!(
            (g.target_heading() - PI / 2.0).abs() < 0.01,
            "{}",
            g.target_heading()
        );
        let a = g.aim(&CostWeights::default(), &still_ship(PI / 2.0));
        // Heading into a 0.5 U0 current: hold 0.5 U0 ahead through the water, no sway.
        assert!((a.weights.u1 - 0.5).abs() < 0.01, "{:?}", a.weights);
        assert!(a.weights.v1.abs() < 0.01, "{:?}", a.weights);
        assert!((a.target.psi - PI / 2.0).abs() < 0.01);
    }

    /// Catches the turn stiffening or the lead acting in a steady current (they would
    /// cost the hold and the capability footprint), not acting while the estimate turns,
    /// or acting under a fixed heading: a ship drifting in a steady current gets Cψ and
    /// the heading into the current exactly, even pointing 6° off it; after the current turns 20° the target
    /// heading leads the unled one toward the new current and Cψ rises while the ship
    /// still points the old way; long after the turn both are back.
    #[test]
    fn a_turning_current_stiffens_and_leads_the_heading_only_while_it_turns() {
        let t = Target {
            x: 0.0,
            y: 0.0,
            psi: 0.0,
        };
        let w = CostWeights::default();
        let unled = CostWeights {
            turn_lead: 0.0,
            ..w
        };
        let dt = 0.04;
        let mut led = Guidance::new(t, HeadingMode::Weathervane, EstimatorConfig::default(), dt);
        let mut plain = led.clone();
        // A ship still through the water at heading 0 drifting with a 1.0 U0 current
        // toward −x (from ahead), turning at step 1500 to flow toward 200° (from 20°).
        let (mut x, mut y) = (0.0, 0.0);
        let mut cur = [-1.0, 0.0];
        let mut turned = None;
        for k in 0..4000 {
            if k == 1500 {
                let a = 200f64.to_radians();
                cur = [a.cos(), a.sin()];
            }
            let obs = [x, y, 0.0, 0.0, 0.0, 0.0];
            led.observe(&obs);
            plain.observe(&obs);
            let a_led = led.aim(&w, &obs);
            let a_plain = plain.aim(&unled, &obs);
            if k == 1499 {
                // Steady: no stiffening, no lead.
                assert_eq!(a_led.weights.cpsi, w.cpsi, "{:?}", a_led.weights);
                assert!((a_led.target.psi - a_plain.target.psi).abs() < 1e-9);
                assert!(a_led.target.psi.abs() < 1e-3, "{}", a_led.target.psi);
                // Nor when the ship points 6° off a steady current (a gust, the
                // disturbances of a hold): the stiffening needs the load to turn.
                let off = [x, y, 0.1, 0.0, 0.0, 0.0];
                assert_eq!(led.clone().aim(&w, &off).weights.cpsi, w.cpsi);
            }
            if k == 1500 + 25 {
                turned = Some((a_led, a_plain));
            }
            if k == 3999 {
                assert!(a_led.weights.cpsi - w.cpsi < 1e-6, "{:?}", a_led.weights);
                assert!((a_led.target.psi - 20f64.to_radians()).abs() < 1e-3);
            }
            x += dt * cur[0];
            y += dt * cur[1];
        }
        let (a_led, a_plain) = turned.expect("recorded");
        // 1 L/U0 after the turn: ahead of the unled heading toward +20°, and stiffer.
        assert!(
            a_led.target.psi > a_plain.target.psi + 0.02,
            "led {} unled {}",
            a_led.target.psi,
            a_plain.target.psi
        );
        assert!(
            a_led.weights.cpsi > w.cpsi + 0.5 * w.cpsi_turn,
            "{:?}",
            a_led.weights
        );
        // A fixed heading is never stiffened.
        let mut fixed = Guidance::new(t, HeadingMode::Fixed, EstimatorConfig::default(), dt);
        let obs = [0.0, 0.3, 0.3, 0.0, 0.0, 0.0];
        fixed.observe(&obs);
        assert_eq!(fixed.aim(&w, &obs).weights.cpsi, w.cpsi);
    }

    /// Catches a look-ahead that does not shrink near the station or changes the approach.
    #[test]
    fn look_ahead_shrinks_near_the_station_only() {
        let w = CostWeights::default();
        let t = Target {
            x: 5.0,
            y: 0.0,
            psi: 0.0,
        };
        let at = |x: f64, y: f64| look_ahead(&w, &t, &[x, y, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(at(0.0, 4.0), w.x_ahead);
        assert_eq!(at(5.0, 0.0), w.x_ahead_near);
        let mid = at(5.0, 0.5 * w.near_zone);
        assert!(
            (mid - 0.5 * (w.x_ahead + w.x_ahead_near)).abs() < 1e-12,
            "{mid}"
        );
        let off = CostWeights {
            near_zone: 0.0,
            ..w
        };
        assert_eq!(
            look_ahead(&off, &t, &[5.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            w.x_ahead
        );
    }

    /// Catches the fixed mode being moved by the estimate.
    #[test]
    fn fixed_heading_stays() {
        let t = Target {
            x: 1.0,
            y: 2.0,
            psi: 0.4,
        };
        let mut g = Guidance::new(t, HeadingMode::Fixed, EstimatorConfig::default(), 0.04);
        for k in 0..200 {
            g.observe(&[0.0, -0.02 * k as f64, 0.0, 0.0, 0.0, 0.0]);
        }
        assert_eq!(g.target_heading(), 0.4);
        let a = g.aim(&CostWeights::default(), &[1.0, 2.0, 0.4, 0.0, 0.0, 0.0]);
        assert_eq!(a.target, t);
    }
}
