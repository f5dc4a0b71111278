//! The dense kernels of a training step on fixed-stride storage, with an AVX2 + FMA path
//! chosen at run time and the scalar path kept.
//!
//! Rows of the design matrix are stored with a fixed stride of [`STRIDE`] values (the
//! largest feature count rounded up to 4), zero-padded past the configured `P`: a dot
//! product may run over the padded length [`padded`]`(P)` in whole 4-lane vectors and
//! still sums exactly the `P` real products (the padding is zero in every row).
//!
//! * [`Path::Scalar`]: four independent accumulators, separate multiply and add (what the
//!   baseline x86-64 target gives; no FMA instruction exists there);
//! * [`Path::Avx2Fma`]: 256-bit vectors, `vfmadd231pd`, selected by
//!   `is_x86_feature_detected!("avx2")` and `("fma")` once, in [`Path::detect`].
//!
//! The two paths round differently (fused vs separate multiply-add, other summation
//! order): they agree to a relative 1e-13 of the sum of |products| (the tests below).
//! The factorisation and the triangular solves of the dual ridge are the exception: their
//! AVX2 kernels compute each scalar operation lane by lane in the scalar order, so both
//! paths give the same bits there (`solve`'s tests).

use super::config::MAX_FEATURES;

/// Row stride of the fixed-size design matrix: [`MAX_FEATURES`] rounded up to 4.
pub(crate) const STRIDE: usize = MAX_FEATURES.div_ceil(4) * 4;

/// `p` rounded up to a whole number of 4-lane vectors (≤ [`STRIDE`]).
pub(crate) const fn padded(p: usize) -> usize {
    p.div_ceil(4) * 4
}

/// Which code path the kernels take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Path {
    /// Baseline x86-64 / any target: scalar multiply and add, four accumulators.
    Scalar,
    /// AVX2 vectors with fused multiply-adds (only constructed when the CPU has both).
    #[cfg(target_arch = "x86_64")]
    Avx2Fma,
}

impl Path {
    /// The fastest path this CPU supports.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return Path::Avx2Fma;
        }
        Path::Scalar
    }

    /// Every path this CPU can run (the scalar one first).
    pub fn available() -> Vec<Path> {
        let mut v = vec![Path::Scalar];
        if Path::detect() != Path::Scalar {
            v.push(Path::detect());
        }
        v
    }

    /// A short name for reports (`scalar`, `avx2+fma`).
    pub fn name(self) -> &'static str {
        match self {
            Path::Scalar => "scalar",
            #[cfg(target_arch = "x86_64")]
            Path::Avx2Fma => "avx2+fma",
        }
    }
}

/// `a·b` over the common length, four scalar accumulators.
#[inline(always)]
pub(crate) fn dot_scalar(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        s += x * y;
    }
    s
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2 {
    use std::arch::x86_64::*;

    /// Horizontal sum of a 4-lane vector.
    #[target_feature(enable = "avx2,fma")]
    fn hsum(v: __m256d) -> f64 {
        let lo = _mm256_castpd256_pd128(v);
        let hi = _mm256_extractf128_pd::<1>(v);
        let s = _mm_add_pd(lo, hi);
        let h = _mm_unpackhi_pd(s, s);
        _mm_cvtsd_f64(_mm_add_sd(s, h))
    }

    /// `a·b`, `a.len() == b.len()` a multiple of 4 (checked by the caller).
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub(super) fn dot4(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len().min(b.len()) / 4 * 4;
        let (mut s0, mut s1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut i = 0;
        while i + 8 <= n {
            // SAFETY: i + 8 ≤ n ≤ len of both slices.
            unsafe {
                s0 = _mm256_fmadd_pd(
                    _mm256_loadu_pd(a.as_ptr().add(i)),
                    _mm256_loadu_pd(b.as_ptr().add(i)),
                    s0,
                );
                s1 = _mm256_fmadd_pd(
                    _mm256_loadu_pd(a.as_ptr().add(i + 4)),
                    _mm256_loadu_pd(b.as_ptr().add(i + 4)),
                    s1,
                );
            }
            i += 8;
        }
        if i < n {
            // SAFETY: i + 4 ≤ n.
            unsafe {
                s0 = _mm256_fmadd_pd(
                    _mm256_loadu_pd(a.as_ptr().add(i)),
                    _mm256_loadu_pd(b.as_ptr().add(i)),
                    s0,
                );
            }
        }
        hsum(_mm256_add_pd(s0, s1))
    }

    /// Four dot products `a·b[c]` at once, each summed exactly as [`dot4`] sums it (two
    /// accumulators over alternate vectors, the same horizontal reduction), so the
    /// results are bit-identical to four `dot4` calls. Loads `a` once for four rows and
    /// keeps eight independent FMA chains in flight instead of two.
    ///
    /// # Safety
    /// `a` and every `b[c]` must be valid for `n / 4 * 4` reads.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn dot4x4(a: *const f64, b: [*const f64; 4], n: usize) -> [f64; 4] {
        let z = _mm256_setzero_pd();
        let (mut s0, mut s1) = ([z; 4], [z; 4]);
        let n = n / 4 * 4;
        let mut i = 0;
        while i + 8 <= n {
            // SAFETY: i + 8 ≤ n, valid for every pointer (the caller's contract).
            unsafe {
                let a0 = _mm256_loadu_pd(a.add(i));
                let a1 = _mm256_loadu_pd(a.add(i + 4));
                for c in 0..4 {
                    let p = b[c];
                    s0[c] = _mm256_fmadd_pd(a0, _mm256_loadu_pd(p.add(i)), s0[c]);
                    s1[c] = _mm256_fmadd_pd(a1, _mm256_loadu_pd(p.add(i + 4)), s1[c]);
                }
            }
            i += 8;
        }
        if i < n {
            // SAFETY: i + 4 ≤ n.
            unsafe {
                let a0 = _mm256_loadu_pd(a.add(i));
                for c in 0..4 {
                    s0[c] = _mm256_fmadd_pd(a0, _mm256_loadu_pd(b[c].add(i)), s0[c]);
                }
            }
        }
        let v: [__m256d; 4] = std::array::from_fn(|c| _mm256_add_pd(s0[c], s1[c]));
        // Per vector v: (v0 + v2) + (v1 + v3), as `hsum`: the 128-bit halves of v[0] and
        // v[2] (and v[1], v[3]) added pairwise, then the pairs summed by `hadd`.
        let ac = _mm256_add_pd(
            _mm256_permute2f128_pd::<0x20>(v[0], v[2]),
            _mm256_permute2f128_pd::<0x31>(v[0], v[2]),
        );
        let bd = _mm256_add_pd(
            _mm256_permute2f128_pd::<0x20>(v[1], v[3]),
            _mm256_permute2f128_pd::<0x31>(v[1], v[3]),
        );
        let r = _mm256_hadd_pd(ac, bd);
        let mut out = [0.0; 4];
        // SAFETY: `out` holds four f64.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), r) };
        out
    }

    /// The Gram matrix of [`super::gram`]'s vector path, the loop itself compiled for
    /// AVX2 so that [`dot4x4`] is inlined and the lengths are checked once: the same
    /// blocks (four rows against one, a short block repeating its last row), so the same
    /// bits. `n` a multiple of 4, at most `S`.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn gram<const S: usize, const K: usize>(
        phi: &[[f64; S]],
        k: usize,
        n: usize,
        g: &mut [[f64; K]],
    ) {
        let k = k.min(phi.len()).min(g.len()).min(K);
        let n = n.min(S);
        let rows = phi.as_ptr().cast::<f64>();
        let out = g.as_mut_ptr().cast::<f64>();
        // SAFETY (every pointer below): rows and columns < k ≤ phi.len(), g.len() and K;
        // each row holds S ≥ n values; `phi` and `g` do not overlap (& and &mut).
        let row = |r: usize| unsafe { rows.add(r * S) };
        let put = |i: usize, j: usize, v: f64| unsafe {
            *out.add(i * K + j) = v;
            *out.add(j * K + i) = v;
        };
        for j in 0..k {
            let a = row(j);
            let mut i = j;
            while i + 4 <= k {
                let d = unsafe { dot4x4(a, [row(i), row(i + 1), row(i + 2), row(i + 3)], n) };
                for (c, v) in d.into_iter().enumerate() {
                    put(i + c, j, v);
                }
                i += 4;
            }
            if i < k {
                // A short last block repeats its last row; only the real results are kept.
                let r = |c: usize| row((i + c).min(k - 1));
                let d = unsafe { dot4x4(a, [r(0), r(1), r(2), r(3)], n) };
                for (c, v) in d.into_iter().enumerate().take(k - i) {
                    put(i + c, j, v);
                }
            }
        }
    }

    /// `a·b` over `n` values summed exactly as [`super::dot_scalar`] sums them: four
    /// lanes over whole 4-blocks (multiply, then add: no fusion), reduced as
    /// `(l0 + l1) + (l2 + l3)`, then the tail added one product at a time — bit for bit
    /// the scalar result, one vector multiply and add per four products.
    ///
    /// # Safety
    /// `a` and `b` must be valid for `n` reads.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn dot_as_scalar(a: *const f64, b: *const f64, n: usize) -> f64 {
        let q = n / 4 * 4;
        let mut acc = _mm256_setzero_pd();
        let mut i = 0;
        while i < q {
            // SAFETY: i + 4 ≤ q ≤ n.
            let (x, y) = unsafe { (_mm256_loadu_pd(a.add(i)), _mm256_loadu_pd(b.add(i))) };
            acc = _mm256_add_pd(acc, _mm256_mul_pd(x, y));
            i += 4;
        }
        let h = _mm_hadd_pd(_mm256_castpd256_pd128(acc), _mm256_extractf128_pd::<1>(acc));
        let mut s = _mm_cvtsd_f64(_mm_add_sd(h, _mm_unpackhi_pd(h, h)));
        // The tail (at most three products), one at a time in order, unrolled.
        // SAFETY: i + t < n for every read.
        unsafe {
            let p = |t: usize| *a.add(i + t) * *b.add(i + t);
            match n - i {
                1 => s += p(0),
                2 => {
                    s += p(0);
                    s += p(1);
                }
                3 => {
                    s += p(0);
                    s += p(1);
                    s += p(2);
                }
                _ => {}
            }
        }
        s
    }

    /// The Cholesky factorisation of `super::super::solve::cholesky`, the same operations
    /// in the same order with its dot products as [`dot_as_scalar`]: bit for bit the
    /// baseline factor. Returns `false` on a non-positive or non-finite pivot.
    #[target_feature(enable = "avx2")]
    pub(in crate::predictor) fn cholesky<const K: usize>(a: &mut [[f64; K]], k: usize) -> bool {
        let k = k.min(K).min(a.len());
        for j in 0..k {
            let pj = a[j].as_ptr();
            // SAFETY: j ≤ k ≤ K values in row j.
            let d = a[j][j] - unsafe { dot_as_scalar(pj, pj, j) };
            if !(d > 0.0 && d.is_finite()) {
                return false;
            }
            let d = d.sqrt();
            a[j][j] = d;
            let inv = 1.0 / d;
            let (upper, lower) = a.split_at_mut(j + 1);
            let lj = upper[j].as_ptr();
            for row in lower[..k - j - 1].iter_mut() {
                // SAFETY: j < K values in both rows.
                let s = unsafe { dot_as_scalar(row.as_ptr(), lj, j) };
                row[j] = (row[j] - s) * inv;
            }
        }
        true
    }

    /// The two triangular solves of `super::super::solve::cholesky_solve` for six
    /// right-hand sides, each row's six values as one 4-lane and one 2-lane vector:
    /// `x − l·b` and `x·(1/l_ii)` per lane as the scalar loop rounds them (no fusion).
    #[target_feature(enable = "avx2")]
    pub(in crate::predictor) fn cholesky_solve6<const K: usize>(
        l: &[[f64; K]],
        k: usize,
        b: &mut [[f64; 6]],
    ) {
        let k = k.min(K).min(l.len()).min(b.len());
        let load = |r: &[f64; 6]| {
            // SAFETY: six values in r.
            unsafe { (_mm256_loadu_pd(r.as_ptr()), _mm_loadu_pd(r.as_ptr().add(4))) }
        };
        let store = |r: &mut [f64; 6], (lo, hi): (__m256d, __m128d)| {
            // SAFETY: six values in r.
            unsafe {
                _mm256_storeu_pd(r.as_mut_ptr(), lo);
                _mm_storeu_pd(r.as_mut_ptr().add(4), hi);
            }
        };
        let row_step = |x: (__m256d, __m128d), f: f64, r: &[f64; 6]| {
            let (blo, bhi) = load(r);
            (
                _mm256_sub_pd(x.0, _mm256_mul_pd(_mm256_set1_pd(f), blo)),
                _mm_sub_pd(x.1, _mm_mul_pd(_mm_set1_pd(f), bhi)),
            )
        };
        let scale = |x: (__m256d, __m128d), inv: f64| {
            (
                _mm256_mul_pd(x.0, _mm256_set1_pd(inv)),
                _mm_mul_pd(x.1, _mm_set1_pd(inv)),
            )
        };
        for i in 0..k {
            let inv = 1.0 / l[i][i];
            let mut x = load(&b[i]);
            for c in 0..i {
                x = row_step(x, l[i][c], &b[c]);
            }
            store(&mut b[i], scale(x, inv));
        }
        for i in (0..k).rev() {
            let inv = 1.0 / l[i][i];
            let mut x = load(&b[i]);
            for c in i + 1..k {
                x = row_step(x, l[c][i], &b[c]);
            }
            store(&mut b[i], scale(x, inv));
        }
    }

    /// `y += a·x` over the common length rounded down to 4.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn axpy4(a: f64, x: &[f64], y: &mut [f64]) {
        let n = x.len().min(y.len()) / 4 * 4;
        let va = _mm256_set1_pd(a);
        let mut i = 0;
        while i < n {
            // SAFETY: i + 4 ≤ n ≤ len of both slices.
            unsafe {
                let p = y.as_mut_ptr().add(i);
                let v = _mm256_fmadd_pd(va, _mm256_loadu_pd(x.as_ptr().add(i)), _mm256_loadu_pd(p));
                _mm256_storeu_pd(p, v);
            }
            i += 4;
        }
    }
}

/// `a·b` over the common length on `path`. On the AVX2 path the length must be a multiple
/// of 4 (the padded rows are); any other length takes the scalar path.
#[inline]
pub(crate) fn dot(path: Path, a: &[f64], b: &[f64]) -> f64 {
    match path {
        #[cfg(target_arch = "x86_64")]
        Path::Avx2Fma if a.len().min(b.len()).is_multiple_of(4) => {
            // SAFETY: `Path::Avx2Fma` exists only after AVX2 and FMA were detected.
            unsafe { avx2::dot4(a, b) }
        }
        _ => dot_scalar(a, b),
    }
}

/// `y += a·x` over the common length on `path` (a multiple of 4 on the AVX2 path, as
/// for [`dot`]).
#[inline]
pub(crate) fn axpy(path: Path, a: f64, x: &[f64], y: &mut [f64]) {
    match path {
        #[cfg(target_arch = "x86_64")]
        Path::Avx2Fma if x.len().min(y.len()).is_multiple_of(4) => {
            // SAFETY: as in `dot`.
            unsafe { avx2::axpy4(a, x, y) }
        }
        _ => {
            for (yi, xi) in y.iter_mut().zip(x) {
                *yi += a * xi;
            }
        }
    }
}

/// The Gram matrix `G = Φ Φᵀ` of the first `k` rows of `phi` (each `n` long, `n` a
/// multiple of 4 on the AVX2 path): the lower triangle computed, mirrored.
pub(crate) fn gram<const S: usize, const K: usize>(
    path: Path,
    phi: &[[f64; S]],
    k: usize,
    n: usize,
    g: &mut [[f64; K]],
) {
    #[cfg(target_arch = "x86_64")]
    if path == Path::Avx2Fma && n.is_multiple_of(4) && n <= S {
        // Four rows against one at a time (a short block repeats its last row).
        // SAFETY: `Path::Avx2Fma` exists only after AVX2 and FMA were detected.
        unsafe { avx2::gram(phi, k, n, g) };
        return;
    }
    for j in 0..k {
        for i in j..k {
            let s = dot(path, &phi[i][..n], &phi[j][..n]);
            g[i][j] = s;
            g[j][i] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predictor::config::MAX_K;
    use crate::predictor::rng::SplitMix64;

    /// Both paths compute the same dot products, axpys and Gram matrix to a relative 1e-13
    /// of the sum of |products| (they differ only in rounding): catches a vector loop that
    /// skips its tail, mixes up lanes, or reads past the real length.
    #[test]
    fn scalar_and_simd_paths_agree() {
        let mut rng = SplitMix64::new(17);
        let paths = Path::available();
        for n in [4usize, 8, 12, 20, 48, 84] {
            let a: Vec<f64> = (0..n).map(|_| rng.uniform(-2.0, 2.0)).collect();
            let b: Vec<f64> = (0..n).map(|_| rng.uniform(-2.0, 2.0)).collect();
            let exact: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            let scale: f64 = a.iter().zip(&b).map(|(x, y)| (x * y).abs()).sum();
            for &p in &paths {
                let d = dot(p, &a, &b);
                assert!(
                    (d - exact).abs() <= 1e-13 * scale,
                    "{p:?} n={n}: {d} vs {exact}"
                );
                let mut y = b.clone();
                axpy(p, 0.7, &a, &mut y);
                for i in 0..n {
                    assert!((y[i] - (b[i] + 0.7 * a[i])).abs() <= 1e-15 * (1.0 + y[i].abs()));
                }
            }
        }
        let (k, n) = (15, 48);
        let mut phi = vec![[0.0; STRIDE]; k];
        for row in phi.iter_mut() {
            for x in row[..47].iter_mut() {
                *x = rng.uniform(-1.0, 1.0);
            }
        }
        let mut g_ref = [[0.0; MAX_K]; MAX_K];
        gram(Path::Scalar, &phi, k, n, &mut g_ref);
        for &p in &paths {
            let mut g = [[0.0; MAX_K]; MAX_K];
            gram(p, &phi, k, n, &mut g);
            for i in 0..k {
                for j in 0..k {
                    assert!(
                        (g[i][j] - g_ref[i][j]).abs() <= 1e-13 * 47.0,
                        "{p:?} {i},{j}"
                    );
                    assert_eq!(g[i][j], g[j][i]);
                }
                let direct: f64 = (0..47).map(|f| phi[i][f] * phi[i][f]).sum();
                assert!((g[i][i] - direct).abs() < 1e-12);
            }
        }
    }

    /// The blocked Gram of the vector path (four rows against one) gives bit for bit the
    /// Gram of one `dot` per pair, for every row count (short last blocks included) and
    /// for lengths with and without a half-block tail (n % 8 = 4): the trained network,
    /// and with it every closed-loop figure, is unchanged by the blocking. Catches a block
    /// that sums in another order, writes a padded row's result, or drops the tail.
    #[test]
    fn the_blocked_gram_equals_one_dot_per_pair_bit_for_bit() {
        let mut rng = SplitMix64::new(29);
        for &p in &Path::available() {
            for n in [4usize, 8, 12, 48, 84] {
                for k in 1..=MAX_K {
                    let mut phi = vec![[0.0; STRIDE]; k];
                    for row in phi.iter_mut() {
                        for x in row[..n].iter_mut() {
                            *x = rng.uniform(-1.0, 1.0);
                        }
                    }
                    let mut g = [[f64::NAN; MAX_K]; MAX_K];
                    gram(p, &phi, k, n, &mut g);
                    for i in 0..k {
                        for j in 0..k {
                            let d = dot(p, &phi[i][..n], &phi[j][..n]);
                            assert_eq!(
                                g[i][j].to_bits(),
                                d.to_bits(),
                                "{p:?} n={n} k={k} ({i},{j})"
                            );
                        }
                        assert!(g[i][k..].iter().all(|x| x.is_nan()), "wrote past k");
                    }
                    assert!(g[k..].iter().flatten().all(|x| x.is_nan()), "wrote past k");
                }
            }
        }
    }

    /// The padding rule: a dot over the padded length equals the dot over the real length
    /// when the padding is zero. Catches a stride or padding smaller than the features.
    #[test]
    fn padding_covers_every_feature_count() {
        assert!(STRIDE >= MAX_FEATURES && STRIDE.is_multiple_of(4));
        for p in 1..=MAX_FEATURES {
            assert!(padded(p) >= p && padded(p) < p + 4 && padded(p) <= STRIDE);
        }
    }
}
