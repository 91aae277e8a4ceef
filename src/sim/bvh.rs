//! A bounding volume hierarchy over a mesh's triangles for closest-hit ray casting.
//!
//! The simulator renders by casting one or more rays per pixel (issue 3 forbids rasterising
//! with the tracker's code). Each rigid mesh gets one BVH in its own frame, built once; rays
//! are moved into the mesh frame instead of moving the mesh, so nothing is rebuilt per frame.
//! Build: binned surface-area heuristic along the longest axis of the centroid bounds,
//! leaves of ≤ 4 triangles; the result depends only on the input (deterministic).

use glam::DVec3;

/// Axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: DVec3,
    /// Maximum corner.
    pub max: DVec3,
}

impl Aabb {
    /// The empty box (grows from nothing).
    pub const EMPTY: Aabb = Aabb {
        min: DVec3::INFINITY,
        max: DVec3::NEG_INFINITY,
    };

    /// Grows the box to contain `p`.
    pub fn grow(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// The eight corners.
    pub fn corners(&self) -> [DVec3; 8] {
        let (a, b) = (self.min, self.max);
        [
            DVec3::new(a.x, a.y, a.z),
            DVec3::new(b.x, a.y, a.z),
            DVec3::new(a.x, b.y, a.z),
            DVec3::new(b.x, b.y, a.z),
            DVec3::new(a.x, a.y, b.z),
            DVec3::new(b.x, a.y, b.z),
            DVec3::new(a.x, b.y, b.z),
            DVec3::new(b.x, b.y, b.z),
        ]
    }

    /// Slab test: the entry distance of the ray if it meets the box within `(0, t_max)`.
    #[inline]
    fn hit(&self, origin: DVec3, inv_dir: DVec3, t_max: f64) -> Option<f64> {
        let t0 = (self.min - origin) * inv_dir;
        let t1 = (self.max - origin) * inv_dir;
        let tmin = t0.min(t1).max_element().max(0.0);
        let tmax = t0.max(t1).min_element().min(t_max);
        (tmin <= tmax).then_some(tmin)
    }
}

/// Where a ray met a triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    /// Ray parameter (distance when the direction is unit length).
    pub t: f64,
    /// Index of the triangle in the mesh.
    pub triangle: u32,
    /// Barycentric coordinates (u, v) of the hit: p = (1-u-v) a + u b + v c.
    pub u: f64,
    /// See `u`.
    pub v: f64,
}

#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Aabb,
    /// Leaf: first triangle slot; inner: index of the left child (right = left + 1).
    start: u32,
    /// Leaf: number of triangles (> 0); inner: 0.
    count: u32,
    /// Split axis of an inner node.
    axis: u8,
}

/// A BVH over a triangle list.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangle index per slot (leaf ranges refer to slots).
    order: Vec<u32>,
    /// Per slot: a, b - a, c - a.
    tris: Vec<[DVec3; 3]>,
}

const LEAF_SIZE: usize = 4;

impl Bvh {
    /// Builds the hierarchy over `triangles` indexing `positions`.
    pub fn build(positions: &[DVec3], triangles: &[[u32; 3]]) -> Bvh {
        let n = triangles.len();
        let centroids: Vec<DVec3> = triangles
            .iter()
            .map(|t| {
                (positions[t[0] as usize] + positions[t[1] as usize] + positions[t[2] as usize])
                    / 3.0
            })
            .collect();
        let mut tri_bounds = Vec::with_capacity(n);
        for t in triangles {
            let mut b = Aabb::EMPTY;
            for &i in t {
                b.grow(positions[i as usize]);
            }
            tri_bounds.push(b);
        }
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut nodes = vec![Node {
            bounds: Aabb::EMPTY,
            start: 0,
            count: 0,
            axis: 0,
        }];
        if n > 0 {
            Self::split(&mut nodes, 0, &mut order, 0, &centroids, &tri_bounds);
        }
        let tris = order
            .iter()
            .map(|&ti| {
                let t = triangles[ti as usize];
                let a = positions[t[0] as usize];
                [
                    a,
                    positions[t[1] as usize] - a,
                    positions[t[2] as usize] - a,
                ]
            })
            .collect();
        Bvh { nodes, order, tris }
    }

    fn split(
        nodes: &mut Vec<Node>,
        node: usize,
        order: &mut [u32],
        offset: usize,
        centroids: &[DVec3],
        tb: &[Aabb],
    ) {
        let mut bounds = Aabb::EMPTY;
        let mut cb = Aabb::EMPTY;
        for &i in order.iter() {
            bounds.grow(tb[i as usize].min);
            bounds.grow(tb[i as usize].max);
            cb.grow(centroids[i as usize]);
        }
        let ext = cb.max - cb.min;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        if order.len() <= LEAF_SIZE || ext[axis] <= 0.0 {
            nodes[node] = Node {
                bounds,
                start: offset as u32,
                count: order.len() as u32,
                axis: 0,
            };
            return;
        }
        // Binned surface-area heuristic over the longest centroid axis (16 bins); falls back to
        // the median when no split beats a leaf-free median split.
        const BINS: usize = 16;
        let lo = cb.min[axis];
        let scale = BINS as f64 / ext[axis];
        let bin_of = |i: u32| (((centroids[i as usize][axis] - lo) * scale) as usize).min(BINS - 1);
        let mut bin_box = [Aabb::EMPTY; BINS];
        let mut bin_n = [0usize; BINS];
        for &i in order.iter() {
            let b = bin_of(i);
            bin_n[b] += 1;
            bin_box[b].grow(tb[i as usize].min);
            bin_box[b].grow(tb[i as usize].max);
        }
        let area = |b: &Aabb| {
            let e = (b.max - b.min).max(DVec3::ZERO);
            e.x * e.y + e.y * e.z + e.z * e.x
        };
        let mut best = (f64::INFINITY, 0usize);
        for split in 1..BINS {
            let (mut lb, mut rb) = (Aabb::EMPTY, Aabb::EMPTY);
            let (mut ln, mut rn) = (0, 0);
            for b in 0..split {
                if bin_n[b] > 0 {
                    lb.grow(bin_box[b].min);
                    lb.grow(bin_box[b].max);
                    ln += bin_n[b];
                }
            }
            for b in split..BINS {
                if bin_n[b] > 0 {
                    rb.grow(bin_box[b].min);
                    rb.grow(bin_box[b].max);
                    rn += bin_n[b];
                }
            }
            if ln == 0 || rn == 0 {
                continue;
            }
            let cost = area(&lb) * ln as f64 + area(&rb) * rn as f64;
            if cost < best.0 {
                best = (cost, split);
            }
        }
        let mid = if best.0.is_finite() {
            // Stable partition by bin keeps the order deterministic.
            let (mut l, mut r): (Vec<u32>, Vec<u32>) =
                order.iter().partition(|&&i| bin_of(i) < best.1);
            let n = l.len();
            l.append(&mut r);
            order.copy_from_slice(&l);
            n
        } else {
            let mid = order.len() / 2;
            order.select_nth_unstable_by(mid, |&a, &b| {
                centroids[a as usize][axis]
                    .total_cmp(&centroids[b as usize][axis])
                    .then(a.cmp(&b))
            });
            mid
        };
        let left = nodes.len();
        nodes.push(Node {
            bounds: Aabb::EMPTY,
            start: 0,
            count: 0,
            axis: 0,
        });
        nodes.push(Node {
            bounds: Aabb::EMPTY,
            start: 0,
            count: 0,
            axis: 0,
        });
        nodes[node] = Node {
            bounds,
            start: left as u32,
            count: 0,
            axis: axis as u8,
        };
        let (lo, hi) = order.split_at_mut(mid);
        Self::split(nodes, left, lo, offset, centroids, tb);
        Self::split(nodes, left + 1, hi, offset + mid, centroids, tb);
    }

    /// Bounds of everything in the hierarchy.
    pub fn bounds(&self) -> Aabb {
        self.nodes[0].bounds
    }

    /// Closest triangle hit with `t` in `(1e-9, t_max)`, if any. Both faces count.
    pub fn closest_hit(&self, origin: DVec3, dir: DVec3, t_max: f64) -> Option<TriHit> {
        if self.tris.is_empty() {
            return None;
        }
        let inv = DVec3::ONE / dir;
        let neg = [dir.x < 0.0, dir.y < 0.0, dir.z < 0.0];
        let mut best: Option<TriHit> = None;
        let mut t_best = t_max;
        let mut stack = [0u32; 128];
        let mut sp = 0usize;
        self.nodes[0].bounds.hit(origin, inv, t_best)?;
        stack[sp] = 0;
        sp += 1;
        while sp > 0 {
            sp -= 1;
            let node = self.nodes[stack[sp] as usize];
            if node.bounds.hit(origin, inv, t_best).is_none() {
                continue;
            }
            if node.count > 0 {
                for slot in node.start..node.start + node.count {
                    let [a, e1, e2] = self.tris[slot as usize];
                    if let Some((t, u, v)) = intersect(origin, dir, a, e1, e2)
                        && t < t_best
                    {
                        t_best = t;
                        best = Some(TriHit {
                            t,
                            triangle: self.order[slot as usize],
                            u,
                            v,
                        });
                    }
                }
            } else {
                // Visit the near child first: push the far one first.
                let (near, far) = if neg[node.axis as usize] {
                    (node.start + 1, node.start)
                } else {
                    (node.start, node.start + 1)
                };
                stack[sp] = far;
                stack[sp + 1] = near;
                sp += 2;
            }
        }
        best
    }
}

/// Möller–Trumbore ray/triangle intersection (two-sided). Returns (t, u, v).
#[inline]
pub fn intersect(
    origin: DVec3,
    dir: DVec3,
    a: DVec3,
    e1: DVec3,
    e2: DVec3,
) -> Option<(f64, f64, f64)> {
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-14 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > 1e-9).then_some((t, u, v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// A closed box of half-size `h` around `c` as 12 triangles (the scene tests' box mesh).
    fn cube(c: DVec3, h: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let m = crate::scene::tests::box_mesh(c - DVec3::splat(h), c + DVec3::splat(h));
        (m.positions, m.triangles)
    }

    fn brute(p: &[DVec3], t: &[[u32; 3]], o: DVec3, d: DVec3) -> Option<(f64, u32)> {
        let mut best: Option<(f64, u32)> = None;
        for (i, tri) in t.iter().enumerate() {
            let a = p[tri[0] as usize];
            if let Some((tt, _, _)) =
                intersect(o, d, a, p[tri[1] as usize] - a, p[tri[2] as usize] - a)
                && best.is_none_or(|b| tt < b.0)
            {
                best = Some((tt, i as u32));
            }
        }
        best
    }

    #[test]
    fn ray_hits_cube_face_at_known_distance() {
        let (p, t) = cube(DVec3::ZERO, 1.0);
        let bvh = Bvh::build(&p, &t);
        let hit = bvh
            .closest_hit(DVec3::new(0.2, 0.1, -5.0), DVec3::Z, f64::INFINITY)
            .unwrap();
        assert!((hit.t - 4.0).abs() < 1e-12);
        assert!(
            bvh.closest_hit(DVec3::new(2.0, 0.0, -5.0), DVec3::Z, f64::INFINITY)
                .is_none()
        );
        assert!(
            bvh.closest_hit(DVec3::new(0.2, 0.1, -5.0), DVec3::Z, 3.5)
                .is_none()
        );
    }

    #[test]
    fn matches_brute_force_on_many_boxes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut p, mut t) = (Vec::new(), Vec::new());
        for _ in 0..60 {
            let c = DVec3::new(
                rng.random_range(-10.0..10.0),
                rng.random_range(-10.0..10.0),
                rng.random_range(-10.0..10.0),
            );
            let (cp, ct) = cube(c, rng.random_range(0.2..1.5));
            let base = p.len() as u32;
            p.extend(cp);
            t.extend(
                ct.iter()
                    .map(|tr| [tr[0] + base, tr[1] + base, tr[2] + base]),
            );
        }
        let bvh = Bvh::build(&p, &t);
        let mut hits = 0;
        for _ in 0..2000 {
            let o = DVec3::new(
                rng.random_range(-15.0..15.0),
                rng.random_range(-15.0..15.0),
                -30.0,
            );
            let target = DVec3::new(
                rng.random_range(-10.0..10.0),
                rng.random_range(-10.0..10.0),
                rng.random_range(-10.0..10.0),
            );
            let d = (target - o).normalize();
            let a = bvh
                .closest_hit(o, d, f64::INFINITY)
                .map(|h| (h.t, h.triangle));
            let b = brute(&p, &t, o, d);
            match (a, b) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    assert!((a.0 - b.0).abs() < 1e-9);
                    hits += 1;
                }
                _ => panic!("bvh {a:?} vs brute {b:?}"),
            }
        }
        assert!(hits > 200, "too few hits to mean anything: {hits}");
    }
}
