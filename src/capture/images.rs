//! Loading the images of a capture: masks as bitmaps, frames as grey images, and headers only
//! (size and pixel type) for fast validation of thousands of files.

use std::path::Path;

use anyhow::{Context, Result, bail};
use image::{
    ColorType, DynamicImage, GrayImage, ImageBuffer, ImageDecoder, ImageFormat, ImageReader, Luma,
};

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

/// Decodes a whole image, refusing a truncated one: the PNG decoder fails on missing data by
/// itself, but a JPEG decoder fills the missing rows with grey without complaint, so a JPEG
/// must end with its end-of-image marker ([`jpeg_is_complete`]).
fn open_image(path: &Path) -> Result<DynamicImage> {
    let bytes =
        std::fs::read(path).with_context(|| format!("cannot open image {}", path.display()))?;
    let reader = ImageReader::new(std::io::Cursor::new(&bytes))
        .with_guessed_format()
        .with_context(|| format!("cannot read image {}", path.display()))?;
    if reader.format() == Some(ImageFormat::Jpeg) && !jpeg_is_complete(&bytes) {
        bail!(
            "{}: the JPEG is truncated (no end-of-image marker): the file was cut short; copy or export it again",
            path.display()
        );
    }
    reader
        .decode()
        .with_context(|| format!("cannot decode image {}", path.display()))
}

/// Whether JPEG bytes end with the end-of-image marker `FF D9` (trailing zero padding
/// allowed). Inside the entropy-coded data every `FF` byte is stuffed (`FF 00`), so the marker
/// cannot appear there by chance; a file cut short lacks it.
pub fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let end = bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    bytes[..end].ends_with(&[0xFF, 0xD9])
}

/// Checks a mask file fully: PNG content (a lossless format; JPEG bytes named `.png` are
/// refused, since lossy compression moves the mask's edges) and every pixel decodable.
pub fn check_mask(path: &Path) -> Result<Mask> {
    let bytes = read_png(path)?;
    let img = image::load_from_memory_with_format(&bytes, ImageFormat::Png)
        .with_context(|| undecodable(path))?;
    Ok(Mask::from_image(&img))
}

/// [`check_mask`] for validating thousands of masks: the same checks (PNG content, every pixel
/// decodable), decoding into `buf` (reused from one call to the next, so no fresh buffer is
/// allocated and page-faulted per mask) and returning the header instead of a [`Mask`].
pub fn check_mask_into(path: &Path, buf: &mut Vec<u8>) -> Result<ImageHeader> {
    let bytes = read_png(path)?;
    let decoder = image::codecs::png::PngDecoder::new(std::io::Cursor::new(&bytes))
        .with_context(|| undecodable(path))?;
    let (width, height) = decoder.dimensions();
    let color = decoder.color_type();
    buf.resize(decoder.total_bytes() as usize, 0);
    decoder.read_image(buf).with_context(|| undecodable(path))?;
    Ok(ImageHeader {
        width,
        height,
        color,
    })
}

/// A mask file's bytes, refused unless they are PNG (by content, not by name).
fn read_png(path: &Path) -> Result<Vec<u8>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot open {}", path.display()))?;
    let format = image::guess_format(&bytes).ok();
    if format != Some(ImageFormat::Png) {
        let what = format.map_or("not an image".to_string(), |f| format!("{f:?} data"));
        bail!(
            "{}: the mask is {what}, not PNG: save masks as lossless PNG (8-bit grey or RGBA); a JPEG's compression moves the mask's edges",
            path.display()
        );
    }
    Ok(bytes)
}

/// The error of a PNG mask that does not decode.
fn undecodable(path: &Path) -> String {
    format!(
        "{}: the PNG cannot be decoded (truncated or damaged): export the mask again",
        path.display()
    )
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

    fn encoded(img: &GrayImage, format: image::ImageFormat) -> Vec<u8> {
        let mut bytes = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut bytes), format)
            .unwrap();
        bytes
    }

    #[test]
    fn a_truncated_jpeg_is_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let img = GrayImage::from_fn(40, 30, |x, y| Luma([(x * 5 + y * 2) as u8]));
        let bytes = encoded(&img, image::ImageFormat::Jpeg);
        assert!(jpeg_is_complete(&bytes));
        let p = dir.path().join("000004.jpg");
        std::fs::write(&p, &bytes[..bytes.len() / 3]).unwrap();
        let e = format!("{:#}", load_gray_f32(&p).unwrap_err());
        assert!(e.contains("000004.jpg") && e.contains("truncated"), "{e}");
        let mut padded = bytes.clone();
        padded.extend([0, 0, 0]);
        assert!(
            jpeg_is_complete(&padded),
            "zero padding after the marker is allowed"
        );
    }

    #[test]
    fn masks_are_decoded_in_full_and_must_be_png() {
        let dir = tempfile::tempdir().unwrap();
        let img = GrayImage::from_fn(64, 48, |x, y| {
            Luma([if (x + y) % 3 == 0 { 255 } else { 0 }])
        });
        let png_bytes = encoded(&img, image::ImageFormat::Png);
        let ok = dir.path().join("ok.png");
        std::fs::write(&ok, &png_bytes).unwrap();
        assert_eq!(
            check_mask(&ok).unwrap().count(),
            Mask::from_image(&img.into()).count()
        );
        let half = dir.path().join("half.png");
        std::fs::write(&half, &png_bytes[..png_bytes.len() / 2]).unwrap();
        assert!(read_header(&half).is_ok(), "the header alone is intact");
        let e = format!("{:#}", check_mask(&half).unwrap_err());
        assert!(
            e.contains("half.png") && e.contains("cannot be decoded"),
            "{e}"
        );
        // The validator's form: the same verdicts, the header, the buffer reused.
        let mut buf = Vec::new();
        let h = check_mask_into(&ok, &mut buf).unwrap();
        assert_eq!((h.width, h.height, h.color), (64, 48, ColorType::L8));
        assert_eq!(buf.len(), 64 * 48);
        let e = format!("{:#}", check_mask_into(&half, &mut buf).unwrap_err());
        assert!(
            e.contains("half.png") && e.contains("cannot be decoded"),
            "{e}"
        );
        let jpeg = dir.path().join("lossy.png");
        let grey = GrayImage::from_pixel(64, 48, Luma([200]));
        std::fs::write(&jpeg, encoded(&grey, image::ImageFormat::Jpeg)).unwrap();
        let e = format!("{:#}", check_mask(&jpeg).unwrap_err());
        assert!(
            e.contains("lossy.png") && e.contains("Jpeg data, not PNG"),
            "{e}"
        );
        let e = format!("{:#}", check_mask_into(&jpeg, &mut buf).unwrap_err());
        assert!(e.contains("Jpeg data, not PNG"), "{e}");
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
