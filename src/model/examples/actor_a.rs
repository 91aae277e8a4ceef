//! Measures the model of issue 4 on a synthetic actor's true poses, without the pipeline:
//! log-map speed, NLPCA training time, reconstruction errors (PCA/NLPCA k = 1..6, Eq. 5,
//! refined), the opening passage, condyle gaps (sampled eminence and the actor's own
//! `Eminence::clearance`), and synthesis with and without bounds.
//!
//! `cargo run --release -p jawkit-model --example actor_a [preset] [frames] [iterations]`

use std::time::Instant;

use glam::DVec3;
use jawkit_actor::{ActorTruth, Landmarks, PassageKind, generate, preset};
use jawkit_geometry::se3;
use jawkit_learn::{Bound, Grow, NlpcaConfig, Pca};
use jawkit_model::anatomy::{GapStats, SampledEminence, condyle_positions, mode_gaps};
use jawkit_model::metric::{Nearest, Stats, pose_errors};
use jawkit_model::rig::{RefineConfig, RefinedRig, Rig};
use jawkit_model::training::{Outcome, Plan, RigStart, Start, Trained};
use jawkit_model::{Bounds, Xi, bounds};

fn v(x: Vec<f64>) -> Xi {
    x.try_into().unwrap()
}

/// What every measurement needs: the truth, its log-map poses and the trained models.
struct Setup<'a> {
    truth: &'a ActorTruth,
    /// The mandible's points (the error metric).
    pts: &'a [DVec3],
    /// The true relative poses in the log map.
    xs: &'a [Xi],
    /// NLPCA iterations per training.
    iterations: usize,
    /// The plan's per-column weights (from its lever arm), if any.
    cw: Option<Vec<f64>>,
    /// The plan's input map, if any (replaces `cw`).
    map: Option<Vec<f64>>,
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).cloned().unwrap_or_else(|| "actor-a".into());
    let frames: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(833);
    let iterations: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(3000);
    let t = Instant::now();
    let truth = generate(&preset(&name)?, frames, 1)?;
    println!(
        "{name}: {frames} frames generated in {:.2} s; rayon threads {}",
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    let xs = time_log_map(&truth);
    let pts = &truth.mandible.positions;
    let plan = plan_from_env(pts, iterations)?;
    let setup = Setup {
        truth: &truth,
        pts,
        xs: &xs,
        iterations,
        cw: plan.lever_mm.map(jawkit_model::metric::se3_weights),
        map: plan.input_map.clone(),
    };
    if std::env::var("NU_BY_K").is_ok() {
        let score = |a: &Xi, b: &Xi| jawkit_model::metric::pose_error(pts, a, b);
        for s in plan.chain_nu_scores(&xs, &score)? {
            println!(
                "chain k {} nu {:>8}: heldout {:.4} mm, train {:.4} mm{}",
                s.k,
                s.nu,
                s.heldout,
                s.train,
                if s.chosen { " (best)" } else { "" }
            );
        }
        return Ok(());
    }
    let out = run_plan(&plan, &setup)?;
    print_reconstructions(&setup, &out, plan.lever_mm.unwrap_or(1.0))?;
    let rig = build_rigs(&setup, &out)?;
    print_refinements(&setup, &rig)?;
    measure_opening(&setup, &plan, out.nu)?;
    measure_synthesis(&setup, &rig)
}

/// Times the log map of the true relative poses and returns them in the log map.
fn time_log_map(truth: &ActorTruth) -> Vec<Xi> {
    let rel = truth.relative_poses();
    let reps = 200;
    let t = Instant::now();
    let mut xs = Vec::new();
    for _ in 0..reps {
        xs = se3::log_many(std::hint::black_box(&rel));
    }
    println!(
        "log map of {} poses: {:.4} ms",
        rel.len(),
        t.elapsed().as_secs_f64() * 1e3 / reps as f64
    );
    xs
}

/// The training plan, with the lever arm from `LEVER` (a number, or `none`) and the ν
/// candidates from `NUS` (comma-separated) where set.
fn plan_from_env(pts: &[DVec3], iterations: usize) -> anyhow::Result<Plan> {
    let mut plan = Plan {
        max_k: 6,
        select_k: 5,
        seeds: vec![1, 2, 3, 4, 5],
        other_k_seeds: 1,
        nu_candidates: vec![1e-2, 1e-3, 1e-4],
        holdout_every: 5,
        iterations,
        optimiser: NlpcaConfig::DEFAULT_OPTIMISER,
        lever_mm: match std::env::var("LEVER").as_deref() {
            Ok("none") => None,
            Ok(x) => Some(x.parse()?),
            Err(_) => Some(jawkit_model::metric::lever_arm(pts)),
        },
        // `MAP=lever` trains on the lever arm's column weights, otherwise the mandible's
        // displacement map (the `nlpca` stage's default `input_map: moments`).
        input_map: match std::env::var("MAP").as_deref() {
            Ok("lever") => None,
            _ => jawkit_model::metric::displacement_map(pts),
        },
        start: match std::env::var("START").as_deref() {
            Ok("random") => Start::Random,
            Ok("pca") => Start::Pca,
            _ => Start::Chain,
        },
        chain_nu: std::env::var("CHAIN_NU").map_or(1e-4, |v| v.parse().unwrap()),
        bound: match std::env::var("BOUND").as_deref() {
            Ok("none") => Bound::None,
            _ => Bound::Pca,
        },
        rig: match std::env::var("RIG").as_deref() {
            Ok("random") => RigStart::Random,
            Ok("pca") => RigStart::Pca,
            _ => RigStart::Chain,
        },
        // `GROW_LAST=all` grows the k = 6 model with every weight trained, as before session 8.
        grow_last: match std::env::var("GROW_LAST").as_deref() {
            Ok("all") => Grow::All,
            _ => Grow::NewOnly,
        },
        // `REFINE=0` drops the chain's final refinement phase (the stage's default: 1000
        // iterations, slack 0.02).
        refine: jawkit_learn::Refine {
            iterations: std::env::var("REFINE").map_or(1000, |v| v.parse().unwrap()),
            slack: 0.02,
        },
    };
    println!(
        "lever arm {:?} mm; input map {}",
        plan.lever_mm,
        plan.input_map.is_some()
    );
    if let Ok(nus) = std::env::var("NUS") {
        plan.nu_candidates = nus.split(',').map(|x| x.parse().unwrap()).collect();
    }
    Ok(plan)
}

/// Runs the plan (all NLPCA trainings and the choice of ν) and prints its timing and scores.
fn run_plan(plan: &Plan, s: &Setup) -> anyhow::Result<Outcome> {
    let t = Instant::now();
    let pts = s.pts;
    let score = |a: &Xi, b: &Xi| jawkit_model::metric::pose_error(pts, a, b);
    let out = plan.run(s.xs, &score)?;
    println!(
        "NLPCA plan ({} trainings + {} for nu): {:.2} s; nu = {}",
        out.models.len(),
        plan.nu_candidates.len(),
        t.elapsed().as_secs_f64(),
        out.nu
    );
    for s in &out.nu_scores {
        println!(
            "  k {} nu {:>8}: heldout {:.4} mm, train {:.4} mm{}",
            s.k,
            s.nu,
            s.heldout,
            s.train,
            if s.chosen { " (chosen)" } else { "" }
        );
    }
    Ok(out)
}

/// Prints the reconstruction errors of PCA, lever-weighted PCA (weight `lw` on the
/// rotation) and the kept NLPCA model for k = 1..6.
fn print_reconstructions(s: &Setup, out: &Outcome, lw: f64) -> anyhow::Result<()> {
    let (pts, xs) = (s.pts, s.xs);
    let wx: Vec<Xi> = xs
        .iter()
        .map(|x| [x[0] * lw, x[1] * lw, x[2] * lw, x[3], x[4], x[5]])
        .collect();
    let wpca = Pca::fit(&wx)?;
    println!("weighted singular values {:?}", wpca.singular_values);
    let pca = Pca::fit(xs)?;
    println!("singular values {:?}", pca.singular_values);
    println!("std             {:?}", pca.standard_deviations());
    for k in 1..=6 {
        let rp: Vec<Xi> = xs
            .iter()
            .map(|x| v(pca.reconstruct(x, k).unwrap()))
            .collect();
        let m = &out.kept(k).unwrap().model;
        let rn: Vec<Xi> = xs.iter().map(|x| v(m.reconstruct(x).unwrap())).collect();
        let (a, b) = (
            Stats::of(&pose_errors(pts, xs, &rp)),
            Stats::of(&pose_errors(pts, xs, &rn)),
        );
        let rw: Vec<Xi> = wx
            .iter()
            .map(|x| {
                let y = wpca.reconstruct(x, k).unwrap();
                [y[0] / lw, y[1] / lw, y[2] / lw, y[3], y[4], y[5]]
            })
            .collect();
        let c = Stats::of(&pose_errors(pts, xs, &rw));
        let eh = m.hierarchy_of(xs, |x, kept| pca.reconstruct_subset(x, kept))?;
        println!(
            "k={k}: PCA {:.3}/{:.3}  wPCA {:.3}/{:.3}  NLPCA {:.3}/{:.3} mm; E_H NLPCA {:.4}, PCA {:.4}",
            a.mean,
            a.max,
            c.mean,
            c.max,
            b.mean,
            b.max,
            m.report.hierarchical_error,
            eh.hierarchical_error
        );
    }
    Ok(())
}

/// Builds the Eq. 5 rig of every k = 5 model, prints its errors, and returns the kept one.
fn build_rigs(s: &Setup, out: &Outcome) -> anyhow::Result<Rig> {
    let (pts, xs) = (s.pts, s.xs);
    let t = Instant::now();
    let mut kept_rig = None;
    let rig_models = if out.rig.is_empty() {
        &out.models
    } else {
        &out.rig
    };
    for tr in rig_models.iter().filter(|t| t.k == 5) {
        let part = NlpcaConfig {
            iterations: s.iterations,
            seed: tr.seed,
            weight_decay: out.nu,
            column_weights: if s.map.is_some() { None } else { s.cw.clone() },
            input_map: s.map.clone(),
            ..NlpcaConfig::new(1)
        };
        let rig = Rig::build(&tr.model, xs, &part, s.truth.landmarks.incisal)?;
        let rec: Vec<Xi> = xs.iter().map(|x| rig.decode(rig.encode(x))).collect();
        let st = Stats::of(&pose_errors(pts, xs, &rec));
        if std::env::var("DIAG").is_ok() {
            print_rig_parts(s, &rig);
        }
        print_rig(tr, &rig, &st);
        if tr.kept {
            kept_rig = Some(rig);
        }
    }
    println!("rigs in {:.2} s", t.elapsed().as_secs_f64());
    Ok(kept_rig.unwrap())
}

/// Prints one rig's Eq. 5 error, its model's objective and its part groups.
fn print_rig(tr: &Trained, rig: &Rig, s: &Stats) {
    println!(
        "seed {} (kept {}): Eq. 5 {:.3}/{:.3} mm, objective {:.5}, groups {:?} {:?}",
        tr.seed,
        tr.kept,
        s.mean,
        s.max,
        tr.model.report.objective,
        rig.lateral_group,
        rig.protrusive_group
    );
}

/// Diagnosis (`DIAG`): the error of the rig's additivity alone and of each 1-D reduction alone.
fn print_rig_parts(s: &Setup, rig: &Rig) {
    let (pts, xs) = (s.pts, s.xs);
    // Additivity alone: the exact parts of the general model, no 1-D reductions.
    let o = rig.offset();
    let add: Vec<Xi> = xs
        .iter()
        .map(|x| {
            let c = rig.general.encode(x).unwrap();
            let p1 = v(rig.general.decode(&[c[0], 0.0, 0.0, 0.0, 0.0]).unwrap());
            jawkit_model::rig::compose(&p1, &rig.lateral_data(x), &rig.protrusive_data(x), &o)
        })
        .collect();
    let a = Stats::of(&pose_errors(pts, xs, &add));
    // The 1-D reductions alone: each part against its own data.
    let lat: Vec<Xi> = xs.iter().map(|x| rig.lateral_data(x)).collect();
    let latr: Vec<Xi> = lat
        .iter()
        .map(|x| v(rig.lateral.reconstruct(x).unwrap()))
        .collect();
    let pro: Vec<Xi> = xs.iter().map(|x| rig.protrusive_data(x)).collect();
    let pror: Vec<Xi> = pro
        .iter()
        .map(|x| v(rig.protrusive.reconstruct(x).unwrap()))
        .collect();
    let l = Stats::of(&pose_errors(pts, &lat, &latr));
    let p = Stats::of(&pose_errors(pts, &pro, &pror));
    println!(
        "    additive parts {:.3}/{:.3}; lateral 1-D {:.3}/{:.3}; protrusive 1-D {:.3}/{:.3} mm",
        a.mean, a.max, l.mean, l.max, p.mean, p.max
    );
}

/// The refinement variants `(hidden, ν, iterations)` from `REFINE` (`h,nu,it;…`) or the
/// default two.
fn refine_variants() -> Vec<(usize, f64, usize)> {
    std::env::var("REFINE")
        .unwrap_or_else(|_| "16,1e-5,2000;24,1e-6,2000".into())
        .split(';')
        .map(|v| {
            let f: Vec<&str> = v.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
            )
        })
        .collect()
}

/// Fits and prints each refinement variant of the kept rig.
fn print_refinements(s: &Setup, rig: &Rig) -> anyhow::Result<()> {
    let (pts, xs) = (s.pts, s.xs);
    for (hidden, nu, iterations) in refine_variants() {
        let t = Instant::now();
        let refined = RefinedRig::fit(
            rig,
            xs,
            &RefineConfig {
                hidden,
                weight_decay: nu,
                iterations,
                seed: 1,
            },
        )?;
        let rec: Vec<Xi> = xs
            .iter()
            .map(|x| refined.decode(refined.encode(x)))
            .collect();
        let s = Stats::of(&pose_errors(pts, xs, &rec));
        println!(
            "refined h={hidden} nu={nu}: {:.3}/{:.3} mm ({:.2} s)",
            s.mean,
            s.max,
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The opening passage: 1-D PCA and NLPCA (weight decay `nu`) errors and condyle gaps.
fn measure_opening(s: &Setup, plan: &Plan, nu: f64) -> anyhow::Result<()> {
    let pts = s.pts;
    let open: Vec<Xi> = s
        .truth
        .passages
        .iter()
        .filter(|p| p.kind == PassageKind::Opening)
        .flat_map(|p| (p.first..=p.last).map(|i| s.xs[i]))
        .collect();
    let p1 = Pca::fit(&open)?;
    let n1 = plan
        .train_passage(&open, nu)?
        .ok_or_else(|| anyhow::anyhow!("the opening passage is too short"))?
        .into_iter()
        .find(|t| t.kept)
        .unwrap()
        .model;
    let rp: Vec<Xi> = open
        .iter()
        .map(|x| v(p1.reconstruct(x, 1).unwrap()))
        .collect();
    let rn: Vec<Xi> = open.iter().map(|x| v(n1.reconstruct(x).unwrap())).collect();
    let (a, b) = (
        Stats::of(&pose_errors(pts, &open, &rp)),
        Stats::of(&pose_errors(pts, &open, &rn)),
    );
    println!(
        "opening ({} frames): PCA-1 {:.3}/{:.3}  NLPCA-1 {:.3}/{:.3} mm",
        open.len(),
        a.mean,
        a.max,
        b.mean,
        b.max
    );
    print_condyle_gaps(s, &[("PCA-1", &rp), ("NLPCA-1", &rn)]);
    Ok(())
}

/// Condyle gaps of each named reconstruction: against the eminence sampled from the true
/// poses, and against the actor's own `Eminence::clearance`.
fn print_condyle_gaps(s: &Setup, recs: &[(&str, &Vec<Xi>)]) {
    let lm = s.truth.landmarks;
    let c = [lm.condyle_left, lm.condyle_right];
    let em = SampledEminence::from_truth(s.xs, &c);
    for &(name, rec) in recs {
        let g: Vec<f64> = mode_gaps(rec, &c, &em).into_iter().flatten().collect();
        let s_ = GapStats::of(&g);
        let exact: Vec<f64> = rec
            .iter()
            .flat_map(|x| {
                let [l, r] = condyle_positions(x, &c);
                [
                    s.truth.joint.left.clearance(l),
                    s.truth.joint.right.clearance(r),
                ]
            })
            .collect();
        let e = GapStats::of(&exact);
        println!(
            "{name} condyle gap (sampled): mean|g| {:.3} max|g| {:.3} above {:.3} below {:.3}; (eminence clearance): mean|g| {:.3} max|g| {:.3}",
            s_.mean_abs, s_.max_abs, s_.max_above, s_.max_below, e.mean_abs, e.max_abs
        );
    }
}

/// Bounds of the kept rig's codes, and synthesis with and without them.
fn measure_synthesis(s: &Setup, rig: &Rig) -> anyhow::Result<()> {
    let (pts, xs) = (s.pts, s.xs);
    let d: Vec<[f64; 3]> = xs.iter().map(|x| rig.encode(x)).collect();
    print_code_ranges(&d, rig);
    if std::env::var("DIAG").is_ok() {
        print_component_spread(rig, xs, &s.truth.landmarks);
        print_code_parts(rig, xs, &s.truth.landmarks);
    }
    let b = Bounds::new(&d, 0.23)?;
    println!(
        "d1 range {:?}, areas {:.4} {:.4}",
        b.d1_range(),
        b.area(jawkit_model::bounds::Shape::Lateral),
        b.area(jawkit_model::bounds::Shape::Protrusive)
    );
    let (with, without) = bounds::draw(&b, &d, 1000, 1)?;
    let nn = Nearest::new(pts, xs);
    let t = Instant::now();
    for (name, set) in [("with", &with), ("without", &without)] {
        let poses: Vec<Xi> = set.iter().map(|d| rig.decode(*d)).collect();
        let dist: Vec<f64> = nn.nearest_many(&poses).into_iter().map(|r| r.1).collect();
        let s = Stats::of(&dist);
        println!("synthesis {name} bounds: {:.3}/{:.3} mm", s.mean, s.max);
    }
    println!(
        "synthesis nearest search {:.2} s",
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The range of each rig code `d` over the data, with its units.
fn print_code_ranges(d: &[[f64; 3]], rig: &Rig) {
    for j in 0..3 {
        let (lo, hi) = d
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x[j]), b.max(x[j]))
            });
        println!("d{} in {lo:.3} .. {hi:.3}; units {:?}", j + 1, rig.units[j]);
    }
}

/// Diagnosis (`DIAG`): the incisal point's spread along each general-model component alone.
fn print_component_spread(rig: &Rig, xs: &[Xi], lm: &Landmarks) {
    let inc = |x: &Xi| se3::exp(*x).transform_point(lm.incisal);
    for j in 0..5 {
        let ps: Vec<_> = xs
            .iter()
            .map(|x| {
                let c = rig.general.encode(x).unwrap();
                let mut z = [0.0; 5];
                z[j] = c[j];
                inc(&v(rig.general.decode(&z).unwrap()))
            })
            .collect();
        let sd = |f: &dyn Fn(&glam::DVec3) -> f64| {
            let m = ps.iter().map(f).sum::<f64>() / ps.len() as f64;
            (ps.iter().map(|p| (f(p) - m).powi(2)).sum::<f64>() / ps.len() as f64).sqrt()
        };
        println!(
            "component {}: incisal std x {:.2} y {:.2} z {:.2} mm",
            j + 1,
            sd(&|p| p.x),
            sd(&|p| p.y),
            sd(&|p| p.z)
        );
    }
}

/// Diagnosis (`DIAG`): lateral and protrusive codes against their parts' incisal motion,
/// every 40th frame in lateral-code order.
fn print_code_parts(rig: &Rig, xs: &[Xi], lm: &Landmarks) {
    let inc = |x: &Xi| se3::exp(*x).transform_point(lm.incisal);
    let mut rows: Vec<(f64, f64, f64, f64, f64)> = xs
        .iter()
        .map(|x| {
            let c = rig.codes(x);
            let [_, p2, p3] = rig.parts(rig.encode(x));
            (c[1], inc(&p2).x, c[2], -inc(&p3).y, inc(x).x)
        })
        .collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    for r in rows.iter().step_by(40) {
        println!(
            "lat code {:8.3} part x {:7.2} | pro code {:8.3} part fwd {:7.2} | pose x {:7.2}",
            r.0, r.1, r.2, r.3, r.4
        );
    }
}
