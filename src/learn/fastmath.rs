//! Branch-free, auto-vectorisable tanh for the NLPCA inner loop.
//!
//! `f64::tanh` calls libm (about 20 ns, one value at a time), and NLPCA spends most of its time
//! in tanh. This version reduces 2x = n ln 2 + r with |r| ≤ ln 2 / 2, evaluates expm1(r) by a
//! degree-13 Taylor polynomial, and forms tanh x = e / (e + 2) with e = expm1(2x) = 2^n (1 +
//! expm1 r) − 1. It has no branches, so loops over it vectorise. Its error is a few ulp
//! (tested against `f64::tanh`), far below what training can notice, and the backward pass uses
//! the exact identity tanh' = 1 − tanh².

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
    // expm1(r) = r (1 + r (1/2! + r (1/3! + ...))) up to r^13 / 13!, by Horner (the
    // coefficients are compile-time constants: no division in the loop).
    const C: [f64; 13] = [
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40320.0,
        1.0 / 362880.0,
        1.0 / 3628800.0,
        1.0 / 39916800.0,
        1.0 / 479001600.0,
        1.0 / 6227020800.0,
    ];
    let mut p = C[12];
    p = p * r + C[11];
    p = p * r + C[10];
    p = p * r + C[9];
    p = p * r + C[8];
    p = p * r + C[7];
    p = p * r + C[6];
    p = p * r + C[5];
    p = p * r + C[4];
    p = p * r + C[3];
    p = p * r + C[2];
    p = p * r + C[1];
    p = p * r + C[0];
    let em1 = r * p;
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
