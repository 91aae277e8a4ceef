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
        // Pass 1, per column: the nearest site row in the same column.
        let mut col_site = vec![u32::MAX; w * h];
        for x in 0..w {
            let mut last = u32::MAX;
            for y in 0..h {
                if site(rect.x0 + x as u32, rect.y0 + y as u32) {
                    last = y as u32;
                }
                col_site[y * w + x] = last;
            }
            let mut next = u32::MAX;
            for y in (0..h).rev() {
                let here = col_site[y * w + x];
                if here == y as u32 {
                    next = y as u32;
                }
                let better =
                    next != u32::MAX && (here == u32::MAX || next - y as u32 <= y as u32 - here);
                if better {
                    col_site[y * w + x] = next;
                }
            }
        }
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
                while k + 1 < env.q.len() && env.z[k + 1] < x as f64 {
                    k += 1;
                }
                let q = env.q[k] as usize;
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

/// The lower envelope of parabolas `(x − q)² + f` in order of `q`, with `z[k]` where parabola
/// `k` starts to be the lowest.
struct Envelope {
    q: Vec<f64>,
    f: Vec<f64>,
    z: Vec<f64>,
}

impl Envelope {
    fn with_capacity(n: usize) -> Envelope {
        Envelope {
            q: Vec::with_capacity(n),
            f: Vec::with_capacity(n),
            z: Vec::with_capacity(n),
        }
    }

    fn clear(&mut self) {
        self.q.clear();
        self.f.clear();
        self.z.clear();
    }

    fn is_empty(&self) -> bool {
        self.q.is_empty()
    }

    fn push(&mut self, q: f64, f: f64) {
        loop {
            let Some(&qk) = self.q.last() else {
                self.q.push(q);
                self.f.push(f);
                self.z.push(f64::NEG_INFINITY);
                return;
            };
            let fk = *self.f.last().unwrap();
            // Where the new parabola meets the last one of the envelope.
            let s = ((f + q * q) - (fk + qk * qk)) / (2.0 * (q - qk));
            if s <= *self.z.last().unwrap() {
                self.q.pop();
                self.f.pop();
                self.z.pop();
            } else {
                self.q.push(q);
                self.f.push(f);
                self.z.push(s);
                return;
            }
        }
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
