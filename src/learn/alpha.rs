//! 2-D alpha shapes on spade's Delaunay triangulation, for the paper's d1-dependent bounds of
//! d2 and d3 (§3.2.2, Fig. 7).
//!
//! # What α means
//!
//! The paper computes its bounds in MATLAB ("α = 0.12"), whose `alphaShape(x, y, a)` takes the
//! **alpha radius**: a Delaunay triangle belongs to the shape when its circumradius is at most
//! a. We follow that: `alpha` is a radius in the units of the points, not 1/radius (jawkit's
//! rig bounds pass points with each axis divided by its captured span, see
//! `jawkit_model::bounds`). A larger α
//! gives a fuller shape; α → ∞ gives the convex hull.
//!
//! # What the shape is
//!
//! The union of the kept triangles (closed). Points that are in no kept triangle (isolated
//! samples, as MATLAB's default also drops) are not in the shape. [`AlphaShape::boundary`]
//! walks the edges between kept and not-kept triangles into closed loops: outer loops run
//! counter-clockwise and holes clockwise (the shape is on the left). Where two parts touch at
//! one vertex the walk keeps them as separate loops.
//!
//! [`AlphaShape::contains`] and [`AlphaShape::range_at_x`] both work on the kept triangles
//! directly, so they agree with each other exactly (up to a 1e-12 relative tolerance on the
//! edges).

use spade::{DelaunayTriangulation, Point2, Triangulation};

use crate::LearnError;

/// An alpha shape of a 2-D point set.
#[derive(Debug, Clone, PartialEq)]
pub struct AlphaShape {
    alpha: f64,
    triangles: Vec<[[f64; 2]; 3]>,
    loops: Vec<Vec<[f64; 2]>>,
    x_range: (f64, f64),
    tolerance: f64,
}

impl AlphaShape {
    /// Builds the alpha shape of `points` with alpha radius `alpha` (see the module docs).
    ///
    /// Fails when `alpha` is not positive and finite, a point is not finite (naming it), the
    /// points are fewer than three distinct or all collinear, or no triangle has a
    /// circumradius ≤ α (the message gives the smallest circumradius, a lower bound for α).
    pub fn new(points: &[[f64; 2]], alpha: f64) -> Result<AlphaShape, LearnError> {
        if !(alpha > 0.0 && alpha.is_finite()) {
            return Err(LearnError::InvalidSetting {
                name: "alpha".into(),
                value: alpha.to_string(),
                why: "the alpha radius must be positive and finite (the paper uses 0.12)".into(),
            });
        }
        if let Some(i) = points
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(LearnError::NotFinite {
                what: "alpha shape points".into(),
                row: i,
                col: if points[i][0].is_finite() { 1 } else { 0 },
                value: if points[i][0].is_finite() {
                    points[i][1]
                } else {
                    points[i][0]
                },
            });
        }
        let vertices: Vec<Point2<f64>> = points.iter().map(|p| Point2::new(p[0], p[1])).collect();
        let tri =
            DelaunayTriangulation::<Point2<f64>>::bulk_load_stable(vertices).map_err(|e| {
                LearnError::Degenerate(format!("alpha shape: Delaunay triangulation failed: {e:?}"))
            })?;
        if tri.num_inner_faces() == 0 {
            return Err(LearnError::Degenerate(format!(
                "alpha shape of {} points: need at least three distinct points that are not all \
                 on one line",
                points.len()
            )));
        }
        // kept[face index]; index 0 is the outer face, never kept.
        let mut kept = vec![false; tri.all_faces().len()];
        let mut triangles = Vec::new();
        let mut smallest = f64::INFINITY;
        for face in tri.inner_faces() {
            let (_, r2) = face.circumcircle();
            let r = r2.sqrt();
            smallest = smallest.min(r);
            if r <= alpha {
                kept[face.fix().index()] = true;
                let p = face.positions();
                triangles.push([[p[0].x, p[0].y], [p[1].x, p[1].y], [p[2].x, p[2].y]]);
            }
        }
        if triangles.is_empty() {
            return Err(LearnError::InvalidSetting {
                name: "alpha".into(),
                value: alpha.to_string(),
                why: format!(
                    "no Delaunay triangle has a circumradius ≤ alpha; the smallest is {smallest}, \
                     so alpha must be at least that"
                ),
            });
        }
        let is_kept = |e: &spade::handles::DirectedEdgeHandle<Point2<f64>, (), (), ()>| {
            e.face().as_inner().is_some_and(|f| kept[f.fix().index()])
        };
        // Boundary half-edges: a kept face on the left, none on the right.
        let edges: Vec<_> = tri
            .directed_edges()
            .filter(|e| is_kept(e) && !is_kept(&e.rev()))
            .collect();
        let mut visited = vec![false; tri.num_directed_edges()];
        let mut loops = Vec::new();
        for start in &edges {
            if visited[start.fix().index()] {
                continue;
            }
            let mut lp = Vec::new();
            let mut e = *start;
            loop {
                visited[e.fix().index()] = true;
                let p = e.from().position();
                lp.push([p.x, p.y]);
                // Rotate around the end vertex through kept faces to the next boundary edge.
                let mut next = e.next();
                while is_kept(&next.rev()) {
                    next = next.rev().next();
                }
                e = next;
                if e.fix() == start.fix() {
                    break;
                }
            }
            loops.push(lp);
        }
        let mut x_range = (f64::INFINITY, f64::NEG_INFINITY);
        let mut extent = 0.0f64;
        for t in &triangles {
            for p in t {
                x_range.0 = x_range.0.min(p[0]);
                x_range.1 = x_range.1.max(p[0]);
                extent = extent.max(p[0].abs()).max(p[1].abs());
            }
        }
        Ok(AlphaShape {
            alpha,
            triangles,
            loops,
            x_range,
            tolerance: 1e-12 * extent.max(1e-300),
        })
    }

    /// The alpha radius this shape was built with.
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// The kept Delaunay triangles (the shape is their union).
    pub fn triangles(&self) -> &[[[f64; 2]; 3]] {
        &self.triangles
    }

    /// The boundary as closed loops: each lists its vertices once (the edge from the last
    /// vertex back to the first closes it); outer loops counter-clockwise, holes clockwise.
    pub fn boundary(&self) -> Vec<Vec<[f64; 2]>> {
        self.loops.clone()
    }

    /// Whether `p` lies in the shape (inside or on a kept triangle).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let tol = self.tolerance;
        self.triangles.iter().any(|t| {
            let (a, b, c) = (t[0], t[1], t[2]);
            let cross = |u: [f64; 2], v: [f64; 2]| {
                (v[0] - u[0]) * (p[1] - u[1]) - (v[1] - u[1]) * (p[0] - u[0])
            };
            let (d1, d2, d3) = (cross(a, b), cross(b, c), cross(c, a));
            // Edge functions scaled by the edge length, so the tolerance is a distance.
            let len = |u: [f64; 2], v: [f64; 2]| ((v[0] - u[0]).hypot(v[1] - u[1])).max(1e-300);
            let (e1, e2, e3) = (d1 / len(a, b), d2 / len(b, c), d3 / len(c, a));
            (e1 >= -tol && e2 >= -tol && e3 >= -tol) || (e1 <= tol && e2 <= tol && e3 <= tol)
        })
    }

    /// The intervals (y_low, y_high), sorted and disjoint, where the vertical line through `x`
    /// cuts the shape (the paper's Fig. 7). Empty outside [`AlphaShape::x_range`]. An interval
    /// can be a single point where the line only touches a vertex.
    pub fn range_at_x(&self, x: f64) -> Vec<(f64, f64)> {
        let tol = self.tolerance;
        let mut pieces: Vec<(f64, f64)> = Vec::new();
        for t in &self.triangles {
            let (xmin, xmax) = t
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p[0]), hi.max(p[0]))
                });
            if x < xmin - tol || x > xmax + tol {
                continue;
            }
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            for i in 0..3 {
                // Order each edge's ends canonically so neighbours compute the same y.
                let (mut u, mut v) = (t[i], t[(i + 1) % 3]);
                if (v[0], v[1]) < (u[0], u[1]) {
                    std::mem::swap(&mut u, &mut v);
                }
                if (u[0] - v[0]).abs() <= tol {
                    if (x - u[0]).abs() <= tol {
                        lo = lo.min(u[1].min(v[1]));
                        hi = hi.max(u[1].max(v[1]));
                    }
                } else if x >= u[0] - tol && x <= v[0] + tol {
                    let s = ((x - u[0]) / (v[0] - u[0])).clamp(0.0, 1.0);
                    let y = u[1] + s * (v[1] - u[1]);
                    lo = lo.min(y);
                    hi = hi.max(y);
                }
            }
            if lo <= hi {
                pieces.push((lo, hi));
            }
        }
        pieces.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let mut merged: Vec<(f64, f64)> = Vec::new();
        for (lo, hi) in pieces {
            match merged.last_mut() {
                Some(last) if lo <= last.1 + tol => last.1 = last.1.max(hi),
                _ => merged.push((lo, hi)),
            }
        }
        merged
    }

    /// The smallest and largest x of the shape.
    pub fn x_range(&self) -> (f64, f64) {
        self.x_range
    }

    /// The area of the shape (sum of the kept triangles' areas).
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                0.5 * ((t[1][0] - t[0][0]) * (t[2][1] - t[0][1])
                    - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1]))
                    .abs()
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn signed_area(lp: &[[f64; 2]]) -> f64 {
        let n = lp.len();
        (0..n)
            .map(|i| {
                let (a, b) = (lp[i], lp[(i + 1) % n]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum::<f64>()
            * 0.5
    }

    fn grid(nx: usize, ny: usize, step: f64, keep: impl Fn(usize, usize) -> bool) -> Vec<[f64; 2]> {
        let mut pts = Vec::new();
        for i in 0..nx {
            for j in 0..ny {
                if keep(i, j) {
                    pts.push([i as f64 * step, j as f64 * step]);
                }
            }
        }
        pts
    }

    #[test]
    fn square_grid_gives_the_square() {
        // 11 × 11 grid on [0, 1]²; grid cells have circumradius 0.1/√2 ≈ 0.0707.
        let pts = grid(11, 11, 0.1, |_, _| true);
        let shape = AlphaShape::new(&pts, 0.12).unwrap();
        assert!((shape.area() - 1.0).abs() < 1e-12);
        let b = shape.boundary();
        assert_eq!(b.len(), 1);
        assert_eq!(
            b[0].len(),
            40,
            "every grid point on the rim is a boundary vertex"
        );
        assert!(
            (signed_area(&b[0]) - 1.0).abs() < 1e-12,
            "counter-clockwise"
        );
        assert_eq!(shape.x_range(), (0.0, 1.0));
        for &x in &[0.0, 0.05, 0.3, 0.77, 1.0] {
            let r = shape.range_at_x(x);
            assert_eq!(r.len(), 1, "x = {x}: {r:?}");
            assert!(
                r[0].0.abs() < 1e-12 && (r[0].1 - 1.0).abs() < 1e-12,
                "{r:?}"
            );
        }
        assert!(shape.range_at_x(1.01).is_empty());
        assert!(shape.contains([0.5, 0.5]) && shape.contains([0.0, 1.0]));
        assert!(!shape.contains([1.001, 0.5]) && !shape.contains([0.5, -0.01]));
        // A radius below the cells' circumradius keeps no triangle, and says why.
        let err = AlphaShape::new(&pts, 0.05).unwrap_err().to_string();
        assert!(err.contains("smallest is 0.0707"), "{err}");
    }

    #[test]
    fn c_shape_is_not_convex() {
        // A C: the unit square without the band x > 0.3, 0.3 < y < 0.7.
        let pts = grid(11, 11, 0.1, |i, j| !(i > 3 && (4..=6).contains(&j)));
        let shape = AlphaShape::new(&pts, 0.12).unwrap();
        let b = shape.boundary();
        assert_eq!(b.len(), 1);
        assert!(!shape.contains([0.8, 0.5]), "the notch is outside");
        assert!(shape.contains([0.8, 0.2]) && shape.contains([0.8, 0.8]));
        assert!(shape.contains([0.1, 0.5]));
        // The vertical line through the notch cuts the C twice.
        let r = shape.range_at_x(0.8);
        assert_eq!(r.len(), 2, "{r:?}");
        assert!((r[0].0 - 0.0).abs() < 1e-12 && (r[0].1 - 0.3).abs() < 1e-12);
        assert!((r[1].0 - 0.7).abs() < 1e-12 && (r[1].1 - 1.0).abs() < 1e-12);
        assert_eq!(shape.range_at_x(0.2).len(), 1);
        // Area: 1 minus the 0.7 × 0.4 notch [0.3, 1] × [0.3, 0.7], plus the two half-cells at
        // its inner corners that the diagonal edges (0.3, 0.4)–(0.4, 0.3) and (0.3, 0.6)–(0.4, 0.7)
        // keep.
        assert!(
            (shape.area() - (1.0 - 0.7 * 0.4 + 0.01)).abs() < 1e-9,
            "{}",
            shape.area()
        );
        assert!(signed_area(&b[0]) > 0.0);
        // With a huge radius the shape is the convex hull and the notch is filled.
        let hull = AlphaShape::new(&pts, 1e6).unwrap();
        assert!(hull.contains([0.8, 0.5]));
        assert!((hull.area() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn ring_has_a_hole_loop() {
        let pts = grid(11, 11, 0.1, |i, j| {
            !((3..=7).contains(&i) && (3..=7).contains(&j))
        });
        let shape = AlphaShape::new(&pts, 0.12).unwrap();
        let b = shape.boundary();
        assert_eq!(b.len(), 2);
        let areas: Vec<f64> = b.iter().map(|l| signed_area(l)).collect();
        assert!(areas.iter().any(|&a| (a - 1.0).abs() < 1e-9), "{areas:?}");
        // The hole is [0.2, 0.8]² less four corner half-cells: 0.36 − 0.02.
        assert!(
            areas.iter().any(|&a| (a + 0.34).abs() < 1e-9),
            "hole clockwise: {areas:?}"
        );
        assert!(!shape.contains([0.5, 0.5]));
    }

    #[test]
    fn contains_and_range_agree_on_scattered_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        // A noisy crescent like the paper's (d1, d2) sets.
        let pts: Vec<[f64; 2]> = (0..800)
            .map(|_| {
                let t = rng.random::<f64>() * 3.0;
                let r = 1.0 + 0.3 * rng.random::<f64>();
                [r * t.cos(), r * t.sin()]
            })
            .collect();
        let shape = AlphaShape::new(&pts, 0.12).unwrap();
        let (x0, x1) = shape.x_range();
        assert!(x0 < -1.0 && x1 > 1.0);
        for i in 0..200 {
            let x = x0 + (x1 - x0) * (i as f64 + 0.5) / 200.0;
            let ranges = shape.range_at_x(x);
            assert!(!ranges.is_empty(), "x = {x}");
            for w in ranges.windows(2) {
                assert!(w[0].1 < w[1].0, "sorted and disjoint");
            }
            for &(lo, hi) in &ranges {
                assert!(shape.contains([x, 0.5 * (lo + hi)]));
                assert!(shape.contains([x, lo]) && shape.contains([x, hi]));
                assert!(
                    !shape.contains([x, lo - 1e-6])
                        || ranges.iter().any(|r| r.1 >= lo - 1e-6 && r.0 < lo)
                );
                assert!(
                    !shape.contains([x, hi + 1e-6])
                        || ranges.iter().any(|r| r.0 <= hi + 1e-6 && r.1 > hi)
                );
            }
            // Random y values: inside a range exactly when contained.
            for _ in 0..20 {
                let y = rng.random::<f64>() * 3.0 - 1.5;
                let in_range = ranges.iter().any(|&(lo, hi)| y >= lo && y <= hi);
                assert_eq!(in_range, shape.contains([x, y]), "x = {x}, y = {y}");
            }
        }
        // Every kept triangle's vertex is on or inside; the boundary loops are closed.
        for lp in shape.boundary() {
            assert!(lp.len() >= 3);
            for p in &lp {
                assert!(shape.contains(*p));
            }
        }
    }

    #[test]
    fn bad_input_is_reported() {
        assert!(AlphaShape::new(&[[0.0, 0.0], [1.0, 0.0]], 1.0).is_err());
        assert!(AlphaShape::new(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], 1.0).is_err());
        let err = AlphaShape::new(&[[0.0, 0.0], [f64::NAN, 0.0], [0.0, 1.0]], 1.0).unwrap_err();
        assert!(err.to_string().contains("row 1"), "{err}");
        assert!(AlphaShape::new(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], 0.0).is_err());
        let tri = AlphaShape::new(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], 1.0).unwrap();
        assert_eq!(tri.boundary()[0].len(), 3);
    }
}
