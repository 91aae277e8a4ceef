//! The paper's error metric and its statistics.
//!
//! Two jaw poses are compared by placing the mandible mesh with each and taking the largest
//! distance any vertex moves (mm); this weighs rotation by the lever arm of the real anatomy,
//! which a distance in se(3) cannot do. Errors are summarised as `{mean, max}` in mm.
//!
//! The nearest captured pose of a synthesised pose (Fig. 13) needs this metric against every
//! captured pose; [`Nearest`] finds it exactly but quickly: since the metric is a maximum over
//! vertices, the maximum over a few extreme vertices is a lower bound, so captured poses are
//! visited in order of that bound and the search stops when the bound exceeds the best exact
//! distance found.

use glam::DVec3;
use jawkit_geometry::{Pose, max_point_distance, se3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::Xi;

/// Mean and maximum of a set of errors (mm).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Mean (mm).
    pub mean: f64,
    /// Maximum (mm).
    pub max: f64,
}

impl Stats {
    /// The statistics of `values` (summed in order, so deterministic). NaN for an empty set.
    pub fn of(values: &[f64]) -> Stats {
        if values.is_empty() {
            return Stats {
                mean: f64::NAN,
                max: f64::NAN,
            };
        }
        let sum: f64 = values.iter().sum();
        Stats {
            mean: sum / values.len() as f64,
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// The error (mm) between two se(3) poses on `points` (the mandible's vertices).
pub fn pose_error(points: &[DVec3], a: &Xi, b: &Xi) -> f64 {
    max_point_distance(points, &se3::exp(*a), &se3::exp(*b))
}

/// The lever arm (mm per radian) that makes a distance in se(3) a displacement of `points`: the
/// root-mean-square distance of the points from the origin of their frame. A small change
/// (δω, δv) of a pose moves a point p by δω × p + δv, so weighing the rotation part of an se(3)
/// vector by this length puts rotations and translations in the same unit (mm) and on the scale
/// of the mandible metric. Returns 1 for an empty or degenerate point set.
pub fn lever_arm(points: &[DVec3]) -> f64 {
    if points.is_empty() {
        return 1.0;
    }
    let ms = points.iter().map(|p| p.length_squared()).sum::<f64>() / points.len() as f64;
    if ms > 0.0 && ms.is_finite() {
        ms.sqrt()
    } else {
        1.0
    }
}

/// The column weights of an se(3) vector (ω, v) for a lever arm in mm per radian:
/// `[l, l, l, 1, 1, 1]`.
pub fn se3_weights(lever_mm: f64) -> Vec<f64> {
    vec![lever_mm, lever_mm, lever_mm, 1.0, 1.0, 1.0]
}

/// The input map (6 × 6, row-major, upper triangular) under which the squared length of an
/// se(3) difference δ = (δω, δv) is the mean squared displacement of `points`:
/// ‖R δ‖² = (1/N) Σ_p ‖δω × p + δv‖² to first order. With A_p = [−[p]×, I] (the displacement
/// of p as a linear map of δ), M = (1/N) Σ_p A_pᵀ A_p = [[⟨‖p‖²⟩ I − ⟨p pᵀ⟩, [p̄]×], [−[p̄]×, I]]
/// and R is its Cholesky factor (M = Rᵀ R). Unlike one lever arm per column
/// ([`se3_weights`]) it keeps the cross terms: a rotation about an axis far from the points
/// moves them almost like a translation, and the two can cancel. None for fewer than three
/// points not on one line (M is then singular).
pub fn displacement_map(points: &[DVec3]) -> Option<Vec<f64>> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let mut m = [[0.0; 6]; 6];
    for p in points {
        let a = displacement_jacobian(*p);
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v += (0..3).map(|r| a[r][i] * a[r][j]).sum::<f64>() / n;
            }
        }
    }
    jawkit_learn::nlpca::map_of_form(6, &m.concat())
}

/// A_p = [−[p]×, I]: the displacement δω × p + δv of the point p as a 3 × 6 matrix of (δω, δv).
fn displacement_jacobian(p: DVec3) -> [[f64; 6]; 3] {
    [
        [0.0, p.z, -p.y, 1.0, 0.0, 0.0],
        [-p.z, 0.0, p.x, 0.0, 1.0, 0.0],
        [p.y, -p.x, 0.0, 0.0, 0.0, 1.0],
    ]
}

/// [`pose_error`] of each pair `(a[i], b[i])`, computed in parallel (each value on its own, so
/// the result does not depend on scheduling).
pub fn pose_errors(points: &[DVec3], a: &[Xi], b: &[Xi]) -> Vec<f64> {
    assert_eq!(
        a.len(),
        b.len(),
        "pose_errors: {} poses against {}",
        a.len(),
        b.len()
    );
    a.par_iter()
        .zip(b.par_iter())
        .map(|(a, b)| pose_error(points, a, b))
        .collect()
}

/// Exact nearest-pose search under the error metric, pruned by a lower bound.
pub struct Nearest<'a> {
    points: &'a [DVec3],
    probe: Vec<DVec3>,
    poses: Vec<Pose>,
}

impl<'a> Nearest<'a> {
    /// Prepares the search over `captured` poses on the mesh `points`.
    pub fn new(points: &'a [DVec3], captured: &[Xi]) -> Nearest<'a> {
        // Probe vertices: the extremes along the axes and the diagonals; they carry most of the
        // lever arm, so their bound is close to the exact metric.
        let mut probe: Vec<DVec3> = Vec::new();
        let dirs = [
            DVec3::X,
            DVec3::Y,
            DVec3::Z,
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(1.0, -1.0, 0.0),
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(0.0, 1.0, 1.0),
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(-1.0, 1.0, 1.0),
        ];
        for d in dirs {
            for s in [1.0, -1.0] {
                if let Some(p) = points
                    .iter()
                    .copied()
                    .max_by(|a, b| (a.dot(d) * s).total_cmp(&(b.dot(d) * s)))
                {
                    probe.push(p);
                }
            }
        }
        Nearest {
            points,
            probe,
            poses: captured.iter().map(|x| se3::exp(*x)).collect(),
        }
    }

    /// The index and distance (mm) of the captured pose nearest to `x`.
    pub fn nearest(&self, x: &Xi) -> (usize, f64) {
        let p = se3::exp(*x);
        let mut bounds: Vec<(f64, usize)> = self
            .poses
            .iter()
            .enumerate()
            .map(|(i, c)| (max_point_distance(&self.probe, &p, c), i))
            .collect();
        bounds.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut best = (usize::MAX, f64::INFINITY);
        for (lb, i) in bounds {
            if lb >= best.1 {
                break;
            }
            let d = max_point_distance(self.points, &p, &self.poses[i]);
            if d < best.1 || (d == best.1 && i < best.0) {
                best = (i, d);
            }
        }
        best
    }

    /// [`Nearest::nearest`] of every pose, in parallel.
    pub fn nearest_many(&self, xs: &[Xi]) -> Vec<(usize, f64)> {
        xs.par_iter().map(|x| self.nearest(x)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> Vec<DVec3> {
        (0..300)
            .map(|i| {
                let a = i as f64 * 0.37;
                DVec3::new(
                    40.0 * a.sin(),
                    -45.0 + 30.0 * (a * 1.3).cos(),
                    10.0 * (a * 0.7).sin(),
                )
            })
            .collect()
    }

    /// ‖R δ‖² against the mean squared displacement of the points, summed vertex by vertex,
    /// for seeded random δ (a property test), and R upper triangular.
    #[test]
    fn displacement_map_gives_the_mean_squared_displacement() {
        use rand::{RngExt, SeedableRng};
        let pts = cloud();
        let r = displacement_map(&pts).expect("a 3-D cloud");
        for i in 0..6 {
            for j in 0..i {
                assert_eq!(r[i * 6 + j], 0.0, "R is upper triangular");
            }
            assert!(r[i * 6 + i] > 0.0);
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..50 {
            let d: [f64; 6] = std::array::from_fn(|_| rng.random::<f64>() * 2.0 - 1.0);
            let (w, v) = (DVec3::new(d[0], d[1], d[2]), DVec3::new(d[3], d[4], d[5]));
            let brute = pts
                .iter()
                .map(|p| (w.cross(*p) + v).length_squared())
                .sum::<f64>()
                / pts.len() as f64;
            let rd: f64 = (0..6)
                .map(|i| (0..6).map(|j| r[i * 6 + j] * d[j]).sum::<f64>().powi(2))
                .sum();
            assert!((rd - brute).abs() < 1e-9 * brute, "{rd} against {brute}");
        }
    }

    /// For small δ the map's length is close to the exact RMS displacement between the poses
    /// exp(0) and exp(δ), and a rotation about the points' centroid moves them far less than
    /// the same rotation about the origin (the cross terms a lever arm per column misses).
    #[test]
    fn displacement_map_matches_small_motions_and_keeps_the_cross_terms() {
        let pts = cloud();
        let r = displacement_map(&pts).unwrap();
        let len = |d: &Xi| {
            (0..6)
                .map(|i| (0..6).map(|j| r[i * 6 + j] * d[j]).sum::<f64>().powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let d: Xi = [1e-4, -2e-4, 3e-4, 0.01, -0.02, 0.005];
        let t = se3::exp(d);
        let exact = (pts
            .iter()
            .map(|p| (t.transform_point(*p) - *p).length_squared())
            .sum::<f64>()
            / pts.len() as f64)
            .sqrt();
        assert!(
            (len(&d) - exact).abs() < 1e-3 * exact,
            "{} against {exact}",
            len(&d)
        );
        let c = pts.iter().copied().sum::<DVec3>() / pts.len() as f64;
        let w = DVec3::new(0.0, 0.0, 1e-3);
        let about_centroid: Xi = {
            let v = -w.cross(c);
            [w.x, w.y, w.z, v.x, v.y, v.z]
        };
        let about_origin: Xi = [w.x, w.y, w.z, 0.0, 0.0, 0.0];
        assert!(len(&about_centroid) < 0.9 * len(&about_origin));
        assert!(displacement_map(&[]).is_none());
        assert!(displacement_map(&[DVec3::X, 2.0 * DVec3::X]).is_none());
    }

    #[test]
    fn stats_known_values() {
        let s = Stats::of(&[1.0, 2.0, 6.0]);
        assert_eq!(
            s,
            Stats {
                mean: 3.0,
                max: 6.0
            }
        );
        assert!(Stats::of(&[]).mean.is_nan());
    }

    #[test]
    fn pure_translation_error_is_its_length() {
        let pts = cloud();
        let a = [0.0; 6];
        let b = [0.0, 0.0, 0.0, 3.0, 4.0, 0.0];
        assert!((pose_error(&pts, &a, &b) - 5.0).abs() < 1e-12);
        assert_eq!(pose_error(&pts, &a, &a), 0.0);
    }

    #[test]
    fn lever_arm_of_a_ring_is_its_radius_and_scales_rotations_to_mm() {
        let ring: Vec<DVec3> = (0..36)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 36.0;
                DVec3::new(30.0 * a.cos(), 30.0 * a.sin(), 0.0)
            })
            .collect();
        let l = lever_arm(&ring);
        assert!((l - 30.0).abs() < 1e-12);
        // A small turn about z moves every ring point by l · θ: the weighted rotation is the
        // displacement in mm.
        let theta = 1e-4;
        let e = pose_error(&ring, &[0.0; 6], &[0.0, 0.0, theta, 0.0, 0.0, 0.0]);
        assert!((e - l * theta).abs() < 1e-9, "{e}");
        assert_eq!(se3_weights(l), vec![l, l, l, 1.0, 1.0, 1.0]);
        assert_eq!(lever_arm(&[]), 1.0);
    }

    #[test]
    fn rotation_error_is_lever_arm() {
        // A rotation by θ about z moves a point at radius r by 2 r sin(θ/2).
        let pts = vec![DVec3::new(10.0, 0.0, 0.0), DVec3::new(0.0, 50.0, 0.0)];
        let th: f64 = 0.1;
        let e = pose_error(&pts, &[0.0; 6], &[0.0, 0.0, th, 0.0, 0.0, 0.0]);
        assert!((e - 2.0 * 50.0 * (th / 2.0).sin()).abs() < 1e-12);
    }

    #[test]
    fn pruned_nearest_equals_brute_force() {
        let pts = cloud();
        let captured: Vec<Xi> = (0..60)
            .map(|i| {
                let s = i as f64 * 0.1;
                [
                    0.3 * s.sin(),
                    0.05 * s.cos(),
                    0.02 * s,
                    s,
                    -s * 0.5,
                    2.0 * s.sin(),
                ]
            })
            .collect();
        let nn = Nearest::new(&pts, &captured);
        for j in 0..15 {
            let s = j as f64 * 0.41 + 0.05;
            let x = [
                0.3 * s.sin() + 0.01,
                0.04 * s.cos(),
                0.02 * s,
                s * 0.9,
                -s * 0.5,
                2.0 * s.cos(),
            ];
            let brute = captured
                .iter()
                .enumerate()
                .map(|(i, c)| (i, pose_error(&pts, &x, c)))
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                .unwrap();
            let got = nn.nearest(&x);
            assert_eq!(got.0, brute.0);
            assert!((got.1 - brute.1).abs() < 1e-9);
        }
    }
}
