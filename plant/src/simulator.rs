//! Advancing the ship by one step of simulated time.
//!
//! Within a step the rudder and thrust ramp linearly from the previous command to the
//! new one (paper §3), the current is the one in force at the step's start and the
//! disturbances follow time.
//! Every trial, the plant process and the bench's in-process runs use this one path,
//! so they produce identical trajectories.

use crate::environment::Environment;
use crate::integrator::{integrate, IntegrateError, Integration};
use crate::model::{Inputs, Mariner, ShipState};

/// Integration of the closed-loop runs (plant process and `bench sim`): four RKF45
/// (fifth-order) sub-steps per control step, a fixed and bounded cost.
pub const LOOP_INTEGRATION: Integration = Integration::Fixed {
    substeps: 4,
    method: crate::integrator::FixedMethod::Rkf45,
};

/// Clamps a command to the vessel's physical limits (the plant's last line of defence);
/// a non-finite order becomes 0.
pub fn clamp_to_vessel(vessel: &shared::VesselConfig, u: [f64; 2]) -> Inputs {
    let r = vessel.limits.max_rudder_deg.to_radians();
    let t = vessel.limits.max_thrust;
    let f = |v: f64, m: f64| if v.is_finite() { v.clamp(-m, m) } else { 0.0 };
    Inputs {
        rudder: f(u[0], r),
        thrust: f(u[1], t),
    }
}

/// A ship, its environment and the clock of simulated time.
#[derive(Debug, Clone)]
pub struct Simulator {
    /// The equations of motion.
    pub model: Mariner,
    /// Current and disturbances.
    pub env: Environment,
    /// How each step is integrated.
    pub integration: Integration,
    /// State at `t_s`.
    pub state: ShipState,
    /// Simulated time (s).
    pub t_s: f64,
    /// Inputs in force at `t_s` (the start of the next ramp).
    pub inputs: Inputs,
}

impl Simulator {
    /// The closed-loop simulator of a scenario at t = 0, rudder and thrust at zero:
    /// used by the plant process and by the bench's in-process runs alike.
    pub fn for_scenario(
        sc: &shared::Scenario,
        vessel: &shared::VesselConfig,
    ) -> Result<Self, shared::ConfigError> {
        let model = Mariner::from_config(vessel)?;
        let units = vessel.units();
        Ok(Self::new(
            model,
            Environment::from_scenario(sc, units),
            LOOP_INTEGRATION,
            crate::environment::initial_state(sc, units),
            Inputs::default(),
        ))
    }

    /// A simulator at t = 0.
    pub fn new(
        model: Mariner,
        env: Environment,
        integration: Integration,
        state: ShipState,
        inputs: Inputs,
    ) -> Self {
        Self {
            model,
            env,
            integration,
            state,
            t_s: 0.0,
            inputs,
        }
    }

    /// Advances by `dt_s` seconds while the inputs ramp from the current ones to `next`.
    pub fn step(&mut self, next: Inputs, dt_s: f64) -> Result<(), IntegrateError> {
        let (t0, from) = (self.t_s, self.inputs);
        let model = &self.model;
        let env = &self.env;
        let ts = model.units().time_scale_s();
        let current = env.current_at(t0);
        let mut f = |t: f64, y: &[f64; 6]| {
            let s = ((t - t0) / dt_s).clamp(0.0, 1.0);
            let inp = from.lerp(next, s);
            let d = env.disturbance(t / ts);
            model.derivatives(&ShipState::from_array(*y), inp, current, d)
        };
        let y = integrate(
            &mut f,
            t0,
            t0 + dt_s,
            self.state.to_array(),
            self.integration,
        )?;
        self.state = ShipState::from_array(y);
        self.t_s = t0 + dt_s;
        self.inputs = next;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::FixedMethod;

    fn sim(integration: Integration) -> Simulator {
        let m = Mariner::builtin();
        Simulator::new(
            m,
            Environment::calm(),
            integration,
            ShipState::default(),
            Inputs::default(),
        )
    }

    #[test]
    fn fixed_and_adaptive_paths_agree_on_a_turn() {
        let mut a = sim(Integration::default());
        let mut b = sim(Integration::Fixed {
            substeps: 4,
            method: FixedMethod::Rkf45,
        });
        let order = Inputs {
            rudder: 20f64.to_radians(),
            thrust: 0.0,
        };
        for _ in 0..200 {
            a.step(order, 0.834).unwrap();
            b.step(order, 0.834).unwrap();
        }
        let (sa, sb) = (a.state, b.state);
        assert!(
            (sa.x - sb.x).abs() < 1e-4 && (sa.y - sb.y).abs() < 1e-4,
            "{:?} {:?}",
            (sa.x, sa.y),
            (sb.x, sb.y)
        );
        assert!((sa.psi - sb.psi).abs() < 1e-8);
    }

    #[test]
    fn inputs_ramp_linearly_across_the_step() {
        // One 10 s step ramping 0 → 20° equals 400 sub-steps holding the ramp's value
        // at each sub-step's midpoint (to the sub-steps' O(h²) error); a step that held
        // the new value throughout, or the old one, would be far off.
        let (to, dt) = (20f64.to_radians(), 10.0);
        let mut ramp = sim(Integration::default());
        ramp.step(
            Inputs {
                rudder: to,
                thrust: 0.02,
            },
            dt,
        )
        .unwrap();
        let n = 400;
        let mut fine = sim(Integration::default());
        for i in 0..n {
            let mid = Inputs {
                rudder: 0.0,
                thrust: 0.0,
            }
            .lerp(
                Inputs {
                    rudder: to,
                    thrust: 0.02,
                },
                (i as f64 + 0.5) / n as f64,
            );
            fine.inputs = mid;
            fine.step(mid, dt / n as f64).unwrap();
        }
        let mut held = sim(Integration::default());
        held.inputs = Inputs {
            rudder: to,
            thrust: 0.02,
        };
        held.step(held.inputs, dt).unwrap();
        let (a, b, c) = (ramp.state, fine.state, held.state);
        assert!((a.r - b.r).abs() < 1e-4 * a.r.abs(), "{a:?} {b:?}");
        assert!((a.du - b.du).abs() < 1e-4 * a.du.abs(), "{a:?} {b:?}");
        assert!((c.r - a.r).abs() > 0.3 * a.r.abs(), "{a:?} {c:?}");
        assert_eq!(ramp.inputs.rudder, to);
    }
}
