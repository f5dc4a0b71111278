//! The one-step step test that measures a vessel's input sensitivities (paper eq. 20).
//!
//! From steady straight sailing at U0 (neutral rudder), one step of `dt` is simulated
//! with the rudder (or thrust) ramping to a slightly changed value, and compared with
//! the unchanged step by central differences. The result is what a model test would
//! give: the increase of (x_body, y_body, ψ, u, v, r) per unit input change, in the
//! ship frame, SI. The controller reads it from the vessel file; it never runs this.

use shared::config::Sensitivity;
use shared::VesselConfig;

use crate::environment::Environment;
use crate::integrator::{IntegrateError, Integration};
use crate::model::{Inputs, Mariner, ShipState};
use crate::simulator::Simulator;

/// Rudder perturbation for the central difference (rad).
const RUDDER_STEP: f64 = 0.5 * std::f64::consts::PI / 180.0;
/// Thrust perturbation for the central difference (X°).
const THRUST_STEP: f64 = 0.001;

/// Measures the one-step sensitivities over `dt_nd` (non-dimensional time).
pub fn measure(model: &Mariner, dt_nd: f64) -> Result<Sensitivity, IntegrateError> {
    let (neutral, v) = model.neutral_rudder();
    let start = ShipState {
        v,
        ..Default::default()
    };
    let base = Inputs {
        rudder: neutral,
        thrust: 0.0,
    };
    let dt_s = model.units().time_to_si(dt_nd);
    let one_step = |to: Inputs| -> Result<[f64; 6], IntegrateError> {
        let mut sim = Simulator::new(
            model.clone(),
            Environment::calm(),
            Integration::Adaptive {
                rtol: 1e-12,
                atol: 1e-12,
            },
            start,
            base,
        );
        sim.step(to, dt_s)?;
        let s = sim.state;
        // Ship frame at the start (ψ0 = 0): body displacement = ground displacement.
        let (sn, cs) = start.psi.sin_cos();
        let (dx, dy) = (s.x - start.x, s.y - start.y);
        Ok([cs * dx + sn * dy, -sn * dx + cs * dy, s.psi, s.du, s.v, s.r])
    };
    let diff = |plus: Inputs, minus: Inputs, h: f64| -> Result<[f64; 6], IntegrateError> {
        let (p, m) = (one_step(plus)?, one_step(minus)?);
        let mut d = [0.0; 6];
        for i in 0..6 {
            d[i] = (p[i] - m[i]) / (2.0 * h);
        }
        Ok(d)
    };
    let rudder = diff(
        Inputs {
            rudder: neutral + RUDDER_STEP,
            thrust: 0.0,
        },
        Inputs {
            rudder: neutral - RUDDER_STEP,
            thrust: 0.0,
        },
        RUDDER_STEP,
    )?;
    let thrust = diff(
        Inputs {
            rudder: neutral,
            thrust: THRUST_STEP,
        },
        Inputs {
            rudder: neutral,
            thrust: -THRUST_STEP,
        },
        THRUST_STEP,
    )?;
    Ok(Sensitivity {
        dt_nd,
        rudder,
        thrust,
    })
}

/// The `[sensitivity]` table of a vessel file, as TOML text.
pub fn to_toml(s: &Sensitivity) -> String {
    #[derive(serde::Serialize)]
    struct Wrap<'a> {
        sensitivity: &'a Sensitivity,
    }
    toml::to_string(&Wrap { sensitivity: s }).unwrap_or_default()
}

/// A vessel file with measured sensitivities.
pub fn with_sensitivity(mut cfg: VesselConfig, s: Sensitivity) -> VesselConfig {
    cfg.sensitivity = Some(s);
    cfg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rudder_to_starboard_turns_starboard_and_thrust_speeds_up() {
        let s = measure(&Mariner::builtin(), 0.04).unwrap();
        // Positive rudder: positive yaw rate and heading, and the stern kicks out so the
        // ship first slides to port (v < 0), as rudder-steered ships do.
        assert!(s.rudder[5] > 0.0 && s.rudder[2] > 0.0, "{s:?}");
        assert!(s.rudder[4] < 0.0, "{s:?}");
        // Thrust: more surge speed, negligible yaw.
        assert!(s.thrust[3] > 0.0 && s.thrust[0] > 0.0, "{s:?}");
        assert!(s.thrust[5].abs() < 1e-3 * s.thrust[3].abs(), "{s:?}");
    }

    #[test]
    fn sensitivities_are_linear_for_small_steps() {
        // Ramping the thrust by X° over one step in the acceleration reading: Δu = X°·a·dt/2.
        let m = Mariner::builtin();
        let s = measure(&m, 0.04).unwrap();
        let u = m.units();
        let expect = u.accel_scale() * u.time_to_si(0.04) / 2.0;
        assert!(
            (s.thrust[3] - expect).abs() / expect < 0.02,
            "{} vs {expect}",
            s.thrust[3]
        );
    }

    #[test]
    fn builtin_vessel_carries_a_fresh_measurement() {
        let fresh = measure(&Mariner::builtin(), 0.04).unwrap();
        let stored = VesselConfig::mariner().sensitivity.unwrap();
        assert_eq!(stored.dt_nd, fresh.dt_nd);
        for (a, b) in stored
            .rudder
            .iter()
            .chain(&stored.thrust)
            .zip(fresh.rudder.iter().chain(&fresh.thrust))
        {
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1e-12),
                "{stored:?} vs {fresh:?}"
            );
        }
    }

    #[test]
    fn toml_output_reads_back_into_a_vessel_file() {
        let s = measure(&Mariner::builtin(), 0.04).unwrap();
        let mut bare = VesselConfig::mariner();
        bare.sensitivity = None;
        let text = format!("{}\n{}", bare.to_toml_string(), to_toml(&s));
        let cfg = VesselConfig::from_toml_str(&text, "identify").unwrap();
        assert_eq!(cfg.sensitivity, Some(s));
    }
}
