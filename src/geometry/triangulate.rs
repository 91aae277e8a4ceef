//! Triangulation of a 3D point from its pixels in two or more calibrated cameras.
//!
//! The linear DLT (in undistorted normalised coordinates, rows scaled to unit length) gives a
//! starting point that needs no guess; a few Gauss–Newton steps on the pixel reprojection
//! error (through the full distortion model) then make it the maximum-likelihood point under
//! isotropic pixel noise, which the DLT's algebraic error is not.

use glam::{DMat3, DVec2, DVec3};
use nalgebra::DMatrix;

use crate::camera::Camera;

/// Rays closer to parallel than this (sine of the largest angle between any two, rad) are
/// treated as having no baseline: the depth is not determined.
const MIN_RAY_ANGLE_SINE: f64 = 1e-9;

/// The world point seen at the given distorted pixels, one per camera, or `None` if there are
/// fewer than two observations, the rays are parallel, or the best point is not in front of
/// every camera.
pub fn triangulate(obs: &[(&Camera, DVec2)]) -> Option<DVec3> {
    triangulate_with_residual(obs).map(|(p, _)| p)
}

/// [`triangulate`] and the root-mean-square reprojection error of the point over the
/// observations, in pixels.
pub fn triangulate_with_residual(obs: &[(&Camera, DVec2)]) -> Option<(DVec3, f64)> {
    if obs.len() < 2 {
        return None;
    }
    if !obs.iter().all(|(_, px)| px.is_finite()) {
        return None;
    }
    let mut p = triangulate_dlt(obs)?;
    let mut cost = reprojection_cost(obs, p)?;
    for _ in 0..10 {
        let mut jtj = DMat3::ZERO;
        let mut jtr = DVec3::ZERO;
        for (cam, px) in obs {
            let (proj, [du, dv]) = cam.project_with_jacobian(p)?;
            let r = proj - *px;
            jtj += outer(du, du) + outer(dv, dv);
            jtr += du * r.x + dv * r.y;
        }
        if jtj.determinant().abs() < 1e-300 {
            break;
        }
        let step = jtj.inverse() * jtr;
        let candidate = p - step;
        match reprojection_cost(obs, candidate) {
            Some(c) if c <= cost => {
                p = candidate;
                cost = c;
            }
            _ => break,
        }
        if step.length() < 1e-12 * (1.0 + p.length()) {
            break;
        }
    }
    Some((p, (cost / obs.len() as f64).sqrt()))
}

/// The linear (DLT) triangulation alone, from the undistorted normalised coordinates; `None`
/// for fewer than two observations, parallel rays, a point at infinity, or a point behind a
/// camera.
pub fn triangulate_dlt(obs: &[(&Camera, DVec2)]) -> Option<DVec3> {
    if obs.len() < 2 {
        return None;
    }
    // Reject configurations without baseline angle (e.g. one camera twice).
    let normalised: Vec<DVec2> = obs
        .iter()
        .map(|(cam, px)| cam.pixel_to_normalised(*px))
        .collect();
    let dirs: Vec<DVec3> = obs
        .iter()
        .zip(&normalised)
        .map(|((cam, _), xn)| {
            cam.extrinsic.rotation.conjugate() * DVec3::new(xn.x, xn.y, 1.0).normalize()
        })
        .collect();
    let mut max_sine: f64 = 0.0;
    for i in 0..dirs.len() {
        for j in i + 1..dirs.len() {
            max_sine = max_sine.max(dirs[i].cross(dirs[j]).length());
        }
    }
    if max_sine.is_nan() || max_sine <= MIN_RAY_ANGLE_SINE {
        return None;
    }
    let mut a = DMatrix::<f64>::zeros(2 * obs.len(), 4);
    for (k, ((cam, _), xn)) in obs.iter().zip(&normalised).enumerate() {
        let r = cam.extrinsic.rotation_matrix();
        let t = cam.extrinsic.translation;
        // Rows of P = [R | t].
        let row = |i: usize| [r.x_axis[i], r.y_axis[i], r.z_axis[i], t[i]];
        let (p0, p1, p2) = (row(0), row(1), row(2));
        for (m, (coord, pr)) in [(xn.x, p0), (xn.y, p1)].into_iter().enumerate() {
            let eq: [f64; 4] = std::array::from_fn(|c| coord * p2[c] - pr[c]);
            let norm = eq.iter().map(|x| x * x).sum::<f64>().sqrt();
            for (c, value) in eq.iter().enumerate() {
                a[(2 * k + m, c)] = value / norm;
            }
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let (smallest, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let x = v_t.row(smallest);
    let w = x[3];
    let scale = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + w * w).sqrt();
    if w.abs() <= 1e-12 * scale {
        return None;
    }
    let p = DVec3::new(x[0] / w, x[1] / w, x[2] / w);
    if obs.iter().all(|(cam, _)| cam.world_to_camera(p).z > 0.0) {
        Some(p)
    } else {
        None
    }
}

/// Sum of squared pixel reprojection errors; `None` if the point is behind a camera.
fn reprojection_cost(obs: &[(&Camera, DVec2)], p: DVec3) -> Option<f64> {
    obs.iter()
        .map(|(cam, px)| cam.project(p).map(|q| (q - *px).length_squared()))
        .sum()
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A distorting camera at `centre` looking at `target`, image up along world +z.
    fn camera_at(centre: DVec3, target: DVec3, fx: f64) -> Camera {
        Camera {
            width: 1280,
            height: 960,
            fx,
            fy: fx * 1.001,
            cx: 641.3,
            cy: 478.9,
            dist: [-0.12, 0.05, 0.0008, -0.0005, -0.01],
            extrinsic: Camera::look_at(centre, target, DVec3::Z),
        }
    }

    fn rig() -> Vec<Camera> {
        // Four cameras on an arc 250 mm in front of the mouth (−y is anterior).
        [-0.6f64, -0.2, 0.25, 0.7]
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                let centre = DVec3::new(250.0 * a.sin(), -45.0 - 250.0 * a.cos(), 10.0 * i as f64);
                camera_at(
                    centre,
                    DVec3::new(0.0, -40.0, 0.0),
                    1400.0 + 50.0 * i as f64,
                )
            })
            .collect()
    }

    #[test]
    fn recovers_exact_points() {
        let cams = rig();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..100 {
            let p = DVec3::new(
                rng.random_range(-30.0..30.0),
                rng.random_range(-60.0..-20.0),
                rng.random_range(-20.0..20.0),
            );
            let obs: Vec<(&Camera, DVec2)> =
                cams.iter().map(|c| (c, c.project(p).unwrap())).collect();
            for c in &obs {
                assert!(c.0.contains(c.1));
            }
            let (got, rms) = triangulate_with_residual(&obs).unwrap();
            assert!((got - p).length() < 1e-9, "{got} vs {p}");
            assert!(rms < 1e-8);
            // Two cameras are enough.
            let two = triangulate(&obs[1..3]).unwrap();
            assert!((two - p).length() < 1e-9);
        }
    }

    #[test]
    fn refinement_beats_dlt_under_noise() {
        let cams = rig();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut dlt_total = 0.0;
        let mut gn_total = 0.0;
        for _ in 0..200 {
            let p = DVec3::new(
                rng.random_range(-25.0..25.0),
                rng.random_range(-55.0..-25.0),
                0.0,
            );
            let obs: Vec<(&Camera, DVec2)> = cams
                .iter()
                .map(|c| {
                    let noise =
                        DVec2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
                    (c, c.project(p).unwrap() + noise)
                })
                .collect();
            let dlt = triangulate_dlt(&obs).unwrap();
            let (gn, rms) = triangulate_with_residual(&obs).unwrap();
            let dlt_cost = reprojection_cost(&obs, dlt).unwrap();
            let gn_cost = reprojection_cost(&obs, gn).unwrap();
            assert!(gn_cost <= dlt_cost + 1e-12);
            assert!((rms - (gn_cost / 4.0).sqrt()).abs() < 1e-12);
            // Half a pixel of noise at 1400 px focal length and 250 mm is a fraction of a mm.
            assert!((gn - p).length() < 0.5, "{gn} vs {p}");
            dlt_total += dlt_cost;
            gn_total += gn_cost;
        }
        assert!(gn_total < dlt_total, "GN {gn_total} vs DLT {dlt_total}");
    }

    #[test]
    fn degenerate_inputs_give_none() {
        let cams = rig();
        let p = DVec3::new(1.0, -40.0, 2.0);
        let px = cams[0].project(p).unwrap();
        assert_eq!(triangulate(&[]), None);
        assert_eq!(triangulate(&[(&cams[0], px)]), None);
        // The same camera twice has no baseline.
        assert_eq!(triangulate(&[(&cams[0], px), (&cams[0], px)]), None);
        // Rays that meet behind the cameras: two cameras side by side, looking the same way,
        // whose pixels diverge.
        let left = Camera::pinhole(640, 480, 500.0, 500.0, 320.0, 240.0, Pose::IDENTITY);
        let right = Camera::pinhole(
            640,
            480,
            500.0,
            500.0,
            320.0,
            240.0,
            Pose::new(glam::DQuat::IDENTITY, DVec3::new(-100.0, 0.0, 0.0)),
        );
        let obs = [
            (&left, DVec2::new(300.0, 240.0)),
            (&right, DVec2::new(340.0, 240.0)),
        ];
        assert_eq!(triangulate(&obs), None);
        // The same pair converging: a point 2500 mm ahead (disparity 20 px at f 500, b 100).
        let obs = [
            (&left, DVec2::new(340.0, 240.0)),
            (&right, DVec2::new(320.0, 240.0)),
        ];
        let got = triangulate(&obs).unwrap();
        assert!(
            (got - DVec3::new(100.0, 0.0, 2500.0)).length() < 1e-9,
            "{got}"
        );
        assert_eq!(
            triangulate(&[(&left, DVec2::new(f64::NAN, 1.0)), (&right, px)]),
            None
        );
    }
}
