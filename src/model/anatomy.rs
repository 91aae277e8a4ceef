//! Condyle paths of a mode and their gap to the eminence: the paper's Fig. 5 as a number.
//!
//! A one-parameter opening mode is only anatomical if its condyles ride on the articular
//! eminence. The PCA opening mode is a straight line in se(3), so its condyles leave the curved
//! eminence or sink into it; the NLPCA mode can follow the curve.
//!
//! The eminence is the surface the true condyle centres move on. It is represented by samples:
//! the condyle centres (landmarks in the lower-teeth frame) placed by every true relative pose,
//! in the upper-teeth (skull) frame. A synthetic actor's condyles ride exactly on its eminence
//! (clearance 0), so these samples lie on the surface. The signed gap of a point is its distance
//! to the nearest sample of the same condyle, positive when the point is above it (lifted off,
//! +z) and negative when below (sunk in). It needs no knowledge of how the actor was made, only
//! the true poses and the landmarks; its resolution is the sample spacing.

use glam::DVec3;
use jawkit_geometry::se3;
use serde::{Deserialize, Serialize};

use crate::Xi;

/// Samples of both condyles' surfaces (skull frame, mm).
#[derive(Clone, Debug)]
pub struct SampledEminence {
    /// Left (+x) condyle centre samples.
    pub left: Vec<DVec3>,
    /// Right condyle centre samples.
    pub right: Vec<DVec3>,
}

/// Condyle centres in the lower-teeth frame: [left, right].
pub type Condyles = [DVec3; 2];

/// The condyle centres placed by a pose: [left, right], skull frame.
pub fn condyle_positions(x: &Xi, condyles: &Condyles) -> [DVec3; 2] {
    let p = se3::exp(*x);
    [
        p.transform_point(condyles[0]),
        p.transform_point(condyles[1]),
    ]
}

impl SampledEminence {
    /// The samples from the true poses.
    pub fn from_truth(truth: &[Xi], condyles: &Condyles) -> SampledEminence {
        let (mut left, mut right) = (Vec::new(), Vec::new());
        for x in truth {
            let [l, r] = condyle_positions(x, condyles);
            left.push(l);
            right.push(r);
        }
        SampledEminence { left, right }
    }

    /// The signed gap (mm) of a condyle centre `p` (side 0 left, 1 right).
    pub fn gap(&self, side: usize, p: DVec3) -> f64 {
        let s = if side == 0 { &self.left } else { &self.right };
        let q = s
            .iter()
            .copied()
            .min_by(|a, b| {
                (*a - p)
                    .length_squared()
                    .total_cmp(&(*b - p).length_squared())
            })
            .unwrap_or(p);
        let d = (p - q).length();
        if p.z < q.z { -d } else { d }
    }
}

/// How far a mode's condyles are from the eminence (mm).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GapStats {
    /// Mean |gap| over both condyles and all poses.
    pub mean_abs: f64,
    /// Largest |gap|.
    pub max_abs: f64,
    /// Largest lift-off (≥ 0).
    pub max_above: f64,
    /// Deepest sink (≥ 0, a depth).
    pub max_below: f64,
}

impl GapStats {
    /// Statistics of signed gaps.
    pub fn of(gaps: &[f64]) -> GapStats {
        let n = gaps.len().max(1) as f64;
        GapStats {
            mean_abs: gaps.iter().map(|g| g.abs()).sum::<f64>() / n,
            max_abs: gaps.iter().fold(0.0, |m, g| m.max(g.abs())),
            max_above: gaps.iter().fold(0.0, |m: f64, g| m.max(*g)),
            max_below: gaps.iter().fold(0.0, |m: f64, g| m.max(-*g)),
        }
    }
}

/// The signed gaps [left, right] of each pose of a mode path.
pub fn mode_gaps(path: &[Xi], condyles: &Condyles, eminence: &SampledEminence) -> Vec<[f64; 2]> {
    path.iter()
        .map(|x| {
            let [l, r] = condyle_positions(x, condyles);
            [eminence.gap(0, l), eminence.gap(1, r)]
        })
        .collect()
}

/// The incisal point in the lower-teeth frame: the landmark where it is known, else the
/// mesh's most anterior vertex (lowest y; anterior is −y), else the origin for an empty mesh.
pub fn incisal_point(mesh: &[DVec3], landmark: Option<[f64; 3]>) -> DVec3 {
    match landmark {
        Some(l) => DVec3::from_array(l),
        None => mesh
            .iter()
            .copied()
            .min_by(|a, b| a.y.total_cmp(&b.y))
            .unwrap_or(DVec3::ZERO),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil;

    #[test]
    fn truth_has_zero_gap_and_a_lifted_pose_a_positive_one() {
        let truth: Vec<Xi> = (0..50)
            .map(|i| se3::log(&testutil::jaw_pose(i as f64 / 49.0, 0.0, 0.0)))
            .collect();
        let c = [testutil::CONDYLE_LEFT, testutil::CONDYLE_RIGHT];
        let e = SampledEminence::from_truth(&truth, &c);
        let g = mode_gaps(&truth, &c, &e);
        assert!(g.iter().all(|g| g[0] == 0.0 && g[1] == 0.0));
        // Lift the jaw 2 mm at the rest pose: both condyles are 2 mm above.
        let lifted = [0.0, 0.0, 0.0, 0.0, 0.0, 2.0];
        let g = mode_gaps(&[lifted], &c, &e)[0];
        assert!(
            (g[0] - 2.0).abs() < 1e-9 && (g[1] - 2.0).abs() < 1e-9,
            "{g:?}"
        );
        let s = GapStats::of(&[1.0, -3.0, 0.5]);
        assert_eq!((s.max_abs, s.max_above, s.max_below), (3.0, 1.0, 3.0));
        assert!((s.mean_abs - 1.5).abs() < 1e-15);
    }

    #[test]
    fn incisal_point_is_the_landmark_else_the_most_anterior_vertex() {
        let mesh = [
            DVec3::new(0.0, 5.0, 0.0),
            DVec3::new(1.0, -40.0, 2.0),
            DVec3::new(2.0, -3.0, 0.0),
        ];
        assert_eq!(incisal_point(&mesh, None), DVec3::new(1.0, -40.0, 2.0));
        assert_eq!(
            incisal_point(&mesh, Some([0.5, -41.0, 1.0])),
            DVec3::new(0.5, -41.0, 1.0)
        );
        assert_eq!(incisal_point(&[], None), DVec3::ZERO);
    }
}
