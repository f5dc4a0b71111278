//! Regularised closed-form training of the output weights, on nalgebra, allocation-free.
//!
//! All methods see the same centred design matrix `Φc` (`K×P`; the column means are
//! removed so the bias is unpenalised) and, per output, centred targets. The predictor
//! stores `Φc` row-major, which is `Φcᵀ` column-major: nalgebra views it as a `P×K`
//! matrix whose column `i` is row `i`, without copying. Three methods:
//!
//! * **dual ridge**: `w = Φcᵀ (Φc Φcᵀ + λI)⁻¹ z` — one `K×K` Cholesky shared by all outputs;
//! * **primal ridge**: `w = (Φcᵀ Φc + λI)⁻¹ Φcᵀ z` — one `P×P` Cholesky; the same answer;
//! * **Gauss–Newton** on eq. 12, `Σ (tanh(c + Φc w) − τ)² + λ‖w‖²`, started from the ridge
//!   solution: each step is a weighted ridge problem with weights `(1 − tanh²)²`, solved in
//!   the dual form from the already computed Gram matrix.
//!
//! Buffers are sized once in [`Solver::new`]; each factorisation decomposes its buffer in
//! place (`Cholesky::new_unchecked` consumes the matrix and `unpack_dirty` hands the
//! storage back), so nothing allocates per step. nalgebra's `Cholesky::insert_column` /
//! `remove_column` / `rank_one_update` would allocate (they build a new factor, or clone
//! the update vector, for dynamically sized matrices) — and they do not apply here anyway:
//! the per-window normalisation rescales every feature each step, so every entry of the
//! Gram matrix changes, not only the oldest and newest rows (docs/performance.md).
#![allow(clippy::needless_range_loop)] // index-heavy dense linear algebra reads best this way

use nalgebra::{Cholesky, DMatrix, DMatrixView, DMatrixViewMut, DVector, DVectorView, Dyn};

use super::config::N_OUTPUTS;

/// A factorisation found a non-positive pivot (the system is not numerically SPD).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct NotPositiveDefinite;

/// Factorises the SPD matrix in `buf` in place, runs `f` with the factor, and puts the
/// storage back into `buf` (no allocation). A non-finite or non-positive pivot is an error
/// (`f` is not run; `buf` then holds a partly factorised matrix).
fn with_cholesky<R>(
    buf: &mut DMatrix<f64>,
    f: impl FnOnce(&Cholesky<f64, Dyn>) -> R,
) -> Result<R, NotPositiveDefinite> {
    let n = buf.nrows();
    if !buf.iter().all(|x| x.is_finite()) {
        return Err(NotPositiveDefinite);
    }
    let m = std::mem::replace(buf, DMatrix::zeros(0, 0));
    let chol = Cholesky::new_unchecked(m);
    let l = chol.l_dirty();
    let ok = (0..n).all(|i| {
        let d = l[(i, i)];
        d > 0.0 && d.is_finite()
    });
    let r = ok.then(|| f(&chol));
    *buf = chol.unpack_dirty();
    r.ok_or(NotPositiveDefinite)
}

/// Preallocated work space for the training methods.
#[derive(Debug, Clone)]
pub(crate) struct Solver {
    k: usize,
    p: usize,
    /// `Φc Φcᵀ`, `K×K`, without the ridge.
    gram: DMatrix<f64>,
    /// Dual factor storage, `K×K`.
    fac: DMatrix<f64>,
    /// Primal factor storage, `P×P`.
    fac_p: DMatrix<f64>,
    /// Dual coefficients, `K×6`.
    alpha: DMatrix<f64>,
    /// Primal right-hand sides / solutions, `P×6`.
    rhs_p: DMatrix<f64>,
    // Gauss–Newton buffers (length K, K, K, K, P, P).
    o: Vec<f64>,
    sqd: Vec<f64>,
    zw: Vec<f64>,
    a_gn: DVector<f64>,
    mu_d: Vec<f64>,
    w_try: Vec<f64>,
}

impl Solver {
    pub(crate) fn new(k: usize, p: usize) -> Self {
        Self {
            k,
            p,
            gram: DMatrix::zeros(k, k),
            fac: DMatrix::zeros(k, k),
            fac_p: DMatrix::zeros(p, p),
            alpha: DMatrix::zeros(k, N_OUTPUTS),
            rhs_p: DMatrix::zeros(p, N_OUTPUTS),
            o: vec![0.0; k],
            sqd: vec![0.0; k],
            zw: vec![0.0; k],
            a_gn: DVector::zeros(k),
            mu_d: vec![0.0; p],
            w_try: vec![0.0; p],
        }
    }

    /// Computes the Gram matrix `Φc Φcᵀ` (needed by the dual and Gauss–Newton methods):
    /// the dots of the columns of `Φcᵀ`, lower triangle mirrored.
    pub(crate) fn gram(&mut self, phi: &[f64]) {
        let (k, p) = (self.k, self.p);
        let phit = DMatrixView::from_slice(phi, p, k);
        for j in 0..k {
            let cj = phit.column(j);
            for i in j..k {
                let s = phit.column(i).dot(&cj);
                self.gram[(i, j)] = s;
                self.gram[(j, i)] = s;
            }
        }
    }

    /// Dual ridge for all outputs. `z` holds the centred targets, output-major (`6×K`);
    /// `w` receives the weights, output-major (`6×P`). Call [`Solver::gram`] first.
    pub(crate) fn dual_ridge(
        &mut self,
        phi: &[f64],
        z: &[f64],
        lambda: f64,
        w: &mut [f64],
    ) -> Result<(), NotPositiveDefinite> {
        let (k, p) = (self.k, self.p);
        self.fac.copy_from(&self.gram);
        for i in 0..k {
            self.fac[(i, i)] += lambda;
        }
        self.alpha
            .copy_from(&DMatrixView::from_slice(&z[..N_OUTPUTS * k], k, N_OUTPUTS));
        let alpha = &mut self.alpha;
        with_cholesky(&mut self.fac, |c| c.solve_mut(alpha))?;
        let phit = DMatrixView::from_slice(phi, p, k);
        let mut w = DMatrixViewMut::from_slice(&mut w[..N_OUTPUTS * p], p, N_OUTPUTS);
        for m in 0..N_OUTPUTS {
            w.column_mut(m).gemv(1.0, &phit, &self.alpha.column(m), 0.0);
        }
        Ok(())
    }

    /// Primal ridge for all outputs; same arguments and result as [`Solver::dual_ridge`].
    pub(crate) fn primal_ridge(
        &mut self,
        phi: &[f64],
        z: &[f64],
        lambda: f64,
        w: &mut [f64],
    ) -> Result<(), NotPositiveDefinite> {
        let (k, p) = (self.k, self.p);
        let phit = DMatrixView::from_slice(phi, p, k);
        // Φcᵀ Φc = Σ_i (row i)(row i)ᵀ, as rank-one updates of the columns of Φcᵀ.
        self.fac_p.fill(0.0);
        for i in 0..k {
            let c = phit.column(i);
            self.fac_p.ger(1.0, &c, &c, 1.0);
        }
        for f in 0..p {
            self.fac_p[(f, f)] += lambda;
        }
        let z = DMatrixView::from_slice(&z[..N_OUTPUTS * k], k, N_OUTPUTS);
        for m in 0..N_OUTPUTS {
            self.rhs_p.column_mut(m).gemv(1.0, &phit, &z.column(m), 0.0);
        }
        let rhs = &mut self.rhs_p;
        with_cholesky(&mut self.fac_p, |c| c.solve_mut(rhs))?;
        w[..N_OUTPUTS * p].copy_from_slice(self.rhs_p.as_slice());
        Ok(())
    }

    /// Refines the weights `w` (`6×P`) and intercepts `c` by up to `steps` Gauss–Newton steps
    /// on `Σ_i (tanh(c + Φc_i·w) − τ_i)² + λ‖w‖²` per output; `tau` is output-major `6×K`.
    /// A step that does not lower the cost is discarded and ends that output's iteration.
    /// Call [`Solver::gram`] first.
    pub(crate) fn gauss_newton(
        &mut self,
        phi: &[f64],
        tau: &[f64],
        lambda: f64,
        steps: usize,
        w: &mut [f64],
        c: &mut [f64; N_OUTPUTS],
    ) -> Result<(), NotPositiveDefinite> {
        let (k, p) = (self.k, self.p);
        for m in 0..N_OUTPUTS {
            let tm = &tau[m * k..(m + 1) * k];
            for _ in 0..steps {
                let wm = &w[m * p..(m + 1) * p];
                // Residuals at the current weights and the linearisation.
                let mut cost = lambda * wm.iter().map(|x| x * x).sum::<f64>();
                let mut dsum = 0.0;
                let mut zbar = 0.0;
                for i in 0..k {
                    let o = c[m] + dot(&phi[i * p..(i + 1) * p], wm);
                    let y = o.tanh();
                    let e = tm[i] - y;
                    cost += e * e;
                    let g = (1.0 - y * y).max(1.0e-6);
                    let d = g * g;
                    self.o[i] = o;
                    self.sqd[i] = g;
                    self.zw[i] = o + e / g;
                    dsum += d;
                    zbar += d * self.zw[i];
                }
                zbar /= dsum;
                // Weighted column means of Φc.
                self.mu_d.fill(0.0);
                for i in 0..k {
                    let d = self.sqd[i] * self.sqd[i] / dsum;
                    for (mf, x) in self.mu_d.iter_mut().zip(&phi[i * p..(i + 1) * p]) {
                        *mf += d * x;
                    }
                }
                let m2 = dot(&self.mu_d, &self.mu_d);
                // h_i = Φc_i·μ_d, stored in `o` (no longer needed).
                for i in 0..k {
                    self.o[i] = dot(&phi[i * p..(i + 1) * p], &self.mu_d);
                }
                let fac = &mut self.fac;
                for i in 0..k {
                    for j in 0..=i {
                        let v = self.sqd[i]
                            * self.sqd[j]
                            * (self.gram[(i, j)] - self.o[i] - self.o[j] + m2);
                        fac[(i, j)] = v;
                        fac[(j, i)] = v;
                    }
                    fac[(i, i)] += lambda;
                }
                for i in 0..k {
                    self.a_gn[i] = self.sqd[i] * (self.zw[i] - zbar);
                }
                let a_gn = &mut self.a_gn;
                with_cholesky(&mut self.fac, |c| c.solve_mut(a_gn))?;
                self.w_try.fill(0.0);
                for i in 0..k {
                    let a = self.sqd[i] * self.a_gn[i];
                    for ((wf, x), mf) in self
                        .w_try
                        .iter_mut()
                        .zip(&phi[i * p..(i + 1) * p])
                        .zip(&self.mu_d)
                    {
                        *wf += a * (x - mf);
                    }
                }
                let c_try = zbar - dot(&self.mu_d, &self.w_try);
                let mut cost_try = lambda * self.w_try.iter().map(|x| x * x).sum::<f64>();
                for i in 0..k {
                    let e = tm[i] - (c_try + dot(&phi[i * p..(i + 1) * p], &self.w_try)).tanh();
                    cost_try += e * e;
                }
                if cost_try.is_nan() || cost_try > cost {
                    break;
                }
                w[m * p..(m + 1) * p].copy_from_slice(&self.w_try);
                c[m] = c_try;
            }
        }
        Ok(())
    }
}

/// `a·b` (nalgebra's dot product over slice views).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    DVectorView::from_slice(&a[..n], n).dot(&DVectorView::from_slice(&b[..n], n))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random(k: usize, p: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = crate::predictor::rng::SplitMix64::new(seed);
        let phi = (0..k * p).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let z = (0..N_OUTPUTS * k).map(|_| rng.uniform(-0.5, 0.5)).collect();
        (phi, z)
    }

    /// The in-place factorisation solves an SPD system, rejects an indefinite or
    /// non-finite one, and hands its buffer back either way (the next solve reuses it).
    #[test]
    fn in_place_cholesky_solves_and_rejects() {
        let a0 = DMatrix::from_row_slice(3, 3, &[4.0, 2.0, 0.4, 2.0, 3.0, 0.5, 0.4, 0.5, 2.0]);
        let x = DVector::from_row_slice(&[1.0, -2.0, 0.5]);
        let mut b = &a0 * &x;
        let mut buf = a0.clone();
        with_cholesky(&mut buf, |c| c.solve_mut(&mut b)).unwrap();
        assert!((b - x).amax() < 1e-12);
        assert_eq!(buf.shape(), (3, 3));
        let mut bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(with_cholesky(&mut bad, |_| ()).is_err());
        assert_eq!(bad.shape(), (2, 2));
        let mut nan = DMatrix::from_row_slice(2, 2, &[f64::NAN, 0.0, 0.0, 1.0]);
        assert!(with_cholesky(&mut nan, |_| ()).is_err());
    }

    /// Dual and primal ridge are the same estimator: catches a transposed view (row- vs
    /// column-major), a missing ridge term or a wrong output column in either.
    #[test]
    fn dual_and_primal_ridge_agree() {
        for (k, p) in [(5, 9), (15, 47), (12, 7)] {
            let (phi, z) = random(k, p, 3 + k as u64);
            let mut s = Solver::new(k, p);
            s.gram(&phi);
            let mut wd = vec![0.0; N_OUTPUTS * p];
            let mut wp = vec![0.0; N_OUTPUTS * p];
            s.dual_ridge(&phi, &z, 1e-3, &mut wd).unwrap();
            s.primal_ridge(&phi, &z, 1e-3, &mut wp).unwrap();
            for (a, b) in wd.iter().zip(&wp) {
                assert!((a - b).abs() < 1e-9, "{k}x{p}: {a} vs {b}");
            }
        }
    }

    /// The dual solution satisfies its normal equations, `(Φ Φᵀ + λI) α = z` with
    /// `w = Φᵀ α`, checked by plain loops independent of nalgebra: catches a Gram matrix
    /// of the wrong orientation or a solve against the wrong factor.
    #[test]
    fn dual_ridge_satisfies_its_normal_equations() {
        let (k, p, lambda) = (15, 47, 1e-2);
        let (phi, z) = random(k, p, 11);
        let mut s = Solver::new(k, p);
        s.gram(&phi);
        let mut w = vec![0.0; N_OUTPUTS * p];
        s.dual_ridge(&phi, &z, lambda, &mut w).unwrap();
        for m in 0..N_OUTPUTS {
            // Residual of the primal normal equations: Φᵀ(Φ w − z) + λ w = 0.
            let wm = &w[m * p..(m + 1) * p];
            let r: Vec<f64> = (0..k)
                .map(|i| (0..p).map(|f| phi[i * p + f] * wm[f]).sum::<f64>() - z[m * k + i])
                .collect();
            for f in 0..p {
                let g = (0..k).map(|i| phi[i * p + f] * r[i]).sum::<f64>() + lambda * wm[f];
                assert!(g.abs() < 1e-10, "output {m} feature {f}: {g}");
            }
        }
    }
}
