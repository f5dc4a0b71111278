//! Explicit Runge–Kutta integrators for `dy/dt = f(t, y)` on fixed-size states.
//!
//! * [`rkf45_step`]: one Runge–Kutta–Fehlberg 4(5) step (the paper's method, §2.3),
//!   returning the fifth-order solution and an error estimate.
//! * [`integrate_adaptive`]: RKF45 with step-size control to a mixed abs/rel tolerance.
//! * [`integrate_fixed`]: a fixed number of RKF45 (5th-order) or classic RK4 steps:
//!   bounded cost, for the real-time loop.
//!
//! No allocation: states are `[f64; N]` on the stack.

use serde::{Deserialize, Serialize};

/// Which fixed-step formula to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FixedMethod {
    /// Classic fourth-order Runge–Kutta.
    Rk4,
    /// Fehlberg's fifth-order solution, without step control.
    Rkf45,
}

/// How to integrate one interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Integration {
    /// RKF45 with error control.
    Adaptive {
        /// Relative tolerance per component.
        rtol: f64,
        /// Absolute tolerance per component.
        atol: f64,
    },
    /// A fixed number of sub-steps.
    Fixed {
        /// Sub-steps per interval.
        substeps: u32,
        /// Formula.
        method: FixedMethod,
    },
}

impl Default for Integration {
    fn default() -> Self {
        Integration::Adaptive {
            rtol: 1e-9,
            atol: 1e-9,
        }
    }
}

/// Integration failures.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntegrateError {
    /// The step size fell below the floor: the problem is stiff or the state blew up.
    #[error("step size underflow at t = {t}")]
    StepUnderflow {
        /// Time reached.
        t: f64,
    },
    /// The state became NaN or infinite.
    #[error("non-finite state at t = {t}")]
    NonFinite {
        /// Time reached.
        t: f64,
    },
    /// More steps than allowed.
    #[error("more than {max} steps")]
    TooManySteps {
        /// The limit.
        max: u32,
    },
}

/// Counters from an adaptive integration.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stats {
    /// Accepted steps.
    pub accepted: u32,
    /// Rejected steps.
    pub rejected: u32,
}

fn axpy<const N: usize>(y: &[f64; N], h: f64, terms: &[(f64, &[f64; N])]) -> [f64; N] {
    let mut out = *y;
    for (i, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for (c, k) in terms {
            acc += c * k[i];
        }
        *o += h * acc;
    }
    out
}

/// One classic RK4 step of size `h`.
pub fn rk4_step<const N: usize, F>(f: &mut F, t: f64, y: &[f64; N], h: f64) -> [f64; N]
where
    F: FnMut(f64, &[f64; N]) -> [f64; N],
{
    let k1 = f(t, y);
    let k2 = f(t + 0.5 * h, &axpy(y, h, &[(0.5, &k1)]));
    let k3 = f(t + 0.5 * h, &axpy(y, h, &[(0.5, &k2)]));
    let k4 = f(t + h, &axpy(y, h, &[(1.0, &k3)]));
    axpy(
        y,
        h,
        &[
            (1.0 / 6.0, &k1),
            (1.0 / 3.0, &k2),
            (1.0 / 3.0, &k3),
            (1.0 / 6.0, &k4),
        ],
    )
}

/// One RKF45 step of size `h`: the fifth-order solution and the per-component
/// difference between the fifth- and fourth-order solutions (the error estimate).
pub fn rkf45_step<const N: usize, F>(
    f: &mut F,
    t: f64,
    y: &[f64; N],
    h: f64,
) -> ([f64; N], [f64; N])
where
    F: FnMut(f64, &[f64; N]) -> [f64; N],
{
    let k1 = f(t, y);
    let k2 = f(t + h / 4.0, &axpy(y, h, &[(1.0 / 4.0, &k1)]));
    let k3 = f(
        t + 3.0 * h / 8.0,
        &axpy(y, h, &[(3.0 / 32.0, &k1), (9.0 / 32.0, &k2)]),
    );
    let k4 = f(
        t + 12.0 * h / 13.0,
        &axpy(
            y,
            h,
            &[
                (1932.0 / 2197.0, &k1),
                (-7200.0 / 2197.0, &k2),
                (7296.0 / 2197.0, &k3),
            ],
        ),
    );
    let k5 = f(
        t + h,
        &axpy(
            y,
            h,
            &[
                (439.0 / 216.0, &k1),
                (-8.0, &k2),
                (3680.0 / 513.0, &k3),
                (-845.0 / 4104.0, &k4),
            ],
        ),
    );
    let k6 = f(
        t + h / 2.0,
        &axpy(
            y,
            h,
            &[
                (-8.0 / 27.0, &k1),
                (2.0, &k2),
                (-3544.0 / 2565.0, &k3),
                (1859.0 / 4104.0, &k4),
                (-11.0 / 40.0, &k5),
            ],
        ),
    );
    let y5 = axpy(
        y,
        h,
        &[
            (16.0 / 135.0, &k1),
            (6656.0 / 12825.0, &k3),
            (28561.0 / 56430.0, &k4),
            (-9.0 / 50.0, &k5),
            (2.0 / 55.0, &k6),
        ],
    );
    let y4 = axpy(
        y,
        h,
        &[
            (25.0 / 216.0, &k1),
            (1408.0 / 2565.0, &k3),
            (2197.0 / 4104.0, &k4),
            (-1.0 / 5.0, &k5),
        ],
    );
    let mut err = [0.0; N];
    for i in 0..N {
        err[i] = y5[i] - y4[i];
    }
    (y5, err)
}

/// Integrates from `t0` to `t1` with `n` fixed steps of `method`.
pub fn integrate_fixed<const N: usize, F>(
    f: &mut F,
    t0: f64,
    t1: f64,
    y0: [f64; N],
    n: u32,
    method: FixedMethod,
) -> [f64; N]
where
    F: FnMut(f64, &[f64; N]) -> [f64; N],
{
    let n = n.max(1);
    let h = (t1 - t0) / n as f64;
    let mut y = y0;
    for i in 0..n {
        let t = t0 + i as f64 * h;
        y = match method {
            FixedMethod::Rk4 => rk4_step(f, t, &y, h),
            FixedMethod::Rkf45 => rkf45_step(f, t, &y, h).0,
        };
    }
    y
}

/// Integrates from `t0` to `t1` with RKF45 and step-size control: every accepted step
/// has `|err_i| <= atol + rtol·|y_i|` for each component. `h0` is the first trial step
/// (it is carried over between calls by the caller if wanted).
pub fn integrate_adaptive<const N: usize, F>(
    f: &mut F,
    t0: f64,
    t1: f64,
    y0: [f64; N],
    rtol: f64,
    atol: f64,
    h0: f64,
) -> Result<([f64; N], Stats), IntegrateError>
where
    F: FnMut(f64, &[f64; N]) -> [f64; N],
{
    const MAX_STEPS: u32 = 1_000_000;
    let span = t1 - t0;
    let mut stats = Stats::default();
    if span == 0.0 {
        return Ok((y0, stats));
    }
    let dir = span.signum();
    let mut h = if h0 > 0.0 {
        h0.min(span.abs())
    } else {
        span.abs()
    } * dir;
    let h_min = span.abs() * 1e-12;
    let (mut t, mut y) = (t0, y0);
    while (t1 - t) * dir > 0.0 {
        if stats.accepted + stats.rejected >= MAX_STEPS {
            return Err(IntegrateError::TooManySteps { max: MAX_STEPS });
        }
        if (t + h - t1) * dir > 0.0 {
            h = t1 - t;
        }
        let (y5, err) = rkf45_step(f, t, &y, h);
        let mut ratio: f64 = 0.0;
        for i in 0..N {
            let sc = atol + rtol * y[i].abs().max(y5[i].abs());
            ratio = ratio.max(err[i].abs() / sc);
        }
        if !ratio.is_finite() {
            return Err(IntegrateError::NonFinite { t });
        }
        if ratio <= 1.0 {
            t = if (t1 - (t + h)) * dir <= h_min {
                t1
            } else {
                t + h
            };
            y = y5;
            stats.accepted += 1;
        } else {
            stats.rejected += 1;
        }
        // Standard controller for a 4th-order error estimate, with safety 0.9.
        let factor = if ratio == 0.0 {
            5.0
        } else {
            (0.9 * ratio.powf(-0.2)).clamp(0.2, 5.0)
        };
        h *= factor;
        if h.abs() < h_min && (t1 - t) * dir > h_min {
            return Err(IntegrateError::StepUnderflow { t });
        }
    }
    Ok((y, stats))
}

/// Integrates one interval with the configured [`Integration`].
pub fn integrate<const N: usize, F>(
    f: &mut F,
    t0: f64,
    t1: f64,
    y0: [f64; N],
    how: Integration,
) -> Result<[f64; N], IntegrateError>
where
    F: FnMut(f64, &[f64; N]) -> [f64; N],
{
    match how {
        Integration::Adaptive { rtol, atol } => {
            integrate_adaptive(f, t0, t1, y0, rtol, atol, 0.0).map(|(y, _)| y)
        }
        Integration::Fixed { substeps, method } => {
            let y = integrate_fixed(f, t0, t1, y0, substeps, method);
            if y.iter().all(|v| v.is_finite()) {
                Ok(y)
            } else {
                Err(IntegrateError::NonFinite { t: t1 })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y'' = −y written as a system, with a time-dependent forcing: y'' = −y + cos(2t).
    /// Exact solution for y(0) = 0, y'(0) = 1: y = sin t + (cos t − cos 2t)/3.
    fn rhs(t: f64, y: &[f64; 2]) -> [f64; 2] {
        [y[1], -y[0] + (2.0 * t).cos()]
    }

    fn exact(t: f64) -> [f64; 2] {
        [
            t.sin() + (t.cos() - (2.0 * t).cos()) / 3.0,
            t.cos() + (-t.sin() + 2.0 * (2.0 * t).sin()) / 3.0,
        ]
    }

    fn global_error(n: u32, m: FixedMethod) -> f64 {
        let y = integrate_fixed(&mut rhs, 0.0, 4.0, [0.0, 1.0], n, m);
        let e = exact(4.0);
        (y[0] - e[0]).abs().max((y[1] - e[1]).abs())
    }

    fn observed_order(m: FixedMethod, n: u32) -> f64 {
        (global_error(n, m) / global_error(2 * n, m)).log2()
    }

    #[test]
    fn rk4_is_fourth_order() {
        let p = observed_order(FixedMethod::Rk4, 40);
        assert!((p - 4.0).abs() < 0.15, "observed order {p}");
    }

    #[test]
    fn rkf45_fifth_order_solution_is_fifth_order() {
        let p = observed_order(FixedMethod::Rkf45, 20);
        assert!((p - 5.0).abs() < 0.3, "observed order {p}");
    }

    #[test]
    fn rkf45_error_estimate_is_fourth_order_local_error() {
        // The local error estimate scales as h^5 (the 4th-order solution's local error).
        let est = |h: f64| {
            let (_, e) = rkf45_step(&mut rhs, 0.3, &exact(0.3), h);
            e[0].abs().max(e[1].abs())
        };
        let p = (est(0.2) / est(0.1)).log2();
        assert!((p - 5.0).abs() < 0.4, "local error order {p}");
    }

    #[test]
    fn adaptive_meets_its_tolerance() {
        for tol in [1e-6, 1e-8, 1e-10] {
            let (y, stats) =
                integrate_adaptive(&mut rhs, 0.0, 10.0, [0.0, 1.0], tol, tol, 0.0).unwrap();
            let e = exact(10.0);
            let err = (y[0] - e[0]).abs().max((y[1] - e[1]).abs());
            // Local control per step; the global error stays within a small multiple.
            assert!(err < 10.0 * tol, "tol {tol}: error {err}, {stats:?}");
            assert!(stats.accepted > 3);
        }
        // Tighter tolerance → more steps.
        let (_, a) = integrate_adaptive(&mut rhs, 0.0, 10.0, [0.0, 1.0], 1e-6, 1e-6, 0.0).unwrap();
        let (_, b) =
            integrate_adaptive(&mut rhs, 0.0, 10.0, [0.0, 1.0], 1e-10, 1e-10, 0.0).unwrap();
        assert!(b.accepted > 3 * a.accepted, "{a:?} {b:?}");
    }

    #[test]
    fn adaptive_reports_blow_up_instead_of_looping() {
        let mut f = |_t: f64, y: &[f64; 1]| [y[0] * y[0]];
        // y' = y², y(0) = 1 blows up at t = 1.
        let r = integrate_adaptive(&mut f, 0.0, 2.0, [1.0], 1e-8, 1e-8, 0.0);
        assert!(r.is_err(), "{r:?}");
    }

    #[test]
    fn adaptive_integrates_backwards_too() {
        let (y, _) = integrate_adaptive(&mut rhs, 4.0, 0.0, exact(4.0), 1e-10, 1e-10, 0.0).unwrap();
        assert!(
            (y[0] - 0.0).abs() < 1e-8 && (y[1] - 1.0).abs() < 1e-8,
            "{y:?}"
        );
    }
}
