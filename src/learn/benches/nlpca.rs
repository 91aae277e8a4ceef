//! NLPCA training speed and quality on jaw-like data.
//!
//! Synthetic 833 × 6 data (three rotations in rad, three translations in mm) on a curved
//! 3-parameter manifold: an opening a ∈ [0, 1] along a curved path, a lateral shift b whose
//! range shrinks as the mouth opens, and a protrusion c, plus 0.01 Gaussian-ish noise. Trains
//! k = 1..6 with the default optimiser and with Scholz's conjugate gradient (each set in
//! parallel, as the stage does) and prints wall seconds, CPU seconds and E_H per k; then, one
//! model at a time, compares the default, plain L-BFGS (`NlpcaConfig::fast`) and conjugate
//! gradient. Run with `cargo bench -p jawkit-learn --bench nlpca` (release profile).
//! `NLPCA_BENCH_CG=0` skips conjugate gradient, `NLPCA_BENCH_ALL=0` skips the all-k parallel
//! part, `NLPCA_BENCH_FAST=0` skips plain L-BFGS in the per-k part, `NLPCA_BENCH_KS=2,5` limits
//! the per-k part (`NLPCA_BENCH_KS=` skips it), `NLPCA_BENCH_SEED=1` changes the weight seed.
//! The per-k table's "ms/eval" is CPU milliseconds per objective-and-gradient evaluation
//! (optimiser bookkeeping included), the figure the evaluation code is tuned on.

use std::time::Instant;

use jawkit_learn::{Nlpca, NlpcaConfig, Optimiser};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn jaw_like(n: usize, seed: u64) -> Vec<[f64; 6]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise = move || (0..4).map(|_| rng.random::<f64>() - 0.5).sum::<f64>() * 0.01;
    let mut rng2 = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    (0..n)
        .map(|_| {
            let a: f64 = rng2.random();
            let b = (rng2.random::<f64>() * 2.0 - 1.0) * (1.0 - 0.6 * a);
            let c = rng2.random::<f64>() * 2.0 - 1.0;
            [
                0.4 * a + 0.05 * a * b + noise(),
                0.08 * b + noise(),
                0.03 * c + 0.02 * b * b + noise(),
                3.0 * b + 0.5 * a * b + noise(),
                -12.0 * (1.0 - (1.5 * a).cos()) + 2.0 * c + noise(),
                -12.0 * a + 3.0 * a * a + 1.5 * c + noise(),
            ]
        })
        .collect()
}

/// CPU time of the calling thread (Linux `schedstat`), robust to other processes sharing the
/// cores; NaN elsewhere.
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// CPU time of the whole process (user + system, Linux `/proc/self/stat`, 100 Hz ticks).
fn process_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let after = s.rsplit_once(')')?.1;
            let f: Vec<&str> = after.split_whitespace().collect();
            Some((f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / 100.0)
        })
        .unwrap_or(f64::NAN)
}

fn main() {
    let data = jaw_like(833, 1);
    let seed: u64 = std::env::var("NLPCA_BENCH_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    println!(
        "NLPCA bench: 833 x 6 jaw-like data, nu = 0.001, at most 3000 iterations, seed {seed}"
    );
    println!("rayon threads: {}", rayon::current_num_threads());
    let flag = |name: &str| std::env::var(name).map_or(true, |v| v != "0");
    let with_cg = flag("NLPCA_BENCH_CG");
    let config = |k: usize, optimiser: Optimiser| NlpcaConfig {
        seed,
        optimiser,
        ..NlpcaConfig::new(k)
    };
    let mut sets: Vec<(&str, Optimiser)> = vec![(
        "default (L-BFGS m = 60, early stop)",
        NlpcaConfig::DEFAULT_OPTIMISER,
    )];
    if with_cg {
        sets.push((
            "conjugate gradient + golden section",
            Optimiser::ConjugateGradient,
        ));
    }
    if !flag("NLPCA_BENCH_ALL") {
        sets.clear();
    }
    for (name, opt) in &sets {
        let configs: Vec<NlpcaConfig> = (1..=6).map(|k| config(k, *opt)).collect();
        let t = Instant::now();
        let cpu = process_cpu_seconds();
        let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
        let models = Nlpca::train_all(&data, &configs);
        let total = t.elapsed().as_secs_f64();
        let cpu = process_cpu_seconds() - cpu;
        println!(
            "all k = 1..6 together, {name} (train_all, parallel): {total:.2} s wall, \
             {cpu:.2} s CPU (load average at start: {})",
            load.trim()
        );
        println!(
            "{:>2} {:>12} {:>12} {:>6} {:>6}",
            "k", "E_H", "objective", "iters", "evals"
        );
        for (k, m) in (1..=6).zip(&models) {
            let r = &m.as_ref().expect("training failed").report;
            println!(
                "{k:>2} {:>12.6} {:>12.6} {:>6} {:>6}",
                r.hierarchical_error, r.objective, r.iterations, r.evaluations
            );
        }
    }
    let ks: Vec<usize> = std::env::var("NLPCA_BENCH_KS")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| (1..=6).collect());
    if ks.is_empty() {
        return;
    }
    println!();
    println!("optimisers compared, one training at a time (at most 3000 iterations each):");
    println!(
        "{:>2} {:>24} {:>8} {:>8} {:>8} {:>12} {:>6} {:>7}",
        "k", "optimiser", "wall s", "CPU s", "ms/eval", "E_H", "iters", "evals"
    );
    let mut opts = vec![("default", NlpcaConfig::DEFAULT_OPTIMISER)];
    if flag("NLPCA_BENCH_FAST") {
        opts.push(("L-BFGS m = 10 (fast)", Optimiser::Lbfgs { memory: 10 }));
    }
    if with_cg {
        opts.push(("CG + golden section", Optimiser::ConjugateGradient));
    }
    for &k in &ks {
        for (name, opt) in &opts {
            let cfg = config(k, *opt);
            let t = Instant::now();
            let cpu = thread_cpu_seconds();
            let m = Nlpca::train(&data, &cfg).expect("training failed");
            let s = t.elapsed().as_secs_f64();
            let cpu = thread_cpu_seconds() - cpu;
            println!(
                "{k:>2} {name:>24} {s:>8.2} {cpu:>8.2} {:>8.3} {:>12.6} {:>6} {:>7}",
                1e3 * cpu / m.report.evaluations as f64,
                m.report.hierarchical_error,
                m.report.iterations,
                m.report.evaluations
            );
        }
    }
}
