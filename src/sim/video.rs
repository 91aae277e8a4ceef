//! Video frame encoding: a linear rendered view through a display gamma with sensor noise,
//! into a JPEG of fixed quality (deterministic bytes).

use crate::JPEG_QUALITY;
use crate::image_ops;
use crate::render::View;
use anyhow::Result;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A table of standard normal samples for fast per-pixel sensor noise (built once,
/// deterministically).
fn normal_table() -> &'static [f32; 4096] {
    static TABLE: std::sync::OnceLock<[f32; 4096]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(0x6a61_776b_6974);
        let mut t = [0f32; 4096];
        t.iter_mut()
            .for_each(|v| *v = image_ops::gaussian(&mut rng) as f32);
        t
    })
}

/// sRGB-like display gamma (1/2.2) as a table over u = sqrt(linear value) in [0, 1].
fn gamma_table() -> &'static [f32; 4096] {
    static TABLE: std::sync::OnceLock<[f32; 4096]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0f32; 4096];
        t.iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v = ((i as f64 / 4095.0).powf(2.0 / 2.2) * 255.0) as f32);
        t
    })
}

/// Gamma-encodes a linear view with sensor noise of `sensor` grey levels (scaled from 0.6 in
/// the dark to 1 in white) into a JPEG frame.
pub(crate) fn encode_video(view: &View, sensor: f64, rng: &mut ChaCha8Rng) -> Result<Vec<u8>> {
    let table = normal_table();
    let gamma = gamma_table();
    let mut out = Vec::with_capacity(view.rgb.len() * 3);
    for px in &view.rgb {
        let r = rng.next_u64();
        for (ch, &v) in px.iter().enumerate() {
            // Index by sqrt(v): fine steps near black, where the gamma curve is steep.
            let u = v.clamp(0.0, 1.0).sqrt();
            let g = gamma[(u * 4095.0).round() as usize];
            let sigma = sensor as f32 * (0.6 + 0.4 * (g / 255.0).sqrt());
            let z = table[((r >> (ch * 12)) & 4095) as usize];
            out.push((g + sigma * z).round().clamp(0.0, 255.0) as u8);
        }
    }
    image_ops::jpeg_rgb(&out, view.width, view.height, JPEG_QUALITY)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_table_is_the_display_curve() {
        let g = gamma_table();
        assert_eq!(g[0], 0.0);
        assert!((g[4095] - 255.0).abs() < 1e-3);
        // u = sqrt(v): v = 0.25 at u = 0.5, shown at 255 · 0.25^(1/2.2).
        let want = 255.0 * 0.25f64.powf(1.0 / 2.2);
        let got = g[(0.5f64 * 4095.0).round() as usize] as f64;
        assert!((got - want).abs() < 0.1, "{got} vs {want}");
    }

    #[test]
    fn normal_table_has_unit_variance() {
        let t = normal_table();
        let mean = t.iter().map(|&v| v as f64).sum::<f64>() / 4096.0;
        let var = t.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / 4096.0;
        assert!(
            mean.abs() < 0.05 && (var - 1.0).abs() < 0.07,
            "{mean} {var}"
        );
    }
}
