//! Branch-free, auto-vectorisable tanh for the NLPCA inner loop, and the crate's deterministic
//! dot product ([`dot_lanes`]).
//!
//! `f64::tanh` calls libm (about 20 ns, one value at a time), and NLPCA spends most of its time
//! in tanh. This version reduces x = n ln 2 / 2 + u with |u| ≤ ln 2 / 4, so that
//! e^{2x} = 2^n e^{2u}, and takes e^{2u} from its [6/6] Padé approximant,
//! e^{2u} ≈ (E + O) / (E − O) with E even and O odd in u (relative error below 1e-19 on that
//! interval). Then
//!
//! tanh x = (e^{2x} − 1) / (e^{2x} + 1) = ((2^n − 1) E + (2^n + 1) O) / ((2^n + 1) E + (2^n − 1) O),
//!
//! one division in all, written with E + O and 2O so that it takes two multiplications. For
//! n = 0 (|x| ≤ ln 2 / 4) this is exactly 2O / 2E, so small arguments keep full relative
//! precision. One reduction constant (ln 2 / 2 rounded) is enough: its rounding error grows
//! with n, but tanh flattens faster than that error grows.
//!
//! It has no branches, so loops over it vectorise, and it needs about two thirds of the
//! floating-point operations of the degree-13 polynomial exp used before (and a shorter chain
//! of dependent ones). Its error is below 1e-15 relative (tested against `f64::tanh`), far
//! below what training can notice, and the backward pass uses the exact identity
//! tanh' = 1 − tanh².
//!
//! Two spellings of the same formula: [`tanh`] with separate multiplies and adds, for the
//! one-value paths (encode, decode) compiled for the baseline CPU, and [`tanh_fused`] with
//! fused multiply–adds for the training's inner loop (compiled with FMA there). They differ by
//! a few ulp, and each gives the same bits on every CPU: Rust never fuses on its own, and
//! `f64::mul_add` rounds once, as IEEE 754 defines, whether the CPU's FMA instruction or libm's
//! `fma` computes it.

/// Coefficients of the [6/6] Padé approximant of e^r at r = 2u, exp(2u) ≈ (E + O) / (E − O):
/// E = 1 + E2 u² + E4 u⁴ + E6 u⁶ and O = u (1 + O3 u² + O5 u⁴), evaluated by Horner in u².
/// (In r: E = 1 + 5/44 r² + 1/792 r⁴ + 1/665280 r⁶, O = r/2 + r³/66 + r⁵/15840.)
const E2: f64 = 5.0 / 11.0;
const E4: f64 = 16.0 / 792.0;
const E6: f64 = 64.0 / 665_280.0;
const O3: f64 = 4.0 / 33.0;
const O5: f64 = 1.0 / 495.0;

/// tanh(x), accurate to a few ulp, branch-free. NaN in gives NaN out.
#[inline(always)]
pub(crate) fn tanh(x: f64) -> f64 {
    // tanh(±19.1) rounds to ±1; clamping keeps 2^n representable.
    let x = x.clamp(-19.5, 19.5);
    const TWO_LOG2E: f64 = 2.0 * std::f64::consts::LOG2_E;
    const HALF_LN2: f64 = 0.5 * std::f64::consts::LN_2;
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52: adding it rounds to an integer.
    let t = x * TWO_LOG2E + MAGIC;
    let n = t - MAGIC;
    let u = x - n * HALF_LN2;
    let u2 = u * u;
    let even = 1.0 + u2 * (E2 + u2 * (E4 + u2 * E6));
    let odd = u * (1.0 + u2 * (O3 + u2 * O5));
    // 2^n from the integer sitting in t's low mantissa bits.
    let bits = t
        .to_bits()
        .wrapping_sub(MAGIC.to_bits())
        .wrapping_add(1023)
        .wrapping_shl(52);
    let two_n = f64::from_bits(bits);
    // Numerator (2^n − 1) E + (2^n + 1) O and denominator (2^n + 1) E + (2^n − 1) O, written
    // with A = E + O and 2O: two multiplies instead of four, and for n = 0 exactly 2O / 2E.
    let (sum, odd2) = (even + odd, odd + odd);
    ((two_n - 1.0) * sum + odd2) / ((two_n + 1.0) * sum - odd2)
}

/// [`tanh`] with fused multiply–adds: the same formula, at most a few ulp away from it. Fast
/// only where it is compiled with the FMA instruction (elsewhere each `mul_add` is a libm call).
#[inline(always)]
pub(crate) fn tanh_fused(x: f64) -> f64 {
    let x = x.clamp(-19.5, 19.5);
    const TWO_LOG2E: f64 = 2.0 * std::f64::consts::LOG2_E;
    const HALF_LN2: f64 = 0.5 * std::f64::consts::LN_2;
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let t = x.mul_add(TWO_LOG2E, MAGIC);
    let n = t - MAGIC;
    let u = (-n).mul_add(HALF_LN2, x);
    let u2 = u * u;
    let even = u2.mul_add(u2.mul_add(u2.mul_add(E6, E4), E2), 1.0);
    let odd = u * u2.mul_add(u2.mul_add(O5, O3), 1.0);
    let bits = t
        .to_bits()
        .wrapping_sub(MAGIC.to_bits())
        .wrapping_add(1023)
        .wrapping_shl(52);
    let two_n = f64::from_bits(bits);
    let (sum, odd2) = (even + odd, odd + odd);
    (two_n - 1.0).mul_add(sum, odd2) / (two_n + 1.0).mul_add(sum, -odd2)
}

/// Applies [`tanh_fused`] to every element in place.
#[inline(always)]
pub(crate) fn tanh_fused_in_place(values: &mut [f64]) {
    for v in values {
        *v = tanh_fused(*v);
    }
}

/// Dot product with `L` fixed partial sums (L a power of two), added pairwise (the first half
/// of the lanes, then the second, recursively), then the remainder in order: deterministic and
/// vectorisable. NLPCA's weight penalty uses 4 lanes, the L-BFGS two-loop recursion 8, so that
/// many independent additions are in flight.
#[inline(always)]
pub(crate) fn dot_lanes<const L: usize>(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; L];
    let (ca, cb) = (a.chunks_exact(L), b.chunks_exact(L));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..L {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = pairwise_sum(&acc);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// The pairwise sum of the `L` values (L a power of two): the sum of the first half plus the
/// sum of the second, recursively, computed level by level (neighbours added, then
/// neighbouring sums), which is the same additions in the same order, without recursion, so
/// that it inlines.
#[inline(always)]
fn pairwise_sum<const L: usize>(v: &[f64; L]) -> f64 {
    let mut v = *v;
    let mut n = L;
    while n > 1 {
        for i in 0..n / 2 {
            v[i] = v[2 * i] + v[2 * i + 1];
        }
        n /= 2;
    }
    v[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Worst relative and absolute errors of `f` against `f64::tanh` on a grid and on special
    /// values, after checking zero, NaN and odd symmetry.
    fn check_against_std(f: impl Fn(f64) -> f64) {
        let mut worst_rel = 0.0f64;
        let mut worst_abs = 0.0f64;
        for i in -40_000..=40_000 {
            let x = i as f64 * 5e-4;
            let (a, b) = (f(x), x.tanh());
            worst_abs = worst_abs.max((a - b).abs());
            if b != 0.0 {
                worst_rel = worst_rel.max(((a - b) / b).abs());
            }
        }
        for &x in &[
            1e-300,
            1e-12,
            -3e-9,
            1e-7,
            1e-4,
            0.1733,
            -0.34657,
            0.173_286_795_139_986_3,
            19.0,
            25.0,
            -1e9,
            1e300,
        ] {
            let (a, b) = (f(x), f64::tanh(x));
            worst_rel = worst_rel.max(((a - b) / b).abs());
        }
        assert!(worst_rel < 1e-15, "relative error {worst_rel}");
        // At most 4 ulp of values in [0.5, 1) (2^-51).
        assert!(worst_abs <= 4.5e-16, "absolute error {worst_abs}");
        assert_eq!(f(0.0), 0.0);
        assert!(f(f64::NAN).is_nan());
        assert_eq!((f(f64::INFINITY), f(f64::NEG_INFINITY)), (1.0, -1.0));
        // Odd symmetry holds to rounding.
        for &x in &[0.01, 0.7, 3.3] {
            assert!((f(x) + f(-x)).abs() <= 2.0 * f64::EPSILON * f(x));
        }
    }

    #[test]
    fn matches_std_tanh() {
        check_against_std(tanh);
    }

    #[test]
    fn fused_matches_std_tanh_and_the_plain_version() {
        check_against_std(tanh_fused);
        let worst = (-4000..=4000)
            .map(|i| {
                let x = i as f64 * 2.7e-3;
                (tanh_fused(x) - tanh(x)).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst <= 4.0 * f64::EPSILON, "{worst}");
    }

    #[test]
    fn dot_lanes_sums_its_lanes_pairwise_then_the_remainder() {
        let a: Vec<f64> = (0..19).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..19).map(|i| (i as f64 * 0.91).cos()).collect();
        let lanes = |l: usize| {
            let mut acc = vec![0.0; l];
            let whole = a.len() / l * l;
            for i in 0..whole {
                acc[i % l] += a[i] * b[i];
            }
            (acc, whole)
        };
        let (acc, whole) = lanes(4);
        let mut want4 = (acc[0] + acc[1]) + (acc[2] + acc[3]);
        let (acc, whole8) = lanes(8);
        let mut want8 =
            ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
        for i in whole..a.len() {
            want4 += a[i] * b[i];
        }
        for i in whole8..a.len() {
            want8 += a[i] * b[i];
        }
        assert_eq!(dot_lanes::<4>(&a, &b).to_bits(), want4.to_bits());
        assert_eq!(dot_lanes::<8>(&a, &b).to_bits(), want8.to_bits());
        let naive: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot_lanes::<8>(&a, &b) - naive).abs() < 1e-14);
    }
}
