//! Small image helpers: Gaussian noise, separable blur, deterministic PNG/JPEG encoding.

use anyhow::Context;
use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};
use rand::RngExt;

/// A standard normal sample (Box–Muller; two uniforms per call, deterministic per RNG state).
pub fn gaussian(rng: &mut impl rand::Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Separable Gaussian blur with standard deviation `sigma` pixels (edges clamped).
pub fn gaussian_blur(img: &[f32], w: usize, h: usize, sigma: f64) -> Vec<f32> {
    if sigma <= 0.0 {
        return img.to_vec();
    }
    let r = (3.0 * sigma).ceil() as isize;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    let mut tmp = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let xx = (x as isize + i as isize - r).clamp(0, w as isize - 1) as usize;
                acc += kv * img[y * w + xx];
            }
            tmp[y * w + x] = acc;
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let yy = (y as isize + i as isize - r).clamp(0, h as isize - 1) as usize;
                acc += kv * tmp[yy * w + x];
            }
            out[y * w + x] = acc;
        }
    }
    out
}

/// Encodes 8-bit grey pixels as PNG (fixed settings: deterministic bytes).
pub fn png_grey(pixels: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(pixels, w, h, ExtendedColorType::L8)
        .context("encoding a grey PNG")?;
    Ok(out)
}

/// Encodes 8-bit RGB pixels as JPEG at a fixed quality (deterministic bytes).
pub fn jpeg_rgb(pixels: &[u8], w: u32, h: u32, quality: u8) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    JpegEncoder::new_with_quality(&mut out, quality)
        .write_image(pixels, w, h, ExtendedColorType::Rgb8)
        .context("encoding a JPEG frame")?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gaussian_has_unit_moments() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let n = 20000;
        let xs: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }

    #[test]
    fn blur_preserves_mass_and_spreads_an_impulse() {
        let (w, h) = (21, 21);
        let mut img = vec![0f32; w * h];
        img[10 * w + 10] = 1.0;
        let b = gaussian_blur(&img, w, h, 1.5);
        let sum: f32 = b.iter().sum();
        assert!((sum - 1.0).abs() < 1e-5);
        assert!(b[10 * w + 10] < 0.1 && b[10 * w + 11] > 0.0);
        assert!((b[10 * w + 9] - b[10 * w + 11]).abs() < 1e-7);
    }

    #[test]
    fn encoders_round_trip() {
        let px: Vec<u8> = (0..64 * 32).map(|i| (i % 251) as u8).collect();
        let png = png_grey(&px, 64, 32).unwrap();
        let back = image::load_from_memory(&png).unwrap().to_luma8();
        assert_eq!(back.as_raw(), &px);
        assert_eq!(png, png_grey(&px, 64, 32).unwrap());
        let rgb: Vec<u8> = (0..64 * 32 * 3).map(|i| (i % 200) as u8).collect();
        let jpg = jpeg_rgb(&rgb, 64, 32, 90).unwrap();
        assert_eq!(image::load_from_memory(&jpg).unwrap().width(), 64);
    }
}
