//! Feature construction of the ARMA functional-link network (eq. 11) and the per-window
//! normalisation that puts every signal into `tanh`'s useful range.
//!
//! A row for output time `k` holds, in this order,
//! * the inputs `U(k), U(k−1), …, U(k−m_u)` (2 each),
//! * the outputs `Y(k−1), …, Y(k−m_y)` (6 each),
//! * the enhancements `g(A_j·Û(k) + b_j)`, `j = 1..N_f`, with `g = tanh`.
//!
//! **Normalisation.** Every signal is centred on the *latest* sample of the window and
//! divided by its spread over the window (`max |s − s_latest|`), floored at the configured
//! resolution so that a constant signal (a ship holding still) is never divided by zero.
//! Centring on the latest sample makes the model independent of where the ship is (positions
//! grow without bound over a run) and keeps the newest, most relevant rows near the origin
//! of the features. ψ is unwrapped by the window before it gets here.

use super::config::{PredictorConfig, MAX_NF, N_INPUTS, N_OUTPUTS};
use super::rng::SplitMix64;
use super::transcendental::tanh;
use super::window::Window;

/// Index arithmetic of a feature row.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Layout {
    pub(crate) m_u: usize,
    pub(crate) m_y: usize,
    pub(crate) n_f: usize,
    pub(crate) p: usize,
}

impl Layout {
    pub(crate) fn new(cfg: &PredictorConfig) -> Self {
        Self {
            m_u: cfg.m_u,
            m_y: cfg.m_y,
            n_f: cfg.n_f,
            p: cfg.n_features(),
        }
    }

    /// First index of the lagged outputs.
    pub(crate) fn y_start(&self) -> usize {
        N_INPUTS * (self.m_u + 1)
    }

    /// First index of the enhancement nodes.
    pub(crate) fn enh_start(&self) -> usize {
        self.y_start() + N_OUTPUTS * self.m_y
    }
}

/// The `N_f` random enhancement nodes `g(A_j·Û + b_j)`; `A_j`, `b_j` uniform in `[−1, 1)`.
#[derive(Debug, Clone)]
pub(crate) struct Enhancements {
    a: [[f64; N_INPUTS]; MAX_NF],
    b: [f64; MAX_NF],
    n: usize,
}

impl Enhancements {
    pub(crate) fn new(n: usize, seed: u64) -> Self {
        let mut rng = SplitMix64::new(seed);
        let mut a = [[0.0; N_INPUTS]; MAX_NF];
        let mut b = [0.0; MAX_NF];
        for j in 0..n.min(MAX_NF) {
            for x in a[j].iter_mut() {
                *x = rng.uniform(-1.0, 1.0);
            }
            b[j] = rng.uniform(-1.0, 1.0);
        }
        Self {
            a,
            b,
            n: n.min(MAX_NF),
        }
    }

    /// Evaluates the nodes for the normalised input `u_hat` into `out[..n]`; with
    /// `activate` false, only their pre-activations `A_j·Û + b_j` (the caller applies
    /// `tanh` to many at once).
    #[inline]
    pub(crate) fn eval(&self, u_hat: [f64; N_INPUTS], out: &mut [f64], activate: bool) {
        for ((o, a), b) in out.iter_mut().zip(&self.a[..self.n]).zip(&self.b[..self.n]) {
            let x = a[0] * u_hat[0] + a[1] * u_hat[1] + b;
            *o = if activate { tanh(x) } else { x };
        }
    }
}

/// Per-window normalisation: reference (latest sample) and spreads.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Scaling {
    pub(crate) ref_u: [f64; N_INPUTS],
    pub(crate) inv_su: [f64; N_INPUTS],
    pub(crate) ref_y: [f64; N_OUTPUTS],
    pub(crate) inv_sy: [f64; N_OUTPUTS],
}

impl Scaling {
    /// Reference = latest sample; spread = `max |s − s_latest|` floored at the resolution.
    #[inline(always)]
    pub(crate) fn from_window(w: &Window, cfg: &PredictorConfig) -> Self {
        let last = w.len() - 1;
        let ref_u = w.u(last);
        let ref_y = w.y(last);
        let mut su = cfg.input_spread_floor;
        let mut sy = cfg.output_spread_floor;
        for i in 0..last {
            let (u, y) = (w.u(i), w.y(i));
            for n in 0..N_INPUTS {
                su[n] = su[n].max((u[n] - ref_u[n]).abs());
            }
            for l in 0..N_OUTPUTS {
                sy[l] = sy[l].max((y[l] - ref_y[l]).abs());
            }
        }
        Self {
            ref_u,
            inv_su: su.map(|s| 1.0 / s),
            ref_y,
            inv_sy: sy.map(|s| 1.0 / s),
        }
    }

    /// The normalised output `(y − y_latest) / spread`, per component.
    #[inline]
    pub(crate) fn y_hat(&self, y: [f64; N_OUTPUTS]) -> [f64; N_OUTPUTS] {
        let mut out = [0.0; N_OUTPUTS];
        for l in 0..N_OUTPUTS {
            out[l] = (y[l] - self.ref_y[l]) * self.inv_sy[l];
        }
        out
    }

    #[inline]
    pub(crate) fn u_hat(&self, u: [f64; N_INPUTS]) -> [f64; N_INPUTS] {
        [
            (u[0] - self.ref_u[0]) * self.inv_su[0],
            (u[1] - self.ref_u[1]) * self.inv_su[1],
        ]
    }
}

/// Writes the feature row for an output whose inputs are `u_lag(r) = U(k−r)`,
/// `r = 0..=m_u`, and previous outputs `y_lag(q) = Y(k−q)`, `q = 1..=m_y`; with `activate`
/// false the enhancement slots hold the nodes' pre-activations (see [`Enhancements::eval`]).
#[inline]
pub(crate) fn fill_row(
    lay: &Layout,
    enh: &Enhancements,
    sc: &Scaling,
    u_lag: impl Fn(usize) -> [f64; N_INPUTS],
    y_lag: impl Fn(usize) -> [f64; N_OUTPUTS],
    out: &mut [f64],
    activate: bool,
) {
    for r in 0..=lay.m_u {
        let uh = sc.u_hat(u_lag(r));
        out[N_INPUTS * r] = uh[0];
        out[N_INPUTS * r + 1] = uh[1];
    }
    let ys = lay.y_start();
    for q in 1..=lay.m_y {
        let base = ys + N_OUTPUTS * (q - 1);
        out[base..base + N_OUTPUTS].copy_from_slice(&sc.y_hat(y_lag(q)));
    }
    let es = lay.enh_start();
    enh.eval(sc.u_hat(u_lag(0)), &mut out[es..es + lay.n_f], activate);
}
