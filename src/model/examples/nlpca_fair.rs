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

/// The command line: R values, from which k the R candidates are grown, the chain's
/// iterations and the refinement phase.
struct Args {
    rs: Vec<usize>,
    from_k: usize,
    iters: usize,
    refine: jawkit_learn::Refine,
}

fn parse_args() -> Args {
    let args: Vec<String> = std::env::args().collect();
    Args {
        rs: args[1].split(',').map(|s| s.parse().unwrap()).collect(),
        from_k: args.get(2).map_or(4, |s| s.parse().unwrap()),
        iters: args.get(3).map_or(3000, |s| s.parse().unwrap()),
        refine: jawkit_learn::Refine {
            iterations: args.get(4).map_or(0, |s| s.parse().unwrap()),
            slack: args.get(5).map_or(1e-3, |s| s.parse().unwrap()),
        },
    }
}

const ACTORS: [&str; 3] = ["actor-a", "actor-b", "actor-c"];

/// Each generated actor's se(3) poses and mandible vertices.
fn actor_data() -> Vec<(Vec<Xi>, Vec<glam::DVec3>)> {
    ACTORS
        .iter()
        .map(|a| {
            let t = generate(&preset(a).unwrap(), 833, 1).unwrap();
            (
                se3::log_many(&t.relative_poses()),
                t.mandible.positions.clone(),
            )
        })
        .collect()
}

/// The bounded chain as the `nlpca` stage trains it, with chain seed `s` (refinement applied
/// by [`chain_errors`], not by the plan).
fn plan(pts: &[glam::DVec3], s: u64, iters: usize) -> Plan {
    Plan {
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
    }
}

/// One candidate of level k grown from `last` (trained at k = 1), then refined (k = 1 is left
/// as it is); the refinement's effect goes to stderr.
fn candidate(
    xs: &[Xi],
    plan: &Plan,
    last: Option<&Nlpca>,
    k: usize,
    seed: u64,
    tag: &str,
    refine: jawkit_learn::Refine,
) -> Nlpca {
    let cfg = plan.config(k, seed, 1e-4);
    let m = match last {
        None => Nlpca::train(xs, &cfg).unwrap(),
        Some(p) => p.grow(xs, &cfg, plan.grow_of(k, 6)).unwrap(),
    };
    let r = m.refine(xs, &cfg, refine).unwrap();
    eprintln!(
        "{tag} k{k}: E_k {:.3e} -> {:.3e}, E_H {:.5} -> {:.5}, it {} -> {}",
        m.report.subnet_errors[k - 1],
        r.report.subnet_errors[k - 1],
        m.report.hierarchical_error,
        r.report.hierarchical_error,
        m.report.iterations,
        r.report.iterations
    );
    r
}

/// NLPCA-k's mean error (mm) for k = 1..6 along one chain: at each k from `from_k` (below 6)
/// the best of `r` candidates (seeds s + 1000 c) is kept and grown from.
fn chain_errors(
    xs: &[Xi],
    pts: &[glam::DVec3],
    a: usize,
    s: u64,
    r: usize,
    args: &Args,
) -> Vec<f64> {
    let plan = plan(pts, s, args.iters);
    let mut last: Option<Nlpca> = None;
    let mut errs = Vec::new();
    for k in 1..=6 {
        let n = if k >= args.from_k && k < 6 { r } else { 1 };
        let mut best: Option<(f64, Nlpca)> = None;
        for c in 0..n {
            let tag = format!("{a} s{s}");
            let m = candidate(
                xs,
                &plan,
                last.as_ref(),
                k,
                s + 1000 * c as u64,
                &tag,
                args.refine,
            );
            let e = mm(&m, xs, pts);
            if best.as_ref().is_none_or(|b| e < b.0) {
                best = Some((e, m));
            }
        }
        let (e, m) = best.unwrap();
        errs.push(e);
        last = Some(m);
    }
    errs
}

/// PCA-k's mean error (mm) for k = 1..6.
fn pca_errors(xs: &[Xi], pts: &[glam::DVec3]) -> anyhow::Result<Vec<f64>> {
    let pca = Pca::fit(xs)?;
    Ok((1..=6)
        .map(|k| {
            let r: Vec<Xi> = xs
                .iter()
                .map(|x| pca.reconstruct(x, k).unwrap().try_into().unwrap())
                .collect();
            Stats::of(&pose_errors(pts, xs, &r)).mean
        })
        .collect())
}

/// One result: actor, chain seed, R, NLPCA-k's errors and the seconds taken.
type Run = (usize, u64, usize, Vec<f64>, f64);

/// Prints one actor's PCA errors, each run's NLPCA errors and, per R, the win and
/// monotonicity counts.
fn print_actor(a: usize, pca: &[f64], out: &[Run], rs: &[usize]) {
    println!("{} PCA {:.3?}", ACTORS[a], pca);
    for &r in rs {
        let mut wins = [0usize; 6];
        let mut mono = 0;
        for (_, s, _, e, t) in out.iter().filter(|o| o.0 == a && o.2 == r) {
            for k in 0..6 {
                if e[k] <= pca[k] {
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

fn main() -> anyhow::Result<()> {
    let args = parse_args();
    let data = actor_data();
    let mut jobs = Vec::new();
    for a in 0..ACTORS.len() {
        for s in 1..=5u64 {
            for &r in &args.rs {
                jobs.push((a, s, r));
            }
        }
    }
    let out: Vec<Run> = jobs
        .par_iter()
        .with_max_len(1)
        .map(|&(a, s, r)| {
            let (xs, pts) = &data[a];
            let t0 = std::time::Instant::now();
            let errs = chain_errors(xs, pts, a, s, r, &args);
            (a, s, r, errs, t0.elapsed().as_secs_f64())
        })
        .collect();
    for (a, (xs, pts)) in data.iter().enumerate() {
        print_actor(a, &pca_errors(xs, pts)?, &out, &args.rs);
    }
    Ok(())
}
