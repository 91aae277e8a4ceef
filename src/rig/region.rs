//! Fast queries of the bounds for the solvers: the same two alpha shapes, tested through their
//! boundary loops with the edges bucketed by d1.
//!
//! `Bounds::contains` and `Bounds::d2_range` test every triangle of a shape (about 1600 for
//! actor-a, some 100 µs a query), which the IK's projection and the dense sampling call
//! thousands of times. A shape is the region its boundary loops enclose (outer loops and
//! holes), so a point is inside exactly when a vertical ray from it crosses the loops an odd
//! number of times, and the valid d2 at an opening d1 are the stretches between successive
//! crossings of the line d1 = const. Edges are kept in [`BUCKETS`] buckets over the d1 range,
//! so a query visits only the few edges that span its d1. An edge counts for d1 in
//! [min, max) of its ends (vertical edges never), so a loop vertex is crossed once. The answers
//! agree with `Bounds` everywhere except exactly on a boundary (a set of zero area), which is
//! why the command line's own check of a user's d still uses `Bounds::contains`.

use jawkit_model::Bounds;
use jawkit_model::bounds::Shape;

/// Buckets over the d1 range.
pub const BUCKETS: usize = 256;

/// One shape's edges, bucketed by d1.
#[derive(Clone, Debug)]
struct Edges {
    lo: f64,
    width: f64,
    buckets: Vec<Vec<[f64; 4]>>,
}

impl Edges {
    fn new(loops: &[Vec<[f64; 2]>]) -> Edges {
        let xs = loops.iter().flatten().map(|p| p[0]);
        let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        let width = if hi > lo {
            (hi - lo) / BUCKETS as f64
        } else {
            1.0
        };
        let mut buckets = vec![Vec::new(); BUCKETS];
        for l in loops {
            for (i, a) in l.iter().enumerate() {
                let b = l[(i + 1) % l.len()];
                if a[0] == b[0] {
                    continue;
                }
                let (x0, x1) = (a[0].min(b[0]), a[0].max(b[0]));
                let (k0, k1) = (((x0 - lo) / width) as usize, ((x1 - lo) / width) as usize);
                for bucket in &mut buckets[k0.min(BUCKETS - 1)..=k1.min(BUCKETS - 1)] {
                    bucket.push([a[0], a[1], b[0], b[1]]);
                }
            }
        }
        Edges { lo, width, buckets }
    }

    /// The sorted y of every crossing of the line x = `x` with the loops.
    fn crossings(&self, x: f64) -> Vec<f64> {
        let k = (x - self.lo) / self.width;
        if k.is_nan() || k < 0.0 || k as usize > BUCKETS {
            return Vec::new();
        }
        let mut ys: Vec<f64> = self.buckets[(k as usize).min(BUCKETS - 1)]
            .iter()
            .filter(|e| (e[0] <= x && x < e[2]) || (e[2] <= x && x < e[0]))
            .map(|e| e[1] + (x - e[0]) / (e[2] - e[0]) * (e[3] - e[1]))
            .collect();
        ys.sort_by(f64::total_cmp);
        ys
    }

    fn range(&self, x: f64) -> Vec<(f64, f64)> {
        self.crossings(x)
            .chunks_exact(2)
            .map(|c| (c[0], c[1]))
            .collect()
    }

    fn contains(&self, x: f64, y: f64) -> bool {
        self.crossings(x).iter().filter(|c| **c > y).count() % 2 == 1
    }
}

/// The bounds, for fast queries (module docs).
#[derive(Clone, Debug)]
pub struct Region {
    lateral: Edges,
    protrusive: Edges,
    d1: (f64, f64),
}

impl Region {
    /// The index of `b`'s two shapes.
    pub fn new(b: &Bounds) -> Region {
        Region {
            lateral: Edges::new(&b.boundary(Shape::Lateral)),
            protrusive: Edges::new(&b.boundary(Shape::Protrusive)),
            d1: b.d1_range(),
        }
    }

    /// Whether d is valid.
    pub fn contains(&self, d: [f64; 3]) -> bool {
        self.lateral.contains(d[0], d[1]) && self.protrusive.contains(d[0], d[2])
    }

    /// The valid d2 intervals at `d1`.
    pub fn d2_range(&self, d1: f64) -> Vec<(f64, f64)> {
        self.lateral.range(d1)
    }

    /// The valid d3 intervals at `d1`.
    pub fn d3_range(&self, d1: f64) -> Vec<(f64, f64)> {
        self.protrusive.range(d1)
    }

    /// The range of d1 where both shapes exist.
    pub fn d1_range(&self) -> (f64, f64) {
        self.d1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_the_alpha_shapes_off_the_boundary() {
        let b = Bounds::new(&crate::project::tests::triangle(), 0.2).unwrap();
        let r = Region::new(&b);
        let (lo, hi) = b.d1_range();
        let mut n = 0;
        for i in 0..=60 {
            let d1 = lo + (hi - lo) * (i as f64 + 0.37) / 61.0;
            for j in -40..=40 {
                let d = [d1, j as f64 * 0.11 + 0.013, -(j as f64) * 0.05 + 0.007];
                assert_eq!(r.contains(d), b.contains(d), "{d:?}");
                n += usize::from(b.contains(d));
            }
            let (x, y) = (r.d2_range(d1), b.d2_range(d1));
            assert_eq!(x.len(), y.len(), "d1 = {d1}: {x:?} vs {y:?}");
            for (p, q) in x.iter().zip(&y) {
                assert!((p.0 - q.0).abs() < 1e-9 && (p.1 - q.1).abs() < 1e-9);
            }
        }
        assert!(n > 1000, "only {n} points inside");
        assert!(!r.contains([hi + 1.0, 0.0, 0.0]) && !r.contains([f64::NAN, 0.0, 0.0]));
    }
}
