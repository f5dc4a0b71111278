//! The environment acting on the ship: a uniform current and external disturbances.
//!
//! Disturbances are force/moment harmonics in the prime system (paper eq. 23,
//! generalised to a list), scaled on the service speed U0 so that their dimensional
//! size does not depend on how fast the ship happens to go; time in them is
//! non-dimensional (t·U0/L).

use serde::{Deserialize, Serialize};

use crate::model::Disturbance;
use shared::Units;

/// One disturbance harmonic: F = amplitude · sin(ω·t' + φ) on each axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    /// Surge force amplitude (prime).
    pub fx: f64,
    /// Sway force amplitude (prime).
    pub fy: f64,
    /// Yaw moment amplitude (prime).
    pub mz: f64,
    /// Angular frequency (rad per non-dimensional time unit).
    pub omega: f64,
    /// Phase (rad).
    #[serde(default)]
    pub phase_rad: f64,
}

/// Current and disturbances.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Environment {
    /// Current velocity in the ground frame (m/s): (toward +x, toward +y).
    pub current_mps: [f64; 2],
    /// Disturbance harmonics.
    pub disturbances: Vec<Harmonic>,
}

impl Environment {
    /// No current, no disturbance (manoeuvring trials).
    pub fn calm() -> Self {
        Self::default()
    }

    /// A current of `speed` (fraction of U0) flowing toward `direction_deg`
    /// (0 = +x, 90 = +y).
    pub fn with_current(mut self, units: Units, speed: f64, direction_deg: f64) -> Self {
        let (s, c) = direction_deg.to_radians().sin_cos();
        let v = units.speed_to_si(speed);
        self.current_mps = [v * c, v * s];
        self
    }

    /// Adds disturbance harmonics.
    pub fn with_disturbances(mut self, h: &[Harmonic]) -> Self {
        self.disturbances.extend_from_slice(h);
        self
    }

    /// The paper's eq. (23): ω1 = 1, ω2 = 2, the second term phased by π/6.
    pub fn paper_eq23() -> [Harmonic; 2] {
        [
            Harmonic {
                fx: 0.0001,
                fy: 0.0002,
                mz: 0.00005,
                omega: 1.0,
                phase_rad: 0.0,
            },
            Harmonic {
                fx: 0.0002,
                fy: 0.0004,
                mz: 0.0001,
                omega: 2.0,
                phase_rad: std::f64::consts::FRAC_PI_6,
            },
        ]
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq23_values_at_a_known_time() {
        let env = Environment::calm().with_disturbances(&Environment::paper_eq23());
        let t = 0.7f64;
        let s1 = t.sin();
        let s2 = (2.0 * t + std::f64::consts::FRAC_PI_6).sin();
        let d = env.disturbance(t);
        assert!((d.x - (1e-4 * s1 + 2e-4 * s2)).abs() < 1e-18);
        assert!((d.y - (2e-4 * s1 + 4e-4 * s2)).abs() < 1e-18);
        assert!((d.n - (5e-5 * s1 + 1e-4 * s2)).abs() < 1e-18);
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
