//! The environment acting on the ship: a uniform current and external disturbances.
//!
//! Disturbances are force/moment harmonics in the prime system (paper eq. 23,
//! generalised to a list), scaled on the service speed U0 so that their dimensional
//! size does not depend on how fast the ship happens to go; time in them is
//! non-dimensional (t·U0/L).

use crate::model::{Disturbance, ShipState};
pub use shared::scenario::Harmonic;
use shared::{Scenario, Units};

/// Current and disturbances.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Environment {
    /// Current velocity in the ground frame (m/s): (toward +x, toward +y).
    pub current_mps: [f64; 2],
    /// Disturbance harmonics.
    pub disturbances: Vec<Harmonic>,
    /// Later current changes: from time (s) on, the current is this (m/s).
    pub current_changes: Vec<(f64, [f64; 2])>,
}

fn current_vector(units: Units, speed: f64, direction_deg: f64) -> [f64; 2] {
    let (s, c) = direction_deg.to_radians().sin_cos();
    let v = units.speed_to_si(speed);
    [v * c, v * s]
}

impl Environment {
    /// No current, no disturbance (manoeuvring trials).
    pub fn calm() -> Self {
        Self::default()
    }

    /// A current of `speed` (fraction of U0) flowing toward `direction_deg`
    /// (0 = +x, 90 = +y).
    pub fn with_current(mut self, units: Units, speed: f64, direction_deg: f64) -> Self {
        self.current_mps = current_vector(units, speed, direction_deg);
        self
    }

    /// Adds disturbance harmonics.
    pub fn with_disturbances(mut self, h: &[Harmonic]) -> Self {
        self.disturbances.extend_from_slice(h);
        self
    }

    /// The environment of a scenario.
    pub fn from_scenario(sc: &Scenario, units: Units) -> Self {
        let mut env = Self::calm()
            .with_current(units, sc.current.speed, sc.current.direction_deg)
            .with_disturbances(&sc.disturbance);
        let steady: Vec<Harmonic> = sc.force.iter().map(|f| f.as_harmonic()).collect();
        env = env.with_disturbances(&steady);
        env.current_changes = sc
            .current_change
            .iter()
            .map(|c| {
                (
                    units.time_to_si(c.t),
                    current_vector(units, c.speed, c.direction_deg),
                )
            })
            .collect();
        env
    }

    /// The current in force at time `t_s` (s).
    pub fn current_at(&self, t_s: f64) -> [f64; 2] {
        self.current_changes
            .iter()
            .rev()
            .find(|(t, _)| *t <= t_s)
            .map_or(self.current_mps, |(_, c)| *c)
    }

    /// Total disturbance at non-dimensional time `t_nd`.
    pub fn disturbance(&self, t_nd: f64) -> Disturbance {
        let mut d = Disturbance {
            x: 0.0,
            y: 0.0,
            n: 0.0,
        };
        for h in &self.disturbances {
            let s = (h.omega * t_nd + h.phase_rad).sin();
            d.x += h.fx * s;
            d.y += h.fy * s;
            d.n += h.mz * s;
        }
        d
    }
}

/// The ship's state at t = 0 of a scenario (SI).
pub fn initial_state(sc: &Scenario, units: Units) -> ShipState {
    let i = &sc.initial;
    ShipState {
        x: units.length_to_si(i.x),
        y: units.length_to_si(i.y),
        psi: i.psi_deg.to_radians(),
        du: units.speed_to_si(i.u - 1.0),
        v: units.speed_to_si(i.v),
        r: units.yaw_rate_to_si(i.r),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq23_values_at_a_known_time() {
        let env = Environment::calm().with_disturbances(&shared::scenario::paper_eq23());
        let t = 0.7f64;
        let s1 = t.sin();
        let s2 = (2.0 * t + std::f64::consts::FRAC_PI_6).sin();
        let d = env.disturbance(t);
        assert!((d.x - (1e-4 * s1 + 2e-4 * s2)).abs() < 1e-18);
        assert!((d.y - (2e-4 * s1 + 4e-4 * s2)).abs() < 1e-18);
        assert!((d.n - (5e-5 * s1 + 1e-4 * s2)).abs() < 1e-18);
    }

    #[test]
    fn current_changes_take_effect_at_their_time() {
        let u = Units::new(160.93, 7.7175);
        let mut sc = Scenario::builtin("dp-calm").unwrap();
        sc.current_change.push(shared::scenario::CurrentChange {
            t: 10.0,
            speed: 0.5,
            direction_deg: 90.0,
        });
        let e = Environment::from_scenario(&sc, u);
        let before = e.current_at(u.time_to_si(9.99));
        let after = e.current_at(u.time_to_si(10.0));
        assert!((before[0] + 7.7175).abs() < 1e-12, "{before:?}");
        assert!(
            after[0].abs() < 1e-12 && (after[1] - 3.85875).abs() < 1e-12,
            "{after:?}"
        );
    }

    #[test]
    fn current_direction_is_where_the_water_goes() {
        let u = Units::new(160.93, 7.7175);
        let e = Environment::calm().with_current(u, 1.0, 180.0);
        assert!((e.current_mps[0] + 7.7175).abs() < 1e-12 && e.current_mps[1].abs() < 1e-12);
        let e = Environment::calm().with_current(u, 0.5, 90.0);
        assert!(e.current_mps[0].abs() < 1e-12 && (e.current_mps[1] - 3.85875).abs() < 1e-12);
    }
}
