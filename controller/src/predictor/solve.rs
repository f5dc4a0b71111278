//! Regularised closed-form training of the output weights, on fixed-size storage,
//! allocation-free.
//!
//! All methods see the same centred design matrix `Φc` (`K×P`, row-major with the fixed
//! stride of [`super::kernels::STRIDE`]; the column means are removed so the bias is
//! unpenalised) and, per output, centred targets. Three methods:
//!
//! * **dual ridge**: `w = Φcᵀ (Φc Φcᵀ + λI)⁻¹ z` — one `K×K` Cholesky shared by all outputs,
//!   on fixed `MAX_K × MAX_K` arrays (the Gram matrix, the factor, the six solves and the
//!   weights `Φcᵀα` run on the [`Path`] chosen at run time: AVX2 + FMA or scalar);
//! * **primal ridge**: `w = (Φcᵀ Φc + λI)⁻¹ Φcᵀ z` — one `P×P` Cholesky (nalgebra); the same
//!   answer, kept as a cross-check;
//! * **Gauss–Newton** on eq. 12, `Σ (tanh(c + Φc w) − τ)² + λ‖w‖²`, started from the ridge
//!   solution: each step is a weighted ridge problem with weights `(1 − tanh²)²`, solved in
//!   the dual form from the already computed Gram matrix.
//!
//! Buffers are sized once in [`Solver::new`]; nothing allocates per step. An incremental
//! (sliding-window) update of the factor does not apply: the per-window normalisation
//! rescales every feature each step, so every entry of the Gram matrix changes, not only
//! the oldest and newest rows (docs/performance.md).
#![allow(clippy::needless_range_loop)] // index-heavy dense linear algebra reads best this way

use nalgebra::{Cholesky, DMatrix, DVectorView, Dyn};

use super::config::{MAX_K, N_OUTPUTS};
use super::kernels::{self, padded, Path, STRIDE};

/// A factorisation found a non-positive pivot (the system is not numerically SPD).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct NotPositiveDefinite;

/// A `MAX_K × MAX_K` matrix, row-major.
pub(crate) type Square = [[f64; MAX_K]; MAX_K];

/// A design matrix: `MAX_K` rows of [`STRIDE`] values.
pub(crate) type Rows = [[f64; STRIDE]; MAX_K];

/// Weights per output, [`STRIDE`] each (zero past `P`).
pub(crate) type Weights = [[f64; STRIDE]; N_OUTPUTS];

/// Targets per output, `MAX_K` each.
pub(crate) type Targets = [[f64; MAX_K]; N_OUTPUTS];

/// Dual coefficients: row `i` (training row), column `m` (output).
pub(crate) type Dual = [[f64; N_OUTPUTS]; MAX_K];

/// Factorises the leading `k×k` block of the SPD matrix `a` in place: its lower triangle
/// becomes `L` with `L Lᵀ = a` (the strict upper triangle is left as it was). A
/// non-positive or non-finite pivot is an error (a NaN or ∞ anywhere reaches a pivot).
pub(crate) fn cholesky(a: &mut Square, k: usize) -> Result<(), NotPositiveDefinite> {
    for j in 0..k {
        // Row j (being finished) and the rows below it, borrowed apart (no row copy).
        let (upper, lower) = a.split_at_mut(j + 1);
        let rj = &mut upper[j];
        let d = rj[j] - kernels::dot_scalar(&rj[..j], &rj[..j]);
        if !(d > 0.0 && d.is_finite()) {
            return Err(NotPositiveDefinite);
        }
        let d = d.sqrt();
        rj[j] = d;
        let inv = 1.0 / d;
        let lj = &rj[..j];
        for row in lower[..k - j - 1].iter_mut() {
            row[j] = (row[j] - kernels::dot_scalar(&row[..j], lj)) * inv;
        }
    }
    Ok(())
}

/// Solves `L Lᵀ x = b` in place for `C` right-hand sides (`b[i][m]`: row `i`, column `m`),
/// `L` the factor [`cholesky`] left in the lower triangle of `l`.
pub(crate) fn cholesky_solve<const C: usize>(l: &Square, k: usize, b: &mut [[f64; C]; MAX_K]) {
    for i in 0..k {
        let inv = 1.0 / l[i][i];
        let mut x = b[i];
        for c in 0..i {
            let lic = l[i][c];
            for m in 0..C {
                x[m] -= lic * b[c][m];
            }
        }
        for v in x.iter_mut() {
            *v *= inv;
        }
        b[i] = x;
    }
    for i in (0..k).rev() {
        let inv = 1.0 / l[i][i];
        let mut x = b[i];
        for c in i + 1..k {
            let lci = l[c][i];
            for m in 0..C {
                x[m] -= lci * b[c][m];
            }
        }
        for v in x.iter_mut() {
            *v *= inv;
        }
        b[i] = x;
    }
}

/// Factorises the SPD matrix in `buf` in place (nalgebra, for the primal `P×P` system),
/// runs `f` with the factor, and puts the storage back into `buf` (no allocation).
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
    /// `p` padded to whole vectors.
    n: usize,
    path: Path,
    /// `Φc Φcᵀ`, `K×K`, without the ridge.
    gram: Box<Square>,
    /// Dual factor storage, `K×K`.
    fac: Box<Square>,
    /// Dual coefficients, `K×6`.
    alpha: Dual,
    /// Primal factor storage, `P×P`.
    fac_p: DMatrix<f64>,
    /// Primal right-hand sides / solutions, `P×6`.
    rhs_p: DMatrix<f64>,
    // Gauss–Newton buffers.
    o: [f64; MAX_K],
    sqd: [f64; MAX_K],
    zw: [f64; MAX_K],
    a_gn: [[f64; 1]; MAX_K],
    mu_d: [f64; STRIDE],
    w_try: [f64; STRIDE],
}

impl Solver {
    pub(crate) fn new(k: usize, p: usize, path: Path) -> Self {
        Self {
            k,
            p,
            n: padded(p),
            path,
            gram: Box::new([[0.0; MAX_K]; MAX_K]),
            fac: Box::new([[0.0; MAX_K]; MAX_K]),
            alpha: [[0.0; N_OUTPUTS]; MAX_K],
            fac_p: DMatrix::zeros(p, p),
            rhs_p: DMatrix::zeros(p, N_OUTPUTS),
            o: [0.0; MAX_K],
            sqd: [0.0; MAX_K],
            zw: [0.0; MAX_K],
            a_gn: [[0.0; 1]; MAX_K],
            mu_d: [0.0; STRIDE],
            w_try: [0.0; STRIDE],
        }
    }

    /// Switches the kernels' code path.
    pub(crate) fn set_path(&mut self, path: Path) {
        self.path = path;
    }

    /// Computes the Gram matrix `Φc Φcᵀ` (needed by the dual and Gauss–Newton methods).
    pub(crate) fn gram(&mut self, phi: &Rows) {
        kernels::gram(self.path, &phi[..], self.k, self.n, &mut self.gram[..]);
    }

    /// The dual coefficients `α = (Φc Φcᵀ + λI)⁻¹ z` of all outputs into `alpha` (row `i`,
    /// column `m`; rows past `K` untouched): the weights are `w_m = Φcᵀ α_m`, never formed
    /// on the per-tick path (the predictor evaluates `Φc (φ − μ)` instead, `K` dots rather
    /// than `6·K` axpys). Call [`Solver::gram`] first.
    pub(crate) fn dual_coefficients(
        &mut self,
        z: &Targets,
        lambda: f64,
        alpha: &mut Dual,
    ) -> Result<(), NotPositiveDefinite> {
        let k = self.k;
        for i in 0..k {
            // Whole rows (a fixed-size copy): the factorisation reads only the first K.
            self.fac[i] = self.gram[i];
            self.fac[i][i] += lambda;
            for m in 0..N_OUTPUTS {
                alpha[i][m] = z[m][i];
            }
        }
        match self.path {
            // The AVX2 kernels compute each scalar operation lane by lane in the scalar
            // order: bit for bit the scalar factor and coefficients
            // (`the_avx2_dual_solve_is_bit_identical_to_the_scalar_one`).
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Path::Avx2Fma` exists only after AVX2 and FMA were detected.
            Path::Avx2Fma => unsafe {
                if !kernels::avx2::cholesky(&mut self.fac[..], k) {
                    return Err(NotPositiveDefinite);
                }
                kernels::avx2::cholesky_solve6(&self.fac[..], k, &mut alpha[..]);
            },
            Path::Scalar => {
                cholesky(&mut self.fac, k)?;
                cholesky_solve(&self.fac, k, alpha);
            }
        }
        Ok(())
    }

    /// Dual ridge for all outputs, the weights formed: `z` holds the centred targets per
    /// output; `w` receives the weights per output (zero past `P`). Call [`Solver::gram`]
    /// first. (Gauss–Newton starts from these weights.)
    pub(crate) fn dual_ridge(
        &mut self,
        phi: &Rows,
        z: &Targets,
        lambda: f64,
        w: &mut Weights,
    ) -> Result<(), NotPositiveDefinite> {
        let (k, n) = (self.k, self.n);
        let mut alpha = self.alpha;
        self.dual_coefficients(z, lambda, &mut alpha)?;
        self.alpha = alpha;
        for (m, wm) in w.iter_mut().enumerate() {
            wm[..n].fill(0.0);
            for i in 0..k {
                kernels::axpy(self.path, self.alpha[i][m], &phi[i][..n], &mut wm[..n]);
            }
        }
        Ok(())
    }

    /// Primal ridge for all outputs; same arguments and result as [`Solver::dual_ridge`].
    pub(crate) fn primal_ridge(
        &mut self,
        phi: &Rows,
        z: &Targets,
        lambda: f64,
        w: &mut Weights,
    ) -> Result<(), NotPositiveDefinite> {
        let (k, p) = (self.k, self.p);
        // Φcᵀ Φc = Σ_i (row i)(row i)ᵀ.
        self.fac_p.fill(0.0);
        for row in &phi[..k] {
            let c = DVectorView::from_slice(&row[..p], p);
            self.fac_p.ger(1.0, &c, &c, 1.0);
        }
        for f in 0..p {
            self.fac_p[(f, f)] += lambda;
        }
        for m in 0..N_OUTPUTS {
            for f in 0..p {
                self.rhs_p[(f, m)] = (0..k).map(|i| phi[i][f] * z[m][i]).sum();
            }
        }
        let rhs = &mut self.rhs_p;
        with_cholesky(&mut self.fac_p, |c| c.solve_mut(rhs))?;
        for (m, wm) in w.iter_mut().enumerate() {
            for f in 0..p {
                wm[f] = self.rhs_p[(f, m)];
            }
            wm[p..].fill(0.0);
        }
        Ok(())
    }

    /// Refines the weights `w` (`6×P`) and intercepts `c` by up to `steps` Gauss–Newton steps
    /// on `Σ_i (tanh(c + Φc_i·w) − τ_i)² + λ‖w‖²` per output; `tau` is output-major `6×K`.
    /// A step that does not lower the cost is discarded and ends that output's iteration.
    /// Call [`Solver::gram`] first.
    pub(crate) fn gauss_newton(
        &mut self,
        phi: &Rows,
        tau: &Targets,
        lambda: f64,
        steps: usize,
        w: &mut Weights,
        c: &mut [f64; N_OUTPUTS],
    ) -> Result<(), NotPositiveDefinite> {
        let (k, p) = (self.k, self.p);
        let path = self.path;
        for m in 0..N_OUTPUTS {
            let tm = &tau[m][..k];
            for _ in 0..steps {
                let wm = &w[m][..p];
                // Residuals at the current weights and the linearisation.
                let mut cost = lambda * wm.iter().map(|x| x * x).sum::<f64>();
                let mut dsum = 0.0;
                let mut zbar = 0.0;
                for i in 0..k {
                    let o = c[m] + kernels::dot(path, &phi[i][..p], wm);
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
                self.mu_d[..p].fill(0.0);
                for i in 0..k {
                    let d = self.sqd[i] * self.sqd[i] / dsum;
                    for (mf, x) in self.mu_d[..p].iter_mut().zip(&phi[i][..p]) {
                        *mf += d * x;
                    }
                }
                let m2 = kernels::dot(path, &self.mu_d[..p], &self.mu_d[..p]);
                // h_i = Φc_i·μ_d, stored in `o` (no longer needed).
                for i in 0..k {
                    self.o[i] = kernels::dot(path, &phi[i][..p], &self.mu_d[..p]);
                }
                let fac = &mut self.fac;
                for i in 0..k {
                    for j in 0..=i {
                        let v = self.sqd[i]
                            * self.sqd[j]
                            * (self.gram[i][j] - self.o[i] - self.o[j] + m2);
                        fac[i][j] = v;
                        fac[j][i] = v;
                    }
                    fac[i][i] += lambda;
                }
                for i in 0..k {
                    self.a_gn[i][0] = self.sqd[i] * (self.zw[i] - zbar);
                }
                cholesky(&mut self.fac, k)?;
                cholesky_solve(&self.fac, k, &mut self.a_gn);
                self.w_try[..p].fill(0.0);
                for i in 0..k {
                    let a = self.sqd[i] * self.a_gn[i][0];
                    for ((wf, x), mf) in self.w_try[..p]
                        .iter_mut()
                        .zip(&phi[i][..p])
                        .zip(&self.mu_d[..p])
                    {
                        *wf += a * (x - mf);
                    }
                }
                let c_try = zbar - kernels::dot(path, &self.mu_d[..p], &self.w_try[..p]);
                let mut cost_try = lambda * self.w_try[..p].iter().map(|x| x * x).sum::<f64>();
                for i in 0..k {
                    let e =
                        tm[i] - (c_try + kernels::dot(path, &phi[i][..p], &self.w_try[..p])).tanh();
                    cost_try += e * e;
                }
                if cost_try.is_nan() || cost_try > cost {
                    break;
                }
                w[m][..p].copy_from_slice(&self.w_try[..p]);
                c[m] = c_try;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random(k: usize, p: usize, seed: u64) -> (Box<Rows>, Targets) {
        let mut rng = crate::predictor::rng::SplitMix64::new(seed);
        let mut phi = Box::new([[0.0; STRIDE]; MAX_K]);
        for row in phi[..k].iter_mut() {
            for x in row[..p].iter_mut() {
                *x = rng.uniform(-1.0, 1.0);
            }
        }
        let mut z = [[0.0; MAX_K]; N_OUTPUTS];
        for zm in z.iter_mut() {
            for x in zm[..k].iter_mut() {
                *x = rng.uniform(-0.5, 0.5);
            }
        }
        (phi, z)
    }

    /// The fixed-size factorisation solves an SPD system and rejects an indefinite or
    /// non-finite one: catches a wrong pivot, a solve against the wrong triangle, or a
    /// NaN that slips through as a "positive" pivot.
    #[test]
    fn fixed_size_cholesky_solves_and_rejects() {
        let a0 = [[4.0, 2.0, 0.4], [2.0, 3.0, 0.5], [0.4, 0.5, 2.0]];
        let x = [1.0, -2.0, 0.5];
        let mut a = [[0.0; MAX_K]; MAX_K];
        let mut b = [[0.0; 1]; MAX_K];
        for i in 0..3 {
            a[i][..3].copy_from_slice(&a0[i]);
            b[i][0] = (0..3).map(|j| a0[i][j] * x[j]).sum();
        }
        cholesky(&mut a, 3).unwrap();
        cholesky_solve(&a, 3, &mut b);
        for i in 0..3 {
            assert!((b[i][0] - x[i]).abs() < 1e-12, "{i}: {}", b[i][0]);
        }
        let mut bad = [[0.0; MAX_K]; MAX_K];
        bad[0][..2].copy_from_slice(&[1.0, 2.0]);
        bad[1][..2].copy_from_slice(&[2.0, 1.0]);
        assert!(cholesky(&mut bad, 2).is_err());
        let mut nan = [[0.0; MAX_K]; MAX_K];
        nan[0][0] = 1.0;
        nan[1][..2].copy_from_slice(&[f64::NAN, 1.0]);
        assert!(cholesky(&mut nan, 2).is_err());
    }

    /// Dual and primal ridge are the same estimator, on every available kernel path:
    /// catches a transposed product, a missing ridge term or a wrong output column in
    /// either, and a SIMD path that differs from the scalar one beyond rounding.
    #[test]
    fn dual_and_primal_ridge_agree() {
        for (k, p) in [(5, 9), (15, 47), (12, 7)] {
            let (phi, z) = random(k, p, 3 + k as u64);
            for path in Path::available() {
                let mut s = Solver::new(k, p, path);
                s.gram(&phi);
                let mut wd = [[0.0; STRIDE]; N_OUTPUTS];
                let mut wp = [[0.0; STRIDE]; N_OUTPUTS];
                s.dual_ridge(&phi, &z, 1e-3, &mut wd).unwrap();
                s.primal_ridge(&phi, &z, 1e-3, &mut wp).unwrap();
                for m in 0..N_OUTPUTS {
                    for f in 0..STRIDE {
                        let (a, b) = (wd[m][f], wp[m][f]);
                        assert!((a - b).abs() < 1e-9, "{path:?} {k}x{p}: {a} vs {b}");
                    }
                }
            }
        }
    }

    /// The dual solution satisfies its normal equations, `(Φ Φᵀ + λI) α = z` with
    /// `w = Φᵀ α`, checked by plain loops: catches a Gram matrix of the wrong orientation
    /// or a solve against the wrong factor, on every kernel path.
    #[test]
    fn dual_ridge_satisfies_its_normal_equations() {
        let (k, p, lambda) = (15, 47, 1e-2);
        let (phi, z) = random(k, p, 11);
        for path in Path::available() {
            let mut s = Solver::new(k, p, path);
            s.gram(&phi);
            let mut w = [[0.0; STRIDE]; N_OUTPUTS];
            s.dual_ridge(&phi, &z, lambda, &mut w).unwrap();
            for m in 0..N_OUTPUTS {
                // Residual of the primal normal equations: Φᵀ(Φ w − z) + λ w = 0.
                let wm = &w[m];
                let r: Vec<f64> = (0..k)
                    .map(|i| (0..p).map(|f| phi[i][f] * wm[f]).sum::<f64>() - z[m][i])
                    .collect();
                for f in 0..p {
                    let g = (0..k).map(|i| phi[i][f] * r[i]).sum::<f64>() + lambda * wm[f];
                    assert!(g.abs() < 1e-10, "{path:?} output {m} feature {f}: {g}");
                }
            }
        }
    }

    /// The AVX2 factorisation and six-column solves give bit for bit the scalar loops'
    /// factor and coefficients at every size `1..=MAX_K` (every tail length of the dot
    /// products), and reject what the scalar factorisation rejects: the dual ridge's
    /// coefficients, and with them every closed-loop figure, do not depend on the path of
    /// these kernels. Catches a lane reduction in another order, a fused multiply-add, a
    /// dropped tail product, a solve against the wrong triangle or with the wrong pivot.
    #[test]
    fn the_avx2_dual_solve_is_bit_identical_to_the_scalar_one() {
        #[cfg(target_arch = "x86_64")]
        if Path::detect() == Path::Avx2Fma {
            use super::kernels::avx2;
            for k in 1..=MAX_K {
                let (phi, z) = random(k, 47, 100 + k as u64);
                let mut a = [[0.0; MAX_K]; MAX_K];
                for i in 0..k {
                    for j in 0..k {
                        a[i][j] = (0..47).map(|f| phi[i][f] * phi[j][f]).sum();
                    }
                    a[i][i] += 1e-3;
                }
                let mut b: Dual = [[0.0; N_OUTPUTS]; MAX_K];
                for i in 0..k {
                    for m in 0..N_OUTPUTS {
                        b[i][m] = z[m][i];
                    }
                }
                let (mut a_s, mut b_s) = (a, b);
                cholesky(&mut a_s, k).unwrap();
                cholesky_solve(&a_s, k, &mut b_s);
                let (mut a_v, mut b_v) = (a, b);
                // SAFETY: AVX2 detected above.
                assert!(unsafe { avx2::cholesky(&mut a_v[..], k) }, "k={k}");
                unsafe { avx2::cholesky_solve6(&a_v[..], k, &mut b_v[..]) };
                let bits = |m: &[[f64; MAX_K]; MAX_K]| m.map(|r| r.map(f64::to_bits));
                assert_eq!(bits(&a_v), bits(&a_s), "factor, k={k}");
                let bits6 = |m: &Dual| m.map(|r| r.map(f64::to_bits));
                assert_eq!(bits6(&b_v), bits6(&b_s), "coefficients, k={k}");
            }
            let mut bad = [[0.0; MAX_K]; MAX_K];
            bad[0][..2].copy_from_slice(&[1.0, 2.0]);
            bad[1][..2].copy_from_slice(&[2.0, 1.0]);
            assert!(cholesky(&mut bad.clone(), 2).is_err());
            assert!(!unsafe { avx2::cholesky(&mut bad[..], 2) }, "indefinite");
            let mut nan = [[0.0; MAX_K]; MAX_K];
            nan[0][0] = 1.0;
            nan[1][..2].copy_from_slice(&[f64::NAN, 1.0]);
            assert!(!unsafe { avx2::cholesky(&mut nan[..], 2) }, "NaN");
        }
    }
}
