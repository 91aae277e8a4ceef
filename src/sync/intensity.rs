//! Mean frame intensity, the one number per frame that flash synchronisation needs.
//!
//! Decoding is the cost, so [`mean_intensities`] decodes frames in parallel (rayon); results
//! keep the input order and sums are exact integer sums, so the output does not depend on
//! thread scheduling. Caching per frame is the engine's job (it keys each frame by its file
//! hash); this module offers the pure pieces it needs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use image::{DynamicImage, GrayImage};
use rayon::prelude::*;

/// Rec. 709 luma weights (relative luminance of linear RGB).
const LUMA: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// How pixel values encode light. A partly exposed frame is a linear mix of the lit and the
/// dark scene *in linear light*, so the mean must be taken after undoing the camera's
/// transfer curve; averaging gamma-encoded values would bend the lit fraction (about 0.17
/// frame of error at half exposure with gamma 2.2 and a 3% dark level).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Transfer {
    /// Values are proportional to light already.
    Linear,
    /// `light = (value / 255)^gamma` (video cameras are close to 2.2).
    Gamma(f64),
    /// The sRGB curve (linear toe, then exponent 2.4).
    Srgb,
}

impl Default for Transfer {
    /// A 2.2 power law: the display gamma that consumer video (sRGB / Rec. 709 encoded, as
    /// GoPro footage is) approximates, and the one `jawkit-sim` encodes with.
    fn default() -> Self {
        Transfer::Gamma(2.2)
    }
}

impl Transfer {
    /// Linear light (scaled to `[0, 255]`) of an 8-bit value.
    pub fn to_linear(self, value: u8) -> f64 {
        let v = value as f64 / 255.0;
        255.0
            * match self {
                Transfer::Linear => v,
                Transfer::Gamma(g) => v.powf(g),
                Transfer::Srgb => {
                    if v <= 0.04045 {
                        v / 12.92
                    } else {
                        ((v + 0.055) / 1.055).powf(2.4)
                    }
                }
            }
    }

    fn table(self) -> [f64; 256] {
        std::array::from_fn(|i| self.to_linear(i as u8))
    }
}

/// Fixed-point scale of the linearisation table: integer sums are exact and fast, so the mean
/// does not depend on summation order; the quantisation (2⁻¹⁶ of a grey level) is negligible.
const FIXED: f64 = 65536.0;

/// Per-channel means of the linearised values of the first `N` channels of interleaved `raw`
/// data with `stride` channels per pixel.
fn channel_means<const N: usize>(raw: &[u8], stride: usize, table: &[f64; 256]) -> [f64; N] {
    let fixed: [u64; 256] = std::array::from_fn(|i| (table[i] * FIXED).round() as u64);
    let mut sums = [0u64; N];
    for px in raw.chunks_exact(stride) {
        for c in 0..N {
            sums[c] += fixed[px[c] as usize];
        }
    }
    let n = (raw.len() / stride) as f64;
    sums.map(|s| if n == 0.0 { 0.0 } else { s as f64 / FIXED / n })
}

/// Mean linear light of an 8-bit grey image with the default [`Transfer`], in `[0, 255]`;
/// 0 for an empty image.
pub fn mean_intensity_of_image(img: &GrayImage) -> f64 {
    mean_intensity_of_image_with(img, Transfer::default())
}

/// Mean linear light of an 8-bit grey image, in `[0, 255]`.
pub fn mean_intensity_of_image_with(img: &GrayImage, transfer: Transfer) -> f64 {
    channel_means::<1>(img.as_raw(), 1, &transfer.table())[0]
}

/// Mean linear luminance of any decoded image, in `[0, 255]`: each channel is linearised, then
/// weighted with Rec. 709 luma. Images of more than 8 bits are reduced to 8 bits first.
pub fn mean_intensity_of_dynamic(img: &DynamicImage, transfer: Transfer) -> f64 {
    let table = transfer.table();
    let rgb = |raw: &[u8], stride: usize| -> f64 {
        let m = channel_means::<3>(raw, stride, &table);
        LUMA[0] * m[0] + LUMA[1] * m[1] + LUMA[2] * m[2]
    };
    match img {
        DynamicImage::ImageLuma8(g) => channel_means::<1>(g.as_raw(), 1, &table)[0],
        DynamicImage::ImageLumaA8(g) => channel_means::<1>(g.as_raw(), 2, &table)[0],
        DynamicImage::ImageRgb8(c) => rgb(c.as_raw(), 3),
        DynamicImage::ImageRgba8(c) => rgb(c.as_raw(), 4),
        other => rgb(other.to_rgb8().as_raw(), 3),
    }
}

/// Decodes an image file (PNG or JPEG) and returns its mean linear luminance in `[0, 255]`.
/// A truncated file is an error naming it: the PNG decoder fails on missing data by itself,
/// and a JPEG must end with its end-of-image marker (a JPEG decoder fills missing rows with
/// grey without complaint, which moves the mean and so the offsets).
pub fn mean_intensity(path: &Path, transfer: Transfer) -> Result<f64> {
    let bytes =
        std::fs::read(path).with_context(|| format!("cannot open frame {}", path.display()))?;
    if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) && !jpeg_is_complete(&bytes) {
        anyhow::bail!(
            "frame {}: the JPEG is truncated (no end-of-image marker): the file was cut short; copy or export it again",
            path.display()
        );
    }
    let img = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .with_context(|| format!("cannot read frame {}", path.display()))?
        .decode()
        .with_context(|| format!("cannot decode frame {}", path.display()))?;
    Ok(mean_intensity_of_dynamic(&img, transfer))
}

/// Whether JPEG bytes end with the end-of-image marker `FF D9` (trailing zero padding
/// allowed); entropy-coded data stuffs every `FF`, so only a complete file ends so. (The same
/// check as `jawkit_capture::images::jpeg_is_complete`; this crate reads frames without the
/// capture crate.)
pub fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let end = bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    bytes[..end].ends_with(&[0xFF, 0xD9])
}

/// Mean linear luminance of every frame, decoded in parallel; the result is in the order of
/// `paths`. The error names the first file (in order) that failed.
pub fn mean_intensities(paths: &[PathBuf], transfer: Transfer) -> Result<Vec<f64>> {
    paths
        .par_iter()
        .map(|p| mean_intensity(p, transfer))
        .collect::<Vec<_>>()
        .into_iter()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{Luma, Rgb, RgbImage};

    #[test]
    fn a_truncated_jpeg_frame_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let img = GrayImage::from_fn(64, 48, |x, y| Luma([((x * 7 + y * 3) % 200) as u8 + 30]));
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Jpeg,
        )
        .unwrap();
        let whole = dir.path().join("000000.jpg");
        std::fs::write(&whole, &bytes).unwrap();
        assert!(mean_intensity(&whole, Transfer::Gamma(2.2)).is_ok());
        let cut = dir.path().join("000001.jpg");
        std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
        let e = format!(
            "{:#}",
            mean_intensity(&cut, Transfer::Gamma(2.2)).unwrap_err()
        );
        assert!(e.contains("000001.jpg") && e.contains("truncated"), "{e}");
        let e = format!(
            "{:#}",
            mean_intensities(&[whole, cut], Transfer::Gamma(2.2)).unwrap_err()
        );
        assert!(e.contains("000001.jpg"), "{e}");
    }

    #[test]
    fn linear_grey_mean_is_exact() {
        let mut g = GrayImage::from_pixel(4, 2, Luma([10]));
        g.put_pixel(0, 0, Luma([90]));
        assert!((mean_intensity_of_image_with(&g, Transfer::Linear) - 20.0).abs() < 1e-4);
        assert_eq!(mean_intensity_of_image(&GrayImage::new(0, 0)), 0.0);
    }

    #[test]
    fn transfer_curves_known_values() {
        for t in [Transfer::Linear, Transfer::Gamma(2.2), Transfer::Srgb] {
            assert_eq!(t.to_linear(0), 0.0);
            assert!((t.to_linear(255) - 255.0).abs() < 1e-12);
        }
        assert!(
            (Transfer::Gamma(2.2).to_linear(128) - 255.0 * (128.0f64 / 255.0).powf(2.2)).abs()
                < 1e-12
        );
        // sRGB mid grey 0.5 → 0.214041.
        let v = Transfer::Srgb.to_linear(128) / 255.0;
        assert!(
            (v - ((128.0 / 255.0 + 0.055) / 1.055f64).powf(2.4)).abs() < 1e-12
                && (v - 0.2158).abs() < 1e-3
        );
        assert!((Transfer::Srgb.to_linear(10) - 10.0 / 12.92).abs() < 1e-12);
    }

    #[test]
    fn half_exposed_frame_is_half_way_in_linear_light() {
        // Lit scene linear 0.8, dark 0.03 · 0.8; a frame lit half of its exposure is the mean.
        let enc = |lin: f64| (lin.powf(1.0 / 2.2) * 255.0).round() as u8;
        let (lit, dark) = (0.8, 0.024);
        let half = 0.5 * (lit + dark);
        let m = |v: f64| mean_intensity_of_image(&GrayImage::from_pixel(4, 4, Luma([enc(v)])));
        let f = (m(half) - m(dark)) / (m(lit) - m(dark));
        assert!((f - 0.5).abs() < 0.01, "lit fraction {f}");
        // Without linearisation the fraction is badly bent.
        let raw = |v: f64| enc(v) as f64;
        let f_raw = (raw(half) - raw(dark)) / (raw(lit) - raw(dark));
        assert!(f_raw > 0.6, "{f_raw}");
    }

    #[test]
    fn colour_mean_uses_luma_weights() {
        let mut rgb = RgbImage::from_pixel(3, 3, Rgb([200, 100, 50]));
        rgb.put_pixel(1, 1, Rgb([0, 255, 0]));
        let img = DynamicImage::ImageRgb8(rgb);
        let m = mean_intensity_of_dynamic(&img, Transfer::Linear);
        let expect =
            (8.0 * (0.2126 * 200.0 + 0.7152 * 100.0 + 0.0722 * 50.0) + 0.7152 * 255.0) / 9.0;
        assert!((m - expect).abs() < 1e-4);
        let g = mean_intensity_of_dynamic(&img, Transfer::Gamma(2.2));
        let t = Transfer::Gamma(2.2);
        let expect = (8.0
            * (0.2126 * t.to_linear(200) + 0.7152 * t.to_linear(100) + 0.0722 * t.to_linear(50))
            + 0.7152 * 255.0)
            / 9.0;
        assert!((g - expect).abs() < 1e-4);
    }

    #[test]
    fn parallel_loader_keeps_order_and_names_bad_file() {
        let dir = tempfile::tempdir().unwrap();
        let paths: Vec<PathBuf> = (0..12u8)
            .map(|i| {
                let p = dir.path().join(format!("{i:06}.png"));
                GrayImage::from_pixel(8, 8, Luma([i * 10]))
                    .save(&p)
                    .unwrap();
                p
            })
            .collect();
        let m = mean_intensities(&paths, Transfer::Linear).unwrap();
        for (i, v) in m.iter().enumerate() {
            assert!((v - i as f64 * 10.0).abs() < 1e-4, "{i}: {v}");
        }
        let bad = dir.path().join("000005.png");
        std::fs::write(&bad, b"nope").unwrap();
        let err = format!(
            "{:#}",
            mean_intensities(&paths, Transfer::Linear).unwrap_err()
        );
        assert!(err.contains("000005.png"), "{err}");
    }
}
