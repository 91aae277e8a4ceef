//! Measures the parallel mean-intensity loader: writes synthetic colour frames (a gradient with
//! noise, PNG and JPEG) into a temporary folder, then times `mean_intensities` over them.
//!
//! `cargo run -p jawkit-sync --example intensity_speed -- [FRAMES] [WIDTH] [HEIGHT]`

use std::path::PathBuf;
use std::time::Instant;

use image::{Rgb, RgbImage};
use rand::{RngExt, SeedableRng};

fn main() -> anyhow::Result<()> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let frames = args.first().copied().unwrap_or(833);
    let (w, h) = (
        args.get(1).copied().unwrap_or(640) as u32,
        args.get(2).copied().unwrap_or(360) as u32,
    );
    let dir = tempfile::tempdir()?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let base = RgbImage::from_fn(w, h, |x, y| {
        let v = (60 + (x * 120 / w) + (y * 60 / h)) as u8;
        Rgb([v, v.saturating_sub(20), v / 2])
    });
    let mut pngs: Vec<PathBuf> = Vec::new();
    let mut jpgs: Vec<PathBuf> = Vec::new();
    let t = Instant::now();
    for i in 0..frames {
        let mut img = base.clone();
        for p in img.pixels_mut() {
            let n: i16 = rng.random_range(-4..=4);
            p.0 = p.0.map(|c| (c as i16 + n).clamp(0, 255) as u8);
        }
        let png = dir.path().join(format!("{i:06}.png"));
        let jpg = dir.path().join(format!("{i:06}.jpg"));
        img.save(&png)?;
        image::codecs::jpeg::JpegEncoder::new_with_quality(std::fs::File::create(&jpg)?, 90)
            .encode_image(&img)?;
        pngs.push(png);
        jpgs.push(jpg);
    }
    eprintln!(
        "wrote {frames} frames of {w}x{h} (png + jpg) in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    for (name, paths) in [("png", &pngs), ("jpg", &jpgs)] {
        let t = Instant::now();
        let decoded: Vec<_> = paths.iter().map(image::open).collect::<Result<_, _>>()?;
        let decode_only = t.elapsed().as_secs_f64();
        let t = Instant::now();
        for img in &decoded {
            std::hint::black_box(jawkit_sync::mean_intensity_of_dynamic(
                img,
                jawkit_sync::Transfer::default(),
            ));
        }
        let mean_only = t.elapsed().as_secs_f64();
        drop(decoded);
        println!(
            "  {name}: decode alone, 1 thread: {:.2} ms/frame; mean of decoded: {:.2} ms/frame",
            1000.0 * decode_only / frames as f64,
            1000.0 * mean_only / frames as f64
        );
        let t = Instant::now();
        let m = jawkit_sync::mean_intensities(paths, jawkit_sync::Transfer::default())?;
        let s = t.elapsed().as_secs_f64();
        println!(
            "mean intensity of {frames} {name} frames {w}x{h}: {s:.2} s ({:.2} ms/frame, {} threads), first {:.2}",
            1000.0 * s / frames as f64,
            rayon::current_num_threads(),
            m[0]
        );
    }
    Ok(())
}
