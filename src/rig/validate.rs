//! Is a jaw pose anatomically valid? (paper §5: "validate if a given jaw motion is anatomically
//! accurate", for discarding invalid poses while tracking faces.)
//!
//! For each relative pose T (lower-teeth frame to upper-teeth frame):
//!
//! - **in_bounds**: the rig's own parameters of T, d = Φ_extr(log T) (the encoder, as the
//!   `params` table has them for the captured poses), lie within the alpha-shape bounds;
//! - **distance_mm**: the distance from T to the model, the largest distance any mandible
//!   vertex moves between T and its best valid reconstruction T(d*). d* is the best under that
//!   metric of four candidates, each within the bounds, so T(d*) is always a pose the rig
//!   allows: the encoder's d moved onto the bounds, the captured d nearest to the encoder's
//!   (each parameter in units of its captured span), and the least-squares fit of the rig's
//!   mandible to T's over at most [`FIT_VERTICES`] evenly spread vertices from each of those two
//!   (Gauss–Newton with projection onto the bounds, [`crate::ik::fit`]). The second start is
//!   needed at the alpha shape's thin ends: there the projection keeps d1 and can move d2 or d3
//!   far (to another interval of the slice), and a fit from it can stop on the boundary far
//!   from the pose (actor-a's most lateral true pose was 13 mm "from" the rig that way, 0.09 mm
//!   from the second start). Those fits minimise the sum of squares, not the largest distance,
//!   and leave a few far vertices (a condyle, the chin) further than they need be; so the best
//!   of them starts [`MINIMAX_ROUNDS`] of Lawson's iteration towards the least largest distance
//!   over the mandible's [`extreme_points`] (where a rigid difference is largest), each round
//!   one more candidate. Every candidate is an upper bound on the distance to the rig, so more
//!   of them only make it tighter. On actor-a's tracked poses the minimax rounds took the
//!   median distance from 0.271 to 0.234 mm and the largest from 1.80 to 1.27 mm (3.5 ms per
//!   pose, was 0.9); the perturbed poses of the issue stayed above 2 mm
//!   (`examples/rig_bench.rs`);
//! - **valid**: distance_mm ≤ the threshold, [`DEFAULT_THRESHOLD_MM`] unless given. A pose the
//!   rig cannot reach within its bounds is far from every valid reconstruction, so the distance
//!   alone is the verdict; in_bounds says whether the encoder's reading of it was in range.
//!
//! The threshold is a property of the data, not of the code: it must sit above the model's own
//! error on valid poses (on actor-a the refined rig's captured poses are at most about 0.3 mm
//! from it, see the README) and below what anatomy forbids (a condyle pushed 3 mm sideways or
//! 4 mm into the fossa).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use glam::{DQuat, DVec3};
use jawkit_geometry::{Pose, se3};
use jawkit_model::metric::pose_error;
use jawkit_table::{Batch, col_f64, col_i64, col_str};
use jawkit_tables::relative;
use jawkit_tables::tracking::is_fitted_flag;
use serde::Serialize;

use crate::ik::{fit, fit_weighted};
use crate::model::RigModel;
use crate::project::project;

/// The default verdict threshold on distance_mm (mm).
pub const DEFAULT_THRESHOLD_MM: f64 = 1.0;

/// Most vertices used in the least-squares fit (the distance uses all of them).
pub const FIT_VERTICES: usize = 400;

/// One pose's verdict.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Verdict {
    /// Its frame.
    pub frame: i64,
    /// Whether the encoder's d lies within the bounds.
    pub in_bounds: bool,
    /// Largest mandible-vertex distance to the best valid reconstruction (mm).
    pub distance_mm: f64,
    /// distance_mm ≤ the threshold.
    pub valid: bool,
    /// The best valid reconstruction's parameters.
    pub d: [f64; 3],
}

const POSE_COLUMNS: [&str; 7] = ["qw", "qx", "qy", "qz", "tx", "ty", "tz"];

/// Fails naming the row (from 1), its frame and the column of the first value that is not a
/// finite number.
fn check_finite(t: &Batch, what: &str) -> Result<()> {
    let frames = jawkit_table::col_i64(t, "frame").with_context(|| what.to_string())?;
    for name in POSE_COLUMNS {
        let c = col_f64(t, name).with_context(|| {
            format!("{what}: a pose table needs the columns frame, qw, qx, qy, qz, tx, ty, tz (Float64; and jaw for upper/lower pairs)")
        })?;
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            bail!(
                "{what}: row {} (frame {}): {name} = {} is not a finite number",
                i + 1,
                frames[i],
                c[i]
            );
        }
    }
    Ok(())
}

/// Reads a pose file: relative poses (frame, qw, qx, qy, qz, tx, ty, tz), or upper and lower
/// world poses as `tracking` writes them (the same with a `jaw` column), paired by frame.
pub fn read_poses(path: &Path) -> Result<Vec<(i64, Pose)>> {
    Ok(read_file(path)?.poses)
}

/// A poses file as [`read_poses`] reads it, with the tracker's flags where it has them.
pub struct PoseFile {
    /// Frame and relative pose, in the file's order.
    pub poses: Vec<(i64, Pose)>,
    /// Per frame, whether the tracker fitted both jaws to the masks
    /// ([`jawkit_tables::tracking::is_fitted_flag`]), where the file is a world-pose table with
    /// a `flag` column (the tracking stage's, `reports/<actor>/poses.parquet`); `None` for
    /// relative poses or a table without flags (the simulator's truth).
    pub fitted: Option<BTreeMap<i64, bool>>,
}

/// Reads a poses file ([`read_poses`]) and its flags.
pub fn read_file(path: &Path) -> Result<PoseFile> {
    let what = path.display().to_string();
    let t = jawkit_table::read_parquet(path)?;
    check_finite(&t, &what)?;
    let world = t.column_by_name("jaw").is_some();
    let rows = if world {
        relative::read_world(&t)
    } else {
        relative::read(&t)
    };
    let fitted = match world && t.column_by_name("flag").is_some() {
        true => Some(fitted_frames(&t).with_context(|| what.clone())?),
        false => None,
    };
    Ok(PoseFile {
        poses: rows.with_context(|| what.clone())?,
        fitted,
    })
}

/// Per frame, whether every row of it has a fitted flag.
fn fitted_frames(t: &Batch) -> Result<BTreeMap<i64, bool>> {
    let (frame, flag) = (col_i64(t, "frame")?, col_str(t, "flag")?);
    let mut out = BTreeMap::new();
    for (f, g) in frame.iter().zip(&flag) {
        let fitted = out.entry(*f).or_insert(true);
        *fitted &= is_fitted_flag(g);
    }
    Ok(out)
}

/// What the verdicts share: the fit's vertices and the captured d within the bounds.
pub struct Search {
    /// Every `stride`-th mandible vertex, at most [`FIT_VERTICES`].
    pub points: Vec<DVec3>,
    /// The captured d that the bounds hold (the second start, module docs).
    pub starts: Vec<[f64; 3]>,
    /// The mandible's [`extreme_points`], which the minimax fits use.
    pub hull: Vec<DVec3>,
}

impl Search {
    /// The search of `m`.
    pub fn new(m: &RigModel) -> Search {
        let pts = &m.mandible.positions;
        let stride = pts.len().div_ceil(FIT_VERTICES).max(1);
        Search {
            points: pts.iter().step_by(stride).copied().collect(),
            starts: m
                .captured
                .iter()
                .copied()
                .filter(|d| m.bounds.contains(*d))
                .collect(),
            hull: extreme_points(pts),
        }
    }

    /// The start nearest to `d`, each parameter in units of its captured span.
    fn nearest(&self, m: &RigModel, d: [f64; 3]) -> Option<[f64; 3]> {
        let far = |c: &[f64; 3]| {
            (0..3)
                .map(|j| ((c[j] - d[j]) / m.span[j]).powi(2))
                .sum::<f64>()
        };
        self.starts
            .iter()
            .copied()
            .min_by(|a, b| far(a).total_cmp(&far(b)))
    }
}

/// The verdict on one pose (module docs).
pub fn verdict(m: &RigModel, s: &Search, frame: i64, t: &Pose, threshold_mm: f64) -> Verdict {
    let x = se3::log(t);
    let enc = m.encode(t);
    let targets: Vec<DVec3> = s.points.iter().map(|p| t.transform_point(*p)).collect();
    let mut candidates = vec![project(&m.region, enc).unwrap_or(enc)];
    candidates.extend(s.nearest(m, enc));
    let fits: Vec<[f64; 3]> = candidates
        .iter()
        .map(|start| fit(m, &s.points, &targets, *start, 30).d)
        .collect();
    candidates.extend(fits);
    let all = &m.mandible.positions;
    let scored = |d: [f64; 3]| (d, pose_error(all, &x, &m.xi(d)));
    let closer = |a: &([f64; 3], f64), b: &([f64; 3], f64)| a.1.total_cmp(&b.1);
    let least_squares = candidates
        .into_iter()
        .map(scored)
        .min_by(closer)
        .expect("at least two candidates");
    let hull_targets: Vec<DVec3> = s.hull.iter().map(|p| t.transform_point(*p)).collect();
    let minimax = minimax_fits(m, &s.hull, &hull_targets, least_squares.0);
    let (d, distance_mm) = std::iter::once(least_squares)
        .chain(minimax.into_iter().map(scored))
        .min_by(closer)
        .expect("at least one candidate");
    Verdict {
        frame,
        in_bounds: m.bounds.contains(enc),
        distance_mm,
        valid: distance_mm <= threshold_mm,
        d,
    }
}

/// Rounds of the minimax fits (`minimax_fits`).
pub const MINIMAX_ROUNDS: usize = 20;

/// Gauss–Newton iterations of each [`minimax_fits`] round.
const MINIMAX_ITERATIONS: usize = 3;

/// Fits towards the least largest distance of `points` (moved by the rig) to `targets`, the
/// metric of distance_mm, from the least-squares fit `start`: Lawson's iteration, each round a
/// weighted least-squares fit (Gauss–Newton from the round before) whose weights are the last
/// ones times each point's distance, so that the far points gain until they balance. One
/// candidate per round. A least-squares fit lets a few far points (a condyle, the chin) stay
/// further from the pose than the rig could bring them.
fn minimax_fits(
    m: &RigModel,
    points: &[DVec3],
    targets: &[DVec3],
    start: [f64; 3],
) -> Vec<[f64; 3]> {
    let mut w = vec![1.0; points.len()];
    let mut d = start;
    (0..MINIMAX_ROUNDS)
        .map(|_| {
            lawson_weights(&mut w, &distances(m, d, points, targets));
            d = fit_weighted(m, points, targets, Some(&w), d, MINIMAX_ITERATIONS).d;
            d
        })
        .collect()
}

/// Lawson's update: `w_i ← w_i r_i`, scaled to sum to the number of points (left as they are
/// when every `r_i` is 0).
fn lawson_weights(w: &mut [f64], r: &[f64]) {
    let total: f64 = w.iter().zip(r).map(|(w, r)| w * r).sum();
    if total > 0.0 && total.is_finite() {
        let scale = w.len() as f64 / total;
        for (w, r) in w.iter_mut().zip(r) {
            *w *= r * scale;
        }
    }
}

/// Each point's distance to its target at rig parameters `d`.
fn distances(m: &RigModel, d: [f64; 3], points: &[DVec3], targets: &[DVec3]) -> Vec<f64> {
    let t = m.pose(d);
    points
        .iter()
        .zip(targets)
        .map(|(p, q)| (t.transform_point(*p) - *q).length())
        .collect()
}

/// Directions spread evenly over the sphere ([`extreme_points`]).
pub const EXTREME_DIRECTIONS: usize = 512;

/// The points furthest along [`EXTREME_DIRECTIONS`] directions spread over the sphere (a
/// Fibonacci lattice), each once: vertices of the points' convex hull. Where two poses differ,
/// a point's distance between them, |(R₁ − R₂) p + t₁ − t₂|, is convex in p, so its largest
/// value over a mesh lies at a vertex of the hull; these stand for the mesh in
/// the minimax fits.
pub fn extreme_points(points: &[DVec3]) -> Vec<DVec3> {
    let mut picked: Vec<usize> = (0..EXTREME_DIRECTIONS)
        .filter_map(|k| {
            let dir = fibonacci_direction(k, EXTREME_DIRECTIONS);
            (0..points.len()).max_by(|&i, &j| points[i].dot(dir).total_cmp(&points[j].dot(dir)))
        })
        .collect();
    picked.sort_unstable();
    picked.dedup();
    picked.into_iter().map(|i| points[i]).collect()
}

/// Direction `k` of `n` on a Fibonacci lattice of the unit sphere (evenly spread: equal
/// steps in z, the golden angle apart around it).
fn fibonacci_direction(k: usize, n: usize) -> DVec3 {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let z = 1.0 - (2.0 * k as f64 + 1.0) / n as f64;
    let r = (1.0 - z * z).sqrt();
    let a = golden * k as f64;
    DVec3::new(r * a.cos(), r * a.sin(), z)
}

/// The verdicts on many poses, in their order.
pub fn validate(m: &RigModel, poses: &[(i64, Pose)], threshold_mm: f64) -> Vec<Verdict> {
    let s = Search::new(m);
    poses
        .iter()
        .map(|(f, t)| verdict(m, &s, *f, t, threshold_mm))
        .collect()
}

/// `pose` with `shift_mm` of extra translation along the upper-teeth frame's x axis (the
/// actor's left): a lateral shift of the whole mandible, condyles included.
pub fn shifted(pose: &Pose, shift_mm: f64) -> Pose {
    Pose::new(pose.rotation, pose.translation + DVec3::X * shift_mm)
}

/// `pose` rolled by `angle` (rad) about the front-to-back axis (the upper-teeth frame's y)
/// through the midpoint of the condyles `c` (lower-teeth frame) at that pose: one condyle goes
/// up into the fossa, the other down.
pub fn rolled(pose: &Pose, condyles: [DVec3; 2], angle: f64) -> Pose {
    let mid = pose.transform_point(0.5 * (condyles[0] + condyles[1]));
    let r = DQuat::from_rotation_y(angle);
    Pose::new(
        (r * pose.rotation).normalize(),
        mid + r * (pose.translation - mid),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_roll_keeps_the_condyle_midpoint_and_turns_about_y() {
        let p = Pose::new(DQuat::from_rotation_x(0.3), DVec3::new(1.0, -2.0, 3.0));
        let c = [DVec3::new(50.0, 80.0, 20.0), DVec3::new(-50.0, 80.0, 20.0)];
        let q = rolled(&p, c, 5f64.to_radians());
        let mid = DVec3::new(0.0, 80.0, 20.0);
        assert!((q.transform_point(mid) - p.transform_point(mid)).length() < 1e-12);
        // The left condyle moves by 50 mm · 2 sin(2.5°) (it lies 50 mm off the axis).
        let moved = (q.transform_point(c[0]) - p.transform_point(c[0])).length();
        assert!(
            (moved - 100.0 * 2.5f64.to_radians().sin()).abs() < 1e-9,
            "{moved}"
        );
        let rel = q.rotation * p.rotation.conjugate();
        let (axis, angle) = rel.to_axis_angle();
        assert!((angle - 5f64.to_radians()).abs() < 1e-12 && (axis - DVec3::Y).length() < 1e-9);
        let s = shifted(&p, 3.0);
        assert!(
            (s.transform_point(mid) - p.transform_point(mid) - DVec3::new(3.0, 0.0, 0.0)).length()
                < 1e-12
        );
    }
}

#[cfg(test)]
mod minimax {
    use super::*;

    #[test]
    fn the_extreme_points_of_a_cube_with_inner_points_are_its_corners() {
        let order = |v: &mut Vec<DVec3>| {
            v.sort_by(|a, b| a.to_array().partial_cmp(&b.to_array()).unwrap());
        };
        let mut pts: Vec<DVec3> = (0..8)
            .map(|k| DVec3::new((k & 1) as f64, ((k >> 1) & 1) as f64, (k >> 2) as f64))
            .collect();
        let mut corners = pts.clone();
        order(&mut corners);
        pts.extend((1..30).map(|k| DVec3::splat(0.5) + 0.3 * DVec3::new(k as f64, 0.0, 0.0).sin()));
        let mut got = extreme_points(&pts);
        order(&mut got);
        assert_eq!(got, corners);
    }

    #[test]
    fn the_fibonacci_directions_are_unit_and_balanced() {
        let n = 64;
        let dirs: Vec<DVec3> = (0..n).map(|k| fibonacci_direction(k, n)).collect();
        assert!(dirs.iter().all(|d| (d.length() - 1.0).abs() < 1e-12));
        // evenly spread: their mean is near the centre, each hemisphere holds half
        let mean = dirs.iter().sum::<DVec3>() / n as f64;
        assert!(mean.length() < 0.05, "{mean}");
        assert_eq!(dirs.iter().filter(|d| d.z > 0.0).count(), n / 2);
    }

    #[test]
    fn lawson_weights_grow_with_the_distance_and_keep_their_sum() {
        let mut w = vec![1.0, 1.0, 2.0];
        lawson_weights(&mut w, &[1.0, 3.0, 0.5]);
        // w·r = (1, 3, 1), scaled to sum to 3
        let want = [0.6, 1.8, 0.6];
        assert!(
            w.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
            "{w:?}"
        );
        let mut z = vec![1.0, 2.0];
        lawson_weights(&mut z, &[0.0, 0.0]);
        assert_eq!(z, [1.0, 2.0], "all distances 0: the weights stay");
    }
}

#[cfg(test)]
mod verdicts {
    use super::*;
    use crate::testutil;

    /// The verdict's distance is the best of its candidates, so the minimax fits only lower
    /// it: never above the least-squares fit's, and below it where a few far vertices set
    /// the distance (a rolled pose: the condyles).
    #[test]
    fn the_minimax_fits_bring_the_farthest_vertex_closer_than_least_squares() {
        let m = testutil::model();
        let s = Search::new(&m);
        let c = [DVec3::new(50.0, 10.0, 20.0), DVec3::new(-50.0, 10.0, 20.0)];
        let mut lower = 0;
        for k in [10, 77, 150] {
            let base = m.pose(project(&m.region, m.captured[k]).unwrap());
            let t = rolled(&base, c, 2f64.to_radians());
            let targets: Vec<DVec3> = s.points.iter().map(|p| t.transform_point(*p)).collect();
            let ls = fit(&m, &s.points, &targets, m.captured[k], 30).d;
            let ls_mm = pose_error(&m.mandible.positions, &se3::log(&t), &m.xi(ls));
            let v = verdict(&m, &s, k as i64, &t, DEFAULT_THRESHOLD_MM);
            assert!(v.distance_mm <= ls_mm + 1e-12, "{k}: {v:?} vs {ls_mm}");
            assert!(m.bounds.contains(v.d), "{v:?}");
            lower += usize::from(v.distance_mm < 0.98 * ls_mm);
        }
        assert!(
            lower >= 2,
            "the minimax fit helped {lower} of 3 rolled poses"
        );
    }

    /// A pose the rig itself makes at a d within the bounds is on the rig: 0 mm from it. The
    /// captured d include the alpha shape's vertices, where the region's projection and the
    /// bounds' test can disagree by rounding (actor-a's most lateral true pose was 13 mm "from"
    /// the rig that way).
    #[test]
    fn the_rigs_own_poses_within_the_bounds_are_on_it() {
        let m = testutil::model();
        let s = Search::new(&m);
        let mut n = 0;
        for (i, d) in m.captured.iter().enumerate() {
            if !m.bounds.contains(*d) {
                continue;
            }
            n += 1;
            let v = verdict(&m, &s, i as i64, &m.pose(*d), DEFAULT_THRESHOLD_MM);
            assert!(
                v.valid && v.distance_mm < 1e-6,
                "captured d {i} {d:?}: {v:?}"
            );
            assert!(m.bounds.contains(v.d), "{v:?}");
        }
        assert!(n > m.captured.len() / 2, "{n} of {}", m.captured.len());
    }

    #[test]
    fn captured_poses_are_close_and_perturbed_ones_far() {
        let m = testutil::model();
        let s = Search::new(&m);
        let near = m.pose(project(&m.region, m.captured[77]).unwrap());
        let v = verdict(&m, &s, 77, &near, DEFAULT_THRESHOLD_MM);
        assert!(v.valid && v.distance_mm < 1e-4, "{v:?}");
        let c = [DVec3::new(50.0, 10.0, 20.0), DVec3::new(-50.0, 10.0, 20.0)];
        let w = verdict(
            &m,
            &s,
            77,
            &rolled(&near, c, 5f64.to_radians()),
            DEFAULT_THRESHOLD_MM,
        );
        assert!(!w.valid && w.distance_mm > 2.0, "{w:?}");
        assert!(m.bounds.contains(w.d));
    }
}
