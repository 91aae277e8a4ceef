//! A small synthetic jaw for the unit tests: a hinge about the intercondylar axis whose
//! centre slides down a curved path as the mouth opens, a lateral swing whose range shrinks with
//! opening, and a protrusion. Curved enough that NLPCA beats PCA; small enough to train fast.

use glam::{DQuat, DVec3};
use jawkit_geometry::{Pose, se3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::Xi;

/// The condyle centres (left +x, right −x) and the incisal point of the test jaw (mm).
pub const CONDYLE_LEFT: DVec3 = DVec3::new(50.0, 10.0, 20.0);
pub const CONDYLE_RIGHT: DVec3 = DVec3::new(-50.0, 10.0, 20.0);
pub const INCISAL: DVec3 = DVec3::new(0.0, -45.0, 0.0);

/// The pose for controls (opening a ∈ [0, 1], lateral b ∈ [−1, 1], protrusion c ∈ [−0.2, 1]).
pub fn jaw_pose(a: f64, b: f64, c: f64) -> Pose {
    let centre = 0.5 * (CONDYLE_LEFT + CONDYLE_RIGHT);
    // Opening: rotate about the axis through the condyles (+x), incisors go down (−z).
    let open = DQuat::from_rotation_x(0.55 * a);
    let lat = DQuat::from_rotation_z(0.09 * b);
    let r = lat * open;
    // The centre slides forward (−y) and down on a curved path, plus protrusion.
    let slide = DVec3::new(1.2 * b, -9.0 * a - 5.0 * c, -5.0 * a * a - 1.5 * c);
    Pose::new(r, centre + slide - r * centre)
}

/// `n` random poses as se(3) vectors.
pub fn jaw_poses(n: usize, seed: u64) -> Vec<Xi> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let a: f64 = rng.random();
            let b = (rng.random::<f64>() * 2.0 - 1.0) * (1.0 - 0.6 * a);
            let c = (rng.random::<f64>() * 1.2 - 0.2) * (1.0 - 0.5 * a);
            se3::log(&jaw_pose(a, b, c))
        })
        .collect()
}

/// A point cloud shaped like a mandible: the arch from incisors to condyles.
pub fn mandible_points() -> Vec<DVec3> {
    let mut p = vec![INCISAL, CONDYLE_LEFT, CONDYLE_RIGHT];
    for i in 0..=40 {
        let s = i as f64 / 40.0 * std::f64::consts::PI;
        p.push(DVec3::new(45.0 * s.cos(), -45.0 * s.sin(), -5.0));
    }
    p
}
