//! The d1-dependent bounds of d2 and d3 (paper §3.2.2, Fig. 7).
//!
//! The captured (d1, d2) and (d1, d3) points each get an alpha shape (`jawkit_learn::AlphaShape`,
//! α an alpha *radius* in the d units, the paper uses 0.12). At a given opening d1, the valid d2
//! values are where the vertical line x = d1 cuts the (d1, d2) shape, and likewise for d3; the
//! valid d1 are those where both shapes exist. A rig parameter d is valid when (d1, d2) and
//! (d1, d3) both lie in their shapes.

use anyhow::{Result, anyhow, bail};
use jawkit_learn::AlphaShape;
use rand::{Rng, RngExt};

/// Rig parameters (d1, d2, d3).
pub type Params = [f64; 3];

/// The two alpha shapes of the rig parameters.
#[derive(Clone, Debug)]
pub struct Bounds {
    /// The (d1, d2) shape.
    pub lateral: AlphaShape,
    /// The (d1, d3) shape.
    pub protrusive: AlphaShape,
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
    /// The alpha shapes of the captured parameters with alpha radius `alpha`.
    pub fn new(params: &[[f64; 3]], alpha: f64) -> Result<Bounds> {
        let lat: Vec<[f64; 2]> = params.iter().map(|d| [d[0], d[1]]).collect();
        let pro: Vec<[f64; 2]> = params.iter().map(|d| [d[0], d[2]]).collect();
        Ok(Bounds {
            lateral: AlphaShape::new(&lat, alpha)
                .map_err(|e| anyhow!("alpha shape of (d1, d2), α = {alpha}: {e}"))?,
            protrusive: AlphaShape::new(&pro, alpha)
                .map_err(|e| anyhow!("alpha shape of (d1, d3), α = {alpha}: {e}"))?,
        })
    }

    /// The range of d1 where both shapes exist.
    pub fn d1_range(&self) -> (f64, f64) {
        let (a, b) = (self.lateral.x_range(), self.protrusive.x_range());
        (a.0.max(b.0), a.1.min(b.1))
    }

    /// The valid d2 intervals at `d1`.
    pub fn d2_range(&self, d1: f64) -> Vec<(f64, f64)> {
        self.lateral.range_at_x(d1)
    }

    /// The valid d3 intervals at `d1`.
    pub fn d3_range(&self, d1: f64) -> Vec<(f64, f64)> {
        self.protrusive.range_at_x(d1)
    }

    /// Whether `d` is a valid rig parameter.
    pub fn contains(&self, d: [f64; 3]) -> bool {
        self.lateral.contains([d[0], d[1]]) && self.protrusive.contains([d[0], d[2]])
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

/// `n` parameters uniform in the bounding box of `params` (the "without bounds" synthesis).
pub fn sample_box<R: Rng>(params: &[[f64; 3]], rng: &mut R, n: usize) -> Vec<[f64; 3]> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for d in params {
        for j in 0..3 {
            lo[j] = lo[j].min(d[j]);
            hi[j] = hi[j].max(d[j]);
        }
    }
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
    fn box_samples_stay_in_the_box() {
        let c = cloud();
        let s = sample_box(&c, &mut ChaCha8Rng::seed_from_u64(2), 100);
        assert!(
            s.iter()
                .all(|d| d[0] >= 0.0 && d[0] <= 0.4 && d[1].abs() <= 0.2 && d[2].abs() <= 0.1)
        );
    }
}
