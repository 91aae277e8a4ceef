//! Times the wgpu silhouette counter on a ~20k-triangle mesh at 940x480: one call with 3 views,
//! and repeated calls of one view each.
//!
//! `cargo run --release -p jawkit-render --features wgpu --example gpu_bench [-- ITERATIONS]`;
//! `WGPU_BACKEND=vulkan|gl` picks the backend, `XDG_RUNTIME_DIR=/tmp` silences Mesa.

use std::time::Instant;

use jawkit_render::gpu::WgpuRasteriser;
use jawkit_render::{Mask, ProjectedMesh, Rasteriser, View};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const WIDTH: u32 = 940;
const HEIGHT: u32 = 480;
/// Grid cells per side: 2 * 100 * 100 = 20,000 triangles.
const CELLS: u32 = 100;

/// A jittered grid mesh over most of the buffer, a third of it boi, and a random blob mask.
fn scene(seed: u64) -> (ProjectedMesh, Mask) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (sx, sy) = (
        WIDTH as f32 * 0.8 / CELLS as f32,
        HEIGHT as f32 * 0.8 / CELLS as f32,
    );
    let vertices = (0..=CELLS)
        .flat_map(|r| (0..=CELLS).map(move |c| (c, r)))
        .map(|(c, r)| {
            let x = 90.0 + (c as f32 + rng.random_range(-0.3..0.3)) * sx;
            [x, 45.0 + (r as f32 + rng.random_range(-0.3..0.3)) * sy]
        })
        .collect();
    let at = |c: u32, r: u32| r * (CELLS + 1) + c;
    let triangles: Vec<[u32; 3]> = (0..CELLS * CELLS)
        .flat_map(|k| {
            let (c, r) = (k % CELLS, k / CELLS);
            [
                [at(c, r), at(c + 1, r), at(c + 1, r + 1)],
                [at(c, r), at(c + 1, r + 1), at(c, r + 1)],
            ]
        })
        .collect();
    let boi = (0..triangles.len())
        .map(|_| rng.random_range(0..3) == 0)
        .collect();
    let (cx, cy) = (
        rng.random_range(300.0..640.0f32),
        rng.random_range(150.0..330.0f32),
    );
    let data = (0..WIDTH * HEIGHT)
        .map(|p| {
            let (x, y) = ((p % WIDTH) as f32 - cx, (p / WIDTH) as f32 - cy);
            u8::from(x * x / 4.0 + y * y < 150.0 * 150.0)
        })
        .collect();
    let mesh = ProjectedMesh {
        vertices,
        triangles,
        boi,
    };
    let mask = Mask {
        width: WIDTH,
        height: HEIGHT,
        data,
    };
    (mesh, mask)
}

/// CPU time of this process, all threads (lavapipe's included), in ms: fields 14 and 15 of
/// /proc/self/stat at 100 ticks per second. None off Linux.
fn cpu_ms() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks * 10.0)
}

/// Wall and CPU milliseconds per view of `calls` calls of `views`. The machine may be shared,
/// so the CPU time (summed over threads) is the steadier measure of work.
fn time(gpu: &WgpuRasteriser, views: &[View<'_>], calls: usize) -> anyhow::Result<(f64, f64)> {
    let (start, cpu0) = (Instant::now(), cpu_ms());
    for _ in 0..calls {
        std::hint::black_box(gpu.count(views)?);
    }
    let per_view = (calls * views.len()) as f64;
    let cpu = cpu_ms()
        .zip(cpu0)
        .map_or(f64::NAN, |(b, a)| (b - a) / per_view);
    Ok((start.elapsed().as_secs_f64() * 1e3 / per_view, cpu))
}

fn main() -> anyhow::Result<()> {
    let calls: usize = match std::env::args().nth(1) {
        Some(n) => n
            .parse()
            .map_err(|e| anyhow::anyhow!("ITERATIONS {n:?}: {e}"))?,
        None => 30,
    };
    let opened = Instant::now();
    let gpu = WgpuRasteriser::new(true)?;
    let open_ms = opened.elapsed().as_secs_f64() * 1e3;
    let scenes: Vec<_> = (0..3).map(scene).collect();
    let views: Vec<View<'_>> = scenes
        .iter()
        .map(|(mesh, mask)| View { mesh, mask })
        .collect();
    let first = Instant::now();
    let counts = gpu.count(&views)?;
    let first_ms = first.elapsed().as_secs_f64() * 1e3;
    time(&gpu, &views, 3)?; // warm-up
    let batched = time(&gpu, &views, calls)?;
    let single = time(&gpu, &views[..1], calls)?;
    println!("adapter: {}", gpu.name());
    println!(
        "scene: {} triangles, {WIDTH}x{HEIGHT}; view 0 counts {:?}",
        scenes[0].0.triangles.len(),
        counts[0]
    );
    println!("device open: {open_ms:.1} ms; first call (3 views, cold cache): {first_ms:.1} ms");
    for (what, (wall, cpu)) in [
        ("one call with 3 views", batched),
        ("repeated calls of 1 view", single),
    ] {
        println!("{what}: {wall:.2} ms wall, {cpu:.2} ms CPU per view ({calls} calls)");
    }
    Ok(())
}
