//! Regularised closed-form training of the output weights, allocation-free.
//!
//! All methods see the same centred design matrix `Φc` (`K×P`, row-major; the column means
//! are removed so the bias is unpenalised) and, per output, centred targets. Three methods:
//!
//! * **dual ridge**: `w = Φcᵀ (Φc Φcᵀ + λI)⁻¹ z` — one `K×K` Cholesky shared by all outputs;
//! * **primal ridge**: `w = (Φcᵀ Φc + λI)⁻¹ Φcᵀ z` — one `P×P` Cholesky; the same answer;
//! * **Gauss–Newton** on eq. 12, `Σ (tanh(c + Φc w) − τ)² + λ‖w‖²`, started from the ridge
//!   solution: each step is a weighted ridge problem with weights `(1 − tanh²)²`, solved in
//!   the dual form from the already computed Gram matrix.
//!
//! Buffers are sized once in [`Solver::new`].
#![allow(clippy::needless_range_loop)] // index-heavy dense linear algebra reads best this way

use super::config::N_OUTPUTS;

/// A factorisation found a non-positive pivot (the system is not numerically SPD).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct NotPositiveDefinite;

/// In-place Cholesky factorisation `A = L Lᵀ` of a row-major `n×n` SPD matrix; the lower
/// triangle of `a` is replaced by `L` (the upper triangle is left untouched).
pub(crate) fn cholesky(a: &mut [f64], n: usize) -> Result<(), NotPositiveDefinite> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(NotPositiveDefinite);
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        let inv = 1.0 / d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s * inv;
        }
    }
    Ok(())
}

/// Solves `L Lᵀ x = b` in place, `l` from [`cholesky`].
pub(crate) fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// Preallocated work space for the training methods.
#[derive(Debug, Clone)]
pub(crate) struct Solver {
    k: usize,
    p: usize,
    /// `Φc Φcᵀ`, `K×K`, without the ridge.
    gram: Vec<f64>,
    /// Factor storage, `max(K, P)²`.
    fac: Vec<f64>,
    /// Right-hand side / solution, `max(K, P)`.
    rhs: Vec<f64>,
    // Gauss–Newton buffers (length K, K, K, P, P).
    o: Vec<f64>,
    sqd: Vec<f64>,
    zw: Vec<f64>,
    mu_d: Vec<f64>,
    w_try: Vec<f64>,
}

impl Solver {
    pub(crate) fn new(k: usize, p: usize) -> Self {
        let n = k.max(p);
        Self {
            k,
            p,
            gram: vec![0.0; k * k],
            fac: vec![0.0; n * n],
            rhs: vec![0.0; n],
            o: vec![0.0; k],
            sqd: vec![0.0; k],
            zw: vec![0.0; k],
            mu_d: vec![0.0; p],
            w_try: vec![0.0; p],
        }
    }

    /// Computes the Gram matrix `Φc Φcᵀ` (needed by the dual and Gauss–Newton methods).
    pub(crate) fn gram(&mut self, phi: &[f64]) {
        let (k, p) = (self.k, self.p);
        for i in 0..k {
            let ri = &phi[i * p..(i + 1) * p];
            for j in 0..=i {
                let rj = &phi[j * p..(j + 1) * p];
                let s: f64 = ri.iter().zip(rj).map(|(a, b)| a * b).sum();
                self.gram[i * k + j] = s;
                self.gram[j * k + i] = s;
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
        self.fac[..k * k].copy_from_slice(&self.gram);
        for i in 0..k {
            self.fac[i * k + i] += lambda;
        }
        cholesky(&mut self.fac[..k * k], k)?;
        for m in 0..N_OUTPUTS {
            let alpha = &mut self.rhs[..k];
            alpha.copy_from_slice(&z[m * k..(m + 1) * k]);
            cholesky_solve(&self.fac[..k * k], k, alpha);
            let wm = &mut w[m * p..(m + 1) * p];
            wm.fill(0.0);
            for i in 0..k {
                let a = alpha[i];
                for (wf, x) in wm.iter_mut().zip(&phi[i * p..(i + 1) * p]) {
                    *wf += a * x;
                }
            }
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
        let a = &mut self.fac[..p * p];
        for f in 0..p {
            for g in 0..=f {
                let mut s = 0.0;
                for i in 0..k {
                    s += phi[i * p + f] * phi[i * p + g];
                }
                a[f * p + g] = s;
                a[g * p + f] = s;
            }
            a[f * p + f] += lambda;
        }
        cholesky(a, p)?;
        for m in 0..N_OUTPUTS {
            let zm = &z[m * k..(m + 1) * k];
            let b = &mut self.rhs[..p];
            for f in 0..p {
                let mut s = 0.0;
                for i in 0..k {
                    s += phi[i * p + f] * zm[i];
                }
                b[f] = s;
            }
            cholesky_solve(&self.fac[..p * p], p, b);
            w[m * p..(m + 1) * p].copy_from_slice(&self.rhs[..p]);
        }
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
                let fac = &mut self.fac[..k * k];
                for i in 0..k {
                    for j in 0..=i {
                        let v = self.sqd[i]
                            * self.sqd[j]
                            * (self.gram[i * k + j] - self.o[i] - self.o[j] + m2);
                        fac[i * k + j] = v;
                        fac[j * k + i] = v;
                    }
                    fac[i * k + i] += lambda;
                }
                cholesky(fac, k)?;
                let alpha = &mut self.rhs[..k];
                for i in 0..k {
                    alpha[i] = self.sqd[i] * (self.zw[i] - zbar);
                }
                cholesky_solve(&self.fac[..k * k], k, alpha);
                self.w_try.fill(0.0);
                for i in 0..k {
                    let a = self.sqd[i] * alpha[i];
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

#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_spd_system() {
        let a0 = [4.0, 2.0, 0.4, 2.0, 3.0, 0.5, 0.4, 0.5, 2.0];
        let mut a = a0;
        cholesky(&mut a, 3).unwrap();
        let x = [1.0, -2.0, 0.5];
        let mut b = [0.0; 3];
        for i in 0..3 {
            b[i] = (0..3).map(|j| a0[i * 3 + j] * x[j]).sum();
        }
        cholesky_solve(&a, 3, &mut b);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-12);
        }
        let mut bad = [1.0, 2.0, 2.0, 1.0];
        assert!(cholesky(&mut bad, 2).is_err());
    }

    #[test]
    fn dual_and_primal_ridge_agree() {
        let (k, p) = (5, 9);
        let mut phi = vec![0.0; k * p];
        let mut rng = crate::predictor::rng::SplitMix64::new(3);
        for x in phi.iter_mut() {
            *x = rng.uniform(-1.0, 1.0);
        }
        let mut z = vec![0.0; N_OUTPUTS * k];
        for x in z.iter_mut() {
            *x = rng.uniform(-0.5, 0.5);
        }
        let mut s = Solver::new(k, p);
        s.gram(&phi);
        let mut wd = vec![0.0; N_OUTPUTS * p];
        let mut wp = vec![0.0; N_OUTPUTS * p];
        s.dual_ridge(&phi, &z, 1e-3, &mut wd).unwrap();
        s.primal_ridge(&phi, &z, 1e-3, &mut wp).unwrap();
        for (a, b) in wd.iter().zip(&wp) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }
}
