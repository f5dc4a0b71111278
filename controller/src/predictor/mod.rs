//! The ARMA functional-link neural-network predictor (paper eqs. 9–12, with eq. 20).
//!
//! Per output `m`, the network is
//!
//! ```text
//! õ_m(k) = c_m + Σ_{r=0..m_u} Σ_n w_u(m,n,r) Û_n(k−r) + Σ_{q=1..m_y} Σ_l w_y(m,l,q) Ŷ_l(k−q)
//!              + Σ_j β_mj tanh(A_j·Û(k) + b_j)
//! Y_m(k) = Y_m(k−1) + [linear rudder/thrust term of eq. 20] + s_m · tanh(õ_m(k))
//! ```
//!
//! where `Û`, `Ŷ` are the window-normalised signals (see the `features` module) and `s_m`
//! scales the largest one-step increment in the window to `target_amplitude` inside `tanh`'s
//! range.
//! The network's output node is thus the paper's `g(õ)`; it learns the scaled one-step
//! **increment** rather than the absolute value. This is still eq. 11 (the `Y_m(k−1)` term is
//! one of its lagged outputs with a fixed unit weight), and with the unpenalised bias the
//! ridge shrinks toward "the window's mean increment" instead of toward "the state is zero".
//!
//! Training every step on the latest `K + max(m_u, m_y)` samples gives `K` rows. Targets are
//! linearised with `atanh`, so training is a linear least-squares problem, regularised
//! (ridge, `λ`, with an unpenalised bias) because it is under-determined (47 weights,
//! 15 rows with the paper's sizes). See the `solve` module and [`TrainingMethod`] for the
//! methods.
//!
//! Nothing allocates after [`Predictor::new`].

mod config;
mod features;
mod kernels;
mod lag;
mod rng;
mod solve;
mod transcendental;
mod window;

pub use config::{
    ConfigError, PredictorConfig, SampleLimits, TrainingMethod, INPUT_NAMES, MAX_FEATURES, MAX_K,
    MAX_MEM, MAX_NF, N_INPUTS, N_OUTPUTS, OUTPUT_NAMES,
};
pub use kernels::Path;
pub use lag::LagState;
pub use rng::SplitMix64;

use crate::decomposition::Decomposition;
use features::{fill_row, Enhancements, Layout, Scaling};
use kernels::{dot_scalar as dot, padded, STRIDE};
use solve::{Dual, Rows, Solver, Targets, Weights};
use thiserror::Error;
use window::{wrap_pi, Window, PSI};

/// The longest training window: `MAX_K` rows and `MAX_MEM` lags before the first.
const WINDOW_MAX: usize = MAX_K + MAX_MEM;

/// The candidate's columns of a row (two inputs, up to `MAX_NF` nodes), padded to whole
/// vectors.
const CANDIDATE_COLS: usize = padded(N_INPUTS + MAX_NF);

/// Why the predictor could not be built or trained.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PredictorError {
    /// A configuration field is out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A decomposition sensitivity is not finite or absurdly large.
    #[error("`{field}` is not finite or exceeds 1e3 in magnitude")]
    Decomposition {
        /// The offending field.
        field: &'static str,
    },
    /// The window does not yet hold `K + max(m_u, m_y)` samples.
    #[error("not enough samples to train: have {have}, need {need}")]
    NotReady {
        /// Samples in the window.
        have: usize,
        /// Samples needed.
        need: usize,
    },
    /// The training system was not numerically positive definite; the previous weights stay.
    #[error("training failed: the {method:?} system is not positive definite")]
    Singular {
        /// The method that failed.
        method: TrainingMethod,
    },
    /// Training produced non-finite weights; the previous weights stay.
    #[error("training produced non-finite weights")]
    NonFinite,
}

/// Why a sample was rejected by [`Predictor::push`]. A rejected sample is not stored and
/// not trained on; the predictor keeps predicting from its last valid window.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum Rejection {
    /// A value is NaN or infinite.
    #[error("sample rejected: `{field}` is not finite")]
    NonFinite {
        /// The offending input or output.
        field: &'static str,
    },
    /// A value exceeds its plausibility limit.
    #[error("sample rejected: |{field}| = {value} exceeds {limit}")]
    OutOfRange {
        /// The offending input or output.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The limit.
        limit: f64,
    },
    /// An output changed implausibly since the previous accepted sample.
    #[error("sample rejected: `{field}` jumped by {step} since the last sample (limit {limit})")]
    Jump {
        /// The offending output.
        field: &'static str,
        /// The change.
        step: f64,
        /// The limit.
        limit: f64,
    },
}

/// What does not depend on the candidate input, precomputed for the current lag state.
#[derive(Debug, Clone, Copy)]
struct Cache {
    /// Any sample at all.
    valid: bool,
    /// A trained network is available.
    net: bool,
    /// Latest output, ψ in the caller's frame.
    base: [f64; N_OUTPUTS],
    /// Latest input.
    u_latest: [f64; N_INPUTS],
    /// Ground-frame decomposition columns at the latest heading (zero without decomposition).
    lin_rudder: [f64; N_OUTPUTS],
    lin_thrust: [f64; N_OUTPUTS],
    /// Bias plus all candidate-independent feature contributions, per output.
    c: [f64; N_OUTPUTS],
    /// Weights of the candidate input `Û(k+1)`, per output.
    w_u0: [[f64; N_INPUTS]; N_OUTPUTS],
    /// Weights of the enhancement nodes, per output.
    w_enh: [[f64; MAX_NF]; N_OUTPUTS],
}

impl Default for Cache {
    fn default() -> Self {
        Self {
            valid: false,
            net: false,
            base: [0.0; N_OUTPUTS],
            u_latest: [0.0; N_INPUTS],
            lin_rudder: [0.0; N_OUTPUTS],
            lin_thrust: [0.0; N_OUTPUTS],
            c: [0.0; N_OUTPUTS],
            w_u0: [[0.0; N_INPUTS]; N_OUTPUTS],
            w_enh: [[0.0; MAX_NF]; N_OUTPUTS],
        }
    }
}

/// The trained network.
///
/// The dual ridge (the default) keeps its **dual form**: `õ_m(φ) = c_m + Σ_i α_im
/// Φc_i·(φ − μ)`, the centred training rows `Φc`, their column means `μ` and the
/// coefficients `α` — the weights `w_m = Φcᵀ α_m` (`6·K·P` multiply-adds) are never
/// formed. The other methods keep primal weights: `õ_m(φ) = bias_m + φ·w_m`.
#[derive(Debug, Clone)]
struct Model {
    trained: bool,
    /// The dual form is in force (else the primal weights).
    dual: bool,
    sc: Scaling,
    /// Increment scale per output.
    st: [f64; N_OUTPUTS],
    /// Primal: weights on the raw (uncentred) normalised features, per output (zero past
    /// `P`).
    w: Box<Weights>,
    /// Primal: `õ = bias + φ·w`.
    bias: [f64; N_OUTPUTS],
    /// Dual: the centred training rows (zero past `P`).
    phi_c: Box<Rows>,
    /// Dual: their column means (zero past `P`).
    mu: [f64; STRIDE],
    /// Dual: the coefficients.
    alpha: Dual,
    /// Dual: the intercepts.
    c: [f64; N_OUTPUTS],
}

impl Model {
    /// Dual form: `g_i = Φc_i·d` for the first `k` rows (`d` padded to whole vectors).
    #[inline(always)]
    fn row_products(&self, path: Path, k: usize, d: &[f64], g: &mut [f64; MAX_K]) {
        for (gi, row) in g[..k].iter_mut().zip(&self.phi_c[..k]) {
            *gi = kernels::dot(path, &row[..d.len()], d);
        }
    }

    /// Dual form: `Σ_i α_im x_i` for output `m`.
    #[inline]
    fn combine(&self, k: usize, m: usize, x: impl Fn(usize) -> f64) -> f64 {
        (0..k).map(|i| self.alpha[i][m] * x(i)).sum()
    }
}

/// The on-line trained ARMA functional-link predictor.
///
/// Typical use, once per control step:
/// 1. [`push`](Self::push) the sample `(U(k), Y(k))` just measured, where `U(k)` is the
///    command that was in force over the step that ended at `Y(k)`;
/// 2. [`train`](Self::train) when [`is_ready`](Self::is_ready);
/// 3. [`predict`](Self::predict) `Y(k+1)` for as many candidate commands `U(k+1)` as the
///    optimiser wants (each costs `O(N_f)` per output).
#[derive(Debug, Clone)]
pub struct Predictor {
    cfg: PredictorConfig,
    decomposition: Option<Decomposition>,
    layout: Layout,
    enh: Enhancements,
    window: Window,
    solver: Solver,
    /// The kernels' code path (AVX2 + FMA where the CPU has it).
    path: Path,
    /// Training design matrix `K×P`, fixed stride (centred in place during training).
    phi: Box<Rows>,
    /// Pre-activations of the `K×N_f` enhancement nodes, gathered for one `tanh` pass.
    enh_args: [f64; MAX_K * MAX_NF],
    /// Column means of `phi`.
    mu: [f64; STRIDE],
    /// Centred `atanh` targets, per output.
    z: Targets,
    /// `tanh`-space targets, per output.
    tau: Targets,
    /// Weights being computed (swapped into the model on success).
    w_new: Box<Weights>,
    /// Dual coefficients being computed (copied into the model on success).
    alpha_new: Dual,
    model: Model,
    cache: Cache,
    rejected: u64,
    jump_streak: u32,
    resets: u64,
}

impl Predictor {
    /// Builds a predictor; allocates every buffer it will ever use.
    ///
    /// `decomposition` enables the output decomposition of eq. 20.
    pub fn new(
        cfg: PredictorConfig,
        decomposition: Option<Decomposition>,
    ) -> Result<Self, PredictorError> {
        cfg.validate()?;
        if let Some(d) = &decomposition {
            d.validate()
                .map_err(|field| PredictorError::Decomposition { field })?;
        }
        let layout = Layout::new(&cfg);
        let (k, p) = (cfg.k, layout.p);
        let path = Path::detect();
        Ok(Self {
            enh: Enhancements::new(cfg.n_f, cfg.seed),
            window: Window::new(cfg.window_len(), decomposition.is_some()),
            solver: Solver::new(k, p, path),
            path,
            phi: Box::new([[0.0; STRIDE]; MAX_K]),
            enh_args: [0.0; MAX_K * MAX_NF],
            mu: [0.0; STRIDE],
            z: [[0.0; MAX_K]; N_OUTPUTS],
            tau: [[0.0; MAX_K]; N_OUTPUTS],
            w_new: Box::new([[0.0; STRIDE]; N_OUTPUTS]),
            alpha_new: [[0.0; N_OUTPUTS]; MAX_K],
            model: Model {
                trained: false,
                dual: false,
                sc: Scaling::default(),
                st: [0.0; N_OUTPUTS],
                w: Box::new([[0.0; STRIDE]; N_OUTPUTS]),
                bias: [0.0; N_OUTPUTS],
                phi_c: Box::new([[0.0; STRIDE]; MAX_K]),
                mu: [0.0; STRIDE],
                alpha: [[0.0; N_OUTPUTS]; MAX_K],
                c: [0.0; N_OUTPUTS],
            },
            cache: Cache::default(),
            rejected: 0,
            jump_streak: 0,
            resets: 0,
            layout,
            decomposition,
            cfg,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &PredictorConfig {
        &self.cfg
    }

    /// The kernels' code path in use ([`Path::detect`] at construction).
    pub fn path(&self) -> Path {
        self.path
    }

    /// Uses the kernels' code path `path` from now on (e.g. [`Path::Scalar`] to compare
    /// against the SIMD path). A path the CPU lacks is not in [`Path::available`].
    pub fn set_path(&mut self, path: Path) {
        if Path::available().contains(&path) {
            self.path = path;
            self.solver.set_path(path);
        }
    }

    /// The output decomposition in force, if any.
    pub fn decomposition(&self) -> Option<&Decomposition> {
        self.decomposition.as_ref()
    }

    /// Samples currently in the window.
    pub fn samples(&self) -> usize {
        self.window.len()
    }

    /// The window holds `K + max(m_u, m_y)` samples, so [`train`](Self::train) can run.
    pub fn is_ready(&self) -> bool {
        self.window.is_full()
    }

    /// A trained network is in use (otherwise [`predict`](Self::predict) falls back to
    /// persistence plus the decomposition's linear terms).
    pub fn is_trained(&self) -> bool {
        self.model.trained
    }

    /// Samples rejected by [`push`](Self::push) so far.
    pub fn rejected_count(&self) -> u64 {
        self.rejected
    }

    /// Times the window was restarted after a persistent jump (see [`SampleLimits`]).
    pub fn reset_count(&self) -> u64 {
        self.resets
    }

    /// Forgets the window and the trained network (counters are kept).
    pub fn reset(&mut self) {
        self.window.clear();
        self.model.trained = false;
        self.jump_streak = 0;
        self.refresh();
    }

    /// Offers sample `(U(k), Y(k))`: `u = (δR, X°)` in force over the step that ended at
    /// `y = (x_g, y_g, ψ, u, v, r)`, all non-dimensional, ψ in rad (wrapped or not).
    ///
    /// A sample with a non-finite or implausible value is rejected, counted and not stored.
    pub fn push(&mut self, u: [f64; N_INPUTS], y: [f64; N_OUTPUTS]) -> Result<(), Rejection> {
        self.push_inner(u, y, true)
    }

    /// [`push`](Self::push) without refreshing the prediction cache, for a caller that
    /// trains next: [`train`](Self::train) refreshes it on success, and the caller must
    /// call [`refresh`](Self::refresh) before predicting when it does not train or the
    /// training fails. Saves one cache refresh per step (a third of the predictor's
    /// arithmetic outside the solve). A rejected sample leaves the cache as it was (the
    /// window did not change); a persistent jump that resets the window refreshes it.
    pub fn push_deferred(
        &mut self,
        u: [f64; N_INPUTS],
        y: [f64; N_OUTPUTS],
    ) -> Result<(), Rejection> {
        self.push_inner(u, y, false)
    }

    fn push_inner(
        &mut self,
        u: [f64; N_INPUTS],
        y: [f64; N_OUTPUTS],
        refresh: bool,
    ) -> Result<(), Rejection> {
        if let Err(rej) = self.check(&u, &y) {
            self.rejected += 1;
            if matches!(rej, Rejection::Jump { .. }) {
                self.jump_streak += 1;
                if self.jump_streak >= self.cfg.limits.jump_reset_after {
                    // The jump persists: take it as real and start a new window.
                    self.resets += 1;
                    self.reset();
                    self.window.push(u, y);
                    self.refresh();
                    return Ok(());
                }
            }
            return Err(rej);
        }
        self.jump_streak = 0;
        self.window.push(u, y);
        if refresh {
            self.refresh();
        }
        Ok(())
    }

    fn check(&self, u: &[f64; N_INPUTS], y: &[f64; N_OUTPUTS]) -> Result<(), Rejection> {
        let lim = &self.cfg.limits;
        for (v, field) in u.iter().zip(INPUT_NAMES).chain(y.iter().zip(OUTPUT_NAMES)) {
            if !v.is_finite() {
                return Err(Rejection::NonFinite { field });
            }
        }
        for ((v, field), limit) in u.iter().zip(INPUT_NAMES).zip(lim.input_abs_max) {
            if v.abs() > limit {
                let value = *v;
                return Err(Rejection::OutOfRange {
                    field,
                    value,
                    limit,
                });
            }
        }
        for ((v, field), limit) in y.iter().zip(OUTPUT_NAMES).zip(lim.output_abs_max) {
            if v.abs() > limit {
                let value = *v;
                return Err(Rejection::OutOfRange {
                    field,
                    value,
                    limit,
                });
            }
        }
        if let Some(prev) = self.window.latest_y() {
            for l in 0..N_OUTPUTS {
                let step = if l == PSI {
                    wrap_pi(y[l] - self.window.last_raw_psi()).abs()
                } else {
                    (y[l] - prev[l]).abs()
                };
                if step > lim.max_step[l] {
                    return Err(Rejection::Jump {
                        field: OUTPUT_NAMES[l],
                        step,
                        limit: lim.max_step[l],
                    });
                }
            }
        }
        Ok(())
    }

    /// Trains the network on the current window (`K` rows). On error the previous network,
    /// if any, stays in use.
    pub fn train(&mut self) -> Result<(), PredictorError> {
        match self.path {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Path::Avx2Fma` exists only after AVX2 and FMA were detected.
            Path::Avx2Fma => unsafe { self.train_avx2() },
            Path::Scalar => self.train_body(),
        }
    }

    /// [`train`](Self::train)'s body compiled for AVX2 + FMA: the compiler may widen its
    /// element-wise loops to 256-bit vectors and inlines the vector kernels it calls.
    /// Rust never fuses a multiply and an add by itself (only the kernels' explicit FMAs,
    /// which both builds call) and never reorders a sum, so every value is bit for bit the
    /// baseline build's (`the_avx2_builds_of_training_and_refresh_are_bit_identical`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn train_avx2(&mut self) -> Result<(), PredictorError> {
        self.train_body()
    }

    #[inline(always)]
    fn train_body(&mut self) -> Result<(), PredictorError> {
        if !self.window.is_full() {
            return Err(PredictorError::NotReady {
                have: self.window.len(),
                need: self.window.capacity(),
            });
        }
        let (k, p) = (self.cfg.k, self.layout.p);
        let mem = self.cfg.memory();
        let sc = Scaling::from_window(&self.window, &self.cfg);
        let w = &self.window;

        // Design matrix (the layout of `fill_row`, which the predictions use): each
        // sample of the window is normalised once, newest first, so that a row's lags
        // (`Û(t) … Û(t−m_u)`, then `Ŷ(t−1) … Ŷ(t−m_y)`) are two contiguous runs: two
        // copies a row instead of one per lag.
        let (us, ys) = (w.us(), w.ys());
        let n_s = us.len().min(WINDOW_MAX);
        let mut uh = [0.0; N_INPUTS * WINDOW_MAX];
        let mut yh = [0.0; N_OUTPUTS * WINDOW_MAX];
        for t in 0..n_s {
            let s = n_s - 1 - t;
            uh[N_INPUTS * s..N_INPUTS * (s + 1)].copy_from_slice(&sc.u_hat(us[t]));
            yh[N_OUTPUTS * s..N_OUTPUTS * (s + 1)].copy_from_slice(&sc.y_hat(ys[t]));
        }
        let (ys0, es, nf) = (
            self.layout.y_start(),
            self.layout.enh_start(),
            self.layout.n_f,
        );
        let (m_u, m_y) = (self.layout.m_u, self.layout.m_y);
        let (nu, ny) = (N_INPUTS * (m_u + 1), N_OUTPUTS * m_y);
        let args = &mut self.enh_args[..k * nf];
        for (i, row) in self.phi[..k].iter_mut().enumerate() {
            // Sample t = mem + i sits at s (t ≥ mem ≥ m_u, m_y: every lag is stored).
            let s = n_s - 1 - (mem + i);
            row[..nu].copy_from_slice(&uh[N_INPUTS * s..N_INPUTS * s + nu]);
            row[ys0..ys0 + ny].copy_from_slice(&yh[N_OUTPUTS * (s + 1)..N_OUTPUTS * (s + 1) + ny]);
            // The enhancement nodes' pre-activations, for one vectorised tanh pass.
            let u_t = [uh[N_INPUTS * s], uh[N_INPUTS * s + 1]];
            self.enh.eval(u_t, &mut args[i * nf..(i + 1) * nf], false);
        }
        transcendental::tanh_slice(self.path, args);
        for (i, a) in args.chunks_exact(nf.max(1)).enumerate().take(k) {
            self.phi[i][es..es + nf].copy_from_slice(a);
        }

        // Targets: one-step increments less the linear decomposition terms.
        let mut st = self.cfg.output_spread_floor;
        for i in 0..k {
            let t = mem + i;
            let (y, yp) = (w.y(t), w.y(t - 1));
            // The rotation by yp's ψ, kept by the window since yp entered it.
            let lin = match &self.decomposition {
                Some(d) => {
                    let (u, u_prev) = (w.u(t), w.u(t - 1));
                    d.linear_response_rotated(w.rot(t - 1), [u[0] - u_prev[0], u[1] - u_prev[1]])
                }
                None => [0.0; N_OUTPUTS],
            };
            for l in 0..N_OUTPUTS {
                let d = y[l] - yp[l] - lin[l];
                self.tau[l][i] = d;
                st[l] = st[l].max(d.abs());
            }
        }
        let amp = self.cfg.target_amplitude;
        for s in st.iter_mut() {
            *s /= amp;
        }
        let mut zbar = [0.0; N_OUTPUTS];
        for l in 0..N_OUTPUTS {
            let inv = 1.0 / st[l];
            for i in 0..k {
                self.tau[l][i] *= inv;
            }
            // The whole row (a fixed-size copy), `atanh` over whole 4-lane vectors: the
            // lanes past K are never read, and each lane is computed on its own.
            self.z[l] = self.tau[l];
            transcendental::atanh_slice(self.path, &mut self.z[l][..padded(k)]);
            let z = &mut self.z[l][..k];
            zbar[l] = z.iter().sum::<f64>() / k as f64;
            for x in z.iter_mut() {
                *x -= zbar[l];
            }
        }

        // Centre the columns (unpenalised bias), over the padded length (the padding
        // is zero in every row and stays zero): `m + 1·x` and `x + (−1)·m` round as
        // `m + x` and `x − m` do, fused or not.
        let n = padded(p);
        self.mu.fill(0.0);
        for row in &self.phi[..k] {
            kernels::axpy(self.path, 1.0, &row[..n], &mut self.mu[..n]);
        }
        for m in self.mu[..p].iter_mut() {
            *m /= k as f64;
        }
        for row in self.phi[..k].iter_mut() {
            kernels::axpy(self.path, -1.0, &self.mu[..n], &mut row[..n]);
        }

        let lambda = self.cfg.ridge;
        let method = self.cfg.method;
        let mut c = zbar;
        let singular = |_| PredictorError::Singular { method };
        match method {
            TrainingMethod::DualRidge => {
                self.solver.gram(&self.phi);
                self.solver
                    .dual_coefficients(&self.z, lambda, &mut self.alpha_new)
                    .map_err(singular)?;
                let finite = self.alpha_new[..k]
                    .iter()
                    .all(|a| a.iter().all(|x| x.is_finite()));
                if !(finite && c.iter().all(|x| x.is_finite())) {
                    return Err(PredictorError::NonFinite);
                }
                // The centred rows become the model's; the old ones are overwritten by
                // the next training.
                std::mem::swap(&mut self.model.phi_c, &mut self.phi);
                self.model.mu = self.mu;
                self.model.alpha = self.alpha_new;
                self.model.c = c;
                self.model.dual = true;
                self.model.sc = sc;
                self.model.st = st;
                self.model.trained = true;
                self.refresh();
                return Ok(());
            }
            TrainingMethod::PrimalRidge => {
                self.solver
                    .primal_ridge(&self.phi, &self.z, lambda, &mut self.w_new)
                    .map_err(singular)?;
            }
            TrainingMethod::GaussNewton => {
                self.solver.gram(&self.phi);
                self.solver
                    .dual_ridge(&self.phi, &self.z, lambda, &mut self.w_new)
                    .map_err(singular)?;
                self.solver
                    .gauss_newton(
                        &self.phi,
                        &self.tau,
                        lambda,
                        self.cfg.gauss_newton_steps,
                        &mut self.w_new,
                        &mut c,
                    )
                    .map_err(singular)?;
            }
        }

        let mut bias = [0.0; N_OUTPUTS];
        for l in 0..N_OUTPUTS {
            bias[l] = c[l] - dot(&self.mu[..p], &self.w_new[l][..p]);
        }
        let finite = self
            .w_new
            .iter()
            .all(|wl| wl[..p].iter().all(|x| x.is_finite()));
        if !(finite && bias.iter().all(|x| x.is_finite())) {
            return Err(PredictorError::NonFinite);
        }
        std::mem::swap(&mut self.model.w, &mut self.w_new);
        self.model.bias = bias;
        self.model.dual = false;
        self.model.sc = sc;
        self.model.st = st;
        self.model.trained = true;
        self.refresh();
        Ok(())
    }

    /// Linear decomposition term for the step from input `u_prev` to `u` starting at `psi`.
    #[inline]
    fn linear(&self, psi: f64, u: [f64; N_INPUTS], u_prev: [f64; N_INPUTS]) -> [f64; N_OUTPUTS] {
        match &self.decomposition {
            Some(d) => d.linear_response(psi, [u[0] - u_prev[0], u[1] - u_prev[1]]),
            None => [0.0; N_OUTPUTS],
        }
    }

    /// Recomputes the prediction cache (the candidate-independent part of the next
    /// prediction) from the window and the trained network: what [`push`](Self::push)
    /// and a successful [`train`](Self::train) do.
    pub fn refresh(&mut self) {
        match self.path {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Path::Avx2Fma` exists only after AVX2 and FMA were detected.
            Path::Avx2Fma => unsafe { self.refresh_avx2() },
            Path::Scalar => self.refresh_body(),
        }
    }

    /// [`refresh`](Self::refresh)'s body compiled for AVX2 + FMA, as
    /// [`train`](Self::train)'s (no fusion the source does not write, no reordered sum:
    /// the same bits).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn refresh_avx2(&mut self) {
        self.refresh_body()
    }

    #[inline(always)]
    fn refresh_body(&mut self) {
        let (Some(y), Some(u)) = (self.window.latest_y(), self.window.latest_u()) else {
            self.cache = Cache::default();
            return;
        };
        let mut cache = Cache {
            valid: true,
            u_latest: u,
            base: y,
            ..Cache::default()
        };
        cache.base[PSI] = self.window.last_raw_psi();
        if let Some(d) = &self.decomposition {
            // The latest sample's rotation, kept by the window: `ground_frame(y[PSI])`.
            (cache.lin_rudder, cache.lin_thrust) =
                d.ground_frame_rotated(self.window.rot(self.window.len() - 1));
        }
        if self.model.trained {
            let p = self.layout.p;
            let mut row = [0.0; MAX_FEATURES];
            let w = &self.window;
            let n = w.len();
            // Candidate slot filled with the reference: only the candidate-independent
            // columns (`N_INPUTS..es`) are read below, so the nodes are left as their
            // pre-activations (no `tanh` for columns nobody reads).
            let sc = &self.model.sc;
            fill_row(
                &self.layout,
                &self.enh,
                sc,
                |r| if r == 0 { sc.ref_u } else { w.u(n - r) },
                |q| w.y(n - q),
                &mut row[..p],
                false,
            );
            let (es, nf) = (self.layout.enh_start(), self.layout.n_f);
            let md = &self.model;
            if md.dual {
                // c_m + Σ_i α_im Φc_i·(φ − μ) with the candidate's features left out of
                // φ (their −μ part stays): K dots of the padded length.
                let (k, n) = (self.cfg.k, padded(p));
                let mut d = [0.0; STRIDE];
                for f in 0..p {
                    let fixed = (N_INPUTS..es).contains(&f);
                    d[f] = if fixed { row[f] } else { 0.0 } - md.mu[f];
                }
                let mut g = [0.0; MAX_K];
                md.row_products(self.path, k, &d[..n], &mut g);
                // The candidate's weights `Σ_i α_il Φc_i[j]` for its columns j (the two
                // inputs, then the nodes), row by row: each row's candidate columns
                // gathered once into a padded vector and added, scaled by α_il, into
                // every output's accumulator (the same sums in the same order as one
                // output at a time).
                let nc = padded(N_INPUTS + nf);
                let mut acc = [[0.0; CANDIDATE_COLS]; N_OUTPUTS];
                let mut cg = [0.0; N_OUTPUTS];
                for (i, (row, a)) in md.phi_c[..k].iter().zip(&md.alpha[..k]).enumerate() {
                    // Fixed-size copies: the nodes are the row's last columns, so the
                    // values past them are the row's zero padding (es + MAX_NF ≤ STRIDE).
                    let mut rc = [0.0; CANDIDATE_COLS];
                    rc[..N_INPUTS].copy_from_slice(&row[..N_INPUTS]);
                    rc[N_INPUTS..N_INPUTS + MAX_NF].copy_from_slice(&row[es..es + MAX_NF]);
                    for l in 0..N_OUTPUTS {
                        cg[l] += a[l] * g[i];
                        // Separate multiply and add (not the fused axpy): the sums round
                        // exactly as before.
                        for (s, x) in acc[l][..nc].iter_mut().zip(&rc[..nc]) {
                            *s += a[l] * x;
                        }
                    }
                }
                for l in 0..N_OUTPUTS {
                    cache.c[l] = md.c[l] + cg[l];
                    cache.w_u0[l] = [acc[l][0], acc[l][1]];
                    // Past the nodes `acc` holds zeros (zero padding times α).
                    cache.w_enh[l].copy_from_slice(&acc[l][N_INPUTS..N_INPUTS + MAX_NF]);
                }
            } else {
                for l in 0..N_OUTPUTS {
                    let wl = &md.w[l][..p];
                    cache.c[l] = md.bias[l] + dot(&row[N_INPUTS..es], &wl[N_INPUTS..es]);
                    cache.w_u0[l] = [wl[0], wl[1]];
                    cache.w_enh[l][..nf].copy_from_slice(&wl[es..p]);
                }
            }
            cache.net = true;
        }
        self.cache = cache;
    }

    /// Predicts `Y(k+1) = (x_g, y_g, ψ, u, v, r)` for the candidate command `u_next = U(k+1)`,
    /// where `k` is the latest accepted sample. ψ is continuous with the last pushed ψ.
    ///
    /// Before the first successful [`train`](Self::train) this is persistence of the latest
    /// sample plus the decomposition's linear terms; with no sample at all it is zero.
    /// Costs `N_f + 6` `tanh` evaluations and about `6·(N_f + 4)` multiply-adds.
    #[inline]
    pub fn predict(&self, u_next: [f64; N_INPUTS]) -> [f64; N_OUTPUTS] {
        let c = &self.cache;
        if !c.valid {
            return [0.0; N_OUTPUTS];
        }
        let du = [u_next[0] - c.u_latest[0], u_next[1] - c.u_latest[1]];
        let mut y = c.base;
        for ((yl, a), b) in y.iter_mut().zip(c.lin_rudder).zip(c.lin_thrust) {
            *yl += a * du[0] + b * du[1];
        }
        if c.net {
            let uh = self.model.sc.u_hat(u_next);
            let nf = self.layout.n_f;
            // The nodes' and the outputs' `tanh` each as one slice over whole vectors (the
            // element function of the scalar `tanh`, lane by lane: the same values; the
            // lanes past the real ones hold zeros and are not read).
            let mut e = [0.0; MAX_NF];
            self.enh.eval(uh, &mut e[..nf], false);
            transcendental::tanh_slice(self.path, &mut e[..padded(nf)]);
            let mut o = [0.0; padded(N_OUTPUTS)];
            for (l, ol) in o.iter_mut().enumerate().take(N_OUTPUTS) {
                *ol = c.c[l]
                    + c.w_u0[l][0] * uh[0]
                    + c.w_u0[l][1] * uh[1]
                    + dot(&c.w_enh[l][..nf], &e[..nf]);
            }
            transcendental::tanh_slice(self.path, &mut o);
            for (l, yl) in y.iter_mut().enumerate() {
                *yl += self.model.st[l] * o[l];
            }
        }
        y
    }

    /// The current lag state (the latest samples), or `None` with an empty window.
    pub fn lag_state(&self) -> Option<LagState> {
        let n = self.window.len();
        if n == 0 {
            return None;
        }
        let mut lag = LagState {
            u: [[0.0; N_INPUTS]; MAX_MEM],
            y: [[0.0; N_OUTPUTS]; MAX_MEM],
            psi_offset: self.window.psi_offset(),
        };
        for i in 0..n.min(MAX_MEM) {
            lag.u[i] = self.window.u(n - 1 - i);
            lag.y[i] = self.window.y(n - 1 - i);
        }
        Some(lag)
    }

    /// Predicts the output one step after `lag` for the candidate `u_next`, in the internal
    /// frame (ψ unwrapped).
    fn predict_internal(&self, lag: &LagState, u_next: [f64; N_INPUTS]) -> [f64; N_OUTPUTS] {
        let mut y = lag.y[0];
        let lin = self.linear(lag.y[0][PSI], u_next, lag.u[0]);
        for (a, b) in y.iter_mut().zip(lin) {
            *a += b;
        }
        if self.model.trained {
            let p = self.layout.p;
            let mut row = [0.0; MAX_FEATURES];
            fill_row(
                &self.layout,
                &self.enh,
                &self.model.sc,
                |r| if r == 0 { u_next } else { lag.u[r - 1] },
                |q| lag.y[q - 1],
                &mut row[..p],
                true,
            );
            let md = &self.model;
            if md.dual {
                let (k, n) = (self.cfg.k, padded(p));
                let mut d = [0.0; STRIDE];
                for f in 0..p {
                    d[f] = row[f] - md.mu[f];
                }
                let mut g = [0.0; MAX_K];
                md.row_products(self.path, k, &d[..n], &mut g);
                for (l, yl) in y.iter_mut().enumerate() {
                    let o = md.c[l] + md.combine(k, l, |i| g[i]);
                    *yl += md.st[l] * transcendental::tanh(o);
                }
            } else {
                for (l, yl) in y.iter_mut().enumerate() {
                    let o = md.bias[l] + dot(&row[..p], &md.w[l][..p]);
                    *yl += md.st[l] * transcendental::tanh(o);
                }
            }
        }
        y
    }

    /// Predicts the output one step after a (possibly hypothetical) lag state, with the
    /// trained weights. `predict_from(&lag_state(), u)` equals [`predict`](Self::predict)`(u)`
    /// up to rounding; this path rebuilds the whole feature row (`O(P)` per output).
    pub fn predict_from(&self, lag: &LagState, u_next: [f64; N_INPUTS]) -> [f64; N_OUTPUTS] {
        let mut y = self.predict_internal(lag, u_next);
        y[PSI] += lag.psi_offset;
        y
    }

    /// Predicts one step after `lag` for `u_next` and advances `lag` by that predicted step
    /// (for recursive multi-step prediction). The trained weights are not touched.
    pub fn rollout_step(&self, lag: &mut LagState, u_next: [f64; N_INPUTS]) -> [f64; N_OUTPUTS] {
        let y = self.predict_internal(lag, u_next);
        lag.shift(u_next, y);
        let mut out = y;
        out[PSI] += lag.psi_offset;
        out
    }
}

#[cfg(test)]
mod tests;
