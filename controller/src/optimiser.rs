//! The bounded search for the optimal command (paper §3): minimise a cost over
//! (δR, X°) inside the box set by the actuator limits and the per-step rate limits.
//!
//! Both methods have a fixed worst-case number of cost evaluations, allocate nothing,
//! and always return a feasible command: a NaN or infinite cost counts as +∞, and if no
//! candidate is finite the result is the feasible point nearest the previous command
//! (hold).
//!
//! * [`Search::Grid`]: an exhaustive n×n grid over the box, then `refinements` rounds of
//!   an n×n grid over a shrunken box around the best point.
//! * [`Search::Newton`]: a 3×3 grid to start, then projected Newton steps with
//!   finite-difference gradient and Hessian, clamped to the box, with a backtracking
//!   safeguard (a step is kept only if it lowers the cost).
//! * [`Search::Exact`]: when the cost is a quadratic in the command (an affine prediction,
//!   see [`crate::cost::quadratic_model`]), the box-constrained minimum is found exactly
//!   by [`minimise_quadratic`]: the interior minimiser if it lies in the box, otherwise
//!   the best of the four edges' one-dimensional minima (which include the corners).
//!   No iteration; the true cost is evaluated twice (the answer and the hold point).

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::cost::QuadraticModel;

/// Actuator limits the controller respects (non-dimensional X°, rudder in rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorLimits {
    /// |δR| ≤ this (rad).
    pub max_rudder: f64,
    /// |ΔδR| per step ≤ this (rad).
    pub max_rudder_step: f64,
    /// |X°| ≤ this.
    pub max_thrust: f64,
    /// |ΔX°| per step ≤ this.
    pub max_thrust_step: f64,
}

impl Default for ActuatorLimits {
    /// The paper's limits: 30°, 2°/step, 0.05, 0.005/step.
    fn default() -> Self {
        Self {
            max_rudder: 30f64.to_radians(),
            max_rudder_step: 2f64.to_radians(),
            max_thrust: 0.05,
            max_thrust_step: 0.005,
        }
    }
}

/// The feasible interval of one input given its previous value.
///
/// Inside the absolute limit the interval is `[prev − step, prev + step] ∩ [−max, max]`.
/// If `prev` lies outside the absolute limit (e.g. after a manual or safe command), the
/// only feasible move is back toward the range at the rate limit: the rate limit is the
/// steering gear's physical limit and is never exceeded.
pub fn feasible_interval(prev: f64, step: f64, max: f64) -> (f64, f64) {
    let lo = (prev - step).max(-max);
    let hi = (prev + step).min(max);
    if lo <= hi {
        (lo, hi)
    } else if prev > max {
        let v = prev - step;
        (v, v)
    } else {
        let v = prev + step;
        (v, v)
    }
}

impl ActuatorLimits {
    /// The feasible box `[(δ_lo, δ_hi), (X_lo, X_hi)]` after command `prev`.
    pub fn feasible_box(&self, prev: [f64; 2]) -> [(f64, f64); 2] {
        [
            feasible_interval(prev[0], self.max_rudder_step, self.max_rudder),
            feasible_interval(prev[1], self.max_thrust_step, self.max_thrust),
        ]
    }

    /// Whether `u` is a feasible successor of `prev` (with a rounding allowance).
    pub fn is_feasible(&self, prev: [f64; 2], u: [f64; 2]) -> bool {
        let b = self.feasible_box(prev);
        (0..2).all(|i| {
            let tol = 1e-12 * (1.0 + b[i].1.abs());
            u[i].is_finite() && u[i] >= b[i].0 - tol && u[i] <= b[i].1 + tol
        })
    }
}

/// Which search, and its fixed budget.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case", deny_unknown_fields)]
pub enum Search {
    /// n×n grid, then `refinements` rounds of n×n grids on a shrunken box.
    Grid {
        /// Points per axis (≥ 2).
        n: usize,
        /// Refinement rounds.
        refinements: usize,
    },
    /// 3×3 grid start, then projected Newton iterations.
    Newton {
        /// Newton iterations.
        iterations: usize,
    },
    /// The exact minimum of the quadratic cost in the box ([`minimise_quadratic`]), for
    /// a prediction affine in the command (the decomposition's input response). Where
    /// the cost is not a known quadratic (the network's own input response, or a cost
    /// given only as a function to [`minimise`]) this is `Newton { iterations: 4 }`.
    Exact,
}

/// What [`Search::Exact`] falls back to where the cost is not a known quadratic.
pub const EXACT_FALLBACK: Search = Search::Newton { iterations: 4 };

impl Default for Search {
    fn default() -> Self {
        Search::Grid {
            n: 7,
            refinements: 3,
        }
    }
}

impl Search {
    /// Worst-case number of cost evaluations per call.
    pub fn max_evaluations(&self) -> usize {
        match *self {
            Search::Grid { n, refinements } => 1 + n.max(2) * n.max(2) * (1 + refinements),
            // hold + 9 start points; per iteration 8 for derivatives + up to 4 trials.
            Search::Newton { iterations } => 10 + iterations * 12,
            // The quadratic solve evaluates the answer and the hold point; the fallback
            // bounds the case without a model.
            Search::Exact => EXACT_FALLBACK.max_evaluations(),
        }
    }
}

/// The optimiser's answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    /// The command (δR rad, X°), always feasible.
    pub u: [f64; 2],
    /// Its cost (+∞ if no candidate had a finite cost).
    pub cost: f64,
    /// Cost evaluations spent.
    pub evaluations: u32,
}

fn clean(c: f64) -> f64 {
    if c.is_nan() {
        f64::INFINITY
    } else {
        c
    }
}

fn clamp_box(u: [f64; 2], b: &[(f64, f64); 2]) -> [f64; 2] {
    [u[0].clamp(b[0].0, b[0].1), u[1].clamp(b[1].0, b[1].1)]
}

/// Counts evaluations and maps NaN to +∞.
struct Evaluator<F> {
    cost: F,
    evals: u32,
}

impl<F: FnMut([f64; 2]) -> f64> Evaluator<F> {
    fn eval(&mut self, u: [f64; 2]) -> f64 {
        self.evals += 1;
        clean((self.cost)(u))
    }

    /// Evaluates an n×n grid over [lo, hi] and keeps the best point in `best`.
    fn grid(&mut self, lo: [f64; 2], hi: [f64; 2], n: usize, best: &mut ([f64; 2], f64)) {
        let n = n.max(2);
        for i in 0..n {
            let a = lo[0] + (hi[0] - lo[0]) * i as f64 / (n - 1) as f64;
            for j in 0..n {
                let t = lo[1] + (hi[1] - lo[1]) * j as f64 / (n - 1) as f64;
                let u = [a, t];
                let c = self.eval(u);
                if c < best.1 {
                    *best = (u, c);
                }
            }
        }
    }
}

/// Minimises `cost` over the feasible box after `prev`, with a fixed budget.
pub fn minimise<F>(limits: &ActuatorLimits, search: Search, prev: [f64; 2], cost: F) -> Solution
where
    F: FnMut([f64; 2]) -> f64,
{
    let search = match search {
        Search::Exact => EXACT_FALLBACK,
        s => s,
    };
    let b = limits.feasible_box(prev);
    let hold = clamp_box(prev, &b);
    let mut ev = Evaluator { cost, evals: 0 };
    let mut best = (hold, ev.eval(hold));
    match search {
        Search::Exact => {}
        Search::Grid { n, refinements } => {
            let n = n.max(2);
            let mut half = [(b[0].1 - b[0].0) / 2.0, (b[1].1 - b[1].0) / 2.0];
            let mut centre = [(b[0].0 + b[0].1) / 2.0, (b[1].0 + b[1].1) / 2.0];
            for _ in 0..=refinements {
                let lo = [
                    (centre[0] - half[0]).max(b[0].0),
                    (centre[1] - half[1]).max(b[1].0),
                ];
                let hi = [
                    (centre[0] + half[0]).min(b[0].1),
                    (centre[1] + half[1]).min(b[1].1),
                ];
                ev.grid(lo, hi, n, &mut best);
                // Next round: ±one grid spacing around the best point.
                half = [
                    2.0 * half[0] / (n - 1) as f64,
                    2.0 * half[1] / (n - 1) as f64,
                ];
                centre = best.0;
            }
        }
        Search::Newton { iterations } => {
            ev.grid([b[0].0, b[1].0], [b[0].1, b[1].1], 3, &mut best);
            let span = [(b[0].1 - b[0].0).max(1e-12), (b[1].1 - b[1].0).max(1e-12)];
            for _ in 0..iterations {
                let (x, fx) = best;
                if !fx.is_finite() {
                    break;
                }
                let h = [span[0] * 1e-3, span[1] * 1e-3];
                let mut at =
                    |d0: f64, d1: f64| ev.eval(clamp_box([x[0] + d0 * h[0], x[1] + d1 * h[1]], &b));
                let (fp0, fm0) = (at(1.0, 0.0), at(-1.0, 0.0));
                let (fp1, fm1) = (at(0.0, 1.0), at(0.0, -1.0));
                let (fpp, fpm, fmp, fmm) =
                    (at(1.0, 1.0), at(1.0, -1.0), at(-1.0, 1.0), at(-1.0, -1.0));
                let g = [(fp0 - fm0) / (2.0 * h[0]), (fp1 - fm1) / (2.0 * h[1])];
                let h00 = (fp0 - 2.0 * fx + fm0) / (h[0] * h[0]);
                let h11 = (fp1 - 2.0 * fx + fm1) / (h[1] * h[1]);
                let h01 = (fpp - fpm - fmp + fmm) / (4.0 * h[0] * h[1]);
                if !(g[0].is_finite() && g[1].is_finite() && h01.is_finite()) {
                    break;
                }
                let det = h00 * h11 - h01 * h01;
                let mut step = if h00 > 0.0 && det > 0.0 {
                    [
                        -(h11 * g[0] - h01 * g[1]) / det,
                        -(h00 * g[1] - h01 * g[0]) / det,
                    ]
                } else {
                    // Not convex here: a steepest-descent step (in box-scaled coordinates)
                    // half the box long.
                    let gs = [g[0] * span[0], g[1] * span[1]];
                    let n = (gs[0] * gs[0] + gs[1] * gs[1]).sqrt();
                    if n == 0.0 {
                        break;
                    }
                    [-0.5 * gs[0] / n * span[0], -0.5 * gs[1] / n * span[1]]
                };
                let mut improved = false;
                for _ in 0..4 {
                    let cand = clamp_box([x[0] + step[0], x[1] + step[1]], &b);
                    let c = ev.eval(cand);
                    if c < fx {
                        best = (cand, c);
                        improved = true;
                        break;
                    }
                    step = [step[0] * 0.5, step[1] * 0.5];
                }
                if !improved {
                    break;
                }
            }
        }
    }
    Solution {
        u: best.0,
        cost: best.1,
        evaluations: ev.evals,
    }
}

/// The exact minimiser of a convex quadratic `q` (in `Δu`) over the box `[lo, hi]`.
///
/// A convex quadratic's minimum over a box is its interior stationary point if that lies
/// in the box; otherwise (or if `H` is singular, when the minimum value is also reached on
/// the boundary) it lies on an edge, where the cost is a 1-D quadratic minimised in closed
/// form and clamped to the edge (so corners are covered). Returns `None` if the model is
/// not finite.
pub fn box_qp(q: &QuadraticModel, lo: DVec2, hi: DVec2) -> Option<DVec2> {
    let (h, g) = (q.h, q.g);
    if !(h.is_finite() && g.is_finite()) {
        return None;
    }
    let mut best: Option<(DVec2, f64)> = None;
    let mut consider = |du: DVec2| {
        let v = q.value(du);
        if v.is_finite() && best.is_none_or(|(_, b)| v < b) {
            best = Some((du, v));
        }
    };
    let (h00, h11, h01) = (h.x_axis.x, h.y_axis.y, h.y_axis.x);
    let det = h00 * h11 - h01 * h01;
    if h00 > 0.0 && det > 1e-12 * h00 * h11 {
        let du = DVec2::new(
            -(h11 * g.x - h01 * g.y) / det,
            -(h00 * g.y - h01 * g.x) / det,
        );
        if du.cmpge(lo).all() && du.cmple(hi).all() {
            return Some(du);
        }
    }
    for (i, hii_j) in [(0usize, h11), (1, h00)] {
        let j = 1 - i;
        for edge in [lo[i], hi[i]] {
            // Fix Δu_i at the edge: Φ(t) = c' + 2 (g_j + H_ij·edge)·t + H_jj·t².
            let lin = g[j] + h01 * edge;
            let t = if hii_j > 0.0 {
                (-lin / hii_j).clamp(lo[j], hi[j])
            } else if lin > 0.0 {
                lo[j]
            } else {
                hi[j]
            };
            let mut du = DVec2::ZERO;
            du[i] = edge;
            du[j] = t;
            consider(du);
        }
    }
    best.map(|(du, _)| du)
}

/// [`Search::Exact`]: the command that minimises the quadratic model `q` of the cost (in
/// the change from `prev`) over the feasible box, checked against holding: the true
/// `cost` is evaluated at the model's answer and at the hold point and the lower wins (so
/// a model that misleads, e.g. a heading error that wraps within the step, can never do
/// worse than holding). Always feasible; at most 2 evaluations.
pub fn minimise_quadratic<F>(
    limits: &ActuatorLimits,
    prev: [f64; 2],
    q: &QuadraticModel,
    cost: F,
) -> Solution
where
    F: FnMut([f64; 2]) -> f64,
{
    let b = limits.feasible_box(prev);
    let hold = clamp_box(prev, &b);
    let mut ev = Evaluator { cost, evals: 0 };
    let mut best = (hold, ev.eval(hold));
    let p = DVec2::from(prev);
    let lo = DVec2::new(b[0].0, b[1].0) - p;
    let hi = DVec2::new(b[0].1, b[1].1) - p;
    if let Some(du) = box_qp(q, lo, hi) {
        let cand = clamp_box((p + du).to_array(), &b);
        if cand != hold {
            let c = ev.eval(cand);
            if c < best.1 {
                best = (cand, c);
            }
        }
    }
    Solution {
        u: best.0,
        cost: best.1,
        evaluations: ev.evals,
    }
}

/// As [`minimise_quadratic`] for the quadratic model plus an L1 rudder-rate cost
/// `lambda·|ΔδR|` (the true `cost` must include it). The exact minimum: either the
/// rudder holds (ΔδR = 0, thrust on its 1-D minimum) or it moves one way, where the cost is
/// a quadratic with the linear term shifted by ±λ/2 on that half of the box. Each of the
/// three candidates is evaluated with the true cost, with the hold point; at most 4
/// evaluations. An L1 move cost makes small moves exactly zero (a soft threshold of
/// λ/(2·H_δδ)), so measurement noise no longer moves the rudder back and forth, while a
/// move the station needs passes (docs/tuning.md §8).
pub fn minimise_quadratic_l1<F>(
    limits: &ActuatorLimits,
    prev: [f64; 2],
    q: &QuadraticModel,
    lambda: f64,
    cost: F,
) -> Solution
where
    F: FnMut([f64; 2]) -> f64,
{
    minimise_quadratic_l1_moves(limits, prev, q, [lambda, 0.0], cost)
}

/// The sign regions of one input's change for an L1 move cost `lambda`: with
/// `lambda > 0` the input holds (zero-width interval at 0, or the nearest edge), moves
/// up (linear term + λ/2) or moves down (− λ/2); without, the whole interval.
fn l1_regions(lo: f64, hi: f64, lambda: f64) -> ([(f64, f64, f64); 3], usize) {
    if lambda <= 0.0 {
        return ([(lo, hi, 0.0); 3], 1);
    }
    let z = 0.0f64.clamp(lo, hi);
    (
        [
            (z, z, 0.0),
            (lo.max(0.0).min(hi), hi, 0.5 * lambda),
            (lo, hi.min(0.0).max(lo), -0.5 * lambda),
        ],
        3,
    )
}

/// As [`minimise_quadratic_l1`] with an L1 move cost on each input:
/// `lambda[0]·|ΔδR| + lambda[1]·|ΔX°|` (the true `cost` must include both). The exact
/// minimum over the sign regions of both changes (3 × 3 candidates when both weights
/// are positive, 3 with one), each evaluated with the true cost, with the hold point.
/// With `lambda[1] = 0` it is [`minimise_quadratic_l1`] exactly.
pub fn minimise_quadratic_l1_moves<F>(
    limits: &ActuatorLimits,
    prev: [f64; 2],
    q: &QuadraticModel,
    lambda: [f64; 2],
    cost: F,
) -> Solution
where
    F: FnMut([f64; 2]) -> f64,
{
    if lambda[0] <= 0.0 && lambda[1] <= 0.0 {
        return minimise_quadratic(limits, prev, q, cost);
    }
    let b = limits.feasible_box(prev);
    let hold = clamp_box(prev, &b);
    let mut ev = Evaluator { cost, evals: 0 };
    let mut best = (hold, ev.eval(hold));
    let p = DVec2::from(prev);
    let lo = DVec2::new(b[0].0, b[1].0) - p;
    let hi = DVec2::new(b[0].1, b[1].1) - p;
    let (rx, nx) = l1_regions(lo.x, hi.x, lambda[0]);
    let (ry, ny) = l1_regions(lo.y, hi.y, lambda[1]);
    for &(xlo, xhi, xs) in &rx[..nx] {
        for &(ylo, yhi, ys) in &ry[..ny] {
            let qs = QuadraticModel {
                g: DVec2::new(q.g.x + xs, q.g.y + ys),
                ..*q
            };
            if let Some(du) = box_qp(&qs, DVec2::new(xlo, ylo), DVec2::new(xhi, yhi)) {
                let cand = clamp_box((p + du).to_array(), &b);
                if cand != best.0 {
                    let c = ev.eval(cand);
                    if c < best.1 {
                        best = (cand, c);
                    }
                }
            }
        }
    }
    Solution {
        u: best.0,
        cost: best.1,
        evaluations: ev.evals,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches an L1 solve that is not the minimum of quadratic + λ|ΔδR| (a wrong sign
    /// of the shift, a half-box on the wrong side): on random convex models it is never
    /// beaten by a dense grid, and a large λ holds the rudder exactly.
    #[test]
    fn l1_solve_is_the_minimum_and_holds_small_moves() {
        let l = ActuatorLimits::default();
        let mut rng = Lcg(11);
        for _ in 0..200 {
            let (q, prev) = rng.convex_model();
            let lambda = 1e-5 * rng.next();
            let cost = |u: [f64; 2]| {
                let du = DVec2::new(u[0] - prev[0], u[1] - prev[1]);
                q.value(du) + lambda * du.x.abs()
            };
            let e = minimise_quadratic_l1(&l, prev, &q, lambda, cost);
            let g = minimise(
                &l,
                Search::Grid {
                    n: 41,
                    refinements: 3,
                },
                prev,
                cost,
            );
            assert!(e.cost <= g.cost + 1e-12, "{e:?} {g:?}");
        }
        let q = QuadraticModel {
            h: glam::DMat2::from_diagonal(DVec2::new(1e-3, 1e-3)),
            g: DVec2::new(1e-6, 0.0),
            c: 0.0,
        };
        let prev = [0.01, 0.0];
        let cost =
            |u: [f64; 2]| q.value(DVec2::new(u[0] - 0.01, u[1])) + 1e-5 * (u[0] - 0.01).abs();
        assert_eq!(minimise_quadratic_l1(&l, prev, &q, 1e-5, cost).u[0], 0.01);
        let cost0 = |u: [f64; 2]| q.value(DVec2::new(u[0] - 0.01, u[1]));
        assert!(minimise_quadratic(&l, prev, &q, cost0).u[0] < 0.01);
    }

    /// Catches an L1 solve on both inputs that is not the minimum of quadratic +
    /// λ₀|ΔδR| + λ₁|ΔX°| (a thrust shift of the wrong sign, a sign region left out, a
    /// region on the wrong side): on random convex models it is never beaten by a dense
    /// grid; a thrust λ above the gradient holds the thrust exactly while the rudder
    /// still moves; and with λ₁ = 0 it is the rudder-only solve bit for bit.
    #[test]
    fn l1_solve_on_both_inputs_is_the_minimum_and_holds_the_thrust() {
        let l = ActuatorLimits::default();
        let mut rng = Lcg(23);
        for _ in 0..200 {
            let (q, prev) = rng.convex_model();
            let lambda = [1e-5 * rng.next(), 1e-5 * rng.next()];
            let cost = |u: [f64; 2]| {
                let du = DVec2::new(u[0] - prev[0], u[1] - prev[1]);
                q.value(du) + lambda[0] * du.x.abs() + lambda[1] * du.y.abs()
            };
            let e = minimise_quadratic_l1_moves(&l, prev, &q, lambda, cost);
            let g = minimise(
                &l,
                Search::Grid {
                    n: 41,
                    refinements: 3,
                },
                prev,
                cost,
            );
            assert!(e.cost <= g.cost + 1e-12, "{e:?} {g:?}");
            let rudder_only = |u: [f64; 2]| {
                q.value(DVec2::new(u[0] - prev[0], u[1] - prev[1]))
                    + lambda[0] * (u[0] - prev[0]).abs()
            };
            assert_eq!(
                minimise_quadratic_l1_moves(&l, prev, &q, [lambda[0], 0.0], rudder_only),
                minimise_quadratic_l1(&l, prev, &q, lambda[0], rudder_only)
            );
        }
        // The thrust's gradient (1e-6) is below λ₁/2: it holds; the rudder's is not.
        let q = QuadraticModel {
            h: glam::DMat2::from_diagonal(DVec2::new(1e-3, 1e-3)),
            g: DVec2::new(-1e-5, 1e-6),
            c: 0.0,
        };
        let prev = [0.0, 0.01];
        let cost =
            |u: [f64; 2]| q.value(DVec2::new(u[0], u[1] - 0.01)) + 1e-5 * (u[1] - 0.01).abs();
        let s = minimise_quadratic_l1_moves(&l, prev, &q, [0.0, 1e-5], cost);
        assert_eq!(s.u[1], 0.01, "{s:?}");
        assert!(s.u[0] > 0.0, "{s:?}");
        let cost0 = |u: [f64; 2]| q.value(DVec2::new(u[0], u[1] - 0.01));
        assert!(minimise_quadratic(&l, prev, &q, cost0).u[1] < 0.01);
    }

    /// A tiny deterministic generator for the fuzz tests.
    struct Lcg(u64);
    impl Lcg {
        /// A random convex quadratic model of the cost in the move (a positive
        /// semi-definite rank-2 part plus a small diagonal) and a previous command.
        fn convex_model(&mut self) -> (QuadraticModel, [f64; 2]) {
            let a = DVec2::new(self.next() - 0.5, self.next() - 0.5);
            let bb = DVec2::new(self.next() - 0.5, self.next() - 0.5);
            let h = glam::DMat2::from_cols(a * a.x + bb * bb.x, a * a.y + bb * bb.y) * 1e-2
                + glam::DMat2::from_diagonal(DVec2::new(1e-3, 1e-4));
            let q = QuadraticModel {
                h,
                g: DVec2::new(self.next() - 0.5, self.next() - 0.5) * 1e-4,
                c: 1.0,
            };
            let prev = [0.1 * (self.next() - 0.5), 0.02 * (self.next() - 0.5)];
            (q, prev)
        }
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    const METHODS: [Search; 3] = [
        Search::Grid {
            n: 7,
            refinements: 3,
        },
        Search::Grid {
            n: 2,
            refinements: 0,
        },
        Search::Newton { iterations: 6 },
    ];

    #[test]
    fn finds_the_minimum_of_a_quadratic_inside_the_box() {
        let l = ActuatorLimits::default();
        let target = [0.01, 0.002];
        for s in [METHODS[0], METHODS[2]] {
            let sol = minimise(&l, s, [0.0, 0.0], |u| {
                (u[0] - target[0]).powi(2) * 100.0 + (u[1] - target[1]).powi(2) * 1e4
            });
            assert!((sol.u[0] - target[0]).abs() < 2e-4, "{s:?}: {sol:?}");
            assert!((sol.u[1] - target[1]).abs() < 1e-4, "{s:?}: {sol:?}");
            assert!(
                sol.evaluations as usize <= s.max_evaluations(),
                "{s:?}: {sol:?}"
            );
        }
    }

    #[test]
    fn clamps_to_the_rate_limit_when_the_optimum_is_outside() {
        let l = ActuatorLimits::default();
        for s in METHODS {
            let sol = minimise(&l, s, [0.1, 0.0], |u| {
                (u[0] - 1.0).powi(2) + (u[1] + 1.0).powi(2)
            });
            assert!(
                (sol.u[0] - (0.1 + l.max_rudder_step)).abs() < 1e-12,
                "{s:?} {sol:?}"
            );
            assert!(
                (sol.u[1] + l.max_thrust_step).abs() < 1e-12,
                "{s:?} {sol:?}"
            );
        }
    }

    #[test]
    fn all_nan_costs_hold_the_previous_command() {
        let l = ActuatorLimits::default();
        for s in METHODS {
            let sol = minimise(&l, s, [0.05, 0.01], |_| f64::NAN);
            assert_eq!(sol.u, [0.05, 0.01], "{s:?}");
            assert!(sol.cost.is_infinite());
        }
    }

    #[test]
    fn outside_the_absolute_limit_moves_back_at_the_rate_limit() {
        let l = ActuatorLimits::default();
        let prev = [40f64.to_radians(), -0.2];
        let sol = minimise(&l, METHODS[0], prev, |u| u[0] * u[0]);
        assert!(
            (sol.u[0] - (prev[0] - l.max_rudder_step)).abs() < 1e-12,
            "{sol:?}"
        );
        assert!(
            (sol.u[1] - (prev[1] + l.max_thrust_step)).abs() < 1e-12,
            "{sol:?}"
        );
        assert!(l.is_feasible(prev, sol.u));
    }

    /// Fuzz: random limits, previous commands and nasty cost surfaces (multi-modal, NaN
    /// patches, infinities, huge values): the result is always feasible and within budget.
    #[test]
    fn never_returns_an_infeasible_command() {
        let mut rng = Lcg(0x5eed);
        for case in 0..4000 {
            let l = ActuatorLimits {
                max_rudder: rng.range(0.05, 0.7),
                max_rudder_step: rng.range(1e-4, 0.1),
                max_thrust: rng.range(0.001, 0.2),
                max_thrust_step: rng.range(1e-5, 0.02),
            };
            let prev = [
                rng.range(-1.0, 1.0) * l.max_rudder * 1.3,
                rng.range(-1.0, 1.0) * l.max_thrust * 1.3,
            ];
            let (a, b, c, d) = (
                rng.range(-50.0, 50.0),
                rng.range(-50.0, 50.0),
                rng.range(0.0, 1e3),
                rng.range(-1.0, 1.0),
            );
            let kind = case % 4;
            let s = METHODS[case % 3];
            let sol = minimise(&l, s, prev, |u| match kind {
                0 => (a * u[0]).sin() * (b * u[1]).cos() * c,
                1 if u[0] > d * l.max_rudder => f64::NAN,
                1 => -u[0] * a,
                2 if u[1] < 0.0 => f64::NEG_INFINITY,
                2 => u[1],
                _ => c * 1e300 * (u[0] - d).abs(),
            });
            assert!(
                l.is_feasible(prev, sol.u),
                "case {case}: {l:?} prev {prev:?} → {sol:?}"
            );
            assert!(
                sol.evaluations as usize <= s.max_evaluations(),
                "case {case}: {sol:?}"
            );
            let inside = prev[0].abs() <= l.max_rudder && prev[1].abs() <= l.max_thrust;
            if inside {
                assert!(
                    sol.u[0].abs() <= l.max_rudder + 1e-15
                        && sol.u[1].abs() <= l.max_thrust + 1e-15
                );
            }
        }
    }

    fn random_quadratic(rng: &mut Lcg) -> QuadraticModel {
        use glam::DMat2;
        // H = AᵀA (+ occasionally rank one or zero), g anything: convex, like Φ's model.
        let a = [
            rng.range(-30.0, 30.0),
            rng.range(-30.0, 30.0),
            rng.range(-300.0, 300.0),
            rng.range(-300.0, 300.0),
        ];
        let kind = (rng.next() * 4.0) as usize;
        let (a2, a3) = if kind == 0 { (0.0, 0.0) } else { (a[2], a[3]) };
        let mut h = DMat2::from_cols(
            DVec2::new(a[0] * a[0] + a2 * a2, a[0] * a[1] + a2 * a3),
            DVec2::new(a[0] * a[1] + a2 * a3, a[1] * a[1] + a3 * a3),
        );
        if kind == 1 {
            h = DMat2::ZERO;
        }
        QuadraticModel {
            h,
            g: DVec2::new(rng.range(-2.0, 2.0), rng.range(-20.0, 20.0)),
            c: rng.range(0.0, 3.0),
        }
    }

    /// The exact box QP agrees with Newton and with a dense grid on random convex
    /// quadratics (full rank, rank one and zero Hessians; minima inside the box, on an
    /// edge and in a corner; random limits and previous commands). Catches a wrong
    /// interior formula, a missed edge or corner case, or a sign error in the edge
    /// minimisation: the exact answer must never be beaten by either search, and the
    /// dense grid must come within its resolution of it.
    #[test]
    fn exact_box_qp_agrees_with_newton_and_the_grid() {
        let mut rng = Lcg(0xB0C5);
        let newton = Search::Newton { iterations: 12 };
        let grid = Search::Grid {
            n: 81,
            refinements: 0,
        };
        let mut interior = 0;
        for case in 0..2000 {
            let l = ActuatorLimits {
                max_rudder: rng.range(0.05, 0.7),
                max_rudder_step: rng.range(1e-3, 0.1),
                max_thrust: rng.range(0.005, 0.2),
                max_thrust_step: rng.range(1e-4, 0.02),
            };
            let prev = [
                rng.range(-1.0, 1.0) * l.max_rudder,
                rng.range(-1.0, 1.0) * l.max_thrust,
            ];
            let q = random_quadratic(&mut rng);
            let f = |u: [f64; 2]| q.value(DVec2::new(u[0] - prev[0], u[1] - prev[1]));
            let e = minimise_quadratic(&l, prev, &q, f);
            assert!(l.is_feasible(prev, e.u), "case {case}: {e:?}");
            assert!(e.evaluations <= 2);
            let n = minimise(&l, newton, prev, f);
            let g = minimise(&l, grid, prev, f);
            let scale = 1e-12 * (1.0 + q.c.abs() + e.cost.abs());
            assert!(
                e.cost <= n.cost + scale,
                "case {case}: exact {e:?} newton {n:?}"
            );
            assert!(
                e.cost <= g.cost + scale,
                "case {case}: exact {e:?} grid {g:?}"
            );
            // The grid's best point is within a cell of the optimum: its cost can exceed
            // the exact one by at most |∇Φ|·d + d·‖H‖·d with d the cell's half diagonal.
            let b = l.feasible_box(prev);
            let d = DVec2::new((b[0].1 - b[0].0) / 80.0, (b[1].1 - b[1].0) / 80.0);
            let du = DVec2::new(e.u[0] - prev[0], e.u[1] - prev[1]);
            let grad = 2.0 * (q.g + q.h * du);
            let bound = grad.abs().dot(d) + 2.0 * d.dot(q.h.abs() * d) + scale;
            assert!(
                g.cost - e.cost <= bound,
                "case {case}: exact {e:?} grid {g:?} bound {bound}"
            );
            let bx = DVec2::new(b[0].1 - b[0].0, b[1].1 - b[1].0);
            let inside =
                (0..2).all(|i| e.u[i] > b[i].0 + 1e-9 * bx[i] && e.u[i] < b[i].1 - 1e-9 * bx[i]);
            if inside {
                interior += 1;
                // An interior minimum is a stationary point.
                assert!(
                    grad.length() <= 1e-6 * (1.0 + q.g.length()),
                    "case {case}: {grad}"
                );
            }
        }
        assert!(
            interior > 100,
            "the cases must exercise interior minima too: {interior}"
        );
    }

    /// A cost whose model is not finite makes the exact search hold: catches a NaN model
    /// leaking into the command.
    #[test]
    fn exact_search_holds_on_a_non_finite_model() {
        let l = ActuatorLimits::default();
        let q = QuadraticModel {
            h: glam::DMat2::from_cols(DVec2::new(f64::NAN, 0.0), DVec2::new(0.0, 1.0)),
            g: DVec2::ZERO,
            c: 0.0,
        };
        let s = minimise_quadratic(&l, [0.05, 0.01], &q, |_| 1.0);
        assert_eq!(s.u, [0.05, 0.01]);
        assert_eq!(s.evaluations, 1);
    }
}
