//! The d1-dependent bounds of d2 and d3 (paper §3.2.2, Fig. 7).
//!
//! The captured (d1, d2) and (d1, d3) points each get an alpha shape (`jawkit_learn::AlphaShape`).
//! At a given opening d1, the valid d2 values are where the vertical line x = d1 cuts the
//! (d1, d2) shape, and likewise for d3; the valid d1 are those where both shapes exist. A rig
//! parameter d is valid when (d1, d2) and (d1, d3) both lie in their shapes.
//!
//! # The scale of α
//!
//! The rig's d1 is a fraction of the captured opening (0..1) while d2 and d3 are millimetres
//! (`crate::rig`), so a disc of one radius in the raw (d1, d2) plane would be a thin ellipse
//! in one axis and a fat one in the other. The shapes are therefore built on the points with
//! each axis divided by its captured span (max − min), and α is an alpha *radius* in those
//! units: α = 0.23 is a disc 23 % of the opening range across. The paper's α = 0.12 is in its
//! NLPCA units, where the captured c1 spans about 0.52 (c1 ∈ [−0.19, 0.33], its Fig. 5), so
//! 0.12 / 0.52 ≈ 0.23 is the same relative size. Every query and output of [`Bounds`] is in the
//! rig's units.

use anyhow::{Result, anyhow, bail};
use jawkit_learn::AlphaShape;
use rand::{Rng, RngExt};

/// Rig parameters (d1, d2, d3).
pub type Params = [f64; 3];

/// The two alpha shapes of the rig parameters.
#[derive(Clone, Debug)]
pub struct Bounds {
    /// The (d1, d2) shape, in span-normalised units (see the module docs).
    lateral: AlphaShape,
    /// The (d1, d3) shape, in span-normalised units.
    protrusive: AlphaShape,
    /// Per axis: (minimum, span) of the captured parameters.
    frame: [(f64, f64); 3],
}

/// One of the two shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// The (d1, d2) shape.
    Lateral,
    /// The (d1, d3) shape.
    Protrusive,
}

fn pick(intervals: &[(f64, f64)], u: f64) -> f64 {
    let total: f64 = intervals.iter().map(|(a, b)| b - a).sum();
    if total <= 0.0 {
        return intervals[0].0;
    }
    let mut t = u * total;
    for &(a, b) in intervals {
        if t <= b - a {
            return a + t;
        }
        t -= b - a;
    }
    intervals[intervals.len() - 1].1
}

impl Bounds {
    /// The alpha shapes of the captured parameters with alpha radius `alpha` in span-normalised
    /// units (module docs).
    pub fn new(params: &[[f64; 3]], alpha: f64) -> Result<Bounds> {
        if params.is_empty() {
            bail!("no rig parameters to bound");
        }
        let (lo, hi) = extent(params);
        let frame: [(f64, f64); 3] = std::array::from_fn(|j| {
            let span = hi[j] - lo[j];
            (
                lo[j],
                if span > 0.0 && span.is_finite() {
                    span
                } else {
                    1.0
                },
            )
        });
        let n = |d: &[f64; 3], j: usize| (d[j] - frame[j].0) / frame[j].1;
        let lat: Vec<[f64; 2]> = params.iter().map(|d| [n(d, 0), n(d, 1)]).collect();
        let pro: Vec<[f64; 2]> = params.iter().map(|d| [n(d, 0), n(d, 2)]).collect();
        Ok(Bounds {
            lateral: AlphaShape::new(&lat, alpha)
                .map_err(|e| anyhow!("alpha shape of (d1, d2), α = {alpha}: {e}"))?,
            protrusive: AlphaShape::new(&pro, alpha)
                .map_err(|e| anyhow!("alpha shape of (d1, d3), α = {alpha}: {e}"))?,
            frame,
        })
    }

    fn shape(&self, s: Shape) -> (&AlphaShape, usize) {
        match s {
            Shape::Lateral => (&self.lateral, 1),
            Shape::Protrusive => (&self.protrusive, 2),
        }
    }

    fn param_to_unit(&self, j: usize, v: f64) -> f64 {
        (v - self.frame[j].0) / self.frame[j].1
    }

    fn unit_to_param(&self, j: usize, u: f64) -> f64 {
        self.frame[j].0 + u * self.frame[j].1
    }

    /// The boundary loops of a shape in rig units (x = d1, y = d2 or d3; outer loops
    /// counter-clockwise, holes clockwise).
    pub fn boundary(&self, s: Shape) -> Vec<Vec<[f64; 2]>> {
        let (a, j) = self.shape(s);
        a.boundary()
            .into_iter()
            .map(|l| {
                l.into_iter()
                    .map(|p| [self.unit_to_param(0, p[0]), self.unit_to_param(j, p[1])])
                    .collect()
            })
            .collect()
    }

    /// The area of a shape in rig units (d1 × mm).
    pub fn area(&self, s: Shape) -> f64 {
        let (a, j) = self.shape(s);
        a.area() * self.frame[0].1 * self.frame[j].1
    }

    /// The range of d1 where both shapes exist.
    pub fn d1_range(&self) -> (f64, f64) {
        let (a, b) = (self.lateral.x_range(), self.protrusive.x_range());
        (
            self.unit_to_param(0, a.0.max(b.0)),
            self.unit_to_param(0, a.1.min(b.1)),
        )
    }

    fn range(&self, s: Shape, d1: f64) -> Vec<(f64, f64)> {
        let (a, j) = self.shape(s);
        a.range_at_x(self.param_to_unit(0, d1))
            .into_iter()
            .map(|(lo, hi)| (self.unit_to_param(j, lo), self.unit_to_param(j, hi)))
            .collect()
    }

    /// The valid d2 intervals at `d1`.
    pub fn d2_range(&self, d1: f64) -> Vec<(f64, f64)> {
        self.range(Shape::Lateral, d1)
    }

    /// The valid d3 intervals at `d1`.
    pub fn d3_range(&self, d1: f64) -> Vec<(f64, f64)> {
        self.range(Shape::Protrusive, d1)
    }

    /// Whether `d` is a valid rig parameter.
    pub fn contains(&self, d: [f64; 3]) -> bool {
        let u: [f64; 3] = std::array::from_fn(|j| self.param_to_unit(j, d[j]));
        self.lateral.contains([u[0], u[1]]) && self.protrusive.contains([u[0], u[2]])
    }

    /// `n` parameters drawn within the bounds: d1 uniform on [`Bounds::d1_range`], then d2 and
    /// d3 uniform on their valid intervals at that d1 (d1 values where either is empty are
    /// drawn again).
    pub fn sample<R: Rng>(&self, rng: &mut R, n: usize) -> Result<Vec<[f64; 3]>> {
        let (lo, hi) = self.d1_range();
        if hi < lo || hi.is_nan() || lo.is_nan() {
            bail!("the (d1, d2) and (d1, d3) shapes have no d1 in common; increase α");
        }
        let mut out = Vec::with_capacity(n);
        let mut tries = 0usize;
        while out.len() < n {
            tries += 1;
            if tries > 100 * n + 1000 {
                bail!("could not draw valid parameters (the shapes are too thin); increase α");
            }
            let d1 = lo + rng.random::<f64>() * (hi - lo);
            let (r2, r3) = (self.d2_range(d1), self.d3_range(d1));
            if r2.is_empty() || r3.is_empty() {
                continue;
            }
            out.push([d1, pick(&r2, rng.random()), pick(&r3, rng.random())]);
        }
        Ok(out)
    }
}

/// Per axis, the smallest and largest value of `params` (±∞ when empty).
fn extent(params: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for d in params {
        for j in 0..3 {
            lo[j] = lo[j].min(d[j]);
            hi[j] = hi[j].max(d[j]);
        }
    }
    (lo, hi)
}

/// `n` parameters uniform in the bounding box of `params` (the "without bounds" synthesis).
pub fn sample_box<R: Rng>(params: &[[f64; 3]], rng: &mut R, n: usize) -> Vec<[f64; 3]> {
    let (lo, hi) = extent(params);
    (0..n)
        .map(|_| std::array::from_fn(|j| lo[j] + rng.random::<f64>() * (hi[j] - lo[j])))
        .collect()
}

/// The Fig. 13 draws: `n` parameters within the bounds and `n` in the data's bounding box,
/// from `ChaCha8Rng::seed_from_u64(seed)` (bounded first, then unbounded).
pub fn draw(
    bounds: &Bounds,
    params: &[[f64; 3]],
    n: usize,
    seed: u64,
) -> Result<(Vec<Params>, Vec<Params>)> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let with = bounds.sample(&mut rng, n)?;
    let without = sample_box(params, &mut rng, n);
    Ok((with, without))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A triangle-shaped cloud: the d2 range shrinks as d1 grows, as in the paper's Fig. 7.
    fn cloud() -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for i in 0..=20 {
            for j in -10..=10 {
                let d1 = i as f64 * 0.02;
                let w = 0.2 * (1.0 - d1 / 0.5);
                v.push([d1, w * j as f64 / 10.0, 0.5 * w * j as f64 / 10.0]);
            }
        }
        v
    }

    #[test]
    fn ranges_shrink_with_opening_and_samples_are_valid() {
        let b = Bounds::new(&cloud(), 0.12).unwrap();
        let (lo, hi) = b.d1_range();
        assert!(lo.abs() < 1e-12 && (hi - 0.4).abs() < 1e-12);
        let r0 = b.d2_range(0.05);
        let r1 = b.d2_range(0.35);
        let width = |r: &[(f64, f64)]| r.iter().map(|(a, b)| b - a).sum::<f64>();
        assert!(width(&r0) > width(&r1));
        // The range at d1 = 0.2 is about ±0.2 · 0.6 (the cloud's edge).
        let r = b.d2_range(0.2);
        assert!(
            (r[0].0 + 0.12).abs() < 0.01 && (r[r.len() - 1].1 - 0.12).abs() < 0.01,
            "{r:?}"
        );
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let s = b.sample(&mut rng, 200).unwrap();
        assert!(s.iter().all(|d| b.contains(*d)));
        assert!(!b.contains([0.38, 0.19, 0.0]));
        let s2 = b.sample(&mut ChaCha8Rng::seed_from_u64(1), 200).unwrap();
        assert_eq!(s, s2);
    }

    #[test]
    fn shapes_do_not_depend_on_the_units_of_an_axis() {
        let c = cloud();
        let mm: Vec<[f64; 3]> = c.iter().map(|d| [d[0], 50.0 * d[1], d[2]]).collect();
        let (a, b) = (
            Bounds::new(&c, 0.12).unwrap(),
            Bounds::new(&mm, 0.12).unwrap(),
        );
        for d1 in [0.05, 0.2, 0.33] {
            let (ra, rb) = (a.d2_range(d1), b.d2_range(d1));
            assert_eq!(ra.len(), rb.len());
            for (x, y) in ra.iter().zip(&rb) {
                assert!((50.0 * x.0 - y.0).abs() < 1e-9 && (50.0 * x.1 - y.1).abs() < 1e-9);
            }
        }
        assert!((50.0 * a.area(Shape::Lateral) - b.area(Shape::Lateral)).abs() < 1e-9);
        let (la, lb) = (a.boundary(Shape::Lateral), b.boundary(Shape::Lateral));
        assert_eq!(la[0].len(), lb[0].len());
        assert!((50.0 * la[0][3][1] - lb[0][3][1]).abs() < 1e-9);
    }

    #[test]
    fn box_samples_stay_in_the_box() {
        let c = cloud();
        let s = sample_box(&c, &mut ChaCha8Rng::seed_from_u64(2), 100);
        assert!(
            s.iter()
                .all(|d| d[0] >= 0.0 && d[0] <= 0.4 && d[1].abs() <= 0.2 && d[2].abs() <= 0.1)
        );
    }
}
