//! NLPCA-k against PCA-k on the pipeline's own poses (issue 13): the `nlpca` stage's bounded
//! chain k = 1..6 (with its refinement phase) for chain seeds 1..5 on each actor's `se3` and
//! `meshes` tables (Parquet files from a store, e.g. the artefacts of a run's `log` and
//! `capture` or `import` nodes), every actor-seed cell at once (rayon). Prints per actor the
//! mean error in mm of PCA-k and of NLPCA-k per seed, the cells where NLPCA-k > PCA-k for
//! k ≤ 5, and those where NLPCA-(k+1) > 1.02 NLPCA-k; and the CPU time of each chain.
//!
//! `cargo run --release --example nlpca_cells -- REFINE_ITERATIONS SLACK NAME=SE3,MESHES...`

use jawkit_learn::{Bound, Grow, Nlpca, NlpcaConfig, Pca, Refine};
use jawkit_model::Xi;
use jawkit_model::metric::{Stats, pose_errors};
use jawkit_model::training::{Plan, RigStart, Start};
use rayon::prelude::*;
use std::path::Path;

/// One actor: its name, se(3) vectors and mandible vertices.
struct Actor {
    name: String,
    xs: Vec<Xi>,
    pts: Vec<glam::DVec3>,
}

fn load(arg: &str) -> anyhow::Result<Actor> {
    let (name, files) = arg.split_once('=').expect("NAME=SE3,MESHES");
    let (se3, meshes) = files.split_once(',').expect("SE3,MESHES");
    let s = jawkit_tables::se3::read(&jawkit_table::read_parquet(Path::new(se3))?)?;
    let m = jawkit_tables::meshes::read_metric(&jawkit_table::read_parquet(Path::new(meshes))?)?;
    Ok(Actor {
        name: name.to_string(),
        xs: s.xs,
        pts: m.positions,
    })
}

fn plan(pts: &[glam::DVec3], seed: u64, refine: Refine) -> Plan {
    Plan {
        max_k: 6,
        select_k: 5,
        seeds: vec![seed],
        other_k_seeds: 1,
        nu_candidates: vec![1e-4],
        holdout_every: 5,
        iterations: 3000,
        optimiser: NlpcaConfig::DEFAULT_OPTIMISER,
        lever_mm: Some(jawkit_model::metric::lever_arm(pts)),
        input_map: jawkit_model::metric::displacement_map(pts),
        start: Start::Chain,
        chain_nu: 1e-4,
        bound: Bound::Pca,
        rig: RigStart::Random,
        grow_last: Grow::NewOnly,
        refine,
    }
}

fn mean_mm(xs: &[Xi], pts: &[glam::DVec3], rec: impl Fn(&Xi) -> Vec<f64>) -> f64 {
    let r: Vec<Xi> = xs.iter().map(|x| rec(x).try_into().unwrap()).collect();
    Stats::of(&pose_errors(pts, xs, &r)).mean
}

fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// The chain as the stage trains it: (mean mm per k, CPU seconds).
fn chain(a: &Actor, seed: u64, refine: Refine) -> (Vec<f64>, f64) {
    let t = thread_cpu_seconds();
    let p = plan(&a.pts, seed, refine);
    let mut last: Option<Nlpca> = None;
    let mut mm = Vec::new();
    for k in 1..=6 {
        let c = p.config(k, seed, p.chain_nu);
        let m = match &last {
            None => Nlpca::train(&a.xs, &c).unwrap(),
            Some(m) => m.grow(&a.xs, &c, p.grow_of(k, 6)).unwrap(),
        };
        // k = 6 = d: PCA is exact there, so no ratio to it is printed.
        let m = if (2..6).contains(&k) {
            let r = m.refine(&a.xs, &c, refine).unwrap();
            let pca = Pca::fit(&a.xs).unwrap();
            let e = |n: &Nlpca| n.report.subnet_errors[k - 1];
            let p = r
                .hierarchy_of(&a.xs, |x, kept| pca.reconstruct_subset(x, kept))
                .unwrap()
                .subnet_errors[k - 1];
            eprintln!(
                "{} s{seed} k{k}: E_1..k/PCA {:.3} -> {:.3}, E_H {:.4} -> {:.4}, phase its {}",
                a.name,
                e(&m) / p,
                e(&r) / p,
                m.report.hierarchical_error,
                r.report.hierarchical_error,
                r.report.iterations - m.report.iterations
            );
            r
        } else if k == 6 {
            m.refine(&a.xs, &c, refine).unwrap()
        } else {
            m
        };
        mm.push(mean_mm(&a.xs, &a.pts, |x| m.reconstruct(x).unwrap()));
        last = Some(m);
    }
    (mm, thread_cpu_seconds() - t)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let refine = Refine {
        iterations: args[1].parse()?,
        slack: args[2].parse()?,
    };
    let actors: Vec<Actor> = args[3..]
        .iter()
        .map(|a| load(a))
        .collect::<Result<_, _>>()?;
    let cells: Vec<(usize, u64)> = (0..actors.len())
        .flat_map(|a| (1..=5).map(move |s| (a, s)))
        .collect();
    let out: Vec<(Vec<f64>, f64)> = cells
        .par_iter()
        .with_max_len(1)
        .map(|&(a, s)| chain(&actors[a], s, refine))
        .collect();
    let (mut lose, mut jump, mut cpu) = (0, 0, 0.0);
    for (ai, a) in actors.iter().enumerate() {
        let pca = Pca::fit(&a.xs)?;
        let p: Vec<f64> = (1..=6)
            .map(|k| mean_mm(&a.xs, &a.pts, |x| pca.reconstruct(x, k).unwrap()))
            .collect();
        println!("{} PCA {}", a.name, fmt(&p));
        for ((_, s), (mm, t)) in cells.iter().zip(&out).filter(|((i, _), _)| *i == ai) {
            let mut flags = String::new();
            for k in 0..5 {
                if mm[k] > p[k] {
                    flags += &format!(" LOSE{}", k + 1);
                    lose += 1;
                }
                if mm[k + 1] > 1.02 * mm[k] {
                    flags += &format!(" JUMP{}", k + 2);
                    jump += 1;
                }
            }
            cpu += t;
            println!("  seed {s} {} ({t:.2} CPU-s){flags}", fmt(mm));
        }
    }
    println!("losses {lose}, jumps {jump}, chain CPU-s {cpu:.1}");
    Ok(())
}

fn fmt(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.3}"))
        .collect::<Vec<_>>()
        .join(" ")
}
