//! NLPCA-k against PCA-k over chain seeds 1–5 on the three generated actors' true poses (833
//! frames, without the pipeline's 16-frame pre-roll), issue 13: the bounded chain k = 1..6 as
//! the `nlpca` stage trains it, optionally with R grown candidates per k from `from_k` on (the
//! lowest mean error in mm kept; seeds s + 1000 r) and with the refinement phase
//! (`Nlpca::refine`, `iterations` and `slack`; 0 iterations: none). Prints per actor, R and
//! chain seed the mean error (mm) of NLPCA-k, in how many seeds NLPCA-k ≤ PCA-k, and in how
//! many NLPCA-(k+1) ≤ 1.02 NLPCA-k for every k; on stderr each refinement's E_{1..k} and E_H
//! before and after.
//!
//! `cargo run --release -p jawkit-model --example nlpca_fair -- R[,R…] [from_k] [chain
//! iterations] [refine iterations] [slack]`, e.g. `… -- 1 4 3000 1000 0.02`
use jawkit_actor::{generate, preset};
use jawkit_geometry::se3;
use jawkit_learn::{Nlpca, NlpcaConfig, Pca};
use jawkit_model::Xi;
use jawkit_model::metric::{Stats, pose_errors};
use jawkit_model::training::{Plan, RigStart, Start};
use rayon::prelude::*;

fn mm(m: &Nlpca, xs: &[Xi], pts: &[glam::DVec3]) -> f64 {
    let r: Vec<Xi> = xs
        .iter()
        .map(|x| m.reconstruct(x).unwrap().try_into().unwrap())
        .collect();
    Stats::of(&pose_errors(pts, xs, &r)).mean
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let rs: Vec<usize> = args[1].split(',').map(|s| s.parse().unwrap()).collect();
    let from_k: usize = args.get(2).map_or(4, |s| s.parse().unwrap());
    let iters: usize = args.get(3).map_or(3000, |s| s.parse().unwrap());
    let refine = jawkit_learn::Refine {
        iterations: args.get(4).map_or(0, |s| s.parse().unwrap()),
        slack: args.get(5).map_or(1e-3, |s| s.parse().unwrap()),
    };
    let actors = ["actor-a", "actor-b", "actor-c"];
    let data: Vec<(Vec<Xi>, Vec<glam::DVec3>)> = actors
        .iter()
        .map(|a| {
            let t = generate(&preset(a).unwrap(), 833, 1).unwrap();
            (
                se3::log_many(&t.relative_poses()),
                t.mandible.positions.clone(),
            )
        })
        .collect();
    let mut jobs = Vec::new();
    for a in 0..3 {
        for s in 1..=5u64 {
            for &r in &rs {
                jobs.push((a, s, r));
            }
        }
    }
    let out: Vec<(usize, u64, usize, Vec<f64>, f64)> = jobs
        .par_iter()
        .with_max_len(1)
        .map(|&(a, s, r)| {
            let (xs, pts) = &data[a];
            let plan = Plan {
                max_k: 6,
                select_k: 5,
                seeds: vec![s],
                other_k_seeds: 1,
                nu_candidates: vec![1e-4],
                holdout_every: 5,
                iterations: iters,
                optimiser: NlpcaConfig::DEFAULT_OPTIMISER,
                lever_mm: None,
                input_map: jawkit_model::metric::displacement_map(pts),
                start: Start::Chain,
                chain_nu: 1e-4,
                bound: jawkit_learn::Bound::Pca,
                rig: RigStart::Random,
                grow_last: jawkit_learn::Grow::NewOnly,
                refine: jawkit_learn::Refine {
                    iterations: 0,
                    slack: 0.0,
                },
            };
            let t0 = std::time::Instant::now();
            let mut last: Option<Nlpca> = None;
            let mut errs = Vec::new();
            for k in 1..=6 {
                let n = if k >= from_k && k < 6 { r } else { 1 };
                let mut best: Option<(f64, Nlpca)> = None;
                for c in 0..n {
                    let seed = s + 1000 * c as u64;
                    let cfg = plan.config(k, seed, 1e-4);
                    let m = match &last {
                        None => Nlpca::train(xs, &cfg).unwrap(),
                        Some(p) => p.grow(xs, &cfg, plan.grow_of(k, 6)).unwrap(),
                    };
                    let m = if k < 6 {
                        let r = m.refine(xs, &cfg, refine).unwrap();
                        eprintln!(
                            "{a} s{s} k{k}: E_k {:.3e} -> {:.3e}, E_H {:.5} -> {:.5}, it {} -> {}",
                            m.report.subnet_errors[k - 1],
                            r.report.subnet_errors[k - 1],
                            m.report.hierarchical_error,
                            r.report.hierarchical_error,
                            m.report.iterations,
                            r.report.iterations
                        );
                        r
                    } else {
                        m
                    };
                    let e = mm(&m, xs, pts);
                    if best.as_ref().is_none_or(|b| e < b.0) {
                        best = Some((e, m));
                    }
                }
                let (e, m) = best.unwrap();
                errs.push(e);
                last = Some(m);
            }
            (a, s, r, errs, t0.elapsed().as_secs_f64())
        })
        .collect();
    for (a, (xs, pts)) in data.iter().enumerate() {
        let pca = Pca::fit(xs)?;
        let p: Vec<f64> = (1..=6)
            .map(|k| {
                let r: Vec<Xi> = xs
                    .iter()
                    .map(|x| pca.reconstruct(x, k).unwrap().try_into().unwrap())
                    .collect();
                Stats::of(&pose_errors(pts, xs, &r)).mean
            })
            .collect();
        println!("{} PCA {:.3?}", actors[a], p);
        for &r in &rs {
            let mut wins = [0usize; 6];
            let mut mono = 0;
            for (_, s, _, e, t) in out.iter().filter(|o| o.0 == a && o.2 == r) {
                for k in 0..6 {
                    if e[k] <= p[k] {
                        wins[k] += 1;
                    }
                }
                if (0..5).all(|k| e[k + 1] <= e[k] * 1.02) {
                    mono += 1;
                }
                println!("  R {r} seed {s}: {:.3?} ({t:.1} s)", e);
            }
            println!("  R {r}: wins per k {wins:?}, monotone {mono}/5");
        }
    }
    Ok(())
}
