//! Fuzz: whatever state the on-line predictor is in (random windows, wild or degenerate
//! histories, NaN samples in between), the ARMA controller's command is always a feasible
//! successor of the command in force: within the rudder and thrust rate limits, and
//! within the absolute limits when the previous command was.

use controller::arma::{Arma, ArmaConfig, InputResponse};
use controller::cost::Target;
use controller::optimiser::ActuatorLimits;
use controller::station::{Observation, StationKeeper};
use controller::Decomposition;

/// splitmix64, deterministic.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

#[test]
fn the_command_is_always_feasible_whatever_the_predictor_learned() {
    let d = Decomposition {
        rudder: [1.1e-6, -4.2e-5, 4.3e-4, 8.5e-5, -3.5e-3, 3.2e-2],
        thrust: [2.7e-4, 4.9e-9, 2.1e-8, 2.0e-2, 4.8e-7, 2.1e-6],
    };
    let limits = ActuatorLimits::default();
    let mut rng = Rng(0xF00D);
    for case in 0..240 {
        let horizon = [1, 3, 20][case % 3];
        let response = if case % 2 == 0 {
            InputResponse::Decomposition
        } else {
            InputResponse::Network
        };
        let cfg = ArmaConfig {
            horizon,
            input_response: response,
            ..ArmaConfig::default()
        };
        let target = Target {
            x: rng.range(-10.0, 10.0),
            y: rng.range(-10.0, 10.0),
            psi: rng.range(-3.2, 3.2),
        };
        let mut keeper = Arma::new(cfg, Some(d), target).expect("arma");
        // A random-walk history: smooth, jumpy, frozen or noisy depending on the case.
        let style = case % 4;
        let mut y = [
            rng.range(-5.0, 5.0),
            rng.range(-5.0, 5.0),
            rng.range(-3.0, 3.0),
            rng.range(0.5, 1.5),
            0.0,
            0.0,
        ];
        let mut u = [rng.range(-0.5, 0.5), rng.range(-0.05, 0.05)];
        for k in 0..40 {
            match style {
                0 => {
                    y[0] += 0.04 * y[3] * y[2].cos();
                    y[1] += 0.04 * y[3] * y[2].sin();
                    y[2] += 0.04 * y[5];
                    y[5] += rng.range(-0.01, 0.01);
                }
                1 => {
                    for v in y.iter_mut() {
                        *v += rng.range(-0.3, 0.3);
                    }
                }
                2 => {} // frozen: every sample identical
                _ => {
                    y[k % 6] += rng.range(-1e-3, 1e-3);
                }
            }
            let mut obs = Observation {
                t: k as f64 * 0.04,
                y,
                applied: u,
                ..Default::default()
            };
            if k % 17 == 16 {
                obs.y[3] = f64::NAN;
            }
            let dcs = keeper.step(&obs);
            assert!(
                limits.is_feasible(u, dcs.u),
                "case {case} step {k}: {:?} after {:?} ({:?})",
                dcs.u,
                u,
                dcs.mode
            );
            let inside = u[0].abs() <= limits.max_rudder && u[1].abs() <= limits.max_thrust;
            if inside {
                assert!(
                    dcs.u[0].abs() <= limits.max_rudder + 1e-15
                        && dcs.u[1].abs() <= limits.max_thrust + 1e-15
                );
            }
            u = dcs.u;
        }
    }
}
