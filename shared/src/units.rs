//! Conversions between SI units and a vessel's non-dimensional (prime) system.
//!
//! The prime system scales lengths by the ship length L, speeds by the service speed
//! U0, and time by L/U0. SI travels on the wire; prime values live only inside the
//! plant model and the predictor.

use serde::{Deserialize, Serialize};

/// The scales of one vessel's prime system.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Units {
    /// Ship length L (m).
    pub length_m: f64,
    /// Service speed U0 (m/s).
    pub speed_mps: f64,
}

impl Units {
    /// Units for a vessel of length `length_m` and service speed `speed_mps`.
    pub const fn new(length_m: f64, speed_mps: f64) -> Self {
        Self {
            length_m,
            speed_mps,
        }
    }

    /// One non-dimensional time unit, L/U0, in seconds.
    pub fn time_scale_s(&self) -> f64 {
        self.length_m / self.speed_mps
    }

    /// Seconds → non-dimensional time.
    pub fn time_to_nd(&self, t_s: f64) -> f64 {
        t_s / self.time_scale_s()
    }

    /// Non-dimensional time → seconds.
    pub fn time_to_si(&self, t_nd: f64) -> f64 {
        t_nd * self.time_scale_s()
    }

    /// Metres → ship lengths.
    pub fn length_to_nd(&self, m: f64) -> f64 {
        m / self.length_m
    }

    /// Ship lengths → metres.
    pub fn length_to_si(&self, l: f64) -> f64 {
        l * self.length_m
    }

    /// m/s → fraction of U0.
    pub fn speed_to_nd(&self, mps: f64) -> f64 {
        mps / self.speed_mps
    }

    /// Fraction of U0 → m/s.
    pub fn speed_to_si(&self, nd: f64) -> f64 {
        nd * self.speed_mps
    }

    /// rad/s → r·L/U0.
    pub fn yaw_rate_to_nd(&self, rad_s: f64) -> f64 {
        rad_s * self.time_scale_s()
    }

    /// r·L/U0 → rad/s.
    pub fn yaw_rate_to_si(&self, nd: f64) -> f64 {
        nd / self.time_scale_s()
    }

    /// Acceleration scale U0²/L in m/s².
    pub fn accel_scale(&self) -> f64 {
        self.speed_mps * self.speed_mps / self.length_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MARINER: Units = Units::new(160.93, 7.7175);

    #[test]
    fn round_trips_are_identity() {
        let u = MARINER;
        for x in [-3.0, 0.0, 0.25, 17.5] {
            assert!((u.time_to_si(u.time_to_nd(x)) - x).abs() < 1e-12);
            assert!((u.length_to_si(u.length_to_nd(x)) - x).abs() < 1e-12);
            assert!((u.speed_to_si(u.speed_to_nd(x)) - x).abs() < 1e-12);
            assert!((u.yaw_rate_to_si(u.yaw_rate_to_nd(x)) - x).abs() < 1e-12);
        }
    }

    #[test]
    fn mariner_scales() {
        // L/U0 = 160.93 / 7.7175 s.
        assert!((MARINER.time_scale_s() - 20.852_607_709_750_57).abs() < 1e-9);
        assert!((MARINER.length_to_nd(160.93) - 1.0).abs() < 1e-15);
        // A ship at U0 covers one length per time unit.
        assert!((MARINER.speed_to_nd(7.7175) - 1.0).abs() < 1e-15);
        assert!((MARINER.accel_scale() - 7.7175f64.powi(2) / 160.93).abs() < 1e-15);
    }
}
