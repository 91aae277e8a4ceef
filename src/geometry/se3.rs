//! The exponential and logarithm maps of SE(3) and SO(3).
//!
//! The jaw kinematics model (Yang et al. 2019, §3.1) works on the se(3) vectors of the
//! relative jaw poses, so this map is evaluated on every pose of every model and must be
//! both exact and cheap. We use the closed forms of Murray, Li and Sastry (1994):
//!
//! ```text
//! exp(ω, v) = [[R, V v], [0, 1]],   R = exp(ω^),
//! V = I + (1 − cos θ)/θ² W + (θ − sin θ)/θ³ W²,   W = ω^,  θ = |ω|,
//! V⁻¹ = I − ½ W + (1 − (θ/2) cot(θ/2))/θ² W².
//! ```
//!
//! Layout: a twist `xi` is `[ωx, ωy, ωz, vx, vy, vz]`, the rotation vector first (radians),
//! then the translational part (millimetres in jawkit). This is also the layout of the
//! authors' public pose data.
//!
//! Numerics: the rotation is built and read as a quaternion, so the angle comes from
//! `atan2(|q_xyz|, q_w)`, which has no cancellation near θ = 0 nor near θ = π (unlike
//! `acos((tr R − 1)/2)`). Every coefficient with a removable singularity at θ = 0 switches to
//! its Taylor series (five terms) below [`SMALL_ANGLE`]; the truncation error there is below
//! 1e-19. Above it the closed forms of B = (θ − sin θ)/θ³ and of the V⁻¹ coefficient have an
//! absolute error of about ε/θ² ≤ 2e-14 from cancellation; they multiply W² v, of size
//! θ²|v|, so a translation moves by at most a few ε|v|.

use glam::{DMat3, DQuat, DVec3};

use crate::pose::Pose;

/// Below this rotation angle (rad) the coefficients use their Taylor series.
pub const SMALL_ANGLE: f64 = 0.1;

/// Taylor coefficients in powers of θ² of sin(θ/2)/θ.
const SIN_HALF_OVER_THETA: [f64; 5] = [
    0.5,
    -1.0 / 48.0,
    1.0 / 3840.0,
    -1.0 / 645120.0,
    1.0 / 185794560.0,
];
/// Taylor coefficients in powers of θ² of cos(θ/2).
const COS_HALF: [f64; 5] = [
    1.0,
    -1.0 / 8.0,
    1.0 / 384.0,
    -1.0 / 46080.0,
    1.0 / 10321920.0,
];
/// Taylor coefficients in powers of θ² of A = (1 − cos θ)/θ².
const A_SERIES: [f64; 5] = [
    0.5,
    -1.0 / 24.0,
    1.0 / 720.0,
    -1.0 / 40320.0,
    1.0 / 3628800.0,
];
/// Taylor coefficients in powers of θ² of B = (θ − sin θ)/θ³.
const B_SERIES: [f64; 5] = [
    1.0 / 6.0,
    -1.0 / 120.0,
    1.0 / 5040.0,
    -1.0 / 362880.0,
    1.0 / 39916800.0,
];
/// Taylor coefficients in powers of θ² of c = (1 − (θ/2) cot(θ/2))/θ², from the
/// Bernoulli-number series of x cot x.
const C_SERIES: [f64; 5] = [
    1.0 / 12.0,
    1.0 / 720.0,
    1.0 / 30240.0,
    1.0 / 1209600.0,
    1.0 / 47900160.0,
];

/// The skew-symmetric matrix `w^` with `w^ x = w × x`.
pub fn hat(w: DVec3) -> DMat3 {
    // glam matrices are column-major: from_cols takes the three columns.
    DMat3::from_cols(
        DVec3::new(0.0, w.z, -w.y),
        DVec3::new(-w.z, 0.0, w.x),
        DVec3::new(w.y, -w.x, 0.0),
    )
}

/// The inverse of [`hat`]: the vector of the skew-symmetric part of `m`
/// (`vee(hat(w)) == w`; for a non-skew `m` the symmetric part is ignored).
pub fn vee(m: DMat3) -> DVec3 {
    0.5 * DVec3::new(
        m.y_axis.z - m.z_axis.y,
        m.z_axis.x - m.x_axis.z,
        m.x_axis.y - m.y_axis.x,
    )
}

/// The rotation `exp(w^)` of the rotation vector `w` (axis times angle, rad) as a unit
/// quaternion. Any angle is accepted; angles beyond π wrap as rotations do.
pub fn so3_exp(w: DVec3) -> DQuat {
    let theta2 = w.length_squared();
    let theta = theta2.sqrt();
    // q = (sin(θ/2)/θ · w, cos(θ/2))
    let (s, c) = if theta < SMALL_ANGLE {
        (
            series(theta2, SIN_HALF_OVER_THETA),
            series(theta2, COS_HALF),
        )
    } else {
        let (sin_h, cos_h) = (0.5 * theta).sin_cos();
        (sin_h / theta, cos_h)
    };
    DQuat::from_xyzw(s * w.x, s * w.y, s * w.z, c).normalize()
}

/// The rotation vector (axis times angle, angle in [0, π]) of a rotation quaternion.
///
/// The quaternion need not be exactly unit length; `q` and `−q` give the same result.
pub fn so3_log(q: DQuat) -> DVec3 {
    let (_, scale) = angle_and_scale(q);
    scale * DVec3::new(q.x, q.y, q.z)
}

/// For a quaternion with `w ≥ 0` (after a sign flip), returns `(θ, θ / |q_xyz|)` with the
/// sign of the flip folded into the scale, so that `ω = scale · q_xyz`.
#[inline]
fn angle_and_scale(q: DQuat) -> (f64, f64) {
    let s = (q.x * q.x + q.y * q.y + q.z * q.z).sqrt();
    let (w, sign) = if q.w < 0.0 { (-q.w, -1.0) } else { (q.w, 1.0) };
    let theta = 2.0 * s.atan2(w);
    // θ/s = 2 atan(s/w)/s; for small s/w use atan(x)/x = 1 − x²/3 + x⁴/5.
    let ratio = s / w;
    let scale = if ratio < 1e-4 {
        let r2 = ratio * ratio;
        2.0 / w * (1.0 - r2 / 3.0 + r2 * r2 / 5.0)
    } else {
        theta / s
    };
    (theta, sign * scale)
}

/// The rotation vector of an orthonormal rotation matrix (angle in [0, π]).
pub fn so3_log_matrix(r: DMat3) -> DVec3 {
    so3_log(DQuat::from_mat3(&r))
}

/// The left Jacobian `V(ω) = I + (1 − cos θ)/θ² W + (θ − sin θ)/θ³ W²` of SO(3), the matrix
/// that maps the translational part `v` of a twist to the translation of its exponential.
pub fn left_jacobian(w: DVec3) -> DMat3 {
    let (a, b) = v_coefficients(w.length_squared());
    let wh = hat(w);
    DMat3::IDENTITY + wh * a + (wh * wh) * b
}

/// The inverse of [`left_jacobian`]: `V⁻¹ = I − ½ W + (1 − (θ/2) cot(θ/2))/θ² W²`.
/// Valid for θ < 2π (the log map only uses θ ≤ π).
pub fn left_jacobian_inverse(w: DVec3) -> DMat3 {
    let theta2 = w.length_squared();
    let c = v_inverse_coefficient(theta2, theta2.sqrt());
    let wh = hat(w);
    DMat3::IDENTITY - wh * 0.5 + (wh * wh) * c
}

/// `c0 + c1 x + c2 x² + c3 x³ + c4 x⁴` by Horner's rule (`x = θ²`).
#[inline]
fn series(x: f64, c: [f64; 5]) -> f64 {
    c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * c[4])))
}

/// The Taylor series of `(1 − (θ/2) cot(θ/2))/θ²` in `θ²`, from the Bernoulli-number series
/// of `x cot x`.
#[inline]
fn v_inverse_series(theta2: f64) -> f64 {
    series(theta2, C_SERIES)
}

/// `(A, B) = ((1 − cos θ)/θ², (θ − sin θ)/θ³)`.
#[inline]
fn v_coefficients(theta2: f64) -> (f64, f64) {
    if theta2 < SMALL_ANGLE * SMALL_ANGLE {
        (series(theta2, A_SERIES), series(theta2, B_SERIES))
    } else {
        let theta = theta2.sqrt();
        let sin_t = theta.sin();
        let half_sin = (0.5 * theta).sin();
        // 1 − cos θ = 2 sin²(θ/2) avoids cancellation.
        (
            2.0 * half_sin * half_sin / theta2,
            (theta - sin_t) / (theta2 * theta),
        )
    }
}

/// `(1 − (θ/2) cot(θ/2)) / θ²`, from θ alone.
#[inline]
fn v_inverse_coefficient(theta2: f64, theta: f64) -> f64 {
    if theta2 < SMALL_ANGLE * SMALL_ANGLE {
        v_inverse_series(theta2)
    } else {
        let (s, c) = (0.5 * theta).sin_cos();
        (1.0 - 0.5 * theta * c / s) / theta2
    }
}

/// The exponential of a twist `xi = (ω, v)`: rotation `exp(ω^)`, translation `V(ω) v`.
pub fn exp(xi: [f64; 6]) -> Pose {
    let w = DVec3::new(xi[0], xi[1], xi[2]);
    let v = DVec3::new(xi[3], xi[4], xi[5]);
    let (a, b) = v_coefficients(w.length_squared());
    // V v = v + A (w × v) + B w × (w × v), without forming matrices.
    let wv = w.cross(v);
    let t = v + a * wv + b * w.cross(wv);
    Pose::new(so3_exp(w), t)
}

/// The logarithm of a pose: the twist `(ω, v)` with `exp(ω, v) == p` and `|ω| ∈ [0, π]`.
pub fn log(p: &Pose) -> [f64; 6] {
    let q = p.rotation;
    let (theta, scale) = angle_and_scale(q);
    let w = scale * DVec3::new(q.x, q.y, q.z);
    let t = p.translation;
    // (θ/2) cot(θ/2) from the quaternion itself: (θ/2) · |q_w| / |q_xyz| = |q_w| · scale / 2.
    let c = if theta < SMALL_ANGLE {
        v_inverse_series(theta * theta)
    } else {
        (1.0 - 0.5 * q.w.abs() * scale.abs()) / (theta * theta)
    };
    // V⁻¹ t = t − ½ w × t + c w × (w × t).
    let wt = w.cross(t);
    let v = t - 0.5 * wt + c * w.cross(wt);
    [w.x, w.y, w.z, v.x, v.y, v.z]
}

/// [`log`] of each pose, in order.
pub fn log_many(poses: &[Pose]) -> Vec<[f64; 6]> {
    poses.iter().map(log).collect()
}

/// [`exp`] of each twist, in order.
pub fn exp_many(xis: &[[f64; 6]]) -> Vec<Pose> {
    xis.iter().map(|&xi| exp(xi)).collect()
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops mirror the matrix notation of the checks
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    fn reference_cases() -> Vec<([f64; 6], [[f64; 4]; 4])> {
        let text = include_str!("testdata/se3-exp-log.json");
        let json: serde_json::Value = serde_json::from_str(text).expect("reference JSON parses");
        json["cases"]
            .as_array()
            .expect("cases array")
            .iter()
            .map(|c| {
                let xi: Vec<f64> = c["xi"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                let mut t = [[0.0; 4]; 4];
                for (i, row) in c["T"].as_array().unwrap().iter().enumerate() {
                    for (j, x) in row.as_array().unwrap().iter().enumerate() {
                        t[i][j] = x.as_f64().unwrap();
                    }
                }
                (xi.try_into().unwrap(), t)
            })
            .collect()
    }

    fn pose_from_rows(t: &[[f64; 4]; 4]) -> Pose {
        let r = DMat3::from_cols(
            DVec3::new(t[0][0], t[1][0], t[2][0]),
            DVec3::new(t[0][1], t[1][1], t[2][1]),
            DVec3::new(t[0][2], t[1][2], t[2][2]),
        );
        Pose::from_rotation_matrix(r, DVec3::new(t[0][3], t[1][3], t[2][3]))
    }

    fn random_unit(rng: &mut ChaCha8Rng) -> DVec3 {
        loop {
            let v = DVec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let n = v.length();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }

    /// Random twists whose angles cover 0, tiny, ordinary and near-π values.
    fn random_twists(n: usize, seed: u64) -> Vec<[f64; 6]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let angles = [
            0.0,
            1e-14,
            1e-10,
            1e-7,
            1e-4,
            0.0999999,
            0.1000001,
            0.3,
            1.5,
            2.9,
            3.1,
            PI - 1e-5,
            PI - 1e-6,
            PI - 1e-9,
        ];
        (0..n)
            .map(|i| {
                let theta = if i < angles.len() {
                    angles[i]
                } else {
                    rng.random_range(0.0..PI)
                };
                let w = random_unit(&mut rng) * theta;
                let v = random_unit(&mut rng) * rng.random_range(0.0..60.0);
                [w.x, w.y, w.z, v.x, v.y, v.z]
            })
            .collect()
    }

    #[test]
    fn hat_and_vee() {
        let w = DVec3::new(0.3, -1.2, 2.5);
        let x = DVec3::new(-4.0, 0.5, 1.5);
        assert!((hat(w) * x - w.cross(x)).length() < 1e-15);
        assert_eq!(vee(hat(w)), w);
    }

    /// How far the reference translation may be from the exact one.
    ///
    /// The reference file was made with the plain quotients (1 − cos θ)/θ² and
    /// (θ − sin θ)/θ³ for every θ ≥ 1e-8 (its θ = 1e-12 cases agree with the Taylor series, its
    /// θ = 1e-8 cases carry A = B = 0). Those quotients have an absolute error of about
    /// ε/θ² each, so the reference `V v` is off by up to about ε (|ω × v| + |ω × (ω × v)|)/θ²
    /// ≈ ε |v| (1/θ + 1): 2e-7 mm at θ = 1e-8 and |v| = 20 mm. We allow four times that on
    /// top of a tight relative tolerance, and check the same cases against an independent
    /// power series in `exp_matches_power_series`.
    fn reference_translation_tolerance(xi: &[f64; 6], t: f64) -> f64 {
        let theta = DVec3::new(xi[0], xi[1], xi[2]).length();
        let v = DVec3::new(xi[3], xi[4], xi[5]).length();
        let reference_cancellation = if theta > 0.0 {
            4.0 * f64::EPSILON * v * (1.0 / theta + 1.0)
        } else {
            0.0
        };
        1e-14 * (1.0 + t.abs()) + reference_cancellation
    }

    #[test]
    fn reference_exp_matches_scipy() {
        let cases = reference_cases();
        assert_eq!(cases.len(), 33);
        for (k, (xi, t)) in cases.iter().enumerate() {
            let p = exp(*xi);
            let r = p.rotation_matrix();
            for i in 0..3 {
                for j in 0..3 {
                    let got = r.col(j)[i];
                    assert!(
                        (got - t[i][j]).abs() < 1e-14,
                        "case {k}: R[{i}][{j}] {got} vs {}",
                        t[i][j]
                    );
                }
                let got = p.translation[i];
                let tol = reference_translation_tolerance(xi, t[i][3]);
                assert!(
                    (got - t[i][3]).abs() < tol,
                    "case {k}: t[{i}] {got} vs {}",
                    t[i][3]
                );
            }
        }
    }

    #[test]
    fn reference_log_matches_scipy() {
        for (k, (xi, t)) in reference_cases().iter().enumerate() {
            let got = log(&pose_from_rows(t));
            for i in 0..3 {
                let tol = 1e-12 * (1.0 + xi[i].abs());
                assert!(
                    (got[i] - xi[i]).abs() < tol,
                    "case {k}: xi[{i}] {} vs {}",
                    got[i],
                    xi[i]
                );
            }
            for i in 3..6 {
                // V⁻¹ is within 1e-7 of I for the small angles, so the reference's translation
                // error passes into v unchanged.
                let tol = 1e-12 * (1.0 + xi[i].abs()) + reference_translation_tolerance(xi, xi[i]);
                assert!(
                    (got[i] - xi[i]).abs() < tol,
                    "case {k}: xi[{i}] {} vs {}",
                    got[i],
                    xi[i]
                );
            }
        }
    }

    /// `V = Σ_k W^k / (k + 1)!` and `R = Σ_k W^k / k!`, summed in f64 up to 40 terms: an
    /// independent check of the closed forms and their Taylor branches for θ ≤ 1.
    fn power_series_exp(xi: &[f64; 6]) -> (DMat3, DVec3) {
        let w = hat(DVec3::new(xi[0], xi[1], xi[2]));
        let v = DVec3::new(xi[3], xi[4], xi[5]);
        let mut term = DMat3::IDENTITY; // W^k / k!
        let mut r = DMat3::ZERO;
        let mut vsum = DMat3::ZERO;
        for k in 0..40 {
            r += term;
            vsum += term * (1.0 / (k as f64 + 1.0));
            term = term * w * (1.0 / (k as f64 + 1.0));
        }
        (r, vsum * v)
    }

    #[test]
    fn exp_matches_power_series() {
        let mut twists: Vec<[f64; 6]> = reference_cases().iter().map(|(xi, _)| *xi).collect();
        twists.extend(random_twists(40, 13));
        let mut checked = 0;
        for xi in twists
            .iter()
            .filter(|xi| DVec3::new(xi[0], xi[1], xi[2]).length() <= 1.0)
        {
            let (r, t) = power_series_exp(xi);
            let p = exp(*xi);
            let dr = (p.rotation_matrix() - r)
                .to_cols_array()
                .iter()
                .fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(dr < 1e-15, "{xi:?}: rotation off by {dr}");
            let dt = (p.translation - t).length();
            assert!(
                dt < 1e-14 * (1.0 + t.length()),
                "{xi:?}: translation off by {dt}"
            );
            checked += 1;
        }
        assert!(checked >= 25, "only {checked} twists checked");
    }

    #[test]
    fn log_of_exp_round_trips() {
        for (k, xi) in random_twists(400, 7).iter().enumerate() {
            let back = log(&exp(*xi));
            for i in 0..6 {
                let tol = 1e-12 * (1.0 + xi[i].abs());
                assert!(
                    (back[i] - xi[i]).abs() < tol,
                    "twist {k} {xi:?}: got {back:?}"
                );
            }
        }
    }

    #[test]
    fn exp_of_log_round_trips() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (k, xi) in random_twists(400, 3).iter().enumerate() {
            // Build the pose independently of exp: axis-angle quaternion, random translation.
            let w = DVec3::new(xi[0], xi[1], xi[2]);
            let rot = if w.length() > 0.0 {
                DQuat::from_axis_angle(w.normalize(), w.length())
            } else {
                DQuat::IDENTITY
            };
            let t = random_unit(&mut rng) * rng.random_range(0.0..60.0);
            let p = Pose::new(rot, t);
            let back = exp(log(&p));
            assert!(
                (back.translation - t).length() < 1e-12 * (1.0 + t.length()),
                "pose {k}"
            );
            assert!(back.rotation.dot(rot).abs() > 1.0 - 1e-15, "pose {k}");
        }
    }

    #[test]
    fn log_chooses_shortest_rotation_and_ignores_quaternion_sign() {
        let xi = [0.2, -0.4, 0.1, 1.0, 2.0, 3.0];
        let p = exp(xi);
        let flipped = Pose::new(-p.rotation, p.translation);
        let a = log(&p);
        let b = log(&flipped);
        for i in 0..6 {
            assert!((a[i] - b[i]).abs() < 1e-15);
        }
        // An angle beyond π comes back as the equivalent rotation with angle 2π − θ.
        let axis = DVec3::new(0.0, 0.0, 1.0);
        let w = so3_log(so3_exp(axis * 4.0));
        assert!((w - axis * (4.0 - 2.0 * std::f64::consts::PI)).length() < 1e-14);
    }

    #[test]
    fn small_angle_limits() {
        // θ → 0: exp(ω, v) → (I + ω^, v + ½ ω × v) to first order.
        let v = DVec3::new(3.0, -1.0, 2.0);
        for eps in [1e-15, 1e-12, 1e-9, 1e-6] {
            let w = DVec3::new(1.0, 2.0, -2.0) / 3.0 * eps;
            let p = exp([w.x, w.y, w.z, v.x, v.y, v.z]);
            let expect_t = v + 0.5 * w.cross(v);
            assert!(
                (p.translation - expect_t).length() < (eps * eps + 4.0 * f64::EPSILON) * v.length()
            );
            let expect_q = DQuat::from_xyzw(0.5 * w.x, 0.5 * w.y, 0.5 * w.z, 1.0);
            assert!((p.rotation - expect_q).length() < eps * eps);
        }
        for theta in [SMALL_ANGLE * (1.0 - 1e-9), SMALL_ANGLE * (1.0 + 1e-9)] {
            let (a, b) = v_coefficients(theta * theta);
            let c = v_inverse_coefficient(theta * theta, theta);
            // Both sides of the switch agree with the series to within the closed forms'
            // cancellation error, about ε/θ² for B and c.
            let t2 = theta * theta;
            let closed_form_error = 8.0 * f64::EPSILON / t2;
            assert!(
                (a - series(
                    t2,
                    [
                        0.5,
                        -1.0 / 24.0,
                        1.0 / 720.0,
                        -1.0 / 40320.0,
                        1.0 / 3628800.0
                    ]
                ))
                .abs()
                    < 4e-16
            );
            assert!(
                (b - series(
                    t2,
                    [
                        1.0 / 6.0,
                        -1.0 / 120.0,
                        1.0 / 5040.0,
                        -1.0 / 362880.0,
                        1.0 / 39916800.0
                    ]
                ))
                .abs()
                    < closed_form_error
            );
            assert!((c - v_inverse_series(t2)).abs() < closed_form_error);
        }
        // Zero twist is the identity and back.
        assert_eq!(exp([0.0; 6]), Pose::IDENTITY);
        assert_eq!(log(&Pose::IDENTITY), [0.0; 6]);
    }

    #[test]
    fn near_pi_is_accurate() {
        let axis = DVec3::new(2.0, -3.0, 6.0) / 7.0;
        for d in [1e-3, 1e-6, 1e-9, 1e-12, 0.0] {
            let theta = std::f64::consts::PI - d;
            let r = DMat3::from_axis_angle(axis, theta);
            let w = so3_log_matrix(r);
            // The sign of the axis is ambiguous at exactly π only.
            let w = if w.dot(axis) < 0.0 { -w } else { w };
            assert!((w - axis * theta).length() < 1e-13, "d = {d}: {w:?}");
        }
    }

    #[test]
    fn jacobians_are_inverse_and_match_exp() {
        for xi in random_twists(60, 5) {
            let w = DVec3::new(xi[0], xi[1], xi[2]);
            let v = DVec3::new(xi[3], xi[4], xi[5]);
            let prod = left_jacobian(w) * left_jacobian_inverse(w);
            let err = (prod - DMat3::IDENTITY)
                .to_cols_array()
                .iter()
                .fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(err < 1e-11, "{xi:?}: {err}");
            assert!(
                (left_jacobian(w) * v - exp(xi).translation).length() < 1e-12 * (1.0 + v.length())
            );
        }
    }

    #[test]
    fn exp_is_a_one_parameter_subgroup() {
        // exp(s ξ) · exp(u ξ) = exp((s + u) ξ), and exp(−ξ) = exp(ξ)⁻¹.
        for xi in random_twists(60, 21) {
            let scaled = |f: f64| xi.map(|x| x * f);
            let lhs = exp(scaled(0.3)) * exp(scaled(0.7));
            let rhs = exp(xi);
            assert!(
                (lhs.translation - rhs.translation).length()
                    < 1e-12 * (1.0 + rhs.translation.length())
            );
            assert!(lhs.rotation.dot(rhs.rotation).abs() > 1.0 - 1e-15);
            let inv = exp(scaled(-1.0));
            let id = inv * rhs;
            assert!(id.translation.length() < 1e-12 * (1.0 + rhs.translation.length()));
            assert!((id.rotation.w.abs() - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn log_many_matches_log() {
        let poses = exp_many(&random_twists(20, 9));
        let many = log_many(&poses);
        for (p, x) in poses.iter().zip(&many) {
            assert_eq!(log(p), *x);
        }
    }
}
