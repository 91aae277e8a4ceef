//! Loading the images of a capture: masks as bitmaps, frames as grey images, and headers only
//! (size and pixel type) for fast validation of thousands of files.

use std::path::Path;

use anyhow::{Context, Result, bail};
use image::{ColorType, DynamicImage, GrayImage, ImageBuffer, ImageDecoder, ImageReader, Luma};

/// A grey image with `f32` values in `[0, 1]` (row-major, `width * height` values).
pub type GrayF32Image = ImageBuffer<Luma<f32>, Vec<f32>>;

/// A teeth mask: `true` where the pixel is teeth (grey value or alpha non-zero).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major bits, `width * height` of them.
    pub bits: Vec<bool>,
}

impl Mask {
    /// Whether pixel `(x, y)` is teeth; `false` outside the image.
    pub fn get(&self, x: i64, y: i64) -> bool {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return false;
        }
        self.bits[(y as usize) * self.width as usize + x as usize]
    }

    /// Number of teeth pixels.
    pub fn count(&self) -> usize {
        self.bits.iter().filter(|&&b| b).count()
    }

    /// The mask as bytes, 1 for teeth and 0 elsewhere.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.bits.iter().map(|&b| b as u8).collect()
    }

    /// A mask from a decoded image, following the contract: for images with alpha, a pixel is
    /// teeth where alpha is non-zero; otherwise where the grey value is non-zero.
    pub fn from_image(img: &DynamicImage) -> Mask {
        let (width, height) = (img.width(), img.height());
        let bits = match img {
            DynamicImage::ImageLuma8(g) => g.as_raw().iter().map(|&v| v != 0).collect(),
            DynamicImage::ImageLumaA8(g) => g.as_raw().chunks_exact(2).map(|p| p[1] != 0).collect(),
            DynamicImage::ImageRgba8(g) => g.as_raw().chunks_exact(4).map(|p| p[3] != 0).collect(),
            other if other.color().has_alpha() => {
                other.to_rgba16().pixels().map(|p| p.0[3] != 0).collect()
            }
            other => other.to_luma16().as_raw().iter().map(|&v| v != 0).collect(),
        };
        Mask {
            width,
            height,
            bits,
        }
    }
}

/// Loads a mask PNG; errors name the file.
pub fn load_mask(path: &Path) -> Result<Mask> {
    let img = open_image(path)?;
    Ok(Mask::from_image(&img))
}

/// Loads any frame or shot as 8-bit grey (colour converted with Rec. 709 luma weights).
pub fn load_gray8(path: &Path) -> Result<GrayImage> {
    Ok(open_image(path)?.into_luma8())
}

/// Loads any frame or shot as grey `f32` in `[0, 1]`.
pub fn load_gray_f32(path: &Path) -> Result<GrayF32Image> {
    Ok(open_image(path)?.to_luma32f())
}

fn open_image(path: &Path) -> Result<DynamicImage> {
    ImageReader::open(path)
        .with_context(|| format!("cannot open image {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read image {}", path.display()))?
        .decode()
        .with_context(|| format!("cannot decode image {}", path.display()))
}

/// Width, height and pixel type of an image, read from its header only (no pixel decoding).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageHeader {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixel layout as the decoder reports it.
    pub color: ColorType,
}

/// Reads an image header (PNG or JPEG; the format is guessed from the content, not the name).
pub fn read_header(path: &Path) -> Result<ImageHeader> {
    let reader = ImageReader::open(path)
        .with_context(|| format!("cannot open {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read {}", path.display()))?;
    if reader.format().is_none() {
        bail!(
            "{} is neither PNG nor JPEG (unrecognised content)",
            path.display()
        );
    }
    let decoder = reader
        .into_decoder()
        .with_context(|| format!("{}: unreadable image header", path.display()))?;
    let (width, height) = decoder.dimensions();
    Ok(ImageHeader {
        width,
        height,
        color: decoder.color_type(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{LumaA, Rgba, RgbaImage};

    #[test]
    fn grey_mask_nonzero_is_teeth() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.png");
        let mut g = GrayImage::new(4, 3);
        g.put_pixel(1, 2, Luma([255]));
        g.put_pixel(3, 0, Luma([1]));
        g.save(&p).unwrap();
        let m = load_mask(&p).unwrap();
        assert_eq!((m.width, m.height), (4, 3));
        assert_eq!(m.count(), 2);
        assert!(m.get(1, 2) && m.get(3, 0) && !m.get(0, 0) && !m.get(-1, 0) && !m.get(4, 0));
        assert_eq!(m.to_bytes().iter().map(|&b| b as usize).sum::<usize>(), 2);
        let h = read_header(&p).unwrap();
        assert_eq!((h.width, h.height, h.color), (4, 3, ColorType::L8));
    }

    #[test]
    fn rgba_and_grey_alpha_masks_use_alpha() {
        let mut rgba = RgbaImage::new(2, 2);
        rgba.put_pixel(0, 0, Rgba([255, 255, 255, 0])); // white but transparent: not teeth
        rgba.put_pixel(1, 1, Rgba([0, 0, 0, 200])); // black but opaque: teeth
        let m = Mask::from_image(&DynamicImage::ImageRgba8(rgba));
        assert_eq!(m.bits, vec![false, false, false, true]);
        let mut la = ImageBuffer::<LumaA<u8>, Vec<u8>>::new(2, 1);
        la.put_pixel(0, 0, LumaA([0, 9]));
        let m = Mask::from_image(&DynamicImage::ImageLumaA8(la));
        assert_eq!(m.bits, vec![true, false]);
    }

    #[test]
    fn grey_f32_is_scaled_to_unit_range() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.png");
        let mut g = GrayImage::new(2, 1);
        g.put_pixel(0, 0, Luma([255]));
        g.put_pixel(1, 0, Luma([51]));
        g.save(&p).unwrap();
        let f = load_gray_f32(&p).unwrap();
        assert!((f.get_pixel(0, 0).0[0] - 1.0).abs() < 1e-6);
        assert!((f.get_pixel(1, 0).0[0] - 0.2).abs() < 1e-6);
        assert_eq!(load_gray8(&p).unwrap().get_pixel(1, 0).0[0], 51);
    }

    #[test]
    fn non_image_header_error_names_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("000000.png");
        std::fs::write(&p, b"not an image").unwrap();
        let err = format!("{:#}", read_header(&p).unwrap_err());
        assert!(err.contains("000000.png"), "{err}");
    }
}
