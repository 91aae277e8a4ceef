//! The paper's pose error metric, prepared once per mesh for many evaluations.
//!
//! Evaluation compares every captured pose with its reconstruction under a dozen models, and
//! the synthesis test compares 1000 synthesised poses with all 833 captured ones: close to a
//! million metric evaluations on a 6,775-vertex mandible. [`crate::max_vertex_distance`] is
//! the plain loop; [`VertexDistance`] gives bit-identical results faster by bounding whole
//! clusters of vertices at once.
//!
//! For the relative motion `D = a⁻¹ b = (R, t)`, the distance of a vertex is
//! `f(p) = |(R − I) p + t|`, and `‖R − I‖ = 2 sin(θ/2)`, so for every `p` within `ρ` of a
//! cluster's representative vertex `c`, `f(p) ≤ f(c) + 2 sin(θ/2) ρ`. Clusters whose bound
//! cannot beat the best distance found so far are skipped; the others are scanned exactly.

use glam::{DMat3, DVec3};

use crate::pose::Pose;

/// Vertices per cluster (a leaf of a median-split k-d tree).
const LEAF_SIZE: usize = 32;

/// Clusters per group: consecutive leaves of the k-d tree, so spatial neighbours. Groups are
/// bounded first, then the clusters of the groups that survive. (Chosen by the `log_map`
/// bench: one level of 16-vertex clusters was slower than the plain loop's 13.5 µs at
/// 8.5 µs, one level of 192 took 2.0 µs, 32 × 8 in two levels 1.8 µs.)
const GROUP_SIZE: usize = 8;

/// A vertex set prepared for fast [`VertexDistance::max_distance`] queries.
#[derive(Clone, Debug)]
pub struct VertexDistance {
    /// The vertices, reordered cluster by cluster.
    points: Vec<DVec3>,
    /// Per cluster: representative vertex, radius around it, and the range in `points`.
    clusters: Vec<Cluster>,
    /// Groups of consecutive clusters; `start..end` index `clusters`.
    groups: Vec<Cluster>,
}

#[derive(Clone, Copy, Debug)]
struct Cluster {
    centre: DVec3,
    radius: f64,
    start: u32,
    end: u32,
}

impl VertexDistance {
    /// Prepares the vertices of a point set (e.g. `&mesh.positions`).
    pub fn new(points: &[DVec3]) -> VertexDistance {
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        let mut leaves = Vec::new();
        split(points, &mut order, 0, &mut leaves);
        let mut reordered = Vec::with_capacity(points.len());
        let mut clusters = Vec::with_capacity(leaves.len());
        for (start, end) in leaves {
            let members = &order[start..end];
            let pts: Vec<DVec3> = members.iter().map(|&i| points[i as usize]).collect();
            let mut c = bounding_cluster(&pts);
            c.start = reordered.len() as u32;
            c.end = (reordered.len() + pts.len()) as u32;
            clusters.push(c);
            reordered.extend(members.iter().map(|&i| points[i as usize]));
        }
        let groups = clusters
            .chunks(GROUP_SIZE)
            .enumerate()
            .map(|(g, chunk)| {
                let first = chunk[0].start as usize;
                let last = chunk[chunk.len() - 1].end as usize;
                let mut c = bounding_cluster(&reordered[first..last]);
                c.start = (g * GROUP_SIZE) as u32;
                c.end = (g * GROUP_SIZE + chunk.len()) as u32;
                c
            })
            .collect();
        VertexDistance {
            points: reordered,
            clusters,
            groups,
        }
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no vertices.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The largest distance any vertex has between its placement by `a` and by `b`; the same
    /// value, to the bit, as [`crate::max_vertex_distance`] on the same vertices.
    pub fn max_distance(&self, a: &Pose, b: &Pose) -> f64 {
        let d = a.inverse().compose(b);
        let m = d.rotation_matrix() - DMat3::IDENTITY;
        let t = d.translation;
        let q = d.rotation;
        // ‖R − I‖ = 2 sin(θ/2) = 2 |q_xyz| / |q|, with a little slack for rounding.
        let norm = 2.0 * DVec3::new(q.x, q.y, q.z).length() / q.length() * (1.0 + 1e-12) + 1e-300;
        let exceeds = |c: &Cluster, best: f64| {
            let bound = (m * c.centre + t).length() + norm * c.radius;
            bound * bound * (1.0 + 1e-12) > best
        };
        // The representatives are real vertices: their distances are valid lower bounds.
        let mut best = 0.0f64;
        for c in &self.groups {
            let e = (m * c.centre + t).length_squared();
            if e > best {
                best = e;
            }
        }
        for g in &self.groups {
            if !exceeds(g, best) {
                continue;
            }
            for c in &self.clusters[g.start as usize..g.end as usize] {
                if !exceeds(c, best) {
                    continue;
                }
                for &p in &self.points[c.start as usize..c.end as usize] {
                    let e = (m * p + t).length_squared();
                    if e > best {
                        best = e;
                    }
                }
            }
        }
        best.sqrt()
    }
}

/// The cluster of a non-empty point list: its representative is the vertex nearest the centre
/// of its bounding box, its radius the largest distance from there (range left empty).
fn bounding_cluster(points: &[DVec3]) -> Cluster {
    let (lo, hi) = points.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let mid = 0.5 * (lo + hi);
    let centre = points
        .iter()
        .copied()
        .min_by(|p, q| p.distance_squared(mid).total_cmp(&q.distance_squared(mid)))
        .unwrap_or(mid);
    let radius = points
        .iter()
        .map(|p| p.distance(centre))
        .fold(0.0, f64::max);
    Cluster {
        centre,
        radius,
        start: 0,
        end: 0,
    }
}

/// Recursively splits `order[..]` at the median of the longest axis until leaves hold at most
/// [`LEAF_SIZE`] vertices; appends the leaves as ranges of `order`, offset by `offset`.
fn split(points: &[DVec3], order: &mut [u32], offset: usize, leaves: &mut Vec<(usize, usize)>) {
    if order.len() <= LEAF_SIZE {
        if !order.is_empty() {
            leaves.push((offset, offset + order.len()));
        }
        return;
    }
    let (lo, hi) = order.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), &i| (lo.min(points[i as usize]), hi.max(points[i as usize])),
    );
    let extent = hi - lo;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let mid = order.len() / 2;
    // Ties broken by vertex id: the split, and so the result layout, is deterministic.
    order.select_nth_unstable_by(mid, |&i, &j| {
        points[i as usize][axis]
            .total_cmp(&points[j as usize][axis])
            .then(i.cmp(&j))
    });
    let (left, right) = order.split_at_mut(mid);
    split(points, left, offset, leaves);
    split(points, right, offset + mid, leaves);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{Mesh, max_point_distance};
    use crate::se3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn equals_the_plain_loop_bit_for_bit() {
        let mesh = Mesh::parse_obj(include_str!("testdata/artisynth-dynjaw/cranium.obj")).unwrap();
        let prepared = VertexDistance::new(&mesh.positions);
        assert_eq!(prepared.len(), mesh.positions.len());
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for k in 0..300 {
            // Angles from tiny to large, translations from 0 to 20 mm.
            let scale = [1e-9, 1e-4, 0.01, 0.1, 1.0, 3.0][k % 6];
            let mut twist = || -> [f64; 6] {
                std::array::from_fn(|i| {
                    let r: f64 = rng.random_range(-1.0..1.0);
                    if i < 3 {
                        r * scale
                    } else {
                        r * 20.0 * scale.min(1.0)
                    }
                })
            };
            let a = se3::exp(twist());
            let b = se3::exp(twist());
            let plain = max_point_distance(&mesh.positions, &a, &b);
            let fast = prepared.max_distance(&a, &b);
            assert_eq!(
                plain.to_bits(),
                fast.to_bits(),
                "case {k}: {plain} vs {fast}"
            );
        }
        assert_eq!(prepared.max_distance(&Pose::IDENTITY, &Pose::IDENTITY), 0.0);
    }

    #[test]
    fn empty_and_tiny_sets() {
        let empty = VertexDistance::new(&[]);
        assert!(empty.is_empty());
        assert_eq!(
            empty.max_distance(&Pose::IDENTITY, &se3::exp([0.1, 0.0, 0.0, 1.0, 0.0, 0.0])),
            0.0
        );
        let one = VertexDistance::new(&[DVec3::new(0.0, 0.0, 10.0)]);
        let b = se3::exp([0.0, 0.0, 0.0, 3.0, 4.0, 0.0]);
        assert!((one.max_distance(&Pose::IDENTITY, &b) - 5.0).abs() < 1e-15);
    }
}
