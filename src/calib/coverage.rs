//! Whether a set of views can determine the intrinsics at all. Zhang's method recovers the
//! focal lengths from how the board's plane turns between views; views that all show the
//! board at the same orientation, or nearly face-on, fit any focal length almost equally
//! well, so the RMS stays excellent while fx and fy are tens of pixels off. This module looks
//! at the fitted board poses and says what to shoot instead.

use glam::DVec3;
use jawkit_geometry::Pose;

/// Two views whose board normals differ by less than this (degrees) count as one orientation.
pub const DISTINCT_DEG: f64 = 5.0;

/// Views with at least this tilt (degrees between the board's normal and the optical axis)
/// carry the focal length; at least [`MIN_TILTED`] of them are needed.
pub const TILT_DEG: f64 = 15.0;

/// Distinct board orientations needed (Zhang's minimum for the zero-skew model).
pub const MIN_ORIENTATIONS: usize = 3;

/// Tilted views needed, in at least two distinct orientations.
pub const MIN_TILTED: usize = 2;

/// The board's unit normal in the camera frame for `T_cam_from_board`.
fn normal(p: &Pose) -> DVec3 {
    p.rotation * DVec3::Z
}

/// The angle between two unit directions, degrees.
fn angle_deg(a: DVec3, b: DVec3) -> f64 {
    a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The tilt of a view, degrees: the angle between the board's normal and the optical axis
/// (0 for a board facing the camera), sign of the normal ignored.
pub fn tilt_deg(p: &Pose) -> f64 {
    normal(p).z.abs().clamp(0.0, 1.0).acos().to_degrees()
}

/// Greedy count of board orientations at least [`DISTINCT_DEG`] apart, in view order
/// (normals taken facing the camera, so a flipped board is the same orientation).
pub fn distinct_orientations(poses: &[&Pose]) -> usize {
    let mut kept: Vec<DVec3> = Vec::new();
    for p in poses {
        let n = normal(p);
        let n = if n.z > 0.0 { -n } else { n };
        if kept.iter().all(|k| angle_deg(*k, n) >= DISTINCT_DEG) {
            kept.push(n);
        }
    }
    kept.len()
}

/// `None` when the views (`T_cam_from_board` of each) can determine the intrinsics; else
/// what is wrong with the view set and what to shoot.
pub fn view_set_defect(poses: &[Pose]) -> Option<String> {
    let all: Vec<&Pose> = poses.iter().collect();
    let orientations = distinct_orientations(&all);
    let tilted: Vec<&Pose> = poses.iter().filter(|p| tilt_deg(p) >= TILT_DEG).collect();
    let max_tilt = poses.iter().map(tilt_deg).fold(0.0, f64::max);
    let shoot = format!(
        "shoot 10-20 views with the board tilted {TILT_DEG:.0}-45° towards the camera in different directions (left, right, up, down) and at different places in the image"
    );
    if orientations < MIN_ORIENTATIONS {
        return Some(format!(
            "the {} views show the board in only {orientations} orientation(s) (normals at least {DISTINCT_DEG}° apart), so the focal length is not determined however small the RMS: {shoot}",
            poses.len()
        ));
    }
    if tilted.len() < MIN_TILTED || distinct_orientations(&tilted) < 2 {
        return Some(format!(
            "too little tilt: {} of {} views tilt the board {TILT_DEG:.0}° or more (the most is {max_tilt:.1}°), so the focal length is poorly determined however small the RMS: {shoot}",
            tilted.len(),
            poses.len()
        ));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    fn board(axis: DVec3, deg: f64) -> Pose {
        Pose {
            rotation: DQuat::from_axis_angle(axis.normalize(), deg.to_radians()),
            translation: DVec3::new(0.0, 0.0, 500.0),
        }
    }

    #[test]
    fn tilt_is_the_angle_between_normal_and_optical_axis() {
        assert!(tilt_deg(&board(DVec3::X, 0.0)) < 1e-9);
        assert!((tilt_deg(&board(DVec3::X, 30.0)) - 30.0).abs() < 1e-9);
        assert!((tilt_deg(&board(DVec3::Y, -40.0)) - 40.0).abs() < 1e-9);
        // Turning the board in its own plane does not tilt it.
        assert!(tilt_deg(&board(DVec3::Z, 70.0)) < 1e-5);
    }

    #[test]
    fn face_on_or_repeated_views_are_refused_saying_what_to_shoot() {
        let same: Vec<Pose> = (0..8).map(|_| board(DVec3::X, 20.0)).collect();
        let e = view_set_defect(&same).unwrap();
        assert!(
            e.contains("only 1 orientation") && e.contains("shoot"),
            "{e}"
        );
        let flat: Vec<Pose> = [DVec3::X, DVec3::Y, -DVec3::X, -DVec3::Y]
            .into_iter()
            .map(|a| board(a, 8.0))
            .collect();
        let e = view_set_defect(&flat).unwrap();
        assert!(e.contains("too little tilt") && e.contains("8.0°"), "{e}");
        let good: Vec<Pose> = [DVec3::X, DVec3::Y, -DVec3::X, -DVec3::Y, DVec3::ONE]
            .into_iter()
            .map(|a| board(a, 30.0))
            .collect();
        assert_eq!(view_set_defect(&good), None);
    }
}
