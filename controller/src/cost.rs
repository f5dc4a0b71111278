//! The station-keeping cost Φ of paper eq. (21) and the intermediate heading of eq. (22),
//! generalised to any target position and heading.
//!
//! All quantities are non-dimensional: positions in ship lengths, speeds as fractions of
//! U0, yaw rate r·L/U0, angles in rad. Eq. (22) steers toward the *target line* (the line
//! through the target along the target heading): ψ_d(t) = ψ_t − atan(e/X_ahead), with e
//! the cross-track offset from that line. For the paper's target (heading 0, line y = y_d)
//! this is exactly ψ_d − atan((y_g − y_d)/X_ahead).

use glam::{DMat2, DVec2};
use serde::{Deserialize, Serialize};

/// Outputs are ordered `(x_g, y_g, ψ, u, v, r)`.
pub const X: usize = 0;
/// Index of y_g.
pub const Y: usize = 1;
/// Index of ψ.
pub const PSI: usize = 2;
/// Index of u.
pub const U: usize = 3;
/// Index of v.
pub const V: usize = 4;
/// Index of r.
pub const R: usize = 5;

/// Where to keep station (non-dimensional).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// Ground x (L).
    pub x: f64,
    /// Ground y (L).
    pub y: f64,
    /// Heading (rad).
    pub psi: f64,
}

impl Target {
    /// Along-track and cross-track offsets of a position from the target, in the frame of
    /// the target heading (L).
    pub fn offsets(&self, x: f64, y: f64) -> (f64, f64) {
        // The inverse (transpose) of the rotation by the target heading.
        let d = DMat2::from_angle(self.psi).transpose() * DVec2::new(x - self.x, y - self.y);
        (d.x, d.y)
    }
}

/// Weights of eq. (21) and the look-ahead of eq. (22).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostWeights {
    /// Weight of (ũ − u1)².
    pub c1: f64,
    /// Weight of r̃².
    pub c2: f64,
    /// Weight of (δR(t+dt) − δR(t))².
    pub c3: f64,
    /// L1 rudder-rate weight: λ·|δR(t+dt) − δR(t)| (beyond the paper; 0 = off). Makes
    /// the rudder hold against measurement noise ([`crate::optimiser::minimise_quadratic_l1`]).
    pub c4: f64,
    /// L1 thrust-move weight: λ·|X°(t+dt) − X°(t)| (beyond the paper; 0 = off), the
    /// thrust's counterpart of C4. One thrust step moves the surge speed by only ~1e-4
    /// U0 (the vessel's sensitivity), so without it the one-step optimiser answers any
    /// error of the measured or held surge speed — a speed-log reading's noise is 60×
    /// that — with a full rate-limit thrust move, and the thrust chatters between its
    /// limits ([`crate::optimiser::minimise_quadratic_l1_moves`]).
    pub c5: f64,
    /// Weight of ṽ² (1 in the paper; 0.1 by default here).
    pub cv: f64,
    /// Weight of the heading error (1 in the paper; 5 by default here).
    pub cpsi: f64,
    /// The speed through the water the u-term pulls toward (fraction of U0). The paper
    /// assumes 1 (its current); the keepers set it each step from the current estimate
    /// ([`crate::guidance::Guidance::aim`]).
    pub u1: f64,
    /// The sway speed through the water the ṽ-term pulls toward (fraction of U0); 0 in the
    /// paper, set with `u1` from the current estimate.
    pub v1: f64,
    /// Look-ahead distance X_ahead of eq. (22) (L), away from the station.
    pub x_ahead: f64,
    /// Look-ahead at the station (L); it shrinks from `x_ahead` over the last
    /// `near_zone` L ([`crate::guidance::look_ahead`]).
    pub x_ahead_near: f64,
    /// Distance from the station (L) within which the look-ahead shrinks; 0 = the
    /// paper's constant look-ahead.
    pub near_zone: f64,
    /// Integral action (beyond the paper): rate at which the aim point moves against the
    /// integrated position error (per L/U0); 0 = the paper's cost. See [`StationIntegrator`].
    pub ki: f64,
    /// Position error (L) within which the error is integrated (no wind-up on approach).
    pub ki_zone: f64,
    /// Load-heading rate under weathervane (beyond the paper; rad per L of cross-track
    /// error per L/U0; 0 = off): how fast the heading turns from "into the current" to
    /// "into the total load" ([`crate::guidance::Guidance`]). A steady force or moment
    /// other than the current needs the ship at an angle to the current, which eq. 22
    /// would otherwise buy with a standing cross-track offset of X_ahead·tan(angle).
    pub kb: f64,
    /// Extra heading weight under weathervane while the estimated load turns (beyond
    /// the paper; 0 = off). Cψ becomes Cψ + `cpsi_turn`·a·d²/(d² + `turn_drift`²): d =
    /// |c|·|sin(ψ_t − ψ)| is the sideways drift the ship's misalignment with the
    /// reference heading gives in the estimated current, and a ∈ [0, 1] the guidance's
    /// turn activity, 1 while the estimated load direction turns faster than
    /// [`crate::guidance::TURN_RATE_SCALE`] and decaying over
    /// [`crate::guidance::TURN_MEMORY`] after. A turning current pushes the ship
    /// sideways until it has turned; a stiffer heading loop turns it sooner. In a steady
    /// load a = 0, so the hold and the capability footprint keep Cψ (a Cψ of 15 under
    /// weathervane everywhere lost capability; docs/observer.md, "A turning current").
    pub cpsi_turn: f64,
    /// The sideways drift (U0) at which half of `cpsi_turn` applies.
    pub turn_drift: f64,
    /// Lead (L/U0) of the weathervane heading on the estimated load direction (beyond
    /// the paper; 0 = off): the reference heading is the filtered heading into the load
    /// plus `turn_lead` times the filtered rate at which the estimate turns
    /// ([`crate::guidance::TURN_RATE_TIME_CONSTANT`]; at most
    /// [`crate::guidance::TURN_LEAD_LIMIT`]), so a turning estimate is followed without
    /// the weathervane filter's lag; 0 in a steady load.
    pub turn_lead: f64,
}

impl Default for CostWeights {
    /// Tuned on the two built-in cases with the paper's one-step cost (docs/tuning.md):
    /// the paper's unit weights on ṽ² and the heading error become 0.1 and 5, C2 = 0.2
    /// damps the yaw rate and X_ahead = 10 L makes the approach to the target line
    /// gentle enough not to overshoot it.
    fn default() -> Self {
        Self {
            c1: 0.03,
            c2: 0.2,
            c3: 0.001,
            c4: 0.0,
            c5: 0.0,
            cv: 0.1,
            cpsi: 5.0,
            u1: 1.0,
            v1: 0.0,
            x_ahead: 10.0,
            x_ahead_near: 2.0,
            near_zone: 2.0,
            ki: 0.0,
            ki_zone: 1.0,
            kb: 0.02,
            cpsi_turn: 20.0,
            turn_drift: 0.05,
            turn_lead: 1.5,
        }
    }
}

/// The L1 rudder-rate weight C4 for noisy instruments (GNSS ~1 m, gyro ~0.1°). First
/// chosen (3.5e-4) on a held-out grid (`sweeps/c4-tuning.toml`) as the smallest C4 that
/// kept every held case within twice its noise-free rudder reversals. Re-chosen (4e-4)
/// together with [`NOISY_INSTRUMENTS_C5`] and [`NOISY_INSTRUMENTS_CPSI`] on held-out
/// noisy cases (`scenarios/tuning/*.toml` and `dp-disturbed-noisy`, sensor seeds 21–40
/// and 41–60; never seeds 1–20): without it the rudder reverses 550 times instead of
/// 70 (docs/observer.md, "Noisy hold"). With exact instruments it leaves a dead band
/// (dp-calm 0.19 L at 3e-4), so the default C4 is 0 and [`CostWeights::for_scenario`]
/// switches it on (docs/tuning.md §8).
pub const NOISY_INSTRUMENTS_C4: f64 = 4e-4;

/// The L1 thrust-move weight C5 for noisy instruments: the thrust holds unless the
/// surge-speed and along-track error it answers exceeds roughly 0.01 U0 (the speed
/// log's noise is 0.0065 U0). Chosen on the held-out noisy cases of
/// [`NOISY_INSTRUMENTS_C4`]: 1.5e-5 / 2e-5 / 3e-5 gave thrust total variation 1.76 /
/// 1.65 / 1.23 on `dp-disturbed-noisy` seeds 21–40 (median; 2.46 without), but 3e-5
/// loosened the weaker-current case's hold from 0.040 to 0.048 L.
pub const NOISY_INSTRUMENTS_C5: f64 = 2e-5;

/// The heading weight Cψ for noisy instruments with a rate-of-turn sensor (5 with
/// exact ones). With the dead bands of C4 and C5 the heading loop must be stiffer, or
/// the cross-track error wanders between rudder moves: Cψ 5 / 8 / 12 / 16 gave
/// `dp-disturbed-noisy` seeds 21–40 hold RMS worst 0.036 / 0.030 / 0.024 / 0.024 L, the
/// rudder reversals rising with it (C4 = 4e-4 brings them back: median 66 at Cψ 12).
/// Without a rate-of-turn sensor the yaw rate is estimated from the heading and lags, and
/// a stiffer heading loop oscillates (Cψ 12 on `dp-disturbed-gnss-gyro` seeds 21–40:
/// 0.106 L median against 0.042 at 5, before the observer's yaw model): there
/// [`UNMEASURED_YAW_RATE_CPSI`] applies.
pub const NOISY_INSTRUMENTS_CPSI: f64 = 12.0;

/// The yaw-rate weight C2 without a rate-of-turn sensor (0.2 otherwise): the estimated
/// yaw rate lags the heading, and a lighter weight on it keeps the heading loop from
/// reacting to the lag. Chosen on held-out GNSS + gyro cases (`dp-disturbed-gnss-gyro`
/// seeds 21–40 and `scenarios/tuning/*-gnss-gyro.toml`), before the observer's yaw
/// model: C2 0.2 / 0.15 / 0.1 gave hold RMS medians 0.042 / 0.036 / 0.037, 0.066 / 0.061
/// / 0.068 and 0.121 / 0.112 / 0.114 L; 0.05 lost the heading loop (2.5 L off). With
/// the yaw model 0.15 stays (0.2 doubled the reversals; 0.1 held worse on two cases).
pub const UNMEASURED_YAW_RATE_C2: f64 = 0.15;

/// The heading weight Cψ without a rate-of-turn sensor, with the observer's yaw model:
/// Cψ 5 / 8 / 12 gave `dp-disturbed-gnss-gyro` seeds 21–40 hold RMS median 0.034 /
/// 0.032 / 0.030 L, but the held-out 1.1 U0 oblique case 0.094 / 0.088 / 0.098 (worst
/// 0.145 at 12).
pub const UNMEASURED_YAW_RATE_CPSI: f64 = 8.0;

/// The L1 thrust-move weight C5 without a speed log (the surge speed is then the
/// observer's, from the GNSS fixes, not a log reading): half of
/// [`NOISY_INSTRUMENTS_C5`]. The dead band sized to the log's noise left the thrust
/// answering only large along-track errors, and the along-track error dominated the
/// hold (seed 26 of `dp-disturbed-gnss-gyro`: x RMS 0.034 L against y 0.017). Chosen on
/// held-out GNSS + gyro cases (`dp-disturbed-gnss-gyro` seeds 21–40, checked on 41–60,
/// and `scenarios/tuning/*-gnss-gyro.toml` seeds 21–40), never seeds 1–20: C5 2e-5 /
/// 1e-5 / 5e-6 gave hold RMS median 0.0320 / 0.0279 / 0.0275 L (worst 0.0381 / 0.0331 /
/// 0.0316), weaker-offset 0.0586 / 0.0578 / 0.0564, stronger-oblique 0.0881 / 0.0822 /
/// 0.0814, thrust total variation 1.25 / 1.45 / 1.55 (docs/observer.md).
pub const UNMEASURED_SPEED_C5: f64 = 1e-5;

impl CostWeights {
    /// The default weights for a scenario's instruments: where its `[sensors]` add noise,
    /// C4 = [`NOISY_INSTRUMENTS_C4`], C5 = [`NOISY_INSTRUMENTS_C5`] and, with a
    /// rate-of-turn sensor, Cψ = [`NOISY_INSTRUMENTS_CPSI`]; without one, C2 =
    /// [`UNMEASURED_YAW_RATE_C2`] and Cψ = [`UNMEASURED_YAW_RATE_CPSI`]; without a speed log,
    /// C5 = [`UNMEASURED_SPEED_C5`]. The defaults (C4 = C5 = 0) with exact instruments.
    /// `bench sim`, `bench sweep` and `controller run` all start from this.
    pub fn for_scenario(sc: &shared::Scenario) -> Self {
        let d = Self::default();
        let Some(s) = sc.sensors.as_ref().filter(|s| !s.is_exact()) else {
            return d;
        };
        let noisy = Self {
            c4: NOISY_INSTRUMENTS_C4,
            c5: NOISY_INSTRUMENTS_C5,
            ..d
        };
        let noisy = if s.absent.contains(shared::scenario::instrument::LOG) {
            Self {
                c5: UNMEASURED_SPEED_C5,
                ..noisy
            }
        } else {
            noisy
        };
        if s.absent.contains(shared::scenario::instrument::ROT) {
            Self {
                c2: UNMEASURED_YAW_RATE_C2,
                cpsi: UNMEASURED_YAW_RATE_CPSI,
                ..noisy
            }
        } else {
            Self {
                cpsi: NOISY_INSTRUMENTS_CPSI,
                ..noisy
            }
        }
    }
}

/// Integral action on the station (beyond the paper): a steady current or force that the
/// cost's speed term does not balance leaves a standing position offset. The integrator
/// accumulates the position error (in the target's frame, only within `ki_zone` of the
/// target) and moves the aim point against it, like the integral term of a DP
/// controller's PID; the cost and eq. 22 then use the shifted aim point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StationIntegrator {
    along: f64,
    cross: f64,
}

impl StationIntegrator {
    /// Largest shift of the aim point (L).
    pub const LIMIT: f64 = 2.0;

    /// Integrates the error of position (x, y) over `dt` (L/U0) and returns the aim point.
    pub fn update(&mut self, w: &CostWeights, target: &Target, x: f64, y: f64, dt: f64) -> Target {
        if w.ki <= 0.0 {
            return *target;
        }
        let (along, cross) = target.offsets(x, y);
        if along.hypot(cross) < w.ki_zone {
            let lim = Self::LIMIT / w.ki;
            self.along = (self.along + along * dt).clamp(-lim, lim);
            self.cross = (self.cross + cross * dt).clamp(-lim, lim);
        }
        let shift = DMat2::from_angle(target.psi) * (-w.ki * DVec2::new(self.along, self.cross));
        Target {
            x: target.x + shift.x,
            y: target.y + shift.y,
            psi: target.psi,
        }
    }
}

/// Wraps an angle into (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f64::consts::PI {
        w + t
    } else {
        w
    }
}

/// Eq. (22) on the target line: ψ_t − atan(e / X_ahead).
pub fn intermediate_heading(target: &Target, x: f64, y: f64, x_ahead: f64) -> f64 {
    let (_, cross) = target.offsets(x, y);
    target.psi - (cross / x_ahead).atan()
}

/// Eq. (21): Φ for a predicted output `pred`, intermediate heading `psi_d` and rudder
/// change `d_rudder` (rad).
pub fn phi(w: &CostWeights, target: &Target, psi_d: f64, pred: &[f64; 6], d_rudder: f64) -> f64 {
    let ex = pred[X] - target.x;
    let ey = pred[Y] - target.y;
    let epsi = wrap_pi(pred[PSI] - psi_d);
    let eu = pred[U] - w.u1;
    let ev = pred[V] - w.v1;
    ex * ex
        + ey * ey
        + w.cpsi * epsi * epsi
        + w.c1 * eu * eu
        + w.cv * ev * ev
        + w.c2 * pred[R] * pred[R]
        + w.c3 * d_rudder * d_rudder
        + w.c4 * d_rudder.abs()
}

/// Eq. (21) with every move term: [`phi`] for the rudder change `du[0]` plus the L1
/// thrust move C5·|ΔX°| for `du[1]`.
pub fn phi_moves(
    w: &CostWeights,
    target: &Target,
    psi_d: f64,
    pred: &[f64; 6],
    du: [f64; 2],
) -> f64 {
    phi(w, target, psi_d, pred, du[0]) + w.c5 * du[1].abs()
}

/// A prediction affine in the candidate's change `Δu = u − prev`:
/// `Y(Δu) = free + forced[0]·ΔδR + forced[1]·ΔX°`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AffinePrediction {
    /// The prediction with the command held (`Δu = 0`).
    pub free: [f64; 6],
    /// Its change per unit rudder change and per unit thrust change.
    pub forced: [[f64; 6]; 2],
}

impl AffinePrediction {
    /// The prediction for the change `du`.
    #[inline]
    pub fn at(&self, du: [f64; 2]) -> [f64; 6] {
        let mut y = self.free;
        for (l, yl) in y.iter_mut().enumerate() {
            *yl += self.forced[0][l] * du[0] + self.forced[1][l] * du[1];
        }
        y
    }
}

/// Φ as a quadratic in `Δu`: `Φ(Δu) = c + 2 g·Δu + Δu·H Δu`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadraticModel {
    /// Hessian / 2 (symmetric positive semi-definite).
    pub h: DMat2,
    /// Gradient / 2 at `Δu = 0`.
    pub g: DVec2,
    /// Φ at `Δu = 0`.
    pub c: f64,
}

impl QuadraticModel {
    /// The model's value at `du`.
    #[inline]
    pub fn value(&self, du: DVec2) -> f64 {
        self.c + 2.0 * self.g.dot(du) + du.dot(self.h * du)
    }
}

/// Eq. (21) for an affine prediction is exactly a quadratic in the command's change (a
/// weighted sum of squared affine residuals plus C3·ΔδR²), as long as the heading error
/// does not cross ±π within the step: the heading residual is wrapped at `Δu = 0` and
/// taken as affine from there. This is the model [`crate::optimiser::Search::Exact`]
/// minimises.
pub fn quadratic_model(
    w: &CostWeights,
    target: &Target,
    psi_d: f64,
    a: &AffinePrediction,
) -> QuadraticModel {
    let f = &a.free;
    let r = [
        f[X] - target.x,
        f[Y] - target.y,
        wrap_pi(f[PSI] - psi_d),
        f[U] - w.u1,
        f[V] - w.v1,
        f[R],
    ];
    let wt = [1.0, 1.0, w.cpsi, w.c1, w.cv, w.c2];
    let mut h = DMat2::from_cols(DVec2::new(w.c3, 0.0), DVec2::ZERO);
    let mut g = DVec2::ZERO;
    let mut c = 0.0;
    for l in 0..6 {
        let b = DVec2::new(a.forced[0][l], a.forced[1][l]);
        let wb = wt[l] * b;
        // H += w·b·bᵀ (symmetric outer product, column-major).
        h += DMat2::from_cols(wb * b.x, wb * b.y);
        g += wb * r[l];
        c += wt[l] * r[l] * r[l];
    }
    QuadraticModel { h, g, c }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn integrator_moves_the_aim_point_against_a_standing_offset() {
        let w = CostWeights {
            ki: 0.1,
            ..CostWeights::default()
        };
        let t = Target {
            x: 5.0,
            y: 0.0,
            psi: 0.0,
        };
        let mut i = StationIntegrator::default();
        // The ship sits 0.3 L ahead and 0.2 L to starboard of the target for 10 L/U0.
        let mut aim = t;
        for _ in 0..250 {
            aim = i.update(&w, &t, 5.3, 0.2, 0.04);
        }
        assert!((aim.x - (5.0 - 0.1 * 0.3 * 10.0)).abs() < 1e-9, "{aim:?}");
        assert!((aim.y - (0.0 - 0.1 * 0.2 * 10.0)).abs() < 1e-9, "{aim:?}");
        // Far from the target nothing is integrated; ki = 0 is the paper's cost.
        let mut j = StationIntegrator::default();
        assert_eq!(j.update(&w, &t, 0.0, 4.0, 0.04), t);
        let off = CostWeights { ki: 0.0, ..w };
        assert_eq!(
            StationIntegrator::default().update(&off, &t, 5.3, 0.2, 0.04),
            t
        );
    }

    #[test]
    fn wrap_keeps_angles_in_half_open_interval() {
        for (a, e) in [
            (0.0, 0.0),
            (PI, PI),
            (-PI, PI),
            (3.0 * PI, PI),
            (7.0, 7.0 - 2.0 * PI),
        ] {
            assert!((wrap_pi(a) - e).abs() < 1e-12, "{a} → {}", wrap_pi(a));
        }
    }

    #[test]
    fn intermediate_heading_matches_eq22_for_the_papers_target() {
        let t = Target {
            x: 5.0,
            y: 0.0,
            psi: 0.0,
        };
        let psi_d = intermediate_heading(&t, 0.0, 4.0, 4.0);
        assert!((psi_d - -(4.0f64 / 4.0).atan()).abs() < 1e-15);
        // Ship to starboard of the line steers to port (negative heading), and vice versa.
        assert!(intermediate_heading(&t, 1.0, -2.0, 4.0) > 0.0);
    }

    #[test]
    fn intermediate_heading_follows_a_rotated_target_line() {
        // Target heading 90° (+y): a ship at larger x is to port of the line... offset
        // e = −(x − x_t)·1 < 0 → steer to starboard of 90°.
        let t = Target {
            x: 0.0,
            y: 0.0,
            psi: PI / 2.0,
        };
        let psi_d = intermediate_heading(&t, 1.0, 0.0, 4.0);
        assert!(
            (psi_d - (PI / 2.0 + (0.25f64).atan())).abs() < 1e-12,
            "{psi_d}"
        );
    }

    #[test]
    fn cost_is_zero_at_the_target_and_grows_with_each_term() {
        let w = CostWeights::default();
        let t = Target {
            x: 5.0,
            y: 0.0,
            psi: 0.0,
        };
        let at = [5.0, 0.0, 0.0, w.u1, 0.0, 0.0];
        assert_eq!(phi(&w, &t, 0.0, &at, 0.0), 0.0);
        for i in 0..6 {
            let mut p = at;
            p[i] += 0.1;
            assert!(phi(&w, &t, 0.0, &p, 0.0) > 0.0, "term {i}");
        }
        assert!(phi(&w, &t, 0.0, &at, 0.01) > 0.0);
        // Heading error wraps: 2π − ε is a small error.
        let mut p = at;
        p[PSI] = 2.0 * PI - 0.01;
        assert!(phi(&w, &t, 0.0, &p, 0.0) < 2e-4 * w.cpsi);
    }
}
