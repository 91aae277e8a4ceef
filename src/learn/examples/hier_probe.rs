use jawkit_learn::{Nlpca, NlpcaConfig};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
fn surface(n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let u = rng.random::<f64>() * 2.0 - 1.0;
            let v = rng.random::<f64>() * 2.0 - 1.0;
            (0..d)
                .map(|j| {
                    let j = j as f64;
                    (u * (1.0 + 0.3 * j)).sin() * 3.0
                        + 1.5 * v * (0.7 * j).cos()
                        + 0.3 * u * v
                        + 0.001 * (rng.random::<f64>() - 0.5)
                })
                .collect()
        })
        .collect()
}
fn main() {
    let data = surface(150, 4, 21);
    for iters in [300, 600] {
        let mut stuck = 0;
        for seed in 0..10 {
            let mut cfg = NlpcaConfig::new(2);
            cfg.iterations = iters;
            cfg.seed = seed;
            let m2 = Nlpca::train(&data, &cfg).unwrap();
            let e = &m2.report.subnet_errors;
            if e[1] > 0.5 * e[0] {
                stuck += 1;
            }
            print!("{:.4}/{:.4} ", e[0], e[1]);
        }
        println!("\niters {iters}: stuck {stuck}/10");
    }
}
