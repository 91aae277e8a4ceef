//! `nlpca`: hierarchical nonlinear PCA (Scholz) with k = 1..6 components; k = 5 feeds the rig.
//!
//! Reads: `se3`, `meshes` (the mandible: ν is chosen by the held-out error in mm); optionally `truth` (synthetic actors), whose `generator.yaml` names the opening
//! passage, on which a separate NLPCA-1 is trained for the Fig. 5 comparison with PCA-1.
//! Writes: `models` (one row per trained network: set `all` or `opening`, k, seed, ν, kept, the
//! training report and the weights as JSON `NlpcaParams`) and `nu_selection` (the held-out
//! error of each ν candidate). Work: `jawkit_model::training` on `jawkit_learn::Nlpca`
//! ([6, 2+2k, k, 2+2k, 6], tanh hidden layers, E_H with the 0.01 tail term, weights in
//! [−0.1, 0.1], rotations weighed by the `rotation_lever` in mm per radian, then the data scaled
//! by 0.1 / max std). All trainings run in parallel and are seeded.

use anyhow::{Result, anyhow, bail};
use jawkit_capture::types::{Generator, PassageKind, from_yaml};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, ParamSpec, Stage, StageSpec};
use jawkit_learn::{Nlpca, NlpcaConfig, NlpcaParams, Optimiser};
use jawkit_model::Xi;
use jawkit_model::training::{Plan, Trained};
use jawkit_table::{Batch, TableBuilder, col_bool, col_f64, col_i64, col_str};

/// The stage.
pub struct NlpcaStage;

/// The k of the rig (the paper's five components: opening, two lateral, two protrusive).
pub const RIG_K: usize = 5;

static SPEC: StageSpec = StageSpec {
    name: "nlpca",
    version: 3,
    doc: "hierarchical nonlinear PCA (Scholz) with k = 1..6 components; nu chosen on held-out frames",
    inputs: &[
        InputSpec {
            name: "se3",
            doc: "se(3) vectors",
            optional: false,
        },
        InputSpec {
            name: "meshes",
            doc: "meshes (name, obj): the mandible for the held-out error in mm",
            optional: false,
        },
        InputSpec {
            name: "truth",
            doc: "truth texts of a synthetic actor (for the opening passage)",
            optional: true,
        },
    ],
    params: &[
        ParamSpec {
            name: "max_k",
            default: "6",
            doc: "models k = 1..max_k are trained (Fig. 12); k = 5 is kept for the rig",
        },
        ParamSpec {
            name: "seeds",
            default: "[1, 2, 3, 4, 5]",
            doc: "seeds of the k = 5 trainings; the lowest training objective is the kept NLPCA-5 (Fig. 12), and `reduction` keeps the seed whose Eq. 5 rig fits the poses best",
        },
        ParamSpec {
            name: "other_k_seeds",
            default: "1",
            doc: "how many of `seeds` the other k use",
        },
        ParamSpec {
            name: "nu_candidates",
            default: "[0.01, 0.001, 0.0001]",
            doc: "weight decays tried; the one with the lowest held-out error (k = 5, mean mandible-vertex metric in mm) is used",
        },
        ParamSpec {
            name: "holdout_every",
            default: "5",
            doc: "every n-th frame is held out when choosing nu",
        },
        ParamSpec {
            name: "iterations",
            default: "3000",
            doc: "optimiser iterations per training",
        },
        ParamSpec {
            name: "rotation_lever",
            default: "\"mesh\"",
            doc: "mm per radian weighing the rotation part of the se(3) vectors in the training error: `mesh` is the RMS distance of the mandible's vertices from the origin, so the error is a squared displacement in mm; 1 is the paper's raw vectors (1 rad counted as 1 mm)",
        },
        ParamSpec {
            name: "optimiser",
            default: "\"lbfgs\"",
            doc: "`lbfgs` (reaches a lower E_H) or `cg` (Scholz's conjugate gradient with golden-section line search)",
        },
    ],
    outputs: &[
        OutputSpec {
            name: "models",
            kind: OutputKind::Table,
            doc: "set, k, seed, nu, kept, objective, hierarchical_error, iterations, lever_mm, params (JSON weights)",
        },
        OutputSpec {
            name: "nu_selection",
            kind: OutputKind::Table,
            doc: "nu, heldout and train mean error (mm, mandible metric), chosen",
        },
    ],
};

/// One row of the models table.
pub(crate) struct ModelRow {
    pub set: String,
    pub k: usize,
    pub seed: u64,
    pub nu: f64,
    pub kept: bool,
    /// The rotation lever (mm per radian) the model was trained with.
    pub lever_mm: f64,
    pub model: Nlpca,
}

/// Reads the models table.
pub(crate) fn read_models(t: &Batch) -> Result<Vec<ModelRow>> {
    let set = col_str(t, "set")?;
    let k = col_i64(t, "k")?;
    let seed = col_i64(t, "seed")?;
    let kept = col_bool(t, "kept")?;
    let nu = col_f64(t, "nu")?;
    let params = col_str(t, "params")?;
    let lever = col_f64(t, "lever_mm")?;
    (0..k.len())
        .map(|i| {
            let p: NlpcaParams = serde_json::from_str(&params[i])
                .map_err(|e| anyhow!("models row {i}: weights JSON: {e}"))?;
            Ok(ModelRow {
                set: set[i].clone(),
                k: k[i] as usize,
                seed: seed[i] as u64,
                nu: nu[i],
                kept: kept[i],
                lever_mm: lever[i],
                model: Nlpca::from_params(&p).map_err(|e| anyhow!("models row {i}: {e}"))?,
            })
        })
        .collect()
}

/// The kept model of a set and k.
pub(crate) fn kept<'a>(rows: &'a [ModelRow], set: &str, k: usize) -> Result<&'a ModelRow> {
    rows.iter()
        .find(|r| r.set == set && r.k == k && r.kept)
        .ok_or_else(|| anyhow!("the nlpca models have no kept k = {k} model of set `{set}`"))
}

/// The frames of the opening passage, from a truth table (None when it has no generator).
pub(crate) fn opening_frames(truth: &Batch) -> Result<Option<Vec<(i64, i64)>>> {
    let g = col_str(truth, "generator_yaml")?;
    let Some(text) = g.first().filter(|s| !s.trim().is_empty()) else {
        return Ok(None);
    };
    let generator: Generator = from_yaml(text, "truth/generator.yaml")?;
    let r: Vec<(i64, i64)> = generator
        .passages
        .iter()
        .filter(|p| p.kind == PassageKind::Opening)
        .map(|p| (p.first, p.last))
        .collect();
    Ok(if r.is_empty() { None } else { Some(r) })
}

/// The rows of `xs` whose frame is in one of the ranges.
pub(crate) fn select(frames: &[i64], xs: &[Xi], ranges: &[(i64, i64)]) -> (Vec<i64>, Vec<Xi>) {
    frames
        .iter()
        .zip(xs)
        .filter(|(f, _)| ranges.iter().any(|(a, b)| *f >= a && *f <= b))
        .map(|(f, x)| (*f, *x))
        .unzip()
}

/// The `rotation_lever` parameter: "mesh" or a positive number (mm per radian).
fn rotation_lever(cx: &Context<'_>, mandible: &[glam::DVec3]) -> Result<f64> {
    let v: serde_json::Value = cx.param("rotation_lever")?;
    match &v {
        serde_json::Value::String(s) if s == "mesh" => {
            Ok(jawkit_model::metric::lever_arm(mandible))
        }
        serde_json::Value::Number(n) => match n.as_f64() {
            Some(l) if l > 0.0 && l.is_finite() => Ok(l),
            _ => bail!(
                "params.nlpca.rotation_lever = {n}: use a number > 0 (mm per radian) or \"mesh\""
            ),
        },
        _ => bail!(
            "params.nlpca.rotation_lever = {v}: use \"mesh\" or a number > 0 (mm per radian; 1 = the paper's raw se(3) vectors)"
        ),
    }
}

fn optimiser(cx: &Context<'_>) -> Result<Optimiser> {
    let s: String = cx.param("optimiser")?;
    match s.as_str() {
        "lbfgs" => Ok(NlpcaConfig::DEFAULT_OPTIMISER),
        "cg" => Ok(Optimiser::ConjugateGradient),
        _ => bail!("params.nlpca.optimiser = {s:?}: use \"lbfgs\" or \"cg\""),
    }
}

impl Stage for NlpcaStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let (frames, xs) = super::log::read_se3(&cx.read_table("se3")?)?;
        let mesh = super::reduction::eval_mesh(&cx.read_table("meshes")?)?;
        let lever = rotation_lever(cx, &mesh.positions)?;
        let plan = Plan {
            max_k: cx.param("max_k")?,
            select_k: RIG_K,
            seeds: cx.param("seeds")?,
            other_k_seeds: cx.param("other_k_seeds")?,
            nu_candidates: cx.param("nu_candidates")?,
            holdout_every: cx.param("holdout_every")?,
            iterations: cx.param("iterations")?,
            optimiser: optimiser(cx)?,
            lever_mm: Some(lever),
        };
        let t0 = std::time::Instant::now();
        let score = |a: &Xi, b: &Xi| jawkit_model::metric::pose_error(&mesh.positions, a, b);
        let bar = cx.progress("NLPCA trainings", plan.trainings() as u64);
        let out = plan.run_with_progress(&xs, &score, &|| bar.inc(1))?;
        bar.finish();
        let mut rows: Vec<(String, Trained)> = out
            .models
            .iter()
            .cloned()
            .map(|t| ("all".to_string(), t))
            .collect();
        let opening = if cx.has_input("truth") {
            opening_frames(&cx.read_table("truth")?)?
        } else {
            None
        };
        if let Some(ranges) = opening {
            let (_, open) = select(&frames, &xs, &ranges);
            if open.len() >= 3 {
                let configs: Vec<NlpcaConfig> = plan
                    .seeds
                    .iter()
                    .map(|&seed| plan.config(1, seed, out.nu))
                    .collect();
                let mut trained: Vec<Trained> = Nlpca::train_all(&open, &configs)
                    .into_iter()
                    .zip(&configs)
                    .map(|(m, c)| {
                        m.map(|model| Trained {
                            k: 1,
                            seed: c.seed,
                            nu: out.nu,
                            kept: false,
                            model,
                        })
                        .map_err(|e| {
                            anyhow!("NLPCA-1 of the opening passage, seed {}: {e}", c.seed)
                        })
                    })
                    .collect::<Result<_>>()?;
                let best = (0..trained.len())
                    .min_by(|&a, &b| {
                        trained[a]
                            .model
                            .report
                            .objective
                            .total_cmp(&trained[b].model.report.objective)
                    })
                    .expect("one seed");
                trained[best].kept = true;
                rows.extend(trained.into_iter().map(|t| ("opening".to_string(), t)));
            }
        }
        let secs = t0.elapsed().as_secs_f64();
        cx.note(&format!(
            "{} NLPCA trainings in {secs:.2} s; nu = {}; rotation lever {lever:.1} mm/rad",
            rows.len(),
            out.nu
        ));
        let g = |f: &dyn Fn(&Trained) -> f64| rows.iter().map(|(_, t)| f(t)).collect::<Vec<f64>>();
        let params: Vec<String> = rows
            .iter()
            .map(|(_, t)| serde_json::to_string(&t.model.to_params()))
            .collect::<Result<_, _>>()?;
        let models = TableBuilder::new()
            .str(
                "set",
                &rows.iter().map(|r| r.0.as_str()).collect::<Vec<_>>(),
            )
            .i64("k", rows.iter().map(|(_, t)| t.k as i64).collect())
            .i64("seed", rows.iter().map(|(_, t)| t.seed as i64).collect())
            .f64("nu", g(&|t| t.nu))
            .bool("kept", rows.iter().map(|(_, t)| t.kept).collect())
            .f64("objective", g(&|t| t.model.report.objective))
            .f64(
                "hierarchical_error",
                g(&|t| t.model.report.hierarchical_error),
            )
            .i64(
                "iterations",
                rows.iter()
                    .map(|(_, t)| t.model.report.iterations as i64)
                    .collect(),
            )
            .f64("lever_mm", vec![lever; rows.len()])
            .str("params", &params)
            .build()?;
        cx.write_table("models", &models)?;
        let nu = TableBuilder::new()
            .f64("nu", out.nu_scores.iter().map(|s| s.nu).collect())
            .f64("heldout", out.nu_scores.iter().map(|s| s.heldout).collect())
            .f64("train", out.nu_scores.iter().map(|s| s.train).collect())
            .bool(
                "chosen",
                out.nu_scores.iter().map(|s| s.nu == out.nu).collect(),
            )
            .build()?;
        cx.write_table("nu_selection", &nu)
    }
}
