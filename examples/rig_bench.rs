//! Measures the rig in use on a built actor (issue 11's targets): `rig pose` against the
//! evaluation's reconstructions, IK residual and time for targets taken from captured poses,
//! Gauss–Newton against the paper's dense sampling, and `rig validate`'s acceptance of the
//! captured poses and rejection of poses made invalid on purpose (3 mm of extra lateral shift
//! at full opening; 5° of extra roll about the front-to-back axis through the condyles'
//! midpoint).
//!
//! `cargo run --release --example rig_bench [-- WORKFLOW [ACTOR]]` (default `workflow.yaml`,
//! `actor-a`) after `jawkit run`. The captured poses are what the model was built from: the
//! store's latest `relative` table (with `poses: tracking`, the smoothed tracked poses). A
//! `simulate:` actor's truth (regenerated from its preset, frame count and seed) gives the
//! condyle centres for the roll, and its true poses are rated as well. IK times are the solving
//! thread's CPU time (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`), so they do not count other
//! work on the machine; wall-clock times are printed beside them.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use glam::DVec3;
use jawkit_engine::{Engine, Reporter};
use jawkit_geometry::{Pose, max_point_distance};
use jawkit_rig::ik::{sample, solve_point};
use jawkit_rig::validate::{DEFAULT_THRESHOLD_MM, Verdict, rolled, shifted, validate};
use jawkit_rig::{Decoder, RigModel};
use jawkit_tables::tracking_truth::TruthFrame;

/// The calling thread's CPU time in seconds, from `clock_gettime(CLOCK_THREAD_CPUTIME_ID)`
/// (nanoseconds, brought up to date when read). `/proc/thread-self/schedstat`, which
/// `jawkit_render::timing` reads, only advances at context switches and scheduler ticks (4 ms
/// here), far coarser than one IK solve. Declared here rather than through the `libc` crate:
/// a new dependency of the root package would change the workspace manifest, which every
/// stage's key covers.
fn thread_cpu_seconds() -> f64 {
    #[repr(C)]
    struct Timespec {
        sec: i64,
        nsec: i64,
    }
    unsafe extern "C" {
        fn clock_gettime(clock: i32, t: *mut Timespec) -> i32;
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    let mut t = Timespec { sec: 0, nsec: 0 };
    // SAFETY: `t` is a valid, writable timespec; the call only writes it.
    let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut t) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    t.sec as f64 + t.nsec as f64 * 1e-9
}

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
        let mut cpu_ms = vec![];
        let mut valid = true;
        for (f, t) in poses.iter().enumerate().step_by(7).skip(1) {
            let from = if drag {
                m.encode(&poses[f - 1])
            } else {
                [0.0; 3]
            };
            for &i in &ids {
                let target = t.transform_point(pts[i]);
                let cpu = thread_cpu_seconds();
                let g = solve_point(m, pts[i], target, from);
                cpu_ms.push((thread_cpu_seconds() - cpu) * 1e3);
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
        let fast = cpu_ms.iter().filter(|t| **t <= 5.0).count();
        println!(
            "IK {name}, {n} targets: Gauss-Newton residual median {:.4} / p95 {:.4} / max {:.4} mm ({within} of {n} ≤ 0.5 mm), thread CPU time median {:.3} / p99 {:.3} / max {:.3} ms ({fast} of {n} ≤ 5 ms), wall median {:.3} / p99 {:.3} / max {:.3} ms; dense sampling residual median {:.4} / max {:.4} mm, wall median {:.3} / max {:.3} ms; all within bounds: {valid}",
            quantile(&mut res.clone(), 0.5),
            quantile(&mut res.clone(), 0.95),
            quantile(&mut res, 1.0),
            quantile(&mut cpu_ms.clone(), 0.5),
            quantile(&mut cpu_ms.clone(), 0.99),
            quantile(&mut cpu_ms, 1.0),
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

/// The captured frames rejected, with their distance, when there are at most ten of them.
fn few_rejected(m: &RigModel, captured: &BTreeMap<i64, Pose>) {
    let rows: Vec<(i64, Pose)> = captured.iter().map(|(f, p)| (*f, *p)).collect();
    let out: Vec<String> = validate(m, &rows, DEFAULT_THRESHOLD_MM)
        .iter()
        .filter(|v| !v.valid)
        .map(|v| format!("frame {} ({:.2} mm)", v.frame, v.distance_mm))
        .collect();
    if !out.is_empty() && out.len() <= 10 {
        println!("  rejected: {}", out.join(", "));
    }
}

/// `rig pose` (the command's own code, `jawkit_rig::cmd::pose`) against the evaluation stage's
/// reconstruction errors: for every frame whose captured d is inside the bounds, the largest
/// mandible-vertex distance of T(d) to the captured pose must be the evaluation's `error_mm`.
fn pose_vs_evaluation(
    m: &RigModel,
    captured: &BTreeMap<i64, Pose>,
    params: &jawkit_table::Batch,
    errors: &jawkit_table::Batch,
) -> Result<()> {
    use jawkit_table::{col_f64, col_i64, col_str};
    let name = match m.decoder {
        Decoder::Eq5 => "final",
        Decoder::Refined => "refined",
    };
    let (model, frame, err) = (
        col_str(errors, "model")?,
        col_i64(errors, "frame")?,
        col_f64(errors, "error_mm")?,
    );
    let want: BTreeMap<i64, f64> = (0..model.len())
        .filter(|&r| model[r] == name)
        .map(|r| (frame[r], err[r]))
        .collect();
    let (frames, d1, d2, d3) = (
        col_i64(params, "frame")?,
        col_f64(params, "d1")?,
        col_f64(params, "d2")?,
        col_f64(params, "d3")?,
    );
    let (mut worst, mut n, mut outside) = (0f64, 0, 0);
    for (i, f) in frames.iter().enumerate() {
        let Ok(v) = jawkit_rig::cmd::pose(m, [d1[i], d2[i], d3[i]], false) else {
            outside += 1; // a captured d on or beyond the alpha shape's edge
            continue;
        };
        let q: Vec<f64> = serde_json::from_value(v["quaternion"].clone())?;
        let t: [f64; 3] = serde_json::from_value(v["translation"].clone())?;
        let p = Pose::new(
            glam::DQuat::from_xyzw(q[1], q[2], q[3], q[0]),
            DVec3::from_array(t),
        );
        let got = max_point_distance(&m.mandible.positions, &captured[f], &p);
        let w = want
            .get(f)
            .ok_or_else(|| anyhow!("evaluation has no `{name}` error for frame {f}"))?;
        worst = worst.max((got - w).abs());
        n += 1;
    }
    println!(
        "rig pose vs the evaluation's `{name}` reconstructions: {n} frames, largest difference in the error {worst:.1e} mm ({outside} captured d outside the bounds skipped)"
    );
    Ok(())
}

/// The share of `v` with `valid == want`, as "k of n (p %)".
fn share(v: &[&Verdict], want: bool) -> String {
    let k = v.iter().filter(|x| x.valid == want).count();
    format!(
        "{k} of {} ({:.1} %)",
        v.len(),
        100.0 * k as f64 / v.len().max(1) as f64
    )
}

/// Median of the finite values (NaN when there are none).
fn median(v: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    quantile(&mut v, 0.5)
}

/// `rig validate`'s verdicts on the captured (tracked) poses against how far tracking was from
/// the truth at each frame (`tracking_truth.frames`; its `relative_mm` is the same metric as
/// `distance_mm`, the largest mandible-vertex distance): which criterion rejects, in the clear
/// and the occluded frames, and how the verdict goes on the frames tracked close to the truth.
/// A tracked pose that the validator rejects may be a tracking error rather than a fault of the
/// rig.
fn rejections_vs_tracking(m: &RigModel, captured: &BTreeMap<i64, Pose>, truth: &[TruthFrame]) {
    let rows: Vec<(i64, Pose)> = captured.iter().map(|(f, p)| (*f, *p)).collect();
    let v = validate(m, &rows, DEFAULT_THRESHOLD_MM);
    let by_frame: BTreeMap<i64, &TruthFrame> = truth.iter().map(|t| (t.frame, t)).collect();
    let pairs: Vec<(&Verdict, &TruthFrame)> = v
        .iter()
        .filter_map(|x| by_frame.get(&x.frame).map(|t| (x, *t)))
        .collect();
    let pick = |f: &dyn Fn(&Verdict, &TruthFrame) -> bool| -> Vec<&Verdict> {
        pairs
            .iter()
            .filter(|(x, t)| f(x, t))
            .map(|(x, _)| *x)
            .collect()
    };
    let err = |want: bool| {
        median(
            pairs
                .iter()
                .filter(|(x, _)| x.valid == want)
                .map(|(_, t)| t.relative_mm),
        )
    };
    let rejected = pick(&|x, _| !x.valid);
    println!(
        "validate vs tracking error (relative_mm against the truth, the same max-vertex metric): {} rejected, tracked {:.2} mm off the truth (median), the accepted {:.2} mm; the verdict is distance_mm alone: of the rejected, {} have the encoder's d in bounds (the pose is in range but off the rig's surface), {} out of bounds",
        rejected.len(),
        err(false),
        err(true),
        rejected.iter().filter(|x| x.in_bounds).count(),
        rejected.iter().filter(|x| !x.in_bounds).count(),
    );
    for (name, occ) in [("clear", false), ("occluded", true)] {
        let sub = pick(&|_, t| t.occluded == occ);
        let err = median(
            pairs
                .iter()
                .filter(|(_, t)| t.occluded == occ)
                .map(|(_, t)| t.relative_mm),
        );
        let out = sub.iter().filter(|x| !x.in_bounds).count();
        println!(
            "  {name} frames: {} accepted; tracking error median {err:.2} mm; encoder's d out of bounds {out}",
            share(&sub, true)
        );
    }
    for within in [0.5, 1.0] {
        let near = pick(&|_, t| t.relative_mm <= within);
        println!(
            "  tracked within {within} mm of the truth: {} accepted; their rejected have distance_mm median {:.2}",
            share(&near, true),
            median(near.iter().filter(|x| !x.valid).map(|x| x.distance_mm))
        );
    }
}

/// The share of each pose set accepted at several thresholds: the trade-off between accepting
/// valid poses and rejecting perturbed ones, which the threshold sets.
fn thresholds(m: &RigModel, sets: &[(&str, &[Pose])]) {
    for (name, poses) in sets {
        let rows: Vec<(i64, Pose)> = poses
            .iter()
            .enumerate()
            .map(|(i, p)| (i as i64, *p))
            .collect();
        let v = validate(m, &rows, DEFAULT_THRESHOLD_MM);
        let line: Vec<String> = [0.6, 0.8, 1.0, 1.25, 1.5, 2.0]
            .iter()
            .map(|t| {
                let k = v.iter().filter(|x| x.distance_mm <= *t).count();
                format!("{t} mm {:.1} %", 100.0 * k as f64 / v.len() as f64)
            })
            .collect();
        println!("  accepted at threshold, {name}: {}", line.join(", "));
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let wf = PathBuf::from(args.first().map(String::as_str).unwrap_or("workflow.yaml"));
    let actor = args.get(1).map(String::as_str).unwrap_or("actor-a");
    let w = jawkit::workflow::Workflow::load(&wf, &[])?;
    let g = jawkit::pipeline::build(&w)?;
    let engine = Engine::open_read_only(&w.store, Reporter::silent())?;
    let st = jawkit_engine::status(&engine.store, &g)?;
    let hint = jawkit_rig::store::build_command(&wf, &[], actor);
    let latest = |node: &str, output: &str| {
        jawkit_rig::store::table(
            &engine.store,
            &st,
            &format!("{actor}/{node}"),
            output,
            &hint,
        )
    };
    let captured: BTreeMap<i64, Pose> =
        jawkit_tables::relative::read(&latest("relative", "relative")?)?
            .into_iter()
            .collect();
    let poses: Vec<Pose> = captured.values().copied().collect();
    let (params, errors) = (
        latest("reduction", "params")?,
        latest("evaluation", "errors")?,
    );
    let (truth_poses, condyles) = truth(&w, actor).context("the actor's truth")?;
    for decoder in [Decoder::Refined, Decoder::Eq5] {
        let origin = jawkit_rig::store::Origin {
            workflow: &wf,
            sets: &[],
            actor,
        };
        let m = jawkit_rig::store::load(&engine.store, &g, &origin, decoder)?;
        println!(
            "== {actor}, {decoder} rig, {} captured poses (the `relative` table)",
            poses.len()
        );
        pose_vs_evaluation(&m, &captured, &params, &errors)?;
        ik(&m, &poses);
        rate(&m, "captured poses", &poses, true);
        few_rejected(&m, &captured);
        if let Ok(t) = latest("tracking_truth", "frames") {
            let rows = jawkit_tables::tracking_truth::read_frames(&t)?;
            rejections_vs_tracking(&m, &captured, &rows);
        }
        rate(&m, "true poses (the simulator's)", &truth_poses, true);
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
        thresholds(
            &m,
            &[
                ("captured", &poses),
                ("true", &truth_poses),
                ("3 mm shift", &shift),
                ("5° roll", &roll),
            ],
        );
    }
    Ok(())
}
