//! Synchronises the cameras of a capture folder from its video (frame folders or video files,
//! `video/<cam>.mp4`) and, where `truth/sync.yaml` exists, compares with the truth (continuous
//! offsets, relative to `cameras[0]`).
//!
//! `cargo run -p jawkit-sync --example sync_folder -- CAPTURE_DIR [linear|srgb]` (the optional
//! second argument replaces the default gamma-2.2 linearisation, to see its effect).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use jawkit_sync::{FlashParams, Transfer, mean_intensities, offsets_with_reference};

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: sync_folder CAPTURE_DIR"))?;
    let capture = jawkit_capture::Capture::open(&dir)?;
    let transfer = match std::env::args().nth(2).as_deref() {
        None => Transfer::default(),
        Some("linear") => Transfer::Linear,
        Some("srgb") => Transfer::Srgb,
        Some(other) => anyhow::bail!("unknown transfer `{other}`: use linear or srgb"),
    };
    let t = Instant::now();
    let mut series = BTreeMap::new();
    let mut frames = 0;
    for cam in capture.cameras() {
        let files = capture.video_files(cam);
        frames += files.len();
        let means = match files.first() {
            Some(f) if jawkit_capture::is_video_file(&f.path) => {
                video_means(&capture.path(&f.path), transfer)?
            }
            _ => {
                let paths: Vec<PathBuf> = files.iter().map(|f| capture.path(&f.path)).collect();
                mean_intensities(&paths, transfer)?
            }
        };
        series.insert(cam.clone(), means);
    }
    let t_read = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let reference = &capture.cameras()[0];
    let result = offsets_with_reference(&series, reference, &FlashParams::default())?;
    let t_sync = t.elapsed().as_secs_f64();
    println!(
        "read {frames} frames in {t_read:.2} s; matched flashes in {:.3} ms",
        t_sync * 1000.0
    );
    for cam in capture.cameras() {
        let f: Vec<String> = result.flashes[cam]
            .iter()
            .map(|f| format!("[{:.3}, {:.3})", f.drop, f.rise))
            .collect();
        println!(
            "{cam}: offset {} subframe {:+.4} (flashes {}, residual {:.4})",
            result.offsets[cam],
            result.subframe[cam],
            f.join(" "),
            result.residual[cam]
        );
    }
    if let Some(truth) = capture.load_truth()? {
        let (r0, t0) = (
            result.continuous_offset(reference).unwrap(),
            truth.sync.continuous_offset(reference).unwrap(),
        );
        let exact = capture
            .cameras()
            .iter()
            .all(|c| result.offsets[c] == truth.sync.offsets[c]);
        let worst = capture
            .cameras()
            .iter()
            .map(|c| {
                let est = result.continuous_offset(c).unwrap() - r0;
                let tru = truth.sync.continuous_offset(c).unwrap() - t0;
                (est - tru).abs()
            })
            .fold(0.0f64, f64::max);
        println!("vs truth: offsets_exact {exact}, subframe_err_max {worst:.4} frames");
    }
    Ok(())
}

/// The mean intensity of every frame of a video file (`video/<cam>.mp4`), decoded by ffmpeg
/// in one pass (`jawkit_capture::video_file`).
fn video_means(path: &std::path::Path, transfer: Transfer) -> anyhow::Result<Vec<f64>> {
    use jawkit_capture::video_file;
    let stream = video_file::probe(path)?;
    let mut means = Vec::with_capacity(stream.frames as usize);
    video_file::decode_frames(path, &stream, 0, stream.frames, |_, img| {
        means.push(jawkit_sync::mean_intensity_of_dynamic(&img, transfer));
        Ok(())
    })?;
    Ok(means)
}
