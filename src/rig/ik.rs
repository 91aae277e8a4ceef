//! Inverse kinematics (paper Eq. 10): the valid d that brings mandible points to targets.
//!
//! Minimises E(d) = Σ_i ‖T(d) p_i − q_i‖² over valid d, with T(d) = exp(Φ(d)) the rig's
//! relative pose; one point gives Eq. 10, several give the best reconstruction of a pose that
//! `rig validate` measures. Two solvers:
//!
//! - [`fit`]: Gauss–Newton with Levenberg damping through the decoder, each step projected
//!   onto the bounds ([`crate::project`]). The 3-column Jacobian is taken by central
//!   differences of the decoder (step 1e-6 of each parameter's captured span): Φ is a small
//!   tanh network and exp is smooth, so this costs six decodes per iteration and is accurate to
//!   about 1e-10 of the span. A step is kept only when E decreases, so E never grows.
//! - [`sample`]: the paper's dense sampling around the current pose: a 9 × 9 × 9 grid over
//!   ±10 % of each parameter's span, keeping the valid samples, then twice more around the best
//!   one at a quarter of the radius (coarse to fine, 2187 decodes at most).

use std::time::Instant;

use glam::{DMat3, DVec3};

use crate::model::RigModel;
use crate::project::project;

/// What a solver found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solution {
    /// The rig parameters (valid).
    pub d: [f64; 3],
    /// RMS distance of the points to their targets at `d` (mm); for one point, its distance.
    pub residual_mm: f64,
    /// Iterations (Gauss–Newton) or rounds (sampling).
    pub iterations: usize,
    /// Rig poses decoded.
    pub evaluations: usize,
    /// Wall time (s).
    pub seconds: f64,
}

/// Σ ‖T(d) p_i − q_i‖².
fn cost(m: &RigModel, d: [f64; 3], points: &[DVec3], targets: &[DVec3]) -> f64 {
    weighted_cost(m, d, points, targets, None)
}

/// Σ w_i ‖T(d) p_i − q_i‖² (w_i = 1 without weights).
fn weighted_cost(
    m: &RigModel,
    d: [f64; 3],
    points: &[DVec3],
    targets: &[DVec3],
    weights: Option<&[f64]>,
) -> f64 {
    let t = m.pose(d);
    points
        .iter()
        .zip(targets)
        .enumerate()
        .map(|(i, (p, q))| weight(weights, i) * (t.transform_point(*p) - *q).length_squared())
        .sum()
}

/// The `i`th weight, 1 without weights.
fn weight(weights: Option<&[f64]>, i: usize) -> f64 {
    weights.map_or(1.0, |w| w[i])
}

fn rms(e: f64, n: usize) -> f64 {
    (e / n.max(1) as f64).sqrt()
}

/// JᵀWJ and JᵀWr of the stacked residuals T(d) p_i − q_i (W = I without weights), by
/// central differences of the decoder.
fn normal_equations(
    m: &RigModel,
    d: [f64; 3],
    points: &[DVec3],
    targets: &[DVec3],
    weights: Option<&[f64]>,
) -> (DMat3, DVec3) {
    let t0 = m.pose(d);
    let cols: [(glam::DQuat, DVec3, glam::DQuat, DVec3, f64); 3] = std::array::from_fn(|j| {
        let h = 1e-6 * m.span[j];
        let (mut a, mut b) = (d, d);
        a[j] += h;
        b[j] -= h;
        let (pa, pb) = (m.pose(a), m.pose(b));
        (pa.rotation, pa.translation, pb.rotation, pb.translation, h)
    });
    let mut jtj = DMat3::ZERO;
    let mut jtr = DVec3::ZERO;
    for (i, (p, q)) in points.iter().zip(targets).enumerate() {
        let w = weight(weights, i);
        let r = t0.transform_point(*p) - *q;
        let g: [DVec3; 3] = std::array::from_fn(|j| {
            let (ra, ta, rb, tb, h) = cols[j];
            ((ra * *p + ta) - (rb * *p + tb)) / (2.0 * h)
        });
        let jt = DMat3::from_cols(g[0], g[1], g[2]).transpose();
        jtj += jt * jt.transpose() * w;
        jtr += jt * r * w;
    }
    (jtj, jtr)
}

/// Gauss–Newton with damping and projection onto the bounds (module docs), from `start`.
/// `points` and `targets` pair up; at most `max_iter` iterations.
pub fn fit(
    m: &RigModel,
    points: &[DVec3],
    targets: &[DVec3],
    start: [f64; 3],
    max_iter: usize,
) -> Solution {
    fit_weighted(m, points, targets, None, start, max_iter)
}

/// [`fit`] of Σ w_i ‖T(d) p_i − q_i‖² (`weights` pair up with `points`; none: all 1).
/// `residual_mm` is then the weighted RMS, √(Σ w_i r_i² / n).
pub fn fit_weighted(
    m: &RigModel,
    points: &[DVec3],
    targets: &[DVec3],
    weights: Option<&[f64]>,
    start: [f64; 3],
    max_iter: usize,
) -> Solution {
    let t0 = Instant::now();
    let mut d = project(&m.region, start).unwrap_or(start);
    let cost = |d| weighted_cost(m, d, points, targets, weights);
    let mut e = cost(d);
    let (mut evals, mut lambda, mut it) = (1usize, 1e-4, 0usize);
    let tiny = 1e-9 * points.len() as f64;
    while it < max_iter && e > tiny {
        it += 1;
        let (a, g) = normal_equations(m, d, points, targets, weights);
        evals += 7;
        let mut improved = false;
        for _ in 0..12 {
            let damped =
                a + DMat3::from_diagonal(DVec3::new(a.x_axis.x, a.y_axis.y, a.z_axis.z) * lambda);
            if damped.determinant().abs() < 1e-300 {
                lambda *= 10.0;
                continue;
            }
            let step = damped.inverse() * -g;
            let cand = [d[0] + step.x, d[1] + step.y, d[2] + step.z];
            let cand = project(&m.region, cand).unwrap_or(d);
            let ec = cost(cand);
            evals += 1;
            if ec < e {
                let moved = (0..3)
                    .map(|j| (cand[j] - d[j]).abs() / m.span[j])
                    .fold(0.0, f64::max);
                d = cand;
                e = ec;
                lambda = (lambda * 0.3).max(1e-9);
                improved = moved > 1e-12;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Solution {
        d,
        residual_mm: rms(e, points.len()),
        iterations: it,
        evaluations: evals,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// Grid points per axis of one sampling round.
const GRID: usize = 9;
/// Sampling rounds (each at a quarter of the radius before).
const ROUNDS: usize = 3;

/// The paper's dense sampling around `start` (module docs).
pub fn sample(m: &RigModel, points: &[DVec3], targets: &[DVec3], start: [f64; 3]) -> Solution {
    let t0 = Instant::now();
    let mut best = project(&m.region, start).unwrap_or(start);
    let mut e = cost(m, best, points, targets);
    let mut evals = 1;
    let mut radius: [f64; 3] = std::array::from_fn(|j| 0.1 * m.span[j]);
    for _ in 0..ROUNDS {
        let centre = best;
        for i in 0..GRID * GRID * GRID {
            let idx = [i / (GRID * GRID), (i / GRID) % GRID, i % GRID];
            let d: [f64; 3] = std::array::from_fn(|j| {
                centre[j] + radius[j] * (2.0 * idx[j] as f64 / (GRID - 1) as f64 - 1.0)
            });
            if !m.region.contains(d) {
                continue;
            }
            let ec = cost(m, d, points, targets);
            evals += 1;
            if ec < e {
                e = ec;
                best = d;
            }
        }
        radius = radius.map(|r| r * 0.25);
    }
    Solution {
        d: best,
        residual_mm: rms(e, points.len()),
        iterations: ROUNDS,
        evaluations: evals,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// Where Gauss–Newton ends farther than this from a one-point target (mm), [`solve_point`]
/// tries again from a captured pose.
pub const RESTART_MM: f64 = 0.1;

/// Captured poses scanned for a restart: every `n / RESTART_SCAN`-th, so every one of a
/// capture of up to this many frames (a decode each, about 2 µs). It was 200: on actor-a
/// (833 poses) one target of `rig_bench`'s 590 then ended 0.52 mm off from rest, where the
/// nearest of all captured poses leads to 0.09 mm; scanning all took the worst from rest to
/// 0.42 mm and the slowest solve from 2.0 to 3.5 ms (thread CPU; the target ≤ 5 ms).
pub const RESTART_SCAN: usize = 1000;

/// Eq. 10 for one point: Gauss–Newton from `start`; where that ends more than [`RESTART_MM`]
/// from the target (a local minimum against a concave stretch of the bounds, or a start far
/// across the range), once more from the captured pose whose point is nearest the target
/// (among at most about [`RESTART_SCAN`] spread over the capture), keeping the better of the
/// two.
pub fn solve_point(m: &RigModel, point: DVec3, target: DVec3, start: [f64; 3]) -> Solution {
    let t0 = Instant::now();
    let (p, q) = ([point], [target]);
    let mut s = fit(m, &p, &q, start, 50);
    if s.residual_mm > RESTART_MM {
        let stride = m.captured.len().div_ceil(RESTART_SCAN).max(1);
        let near = m
            .captured
            .iter()
            .step_by(stride)
            .map(|d| (*d, (m.pose(*d).transform_point(point) - target).length()))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((d, _)) = near {
            let again = fit(m, &p, &q, d, 50);
            let evals = s.evaluations + again.evaluations + m.captured.len().div_ceil(stride);
            if again.residual_mm < s.residual_mm {
                s = again;
            }
            s.evaluations = evals;
        }
    }
    s.seconds = t0.elapsed().as_secs_f64();
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil;

    #[test]
    fn both_solvers_reach_a_reachable_target_and_stay_valid() {
        let m = testutil::model();
        let p = m.mandible.positions[0];
        for d in [m.captured[40], m.captured[100], m.captured[170]] {
            let goal = project(&m.region, d).unwrap();
            let target = m.pose(goal).transform_point(p);
            let start = [0.5 * goal[0], 0.0, 0.0];
            let gn = solve_point(&m, p, target, start);
            assert!(m.bounds.contains(gn.d), "{:?}", gn.d);
            assert!(gn.residual_mm < 1e-4, "Gauss–Newton {gn:?}");
            let sa = sample(&m, &[p], &[target], goal.map(|v| v * 0.98));
            assert!(m.bounds.contains(sa.d));
            assert!(sa.residual_mm < 0.5, "sampling {sa:?}");
            // The residual is the distance at the answer.
            let r = (m.pose(gn.d).transform_point(p) - target).length();
            assert!((r - gn.residual_mm).abs() < 1e-12);
        }
    }

    /// A captured pose in the bounds is the restart's start for its own points (the nearest
    /// captured point is the target itself), so its points are reached from anywhere.
    #[test]
    fn every_captured_pose_in_the_bounds_is_reached_from_rest() {
        let m = testutil::model();
        assert!(
            m.captured.len() <= RESTART_SCAN,
            "the test needs a full scan"
        );
        let p = m.mandible.positions[m.mandible.positions.len() / 3];
        let mut n = 0;
        for d in m
            .captured
            .iter()
            .step_by(5)
            .filter(|d| m.bounds.contains(**d))
        {
            let target = m.pose(*d).transform_point(p);
            let s = solve_point(&m, p, target, [0.0; 3]);
            assert!(s.residual_mm < 1e-4, "captured {d:?}: {s:?}");
            n += 1;
        }
        assert!(n > 10, "{n}");
    }

    #[test]
    fn an_unreachable_target_ends_on_the_bounds_closer_than_it_started() {
        let m = testutil::model();
        let p = m.mandible.positions[0];
        let start = project(&m.region, [0.5, 0.0, 0.0]).unwrap();
        let far = m.pose(start).transform_point(p) + DVec3::new(60.0, 0.0, 0.0);
        let s = fit(&m, &[p], &[far], start, 50);
        assert!(m.bounds.contains(s.d));
        assert!(s.residual_mm < 60.0 - 1.0, "{s:?}");
    }

    #[test]
    fn the_normal_equations_match_a_direct_difference() {
        let m = testutil::model();
        let d = project(&m.region, m.captured[60]).unwrap();
        let p = m.mandible.positions[5];
        let q = DVec3::new(1.0, 2.0, 3.0);
        let (a, g) = normal_equations(&m, d, &[p], &[q], None);
        // Jᵀr = ½ ∇E: compare with a central difference of E itself.
        for j in 0..3 {
            let h = 1e-5 * m.span[j];
            let (mut u, mut v) = (d, d);
            u[j] += h;
            v[j] -= h;
            let de = (cost(&m, u, &[p], &[q]) - cost(&m, v, &[p], &[q])) / (2.0 * h);
            assert!(
                (0.5 * de - g[j]).abs() < 1e-5 * (1.0 + de.abs()),
                "{j}: {de} {}",
                g[j]
            );
        }
        assert!(a.determinant() >= 0.0);
    }
}
