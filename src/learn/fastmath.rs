//! Branch-free, auto-vectorisable tanh for the NLPCA inner loop.
//!
//! `f64::tanh` calls libm (about 20 ns, one value at a time), and NLPCA spends most of its time
//! in tanh. This version reduces x = n ln 2 / 2 + u with |u| ≤ ln 2 / 4 (so that 2x = n ln 2 +
//! 2u), evaluates expm1(2u) = u q(u) with q a degree-10 near-minimax (Chebyshev) polynomial of
//! expm1(2u)/u on that interval (approximation error 4e-17 relative), and forms
//! tanh x = e / (e + 2) with e = expm1(2x) = 2^n (1 + expm1 2u) − 1.
//!
//! - One reduction constant (ln 2 / 2 rounded) is enough: its rounding error grows with n, but
//!   tanh flattens exactly as fast as that error grows, so it stays below an ulp of tanh.
//! - The polynomial is evaluated by Estrin's scheme (a tree of depth 4 instead of Horner's
//!   chain of 10), so the independent values of a loop overlap in the pipeline.
//! - [`tanh_tile`] shares one division between two values: a/b and c/d are a·d·(1/(bd)) and
//!   c·b·(1/(bd)) (the denominators are in [1, 4e16], so bd cannot overflow); division is the
//!   slowest instruction here.
//!
//! It has no branches, so loops over it vectorise. Its error is below 1e-15 relative (tested
//! against `f64::tanh`), far below what training can notice, and the backward pass uses the
//! exact identity tanh' = 1 − tanh². The same operations in the same order run on every CPU
//! (no fused multiply–add), so the results are reproducible bit for bit.

/// Coefficients of q(u) ≈ expm1(2u)/u on [−ln 2 / 4, ln 2 / 4], lowest degree first: the
/// Chebyshev fit of degree 10 (mpmath `chebyfit`; relative error 2.4e-17 with these rounded
/// values).
const EXPM1_Q: [f64; 11] = [
    2.0,
    2.000_000_000_000_002,
    1.333_333_333_333_333_7,
    0.666_666_666_665_170_3,
    0.266_666_666_666_436_5,
    0.088_888_889_167_927_03,
    0.025_396_825_439_744_63,
    0.006_349_185_112_831_408,
    0.001_410_931_477_798_217_5,
    0.000_282_893_898_152_419_56,
    5.141_546_265_386_396e-5,
];

/// (e, e + 2) with e = expm1(2x), so that tanh x = e / (e + 2). NaN in gives NaN out.
#[inline(always)]
fn tanh_parts(x: f64) -> (f64, f64) {
    // tanh(±19.1) rounds to ±1; clamping keeps 2^n representable.
    let x = x.clamp(-19.5, 19.5);
    const TWO_LOG2E: f64 = 2.0 * std::f64::consts::LOG2_E;
    const HALF_LN2: f64 = 0.5 * std::f64::consts::LN_2;
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52: adding it rounds to an integer.
    let t = x * TWO_LOG2E + MAGIC;
    let n = t - MAGIC;
    let u = x - n * HALF_LN2;
    // Estrin: pairs, then pairs of pairs, with u², u⁴, u⁸.
    let c = &EXPM1_Q;
    let u2 = u * u;
    let u4 = u2 * u2;
    let u8 = u4 * u4;
    let p01 = c[0] + c[1] * u;
    let p23 = c[2] + c[3] * u;
    let p45 = c[4] + c[5] * u;
    let p67 = c[6] + c[7] * u;
    let p89 = c[8] + c[9] * u;
    let p03 = p01 + p23 * u2;
    let p47 = p45 + p67 * u2;
    let p8a = p89 + c[10] * u2;
    let p07 = p03 + p47 * u4;
    let em1 = u * (p07 + p8a * u8);
    // 2^n from the integer sitting in t's low mantissa bits.
    let bits = t
        .to_bits()
        .wrapping_sub(MAGIC.to_bits())
        .wrapping_add(1023)
        .wrapping_shl(52);
    let two_n = f64::from_bits(bits);
    // expm1(2x) = 2^n · expm1(2u) + (2^n − 1); exact when n = 0, so small x keep full
    // precision.
    let e = two_n * em1 + (two_n - 1.0);
    (e, e + 2.0)
}

/// tanh(x), accurate to a few ulp, branch-free. NaN in gives NaN out.
#[inline(always)]
pub(crate) fn tanh(x: f64) -> f64 {
    let (e, e2) = tanh_parts(x);
    e / e2
}

/// Applies tanh to every element of a tile in place, one division per two values (element q
/// is paired with q + N/2). Each result is within an ulp or two of [`tanh`]'s. N must be even.
/// A NaN makes its partner NaN too (harmless in training: the objective is NaN either way).
#[inline(always)]
pub(crate) fn tanh_tile<const N: usize>(values: &mut [f64; N]) {
    const { assert!(N % 2 == 0, "tanh_tile pairs values: N must be even") };
    let mut num = [0.0; N];
    let mut den = [0.0; N];
    for q in 0..N {
        (num[q], den[q]) = tanh_parts(values[q]);
    }
    let half = N / 2;
    for q in 0..half {
        let inv = 1.0 / (den[q] * den[q + half]);
        values[q] = num[q] * den[q + half] * inv;
        values[q + half] = num[q + half] * den[q] * inv;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_std_tanh() {
        let mut worst_rel = 0.0f64;
        let mut worst_abs = 0.0f64;
        for i in -40_000..=40_000 {
            let x = i as f64 * 5e-4;
            let (a, b) = (tanh(x), x.tanh());
            worst_abs = worst_abs.max((a - b).abs());
            if b != 0.0 {
                worst_rel = worst_rel.max(((a - b) / b).abs());
            }
        }
        for &x in &[
            1e-300, 1e-12, -3e-9, 1e-4, 0.1733, -0.34657, 19.0, 25.0, -1e9, 1e300,
        ] {
            let (a, b) = (tanh(x), f64::tanh(x));
            worst_rel = worst_rel.max(((a - b) / b).abs());
        }
        assert!(worst_rel < 1e-15, "relative error {worst_rel}");
        assert!(worst_abs < 4e-16, "absolute error {worst_abs}");
        assert_eq!(tanh(0.0), 0.0);
        assert!(tanh(f64::NAN).is_nan());
        // Odd symmetry holds to rounding.
        for &x in &[0.01, 0.7, 3.3] {
            assert!((tanh(x) + tanh(-x)).abs() <= 2.0 * f64::EPSILON * tanh(x));
        }
    }

    #[test]
    fn tile_matches_std_tanh_and_the_scalar_version() {
        let mut worst_rel = 0.0f64;
        let mut worst_vs_scalar = 0.0f64;
        for block in -2_500..2_500 {
            let mut t: [f64; 16] = std::array::from_fn(|q| (block * 16 + q as i64) as f64 * 5e-4);
            let x = t;
            tanh_tile(&mut t);
            for (y, x) in t.iter().zip(&x) {
                let (s, b) = (tanh(*x), x.tanh());
                if b != 0.0 {
                    worst_rel = worst_rel.max(((y - b) / b).abs());
                    worst_vs_scalar = worst_vs_scalar.max(((y - s) / b).abs());
                } else {
                    assert_eq!(*y, 0.0);
                }
            }
        }
        assert!(worst_rel < 1e-15, "relative error {worst_rel}");
        assert!(worst_vs_scalar <= 4.0 * f64::EPSILON, "{worst_vs_scalar}");
        // Pairs (q, q + 4): extremes beside ordinary values.
        let mut t = [1e300, -1e300, 1e-300, 0.5, -0.5, 30.0, -19.4, 1e-300];
        tanh_tile(&mut t);
        assert_eq!(&t[..2], &[1.0, -1.0]);
        assert!((t[2] - 1e-300).abs() <= 1e-315 && (t[7] - 1e-300).abs() <= 1e-315);
        assert!((t[3] - 0.5f64.tanh()).abs() < 1e-16 && t[4] == -t[3]);
        assert_eq!(&t[5..7], &[1.0, -1.0]);
        // NaN in gives NaN out (and, through the shared division, NaN for its partner).
        let mut t = [f64::NAN, 0.5];
        tanh_tile(&mut t);
        assert!(t[0].is_nan());
    }
}
