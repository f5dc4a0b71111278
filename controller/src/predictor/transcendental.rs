//! Branch-free `tanh` and `atanh` for the training step, written so that a loop over a
//! slice vectorises (4 lanes with AVX2), with the scalar build kept.
//!
//! * `tanh(x) = −e / (2 + e)` with `e = expm1(−2|x|)`, the sign put back; `expm1` by
//!   Cody–Waite reduction `y = n·ln2 + r`, `|r| ≤ ln2/2`, a degree-14 Taylor polynomial in
//!   `r` and `expm1(y) = 2ⁿ·expm1(r) + (2ⁿ − 1)`; `|x|` is clamped at 20
//!   (`1 − tanh(20) < 1e-17`).
//! * `atanh(x) = ½·log1p(2x / (1 − x))`, `log1p(u) = log(w) + (u − (w − 1))/w` with
//!   `w = 1 + u` (the rounding of `w` corrected), `log(w) = e·ln2 + 2·atanh_series(s)`,
//!   `w = m·2ᵉ`, `m ∈ [√½, √2)`, `s = (m − 1)/(m + 1)`, series to `s²¹`. Outside `(−1, 1)`
//!   the result is what `f64::atanh` gives (±∞ at ±1, NaN beyond).
//!
//! Measured accuracy against `std` (the tests below, on dense grids and random
//! arguments; asserted ≤ 6e-16): `tanh` **max relative error 4.7e-16** (≈ 2.1 units of
//! 2⁻⁵²) over [−25, 25]; `atanh` on `|x| ≤ 0.999` **max relative error 4.4e-16**. Both are
//! far below the ridge regression's own rounding (≈ 1e-13 relative on the weights), so the
//! controller's commands do not change beyond rounding.
//!
//! The same element function is compiled twice: once for the baseline target and once
//! inside a `#[target_feature(enable = "avx2,fma")]` wrapper (selected at run time by
//! [`super::kernels::Path`]). Neither uses fused multiply-adds, so both paths give
//! bit-identical results.

use super::kernels::Path;

const LN2_HI: f64 = 6.931_471_803_691_238e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
const INV_LN2: f64 = std::f64::consts::LOG2_E;
/// `1.5·2⁵²`: adding it rounds to an integer held in the low mantissa bits.
const MAGIC: f64 = 6_755_399_441_055_744.0;

/// `2ⁿ` for an integer-valued `n` in `[−1022, 1023]`, branch-free.
#[inline(always)]
fn pow2(n: f64) -> f64 {
    let bits = (n + MAGIC).to_bits();
    // The low 52 bits hold n + 2⁵¹ (two's complement offset); rebuild the exponent.
    let e = (bits as i64).wrapping_sub(MAGIC.to_bits() as i64);
    f64::from_bits((e.wrapping_add(1023) as u64) << 52)
}

/// `expm1(y)` for `y ∈ [−40, 0]`.
#[inline(always)]
fn expm1_neg(y: f64) -> f64 {
    let n = (y * INV_LN2 + MAGIC) - MAGIC;
    let r = (y - n * LN2_HI) - n * LN2_LO;
    // r·(1 + r/2·(1 + r/3·(1 + … (1 + r/14)))).
    let mut q = 1.0 + r * (1.0 / 14.0);
    q = 1.0 + r * (1.0 / 13.0) * q;
    q = 1.0 + r * (1.0 / 12.0) * q;
    q = 1.0 + r * (1.0 / 11.0) * q;
    q = 1.0 + r * (1.0 / 10.0) * q;
    q = 1.0 + r * (1.0 / 9.0) * q;
    q = 1.0 + r * (1.0 / 8.0) * q;
    q = 1.0 + r * (1.0 / 7.0) * q;
    q = 1.0 + r * (1.0 / 6.0) * q;
    q = 1.0 + r * (1.0 / 5.0) * q;
    q = 1.0 + r * (1.0 / 4.0) * q;
    q = 1.0 + r * (1.0 / 3.0) * q;
    q = 1.0 + r * 0.5 * q;
    let p = r * q;
    let s = pow2(n);
    s * p + (s - 1.0)
}

/// `tanh(x)`, branch-free (see the module docs for the method and its accuracy).
#[inline(always)]
pub(crate) fn tanh(x: f64) -> f64 {
    let a = x.abs().min(20.0);
    let e = expm1_neg(-2.0 * a);
    let t = -e / (2.0 + e);
    // NaN stays NaN (min(NaN, 20) is 20 in Rust, so put it back explicitly).
    let t = if x.is_nan() { x } else { t };
    t.copysign(x)
}

/// `log1p(u)` for `u > −1`.
#[inline(always)]
fn log1p(u: f64) -> f64 {
    let w = 1.0 + u;
    // w = m·2^e with m ∈ [√½, √2) (musl's split): offset the bits so the exponent field
    // steps at √2 instead of at 2, then put the mantissa back above √½.
    const SQRT_HALF_BITS: u64 = 0x3FE6_A09E_667F_3BCD;
    const ONE_BITS: u64 = 0x3FF0_0000_0000_0000;
    let ix = w.to_bits().wrapping_add(ONE_BITS - SQRT_HALF_BITS);
    let e = ((ix >> 52) as i64) - 0x3ff;
    let m = f64::from_bits((ix & 0x000F_FFFF_FFFF_FFFF) + SQRT_HALF_BITS);
    // e as f64, branch-free through the magic number.
    let ef = f64::from_bits((e.wrapping_add(MAGIC.to_bits() as i64)) as u64) - MAGIC;
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let mut q = 1.0 / 21.0;
    q = 1.0 / 19.0 + s2 * q;
    q = 1.0 / 17.0 + s2 * q;
    q = 1.0 / 15.0 + s2 * q;
    q = 1.0 / 13.0 + s2 * q;
    q = 1.0 / 11.0 + s2 * q;
    q = 1.0 / 9.0 + s2 * q;
    q = 1.0 / 7.0 + s2 * q;
    q = 1.0 / 5.0 + s2 * q;
    q = 1.0 / 3.0 + s2 * q;
    q = 1.0 + s2 * q;
    let log_w = (ef * LN2_HI + 2.0 * s * q) + ef * LN2_LO;
    log_w + (u - (w - 1.0)) / w
}

/// `atanh(x)`, branch-free for `|x| < 1`; `f64::atanh`'s values outside.
#[inline(always)]
pub(crate) fn atanh(x: f64) -> f64 {
    let inside = 0.5 * log1p(2.0 * x / (1.0 - x));
    let a = x.abs();
    let outside = if a == 1.0 {
        f64::INFINITY.copysign(x)
    } else {
        f64::NAN
    };
    if a < 1.0 {
        inside
    } else {
        outside
    }
}

#[inline(always)]
fn tanh_body(xs: &mut [f64]) {
    for x in xs.iter_mut() {
        *x = tanh(*x);
    }
}

#[inline(always)]
fn atanh_body(xs: &mut [f64]) {
    for x in xs.iter_mut() {
        *x = atanh(*x);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn tanh_avx2(xs: &mut [f64]) {
    tanh_body(xs);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn atanh_avx2(xs: &mut [f64]) {
    atanh_body(xs);
}

/// Replaces every element of `xs` by its `tanh`.
pub(crate) fn tanh_slice(path: Path, xs: &mut [f64]) {
    match path {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Path::Avx2Fma` is only ever constructed after detecting AVX2 and FMA.
        Path::Avx2Fma => unsafe { tanh_avx2(xs) },
        _ => tanh_body(xs),
    }
}

/// Replaces every element of `xs` by its `atanh`.
pub(crate) fn atanh_slice(path: Path, xs: &mut [f64]) {
    match path {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Path::Avx2Fma` is only ever constructed after detecting AVX2 and FMA.
        Path::Avx2Fma => unsafe { atanh_avx2(xs) },
        _ => atanh_body(xs),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predictor::rng::SplitMix64;

    fn rel(a: f64, b: f64) -> f64 {
        if a == b {
            0.0
        } else {
            (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
        }
    }

    /// The stated accuracy of `tanh`: relative error ≤ 6e-16 against `f64::tanh` on a
    /// dense grid over [−25, 25], tiny and huge arguments, and ±0, NaN, ±∞ handled as std
    /// does. Catches a wrong polynomial coefficient, a wrong reduction constant or a lost
    /// sign.
    #[test]
    fn tanh_matches_std_to_the_stated_error() {
        let mut worst: f64 = 0.0;
        let mut xs: Vec<f64> = (-250_000..=250_000).map(|i| i as f64 * 1e-4).collect();
        xs.extend([
            1e-300, -1e-300, 1e-20, 3e-9, -7e-6, 0.3465, 0.3466, 700.0, -1e300,
        ]);
        for &x in &xs {
            let e = rel(tanh(x), x.tanh());
            worst = worst.max(e);
        }
        assert!(worst <= 6e-16, "max relative error {worst:e}");
        println!("max relative error {worst:e}");
        assert_eq!(tanh(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        assert!(tanh(f64::NAN).is_nan());
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
    }

    /// The stated accuracy of `atanh`: relative error ≤ 6e-16 against `f64::atanh` on a
    /// dense grid over (−0.999, 0.999) and random arguments down to 1e-12; ±1, beyond ±1
    /// and NaN as std. Catches a wrong mantissa split, a missing `log1p` correction (the
    /// small arguments would lose their relative accuracy) or a wrong series term.
    #[test]
    fn atanh_matches_std_to_the_stated_error() {
        let mut worst: f64 = 0.0;
        let mut xs: Vec<f64> = (-99_900..=99_900).map(|i| i as f64 * 1e-5).collect();
        let mut rng = SplitMix64::new(7);
        for _ in 0..100_000 {
            let mag = 10f64.powf(rng.uniform(-12.0, 0.0)) * 0.999;
            xs.push(if rng.uniform(-1.0, 1.0) < 0.0 {
                -mag
            } else {
                mag
            });
        }
        for &x in &xs {
            worst = worst.max(rel(atanh(x), x.atanh()));
        }
        assert!(worst <= 6e-16, "max relative error {worst:e}");
        println!("max relative error {worst:e}");
        assert_eq!(atanh(1.0), f64::INFINITY);
        assert_eq!(atanh(-1.0), f64::NEG_INFINITY);
        assert!(atanh(1.5).is_nan() && atanh(-2.0).is_nan() && atanh(f64::NAN).is_nan());
    }

    /// The slice functions give the element function's results on both paths, bit for bit
    /// (no fused multiply-adds in either): catches a vectorised path that computes
    /// something else, or a remainder loop that is skipped.
    #[test]
    fn slice_paths_agree_bit_for_bit() {
        let mut rng = SplitMix64::new(3);
        let xs: Vec<f64> = (0..1003).map(|_| rng.uniform(-3.0, 3.0)).collect();
        let ts: Vec<f64> = xs.iter().map(|x| x / 3.1).collect();
        for path in Path::available() {
            let mut a = xs.clone();
            tanh_slice(path, &mut a);
            let mut b = ts.clone();
            atanh_slice(path, &mut b);
            for i in 0..xs.len() {
                assert_eq!(a[i].to_bits(), tanh(xs[i]).to_bits(), "{path:?} tanh {i}");
                assert_eq!(b[i].to_bits(), atanh(ts[i]).to_bits(), "{path:?} atanh {i}");
            }
        }
    }
}
