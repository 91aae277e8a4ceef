//! The paper's pose parameters: Euler angles with R = Rz(θz) Ry(θy) Rx(θx), and a translation.
//!
//! The tracker varies a pose around a start pose: the six numbers `(θx, θy, θz, tx, ty, tz)`
//! (radians, mm) rotate the model about its centroid `c` (in world axes) and then translate it,
//!
//! ```text
//! T(x) = Tr(c + t) · R(θ) · Tr(−c) · T_start,
//! ```
//!
//! so that rotation and translation are nearly decoupled (a rotation about the scan frame's
//! origin, which may lie far from the teeth, would also move them).

use glam::{DQuat, DVec3};
use jawkit_geometry::Pose;

/// R = Rz(θz) Ry(θy) Rx(θx) as the paper writes it.
pub fn rotation(theta: [f64; 3]) -> DQuat {
    DQuat::from_rotation_z(theta[2])
        * DQuat::from_rotation_y(theta[1])
        * DQuat::from_rotation_x(theta[0])
}

/// The pose `T(x)` of the module doc: `x = (θx, θy, θz, tx, ty, tz)` applied to `start` about
/// the world point `centre`.
pub fn perturb(start: &Pose, centre: DVec3, x: &[f64; 6]) -> Pose {
    let r = rotation([x[0], x[1], x[2]]);
    let t = DVec3::new(x[3], x[4], x[5]);
    Pose::new(
        (r * start.rotation).normalize(),
        r * (start.translation - centre) + centre + t,
    )
}

/// The same kind of step with the rotation as a rotation vector `omega` (rad): what the
/// Gauss–Newton steps of the fast mode produce.
pub fn perturb_rotvec(start: &Pose, centre: DVec3, omega: DVec3, t: DVec3) -> Pose {
    let r = jawkit_geometry::se3::so3_exp(omega);
    Pose::new(
        (r * start.rotation).normalize(),
        r * (start.translation - centre) + centre + t,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    #[test]
    fn rotation_is_rz_ry_rx() {
        let (x, y, z) = (0.3f64, -0.2f64, 0.7f64);
        let rx =
            DMat3::from_cols_array(&[1.0, 0.0, 0.0, 0.0, x.cos(), x.sin(), 0.0, -x.sin(), x.cos()]);
        let ry =
            DMat3::from_cols_array(&[y.cos(), 0.0, -y.sin(), 0.0, 1.0, 0.0, y.sin(), 0.0, y.cos()]);
        let rz =
            DMat3::from_cols_array(&[z.cos(), z.sin(), 0.0, -z.sin(), z.cos(), 0.0, 0.0, 0.0, 1.0]);
        let want = rz * ry * rx;
        let got = DMat3::from_quat(rotation([x, y, z]));
        assert!((got - want).to_cols_array().iter().all(|d| d.abs() < 1e-12));
    }

    #[test]
    fn perturbation_rotates_about_the_centre() {
        let start = Pose::new(DQuat::from_rotation_y(0.4), DVec3::new(1.0, 2.0, 3.0));
        let centre = DVec3::new(5.0, -1.0, 2.0);
        // The mesh point that sits at the centre stays there under a pure rotation.
        let p = start.inverse().transform_point(centre);
        let moved = perturb(&start, centre, &[0.1, 0.2, -0.3, 0.0, 0.0, 0.0]);
        assert!((moved.transform_point(p) - centre).length() < 1e-12);
        let shifted = perturb(&start, centre, &[0.0, 0.0, 0.0, 1.0, -2.0, 0.5]);
        assert!(
            (shifted.transform_point(p) - centre - DVec3::new(1.0, -2.0, 0.5)).length() < 1e-12
        );
        let w = DVec3::new(0.05, -0.02, 0.01);
        let a = perturb_rotvec(&start, centre, w, DVec3::ZERO);
        assert!((a.transform_point(p) - centre).length() < 1e-12);
    }
}
