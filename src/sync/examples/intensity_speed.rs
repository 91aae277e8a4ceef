//! Measures synchronisation's frame read (decode + mean intensity) for PNG, JPEG and MP4 the
//! same way: writes synthetic colour frames (a gradient with noise) as PNG and JPEG into a
//! temporary folder and encodes the JPEGs into an MP4 as `jawkit simulate --video mp4` does
//! (libx264, crf 18); then reads each on one thread, in the stage's code path (a frame file
//! by `mean_intensity`; the MP4 in chunks of 64 frames decoded by ffmpeg,
//! `jawkit_capture::video_file`, one decoder thread), and reports frames per CPU-second: the
//! CPU time of this process and of its ffmpeg children together (`/proc/self/stat`), which a
//! loaded machine does not inflate as it does wall time. Wall time and the stage's parallel
//! loader for frame files are printed too.
//!
//! `cargo run --release -p jawkit-sync --example intensity_speed -- [FRAMES] [WIDTH] [HEIGHT]`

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
        let (t, cpu0) = (Instant::now(), cpu_seconds()?);
        let mut first = None;
        for p in paths.iter() {
            let m = jawkit_sync::mean_intensity(p, jawkit_sync::Transfer::default())?;
            first.get_or_insert(m);
        }
        let (wall, cpu) = (t.elapsed().as_secs_f64(), cpu_seconds()? - cpu0);
        report(name, frames, w, h, wall, cpu, first.unwrap_or(0.0));
        let t = Instant::now();
        jawkit_sync::mean_intensities(paths, jawkit_sync::Transfer::default())?;
        println!(
            "  {name}, the stage's parallel loader ({} threads): {:.1} frames/s wall",
            rayon::current_num_threads(),
            frames as f64 / t.elapsed().as_secs_f64()
        );
    }
    mp4_rate(dir.path(), frames, w, h)
}

/// Encodes the JPEG frames of `dir` into `dir/v.mp4` and times decoding it with the means.
fn mp4_rate(dir: &std::path::Path, frames: usize, w: u32, h: u32) -> anyhow::Result<()> {
    let mp4 = dir.join("v.mp4");
    let o = jawkit_capture::video_file::tool("ffmpeg")
        .args(["-y", "-framerate", "24", "-i"])
        .arg(dir.join("%06d.jpg"))
        .args([
            "-c:v", "libx264", "-crf", "18", "-pix_fmt", "yuv420p", "-g", "24",
        ])
        .arg(&mp4)
        .output()?;
    anyhow::ensure!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = jawkit_capture::video_file::probe(&mp4)?;
    let (t, cpu0) = (Instant::now(), cpu_seconds()?);
    let mut first = None;
    for start in (0..s.frames).step_by(64) {
        let n = 64.min(s.frames - start);
        jawkit_capture::video_file::decode_frames(&mp4, &s, start, n, |_, img| {
            let m = jawkit_sync::mean_intensity_of_dynamic(&img, jawkit_sync::Transfer::default());
            first.get_or_insert(m);
            Ok(())
        })?;
    }
    let (wall, cpu) = (t.elapsed().as_secs_f64(), cpu_seconds()? - cpu0);
    report("mp4", frames, w, h, wall, cpu, first.unwrap_or(0.0));
    Ok(())
}

/// One line per format: the rate per CPU-second (the comparable figure) and per wall second.
fn report(name: &str, frames: usize, w: u32, h: u32, wall: f64, cpu: f64, first: f64) {
    println!(
        "{name} {w}x{h}, {frames} frames, decode + mean on one thread: {:.1} frames per CPU-s ({:.2} CPU-ms/frame), {:.1} frames/s wall; first mean {first:.2}",
        frames as f64 / cpu,
        1000.0 * cpu / frames as f64,
        frames as f64 / wall
    );
}

/// CPU seconds of this process and of its children that have ended (`/proc/self/stat`).
fn cpu_seconds() -> anyhow::Result<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat")?;
    let after = &stat[stat.rfind(')').unwrap_or(0) + 2..];
    let f: Vec<f64> = after
        .split_whitespace()
        .skip(11)
        .take(4)
        .map(|v| v.parse().unwrap_or(0.0))
        .collect();
    Ok(f.iter().sum::<f64>() / 100.0) // utime stime cutime cstime, in ticks of 1/100 s
}
