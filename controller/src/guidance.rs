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
    integrator: StationIntegrator,
    dt: f64,
}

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
            integrator: StationIntegrator::default(),
            dt,
        }
    }

    /// Forgets the current estimate, the weathervane heading and the integrator (a new
    /// state source); keeps the station, mode and settings.
    pub fn reset(&mut self) {
        self.estimator.reset();
        self.heading = None;
        self.load_heading = 0.0;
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
                Some(h) => wrap_pi(h + self.load_heading),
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
                let a = (self.dt / WEATHERVANE_TIME_CONSTANT).min(1.0);
                self.heading = Some(wrap_pi(start + a * wrap_pi(e.heading_into() - start)));
            }
        }
    }

    /// The aim for the step whose observation `y` has just been [`observe`](Self::observe)d.
    pub fn aim(&mut self, w: &CostWeights, y: &[f64; 6]) -> Aim {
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
        Aim {
            target,
            psi_d,
            weights: CostWeights { u1, v1, ..*w },
            current,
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
