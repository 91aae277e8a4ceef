//! The exact Euclidean feature transform (nearest "site" pixel of every pixel) of a binary
//! image region, by Felzenszwalb and Huttenlocher's two passes of 1-D lower envelopes of
//! parabolas: linear in the number of pixels.
//!
//! Why by hand: the tracker needs the nearest site itself (to find the model point behind it),
//! not only the distance, on a sub-region of an image, with no image-processing framework in
//! the dependency tree; the algorithm is forty lines.

use jawkit_render::cpu::Rect;

/// The nearest site of every pixel of a region.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureTransform {
    /// The image region covered.
    pub rect: Rect,
    /// Per pixel of the region (row-major), the nearest site's (x, y) in image pixels, or
    /// `None` where the region has no site at all.
    nearest: Vec<Option<(u32, u32)>>,
}

impl FeatureTransform {
    /// The transform of `site(x, y)` (image coordinates) over `rect`.
    pub fn new(rect: Rect, site: impl Fn(u32, u32) -> bool) -> FeatureTransform {
        let (w, h) = (rect.width() as usize, rect.height() as usize);
        let col_site = column_sites(rect, &site);
        // Pass 2, per row: the lower envelope of the parabolas (x − q)² + g(q)².
        let mut nearest = vec![None; w * h];
        let mut env = Envelope::with_capacity(w);
        for y in 0..h {
            env.clear();
            for q in 0..w {
                let s = col_site[y * w + q];
                if s != u32::MAX {
                    let g = f64::from(s) - y as f64;
                    env.push(q as f64, g * g);
                }
            }
            if env.is_empty() {
                continue;
            }
            let mut k = 0;
            for x in 0..w {
                let q = env.lowest_at(x as f64, &mut k) as usize;
                let sy = col_site[y * w + q];
                nearest[y * w + x] = Some((rect.x0 + q as u32, rect.y0 + sy));
            }
        }
        FeatureTransform { rect, nearest }
    }

    /// The nearest site of image pixel (x, y), if (x, y) is in the region and it has a site.
    pub fn nearest(&self, x: u32, y: u32) -> Option<(u32, u32)> {
        let r = &self.rect;
        if x < r.x0 || y < r.y0 || x >= r.x1 || y >= r.y1 {
            return None;
        }
        self.nearest[(y - r.y0) as usize * r.width() as usize + (x - r.x0) as usize]
    }
}

/// Pass 1 of [`FeatureTransform::new`]: per pixel of `rect` (row-major, region rows), the row
/// of the nearest site in the same column (the lower one on a tie), `u32::MAX` where the
/// column has none. Both sweeps run along rows, every column at once, so that the image is
/// read in memory order.
fn column_sites(rect: Rect, site: &impl Fn(u32, u32) -> bool) -> Vec<u32> {
    let (w, h) = (rect.width() as usize, rect.height() as usize);
    let mut col_site = vec![u32::MAX; w * h];
    let mut last = vec![u32::MAX; w];
    for (y, row) in col_site.chunks_exact_mut(w.max(1)).enumerate().take(h) {
        for (x, (cell, last)) in row.iter_mut().zip(&mut last).enumerate() {
            if site(rect.x0 + x as u32, rect.y0 + y as u32) {
                *last = y as u32;
            }
            *cell = *last;
        }
    }
    let mut next = vec![u32::MAX; w];
    for (y, row) in col_site
        .chunks_exact_mut(w.max(1))
        .enumerate()
        .take(h)
        .rev()
    {
        let y = y as u32;
        for (cell, next) in row.iter_mut().zip(&mut next) {
            let here = *cell;
            if here == y {
                *next = y;
            }
            if *next != u32::MAX && (here == u32::MAX || *next - y <= y - here) {
                *cell = *next;
            }
        }
    }
    col_site
}

/// The lower envelope of parabolas `(x − q)² + f` in order of `q`: parabola `k` (of the
/// first `len`) has its apex at `q[k]`, `c[k] = f + q²`, and is the lowest from `z[k]` on.
/// Fixed arrays with a length, not growing vectors: the envelope is rebuilt for every row.
struct Envelope {
    q: Vec<f64>,
    c: Vec<f64>,
    z: Vec<f64>,
    len: usize,
}

impl Envelope {
    fn with_capacity(n: usize) -> Envelope {
        Envelope {
            q: vec![0.0; n],
            c: vec![0.0; n],
            z: vec![0.0; n],
            len: 0,
        }
    }

    fn clear(&mut self) {
        self.len = 0;
    }

    fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The apex of the lowest parabola at `x`, with the index to start from at the next,
    /// larger `x` (`k`, updated).
    fn lowest_at(&self, x: f64, k: &mut usize) -> f64 {
        while *k + 1 < self.len && self.z[*k + 1] < x {
            *k += 1;
        }
        self.q[*k]
    }

    fn push(&mut self, q: f64, f: f64) {
        let c = f + q * q;
        while self.len > 0 {
            let k = self.len - 1;
            // Where the new parabola meets the last one of the envelope.
            let s = (c - self.c[k]) / (2.0 * (q - self.q[k]));
            if s > self.z[k] {
                self.set(self.len, q, c, s);
                return;
            }
            self.len -= 1;
        }
        self.set(0, q, c, f64::NEG_INFINITY);
    }

    /// Puts parabola `k` and makes it the last.
    fn set(&mut self, k: usize, q: f64, c: f64, z: f64) {
        (self.q[k], self.c[k], self.z[k]) = (q, c, z);
        self.len = k + 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equals_brute_force_nearest_distance() {
        let rect = Rect {
            x0: 3,
            y0: 2,
            x1: 40,
            y1: 27,
        };
        let mut state = 12345u64;
        let mut sites = Vec::new();
        for _ in 0..25 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            let x = 3 + ((state >> 33) % 37) as u32;
            let y = 2 + ((state >> 13) % 25) as u32;
            sites.push((x, y));
        }
        let ft = FeatureTransform::new(rect, |x, y| sites.contains(&(x, y)));
        for y in rect.y0..rect.y1 {
            for x in rect.x0..rect.x1 {
                let d2 = |(sx, sy): (u32, u32)| {
                    (f64::from(sx) - f64::from(x)).powi(2) + (f64::from(sy) - f64::from(y)).powi(2)
                };
                let best = sites.iter().map(|&s| d2(s)).fold(f64::INFINITY, f64::min);
                let got = ft.nearest(x, y).unwrap();
                assert!(sites.contains(&got));
                assert_eq!(d2(got), best, "pixel ({x}, {y})");
            }
        }
        assert_eq!(ft.nearest(0, 0), None);
    }

    #[test]
    fn a_region_without_sites_has_no_nearest() {
        let ft = FeatureTransform::new(Rect::full(5, 4), |_, _| false);
        assert_eq!(ft.nearest(2, 2), None);
    }
}
