//! Between the plant's ship state and what a controller sees: the state sample the plant
//! publishes, the controller's observation of it and the non-dimensional outputs. Used
//! by the closed loop ([`crate::sim`]) and by the model-based keepers ([`crate::exact`]),
//! which integrate the plant's equations from an observed state.

use controller::station::{observation_from_state, Observation};
use plant::{Inputs, ShipState};
use shared::{StateSample, Units};

/// The state sample the plant publishes for a ship state (SI), without timing fields.
pub fn state_sample(units: Units, s: &ShipState, applied: Inputs, t_s: f64) -> StateSample {
    StateSample {
        t_sim: t_s,
        x: s.x,
        y: s.y,
        psi: s.psi,
        u: units.speed_mps + s.du,
        v: s.v,
        r: s.r,
        rudder: applied.rudder,
        thrust: applied.thrust,
        ..Default::default()
    }
}

/// The observation a controller gets of a ship state: through the same state sample
/// and conversion as over IPC.
pub fn observe(units: Units, s: &ShipState, applied: Inputs, t_s: f64) -> Observation {
    observation_from_state(&state_sample(units, s, applied, t_s), units)
}

/// `(x_g, y_g, ψ, u, v, r)` non-dimensional.
pub fn nd_outputs(units: Units, s: &ShipState) -> [f64; 6] {
    [
        units.length_to_nd(s.x),
        units.length_to_nd(s.y),
        s.psi,
        units.speed_to_nd(units.speed_mps + s.du),
        units.speed_to_nd(s.v),
        units.yaw_rate_to_nd(s.r),
    ]
}

/// The SI ship state of non-dimensional outputs.
pub fn si_state(units: Units, y: &[f64; 6]) -> ShipState {
    ShipState {
        x: units.length_to_si(y[0]),
        y: units.length_to_si(y[1]),
        psi: y[2],
        du: units.speed_to_si(y[3] - 1.0),
        v: units.speed_to_si(y[4]),
        r: units.yaw_rate_to_si(y[5]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::VesselConfig;

    #[test]
    fn nondimensional_round_trip() {
        let u = VesselConfig::mariner().units();
        let s = ShipState {
            x: 100.0,
            y: -50.0,
            psi: 0.3,
            du: -0.5,
            v: 0.2,
            r: 0.001,
        };
        let back = si_state(u, &nd_outputs(u, &s));
        for (a, b) in back.to_array().iter().zip(s.to_array()) {
            assert!((a - b).abs() < 1e-12, "{back:?} {s:?}");
        }
    }
}
