//! Writes a capture folder and reports how long it took.
//!
//! `cargo run --release -p jawkit-sim --example simulate -- PRESET OUT [FRAMES] [WxH] [SEED] [--items N]`
//! With `--items N` only the static files and the first N video moments (after calibration)
//! are made, to estimate the time of a large capture from a short run.

use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let preset = args.get(1).map(String::as_str).unwrap_or("actor-a");
    let out = std::path::PathBuf::from(
        args.get(2)
            .map(String::as_str)
            .unwrap_or("/tmp/jawkit-sim-capture"),
    );
    let frames: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(120);
    let size = match args.get(4) {
        Some(s) => {
            let (w, h) = s
                .split_once('x')
                .ok_or_else(|| anyhow::anyhow!("size must be WxH, got {s}"))?;
            (w.parse()?, h.parse()?)
        }
        None => (640, 360),
    };
    let seed: u64 = args.get(5).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let limit: Option<usize> = args
        .iter()
        .position(|a| a == "--items")
        .map(|i| args[i + 1].parse())
        .transpose()?;
    let opts = jawkit_sim::SimOptions {
        frames,
        seed,
        size,
        subframe: true,
    };
    let t0 = Instant::now();
    let sim = jawkit_sim::Simulation::new(preset, &opts)?;
    let t_setup = t0.elapsed().as_secs_f64();
    if args.iter().any(|a| a == "--profile") {
        let k = sim.preroll() + 10;
        for c in 0..3 {
            let t = Instant::now();
            let v = sim.render(c, k, true, jawkit_sim::Occluders::All);
            let tr = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let m = sim.render(c, k, false, jawkit_sim::Occluders::All);
            let tm = t.elapsed().as_secs_f64();
            println!(
                "cam{c}: video view {:.1} ms ({} rays, roi {:?}), mask-only view {:.1} ms ({} rays)",
                tr * 1e3,
                v.rays,
                v.roi,
                tm * 1e3,
                m.rays
            );
        }
        let t = Instant::now();
        let files = sim.item_files(jawkit_sim::CALIBRATION_SHOTS + 40)?;
        println!(
            "one video item: {:.1} ms, {} files",
            t.elapsed().as_secs_f64() * 1e3,
            files.len()
        );
        let t = Instant::now();
        let files = sim.item_files(0)?;
        println!(
            "one calibration item: {:.1} ms, {} files",
            t.elapsed().as_secs_f64() * 1e3,
            files.len()
        );
        return Ok(());
    }
    let t1 = Instant::now();
    match limit {
        None => jawkit_sim::write_capture(&sim, &out, &|_, _| {})?,
        Some(n) => {
            use rayon::prelude::*;
            let first = jawkit_sim::CALIBRATION_SHOTS;
            let n = n.min(sim.item_count() - first);
            (first..first + n)
                .into_par_iter()
                .try_for_each(|i| -> anyhow::Result<()> {
                    let files = sim.item_files(i)?;
                    std::hint::black_box(files);
                    Ok(())
                })?;
            let per = t1.elapsed().as_secs_f64() / n as f64;
            println!(
                "{n} video moments: {:.4} s per moment; estimated video total for {} moments: {:.1} s",
                per,
                sim.item_count() - first,
                per * (sim.item_count() - first) as f64
            );
        }
    }
    println!(
        "{preset} {frames} frames {}x{}: setup {t_setup:.2} s, writing {:.2} s, {} items, {} threads",
        size.0,
        size.1,
        t1.elapsed().as_secs_f64(),
        sim.item_count(),
        rayon::current_num_threads()
    );
    Ok(())
}
