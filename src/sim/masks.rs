//! Segmentation imperfections added to the rendered silhouettes, as a real rotoscoped mask
//! would have them: a few pixels of wavy boundary noise, occasional blobs added or bitten out.

use rand::RngExt;

/// Moves the mask boundary by a smooth random displacement field of amplitude `amp` pixels
/// (two plane waves per axis, wavelengths 12–40 px × `scale`), sampling the clean mask at the
/// displaced position. Interior and exterior far from the boundary are unchanged.
pub fn wobble(
    mask: &[bool],
    w: usize,
    h: usize,
    amp: f64,
    scale: f64,
    rng: &mut impl rand::Rng,
) -> Vec<bool> {
    if amp <= 0.0 {
        return mask.to_vec();
    }
    let mut waves = [[0f64; 4]; 4]; // per wave: kx, ky, phase, weight
    for wv in waves.iter_mut() {
        let len = rng.random_range(12.0..40.0) * scale;
        let ang: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let k = std::f64::consts::TAU / len;
        *wv = [
            k * ang.cos(),
            k * ang.sin(),
            rng.random_range(0.0..std::f64::consts::TAU),
            rng.random_range(0.5..1.0),
        ];
    }
    // Only pixels within reach of a mask pixel can change.
    let Some((x0, y0, x1, y1)) = bbox(mask, w, h) else {
        return mask.to_vec();
    };
    let r = amp.ceil() as usize + 1;
    let (x0, y0, x1, y1) = (
        x0.saturating_sub(r),
        y0.saturating_sub(r),
        (x1 + r).min(w - 1),
        (y1 + r).min(h - 1),
    );
    let mut out = mask.to_vec();
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (fx, fy) = (x as f64, y as f64);
            let f = |wv: &[f64; 4]| wv[3] * (wv[0] * fx + wv[1] * fy + wv[2]).sin();
            let dx = amp * 0.5 * (f(&waves[0]) + f(&waves[1]));
            let dy = amp * 0.5 * (f(&waves[2]) + f(&waves[3]));
            let sx = (fx + dx).round().clamp(0.0, w as f64 - 1.0) as usize;
            let sy = (fy + dy).round().clamp(0.0, h as f64 - 1.0) as usize;
            out[y * w + x] = mask[sy * w + sx];
        }
    }
    out
}

/// Bounding box `(x0, y0, x1, y1)` (inclusive) of the set pixels.
pub fn bbox(mask: &[bool], w: usize, h: usize) -> Option<(usize, usize, usize, usize)> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for y in 0..h {
        for x in 0..w {
            if mask[y * w + x] {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
        }
    }
    (x0 != usize::MAX).then_some((x0, y0, x1, y1))
}

/// A segmentation error: an elliptic blob of radius 2–7 px × `scale`, centred on a random
/// boundary pixel, either added to (`add`) or removed from the mask. Returns whether a blob
/// was placed (not when the mask is empty).
pub fn blob(
    mask: &mut [bool],
    w: usize,
    h: usize,
    add: bool,
    scale: f64,
    rng: &mut impl rand::Rng,
) -> bool {
    let mut boundary = Vec::new();
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let i = y * w + x;
            if mask[i] && (!mask[i - 1] || !mask[i + 1] || !mask[i - w] || !mask[i + w]) {
                boundary.push((x, y));
            }
        }
    }
    if boundary.is_empty() {
        return false;
    }
    let (cx, cy) = boundary[rng.random_range(0..boundary.len())];
    let rx = rng.random_range(2.0..7.0) * scale;
    let ry = rng.random_range(2.0..7.0) * scale;
    let (xa, xb) = (
        (cx as f64 - rx).floor().max(0.0) as usize,
        ((cx as f64 + rx).ceil() as usize).min(w - 1),
    );
    let (ya, yb) = (
        (cy as f64 - ry).floor().max(0.0) as usize,
        ((cy as f64 + ry).ceil() as usize).min(h - 1),
    );
    for y in ya..=yb {
        for x in xa..=xb {
            let u = (x as f64 - cx as f64) / rx;
            let v = (y as f64 - cy as f64) / ry;
            if u * u + v * v <= 1.0 {
                mask[y * w + x] = add;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn disc(w: usize, h: usize, r: f64) -> Vec<bool> {
        (0..w * h)
            .map(|i| {
                let (x, y) = (
                    (i % w) as f64 - w as f64 / 2.0,
                    (i / w) as f64 - h as f64 / 2.0,
                );
                x * x + y * y <= r * r
            })
            .collect()
    }

    #[test]
    fn wobble_changes_only_a_thin_band() {
        let (w, h) = (120, 100);
        let m = disc(w, h, 30.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let n = wobble(&m, w, h, 2.0, 1.0, &mut rng);
        let changed: Vec<usize> = (0..w * h).filter(|&i| m[i] != n[i]).collect();
        assert!(!changed.is_empty());
        for &i in &changed {
            let (x, y) = ((i % w) as f64 - 60.0, (i / w) as f64 - 50.0);
            let r = (x * x + y * y).sqrt();
            assert!((r - 30.0).abs() <= 3.5, "pixel at radius {r} changed");
        }
        let area = |v: &[bool]| v.iter().filter(|&&b| b).count() as f64;
        assert!((area(&n) / area(&m) - 1.0).abs() < 0.1);
    }

    #[test]
    fn blobs_add_and_remove() {
        let (w, h) = (120, 100);
        let m = disc(w, h, 30.0);
        let area = |v: &[bool]| v.iter().filter(|&&b| b).count();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut a = m.clone();
        assert!(blob(&mut a, w, h, true, 1.0, &mut rng));
        assert!(area(&a) > area(&m));
        let mut b = m.clone();
        assert!(blob(&mut b, w, h, false, 1.0, &mut rng));
        assert!(area(&b) < area(&m));
        let mut e = vec![false; w * h];
        assert!(!blob(&mut e, w, h, true, 1.0, &mut rng));
    }
}
