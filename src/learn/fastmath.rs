//! Branch-free, auto-vectorisable tanh for the NLPCA inner loop.
//!
//! `f64::tanh` calls libm (about 20 ns, one value at a time), and NLPCA spends most of its time
//! in tanh. This version reduces 2x = n ln 2 + r with |r| ≤ ln 2 / 2, evaluates expm1(r) = r p(r)
//! with p a degree-10 near-minimax (Chebyshev) polynomial of expm1(r)/r on that interval
//! (approximation error 2e-17), and forms tanh x = e / (e + 2) with e = expm1(2x) = 2^n (1 +
//! expm1 r) − 1. The polynomial is evaluated by Estrin's scheme (a tree of depth 4 instead of
//! Horner's chain of 10), so the independent values of a loop overlap in the pipeline. It has
//! no branches, so loops over it vectorise. Its error is a few ulp (tested against
//! `f64::tanh`), far below what training can notice, and the backward pass uses the exact
//! identity tanh' = 1 − tanh². The same operations in the same order run on every CPU (no
//! fused multiply–add), so the results are reproducible bit for bit.

/// Coefficients of p(r) ≈ expm1(r)/r on [−ln 2 / 2, ln 2 / 2], lowest degree first: the
/// Chebyshev fit of degree 10 (mpmath `chebyfit`, error 2.0e-17 with these rounded values).
const EXPM1_P: [f64; 11] = [
    1.0,
    0.500_000_000_000_000_6,
    0.166_666_666_666_666_7,
    0.041_666_666_666_573_14,
    0.008_333_333_333_326_141,
    0.001_388_888_893_248_859_9,
    0.000_198_412_698_748_004_93,
    2.480_150_434_699_768_6e-5,
    2.755_725_542_574_643_5e-6,
    2.762_635_724_144_722_3e-7,
    2.510_520_637_395_701e-8,
];

/// tanh(x), accurate to a few ulp, branch-free. NaN in gives NaN out.
#[inline(always)]
pub(crate) fn tanh(x: f64) -> f64 {
    // tanh(±19.1) rounds to ±1; clamping keeps 2^n representable.
    let x = x.clamp(-19.5, 19.5);
    let v = 2.0 * x;
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52: adding it rounds to an integer.
    let t = v * LOG2E + MAGIC;
    let n = t - MAGIC;
    let r = (v - n * LN2_HI) - n * LN2_LO;
    // Estrin: pairs, then pairs of pairs, with r², r⁴, r⁸.
    let c = &EXPM1_P;
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let p01 = c[0] + c[1] * r;
    let p23 = c[2] + c[3] * r;
    let p45 = c[4] + c[5] * r;
    let p67 = c[6] + c[7] * r;
    let p89 = c[8] + c[9] * r;
    let p03 = p01 + p23 * r2;
    let p47 = p45 + p67 * r2;
    let p8a = p89 + c[10] * r2;
    let p07 = p03 + p47 * r4;
    let em1 = r * (p07 + p8a * r8);
    // 2^n from the integer sitting in t's low mantissa bits.
    let bits = t
        .to_bits()
        .wrapping_sub(MAGIC.to_bits())
        .wrapping_add(1023)
        .wrapping_shl(52);
    let two_n = f64::from_bits(bits);
    // expm1(2x) = 2^n · expm1(r) + (2^n − 1); exact when n = 0, so small x keep full precision.
    let e = two_n * em1 + (two_n - 1.0);
    e / (e + 2.0)
}

/// Applies [`tanh`] to every element in place.
#[inline(always)]
pub(crate) fn tanh_in_place(values: &mut [f64]) {
    for v in values {
        *v = tanh(*v);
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
}
