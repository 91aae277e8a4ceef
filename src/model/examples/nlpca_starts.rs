//! Measures NLPCA's starting schemes (issue 13) on a synthetic actor's true poses, without the
//! pipeline: Scholz's random start, a start at PCA for every k, and a chain that grows k + 1
//! from the trained k, each for k = 1..6, with the mean pose error (mm) and E_H next to PCA's.
//!
//! `cargo run --release -p jawkit-model --example nlpca_starts [preset] [iterations] [nu,…]`

use std::time::Instant;

use jawkit_actor::{generate, preset};
use jawkit_geometry::se3;
use jawkit_learn::{Bound, Grow, Init, Nlpca, NlpcaConfig, Pca};
use jawkit_model::Xi;
use jawkit_model::metric::{Stats, lever_arm, pose_errors, se3_weights};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).cloned().unwrap_or_else(|| "actor-a".into());
    let iterations: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3000);
    let nus: Vec<f64> = args
        .get(3)
        .map(|s| s.split(',').map(|x| x.parse().unwrap()).collect())
        .unwrap_or_else(|| vec![1e-3]);
    let truth = generate(&preset(&name)?, 833, 1)?;
    let xs = se3::log_many(&truth.relative_poses());
    let pts = &truth.mandible.positions;
    let cw = se3_weights(lever_arm(pts));
    let pca = Pca::fit(&xs)?;
    let err = |m: &dyn Fn(&Xi) -> Xi| {
        let r: Vec<Xi> = xs.iter().map(m).collect();
        Stats::of(&pose_errors(pts, &xs, &r)).mean
    };
    let pca_err: Vec<f64> = (1..=6)
        .map(|k| err(&|x| pca.reconstruct(x, k).unwrap().try_into().unwrap()))
        .collect();
    println!("{name}: PCA-k mean {pca_err:.3?}");
    let wxs: Vec<Xi> = xs
        .iter()
        .map(|x| std::array::from_fn(|j| x[j] * cw[j]))
        .collect();
    let wpca = Pca::fit(&wxs)?;
    let wpca_err: Vec<f64> = (1..=6)
        .map(|k| {
            err(&|x| {
                let w: Xi = std::array::from_fn(|j| x[j] * cw[j]);
                let r = wpca.reconstruct(&w, k).unwrap();
                std::array::from_fn(|j| r[j] / cw[j])
            })
        })
        .collect();
    println!("{name}: weighted PCA-k mean {wpca_err:.3?} (weights {cw:.3?})");
    for nu in nus {
        let cfg = |k: usize, init: Init| NlpcaConfig {
            iterations,
            seed: 1,
            weight_decay: nu,
            column_weights: Some(cw.clone()),
            init,
            bound: match std::env::var("BOUND").as_deref() {
                Ok("pca") => Bound::Pca,
                _ => Bound::None,
            },
            hidden: std::env::var("HIDDEN")
                .ok()
                .map(|f| 2 + f.parse::<usize>().unwrap() * k),
            ..NlpcaConfig::new(k)
        };
        let schemes = std::env::var("SCHEMES").unwrap_or_else(|_| "random,pca,chain".into());
        for scheme in schemes.split(',') {
            let t = Instant::now();
            let mut prev: Option<Nlpca> = None;
            let mut line = Vec::new();
            for k in 1..=6 {
                let m = match (scheme, &prev) {
                    ("random", _) => Nlpca::train(&xs, &cfg(k, Init::Random))?,
                    ("chain", Some(p)) => p.grow(&xs, &cfg(k, Init::PCA), Grow::All)?,
                    ("frozen", Some(p)) => p.grow(&xs, &cfg(k, Init::PCA), Grow::NewOnly)?,
                    _ => Nlpca::train(&xs, &cfg(k, Init::PCA))?,
                };
                let e = err(&|x| m.reconstruct(x).unwrap().try_into().unwrap());
                let ph = m.hierarchy_of(&xs, |x, kept| pca.reconstruct_subset(x, kept))?;
                line.push(format!(
                    "k={k} {e:.3} (PCA {:.3}) E_H {:.4} vs PCA {:.4}; E_1..k {:.5} vs {:.5}; it {}",
                    pca_err[k - 1],
                    m.report.hierarchical_error,
                    ph.hierarchical_error,
                    m.report.subnet_errors[k - 1],
                    ph.subnet_errors[k - 1],
                    m.report.iterations
                ));
                prev = Some(m);
            }
            println!("nu {nu} {scheme}: {:.2} s", t.elapsed().as_secs_f64());
            for l in line {
                println!("  {l}");
            }
        }
    }
    Ok(())
}
