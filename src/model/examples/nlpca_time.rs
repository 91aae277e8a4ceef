//! Where the `nlpca` stage's time goes (issue 13): the stage's 19 trainings with its default
//! plan (the bounded chain k = 1..6 with the refinement phase of k = 2..6, the rig's three ν candidates on the held-out split and its
//! five random-start seeds, five NLPCA-1 of the opening passage) on a synthetic actor's true
//! poses, one after another on one thread, each timed by the thread's CPU time
//! (`/proc/thread-self/schedstat`, so other work on the machine counts less than in wall
//! time), with its iterations, evaluations and final objective.
//!
//! `cargo run --release -p jawkit-model --example nlpca_time [preset] [frames]`

use jawkit_actor::{PassageKind, generate, preset};
use jawkit_geometry::se3;
use jawkit_learn::{Bound, Grow, Nlpca, NlpcaConfig};
use jawkit_model::Xi;
use jawkit_model::training::{Plan, RigStart, Start};

/// CPU time of the calling thread in seconds (Linux), NaN elsewhere.
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// Trains with `f`, prints one line and returns the model and its CPU seconds.
fn timed(what: &str, f: impl FnOnce() -> Nlpca) -> (Nlpca, f64) {
    let t = thread_cpu_seconds();
    let m = f();
    let s = thread_cpu_seconds() - t;
    let r = &m.report;
    println!(
        "{what:<24} {s:>6.2} CPU-s  {:>5} it  {:>5} evals  {:.3} ms/eval  objective {:.6}",
        r.iterations,
        r.evaluations,
        1e3 * s / r.evaluations.max(1) as f64,
        r.objective
    );
    (m, s)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).cloned().unwrap_or_else(|| "actor-a".into());
    let frames: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(833);
    let truth = generate(&preset(&name)?, frames, 1)?;
    let xs: Vec<Xi> = se3::log_many(&truth.relative_poses());
    let pts = &truth.mandible.positions;
    let plan = Plan {
        max_k: 6,
        select_k: 5,
        seeds: vec![1, 2, 3, 4, 5],
        other_k_seeds: 1,
        nu_candidates: vec![1e-2, 1e-3, 1e-4],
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
        refine: jawkit_learn::Refine {
            iterations: 1000,
            slack: 0.02,
        },
    };
    let random = Plan {
        start: Start::Random,
        ..plan.clone()
    };
    let mut total = [0.0; 3];
    let mut last: Option<Nlpca> = None;
    for k in 1..=6 {
        let c = plan.config(k, 1, plan.chain_nu);
        let (m, s) = timed(&format!("chain k = {k}"), || match &last {
            None => Nlpca::train(&xs, &c).unwrap(),
            Some(p) => p.grow(&xs, &c, plan.grow_of(k, 6)).unwrap(),
        });
        total[0] += s;
        let m = if (2..=6).contains(&k) {
            let (r, s) = timed(&format!("chain k = {k} refined"), || {
                m.refine(&xs, &c, plan.refine).unwrap()
            });
            total[0] += s;
            r
        } else {
            m
        };
        last = Some(m);
    }
    let train: Vec<Xi> = (0..xs.len())
        .filter(|i| i % 5 != 0)
        .map(|i| xs[i])
        .collect();
    for nu in &plan.nu_candidates {
        let c = random.config(5, 1, *nu);
        total[1] += timed(&format!("rig ν = {nu}"), || {
            Nlpca::train(&train, &c).unwrap()
        })
        .1;
    }
    for seed in &plan.seeds {
        let c = random.config(5, *seed, 1e-4);
        total[1] += timed(&format!("rig seed {seed}"), || {
            Nlpca::train(&xs, &c).unwrap()
        })
        .1;
    }
    let open: Vec<Xi> = truth
        .passages
        .iter()
        .filter(|p| p.kind == PassageKind::Opening)
        .flat_map(|p| (p.first..=p.last).map(|i| xs[i]))
        .collect();
    for seed in &plan.seeds {
        let c = plan.config(1, *seed, 1e-4);
        total[2] += timed(&format!("opening seed {seed} ({})", open.len()), || {
            Nlpca::train(&open, &c).unwrap()
        })
        .1;
    }
    println!(
        "CPU-s: chain {:.2}, rig {:.2}, opening {:.2}, all {:.2}",
        total[0],
        total[1],
        total[2],
        total.iter().sum::<f64>()
    );
    Ok(())
}
