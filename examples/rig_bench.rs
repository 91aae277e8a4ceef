//! Measures the rig in use on a built actor (issue 11's targets): IK residual and time for
//! targets taken from captured poses, Gauss–Newton against the paper's dense sampling, and
//! `rig validate`'s acceptance of the captured poses and rejection of poses made invalid on
//! purpose (3 mm of extra lateral shift at full opening; 5° of extra roll about the
//! front-to-back axis through the condyles' midpoint).
//!
//! `cargo run --release --example rig_bench [-- WORKFLOW [ACTOR]]` (default `workflow.yaml`,
//! `actor-a`) after `jawkit run`. The captured poses and the condyles are the synthetic
//! actor's truth, regenerated from its preset, frame count and seed in the workflow.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use glam::DVec3;
use jawkit_engine::{Engine, Reporter};
use jawkit_geometry::Pose;
use jawkit_rig::ik::{sample, solve_point};
use jawkit_rig::validate::{DEFAULT_THRESHOLD_MM, rolled, shifted, validate};
use jawkit_rig::{Decoder, RigModel};

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The truth of a `simulate:` actor: its relative poses and condyle centres.
fn truth(w: &jawkit::workflow::Workflow, actor: &str) -> Result<(Vec<Pose>, [DVec3; 2])> {
    let text = std::fs::read_to_string(&w.path)?;
    let y: serde_json::Value = serde_norway::from_str(&text)?;
    let s = &y["actors"][actor]["simulate"];
    let preset = s["preset"]
        .as_str()
        .ok_or_else(|| anyhow!("actor `{actor}` is not a simulate: actor"))?;
    let frames = s["frames"].as_u64().unwrap_or(833) as usize;
    let seed = s["seed"].as_u64().unwrap_or(1);
    let t = jawkit_actor::generate(&jawkit_actor::preset(preset)?, frames, seed)?;
    let l = t.landmarks;
    Ok((t.relative_poses(), [l.condyle_left, l.condyle_right]))
}

fn ik(m: &RigModel, poses: &[Pose]) {
    let pts = &m.mandible.positions;
    let ids: Vec<usize> = (0..5).map(|k| k * (pts.len() - 1) / 4).collect();
    for (name, drag) in [
        ("from rest (0, 0, 0)", false),
        ("from the previous frame (a drag)", true),
    ] {
        let (mut res, mut ms, mut sres, mut sms) = (vec![], vec![], vec![], vec![]);
        let mut valid = true;
        for (f, t) in poses.iter().enumerate().step_by(7).skip(1) {
            let from = if drag {
                m.encode(&poses[f - 1])
            } else {
                [0.0; 3]
            };
            for &i in &ids {
                let target = t.transform_point(pts[i]);
                let g = solve_point(m, pts[i], target, from);
                let s = sample(m, &[pts[i]], &[target], from);
                valid &= m.bounds.contains(g.d) && m.bounds.contains(s.d);
                res.push(g.residual_mm);
                ms.push(g.seconds * 1e3);
                sres.push(s.residual_mm);
                sms.push(s.seconds * 1e3);
            }
        }
        let n = res.len();
        let within = res.iter().filter(|r| **r <= 0.5).count();
        let fast = ms.iter().filter(|t| **t <= 5.0).count();
        println!(
            "IK {name}, {n} targets: Gauss-Newton residual median {:.4} / p95 {:.4} / max {:.4} mm ({within} of {n} ≤ 0.5 mm), time median {:.3} / p99 {:.3} / max {:.3} ms ({fast} of {n} ≤ 5 ms); dense sampling residual median {:.4} / max {:.4} mm, time median {:.3} / max {:.3} ms; all within bounds: {valid}",
            quantile(&mut res.clone(), 0.5),
            quantile(&mut res.clone(), 0.95),
            quantile(&mut res, 1.0),
            quantile(&mut ms.clone(), 0.5),
            quantile(&mut ms.clone(), 0.99),
            quantile(&mut ms, 1.0),
            quantile(&mut sres.clone(), 0.5),
            quantile(&mut sres, 1.0),
            quantile(&mut sms.clone(), 0.5),
            quantile(&mut sms, 1.0),
        );
    }
}

fn rate(m: &RigModel, name: &str, poses: &[Pose], want_valid: bool) {
    let rows: Vec<(i64, Pose)> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| (i as i64, *p))
        .collect();
    let t0 = Instant::now();
    let v = validate(m, &rows, DEFAULT_THRESHOLD_MM);
    let ok = v.iter().filter(|v| v.valid == want_valid).count();
    let mut d: Vec<f64> = v.iter().map(|v| v.distance_mm).collect();
    println!(
        "validate {name}: {} of {} {} ({:.1} %), distance median {:.3} / p99 {:.3} / max {:.3} mm, in bounds {}, {:.2} ms per pose",
        ok,
        v.len(),
        if want_valid { "accepted" } else { "rejected" },
        100.0 * ok as f64 / v.len() as f64,
        quantile(&mut d.clone(), 0.5),
        quantile(&mut d.clone(), 0.99),
        quantile(&mut d, 1.0),
        v.iter().filter(|v| v.in_bounds).count(),
        t0.elapsed().as_secs_f64() * 1e3 / v.len() as f64
    );
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let wf = PathBuf::from(args.first().map(String::as_str).unwrap_or("workflow.yaml"));
    let actor = args.get(1).map(String::as_str).unwrap_or("actor-a");
    let w = jawkit::workflow::Workflow::load(&wf, &[])?;
    let g = jawkit::pipeline::build(&w)?;
    let engine = Engine::open_read_only(&w.store, Reporter::silent())?;
    let (poses, condyles) = truth(&w, actor).context("the actor's truth")?;
    for decoder in [Decoder::Refined, Decoder::Eq5] {
        let origin = jawkit_rig::store::Origin {
            workflow: &wf,
            sets: &[],
            actor,
        };
        let m = jawkit_rig::store::load(&engine.store, &g, &origin, decoder)?;
        println!("== {actor}, {decoder} rig, {} captured poses", poses.len());
        ik(&m, &poses);
        rate(&m, "captured poses", &poses, true);
        let open: Vec<Pose> = poses
            .iter()
            .filter(|p| m.encode(p)[0] >= 0.9)
            .copied()
            .collect();
        let shift: Vec<Pose> = open
            .iter()
            .flat_map(|p| [shifted(p, 3.0), shifted(p, -3.0)])
            .collect();
        rate(
            &m,
            "3 mm lateral shift at full opening (d1 ≥ 0.9, ±x)",
            &shift,
            false,
        );
        let a = 5f64.to_radians();
        let roll: Vec<Pose> = poses
            .iter()
            .flat_map(|p| [rolled(p, condyles, a), rolled(p, condyles, -a)])
            .collect();
        rate(
            &m,
            "5° roll about the condyles' front-to-back axis (±)",
            &roll,
            false,
        );
    }
    Ok(())
}
