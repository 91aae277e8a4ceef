//! Rigid alignment of corresponding point sets (Kabsch / Umeyama without scale).
//!
//! Used to place a tracked mesh from landmark correspondences, to fit poses to triangulated
//! points, and to compare a recovered trajectory with the truth up to a rigid frame change.

use glam::{DMat3, DVec3};
use nalgebra::Matrix3;

use crate::pose::Pose;

/// The rigid pose `T` that minimises `Σ wᵢ |dst[i] − T·src[i]|²`, so that `dst ≈ T·src`.
///
/// The rotation comes from the SVD of the weighted cross-covariance; the sign of the smallest
/// singular direction is flipped when needed, so the result is always a proper rotation (never a
/// reflection), also for coplanar or mirrored inputs. With `weights = None` all points weigh 1.
/// An empty input, or weights summing to zero, gives the identity. One point gives the pure
/// translation; two points (or collinear points) leave the rotation about their line at the
/// SVD's choice.
///
/// # Panics
/// If `src`, `dst` (and `weights`) have different lengths, or a weight is negative or not finite.
pub fn align(src: &[DVec3], dst: &[DVec3], weights: Option<&[f64]>) -> Pose {
    assert_eq!(
        src.len(),
        dst.len(),
        "align: {} source points but {} destination points",
        src.len(),
        dst.len()
    );
    if let Some(w) = weights {
        assert_eq!(
            w.len(),
            src.len(),
            "align: {} weights for {} points",
            w.len(),
            src.len()
        );
        assert!(
            w.iter().all(|x| x.is_finite() && *x >= 0.0),
            "align: weights must be finite and >= 0"
        );
    }
    let weight = |i: usize| weights.map_or(1.0, |w| w[i]);
    let total: f64 = (0..src.len()).map(weight).sum();
    if src.is_empty() || total <= 0.0 {
        return Pose::IDENTITY;
    }
    let mut cs = DVec3::ZERO;
    let mut cd = DVec3::ZERO;
    for i in 0..src.len() {
        cs += src[i] * weight(i);
        cd += dst[i] * weight(i);
    }
    cs /= total;
    cd /= total;
    // H = Σ w (s − cs)(d − cd)ᵀ
    let mut h = Matrix3::<f64>::zeros();
    for i in 0..src.len() {
        let w = weight(i);
        let s = src[i] - cs;
        let d = dst[i] - cd;
        for r in 0..3 {
            for c in 0..3 {
                h[(r, c)] += w * s[r] * d[c];
            }
        }
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Pose::new(glam::DQuat::IDENTITY, cd - cs);
    };
    let v = v_t.transpose();
    let mut d = Matrix3::<f64>::identity();
    if (v * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = v * d * u.transpose();
    let rot = DMat3::from_cols_array(&[
        r[(0, 0)],
        r[(1, 0)],
        r[(2, 0)],
        r[(0, 1)],
        r[(1, 1)],
        r[(2, 1)],
        r[(0, 2)],
        r[(1, 2)],
        r[(2, 2)],
    ]);
    let pose = Pose::from_rotation_matrix(rot, DVec3::ZERO);
    Pose::new(pose.rotation, cd - pose.rotation * cs)
}

/// Root-mean-square of `|dst[i] − T·src[i]|` (same units as the points); 0 for no points.
pub fn rms_error(src: &[DVec3], dst: &[DVec3], pose: &Pose) -> f64 {
    assert_eq!(
        src.len(),
        dst.len(),
        "rms_error: {} source points but {} destination points",
        src.len(),
        dst.len()
    );
    if src.is_empty() {
        return 0.0;
    }
    let sum: f64 = src
        .iter()
        .zip(dst)
        .map(|(s, d)| (*d - pose.transform_point(*s)).length_squared())
        .sum();
    (sum / src.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cloud(rng: &mut ChaCha8Rng, n: usize) -> Vec<DVec3> {
        (0..n)
            .map(|_| {
                DVec3::new(
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-50.0..0.0),
                    rng.random_range(-10.0..20.0),
                )
            })
            .collect()
    }

    fn random_pose(rng: &mut ChaCha8Rng, max_angle: f64) -> Pose {
        let w = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize()
            * rng.random_range(0.0..max_angle);
        se3::exp([
            w.x,
            w.y,
            w.z,
            rng.random_range(-40.0..40.0),
            rng.random_range(-40.0..40.0),
            5.0,
        ])
    }

    fn assert_close(a: &Pose, b: &Pose, tol: f64) {
        assert!(
            (a.translation - b.translation).length() < tol,
            "{a:?} vs {b:?}"
        );
        assert!(
            (a.rotation_matrix() - b.rotation_matrix())
                .to_cols_array()
                .iter()
                .all(|x| x.abs() < tol)
        );
    }

    #[test]
    fn recovers_random_poses_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..50 {
            let src = cloud(&mut rng, 20);
            let truth = random_pose(&mut rng, 3.1);
            let dst: Vec<DVec3> = src.iter().map(|&p| truth.transform_point(p)).collect();
            let got = align(&src, &dst, None);
            assert_close(&got, &truth, 1e-11);
            assert!(rms_error(&src, &dst, &got) < 1e-11);
        }
    }

    #[test]
    fn near_pi_and_minimal_sets() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let src = cloud(&mut rng, 3);
        let truth = se3::exp([0.0, std::f64::consts::PI - 1e-9, 0.0, 1.0, 2.0, 3.0]);
        let dst: Vec<DVec3> = src.iter().map(|&p| truth.transform_point(p)).collect();
        assert_close(&align(&src, &dst, None), &truth, 1e-10);
        // One point: a translation.
        let one = align(&src[..1], &dst[..1], None);
        assert!((one.transform_point(src[0]) - dst[0]).length() < 1e-12);
        assert_eq!(align(&[], &[], None), Pose::IDENTITY);
    }

    #[test]
    fn never_returns_a_reflection() {
        // Mirror a cloud: the best proper rotation is returned, with determinant +1.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let src = cloud(&mut rng, 30);
        let dst: Vec<DVec3> = src.iter().map(|p| DVec3::new(-p.x, p.y, p.z)).collect();
        let got = align(&src, &dst, None);
        assert!((got.rotation_matrix().determinant() - 1.0).abs() < 1e-12);
        // Coplanar points (z = 0) are aligned exactly, in spite of a zero singular value.
        let flat: Vec<DVec3> = src.iter().map(|p| DVec3::new(p.x, p.y, 0.0)).collect();
        let truth = random_pose(&mut rng, 2.0);
        let moved: Vec<DVec3> = flat.iter().map(|&p| truth.transform_point(p)).collect();
        assert_close(&align(&flat, &moved, None), &truth, 1e-10);
    }

    #[test]
    fn weights_select_the_trusted_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let src = cloud(&mut rng, 12);
        let truth = random_pose(&mut rng, 1.0);
        let mut dst: Vec<DVec3> = src.iter().map(|&p| truth.transform_point(p)).collect();
        // Corrupt two points and give them zero weight.
        dst[3] += DVec3::new(50.0, 0.0, 0.0);
        dst[7] += DVec3::new(0.0, -20.0, 9.0);
        let mut w = vec![1.0; 12];
        w[3] = 0.0;
        w[7] = 0.0;
        assert_close(&align(&src, &dst, Some(&w)), &truth, 1e-11);
        let unweighted = align(&src, &dst, None);
        assert!((unweighted.translation - truth.translation).length() > 0.1);
        // Uniform weights of any size equal no weights.
        let w2 = vec![2.5; 12];
        assert_close(&align(&src, &dst, Some(&w2)), &unweighted, 1e-11);
    }
}
