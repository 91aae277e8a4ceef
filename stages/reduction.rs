//! `reduction`: D23/D45 reduction of the k = 5 NLPCA to the three-parameter rig (Eq. 5), and
//! the refined rig.
//!
//! Reads: `se3`, `models` (the k = 5 networks of every seed), `meshes` (for the incisal point when
//! there are no landmarks), optionally `truth` (landmarks). Writes: `rig` (one row per network
//! set: seed, kept, kind `eq5` or `refined`, JSON weights) and `params` ((d1, d2, d3) of every
//! captured pose under the kept rig). A rig is built for every seed so that the evaluation can
//! report the spread over seeds; the kept rig is the seed whose Eq. 5 rig reconstructs the
//! captured poses best, and the refined rig is fitted for it.
//!
//! Conventions (see `jawkit_model::rig`): Φ(d) = Φ1(d1) + Φ2(d2) + Φ3(d3) − 2 Φ_gen(0) (the rest
//! offset once); components 2–5 are grouped into lateral and protrusive by how they move the
//! incisal point; d1 grows with opening and is a fraction of the captured range (0 closed,
//! 1 widest), d2 is mm of incisal travel towards the actor's left, d3 mm forwards (both 0 at
//! the rest pose).

use anyhow::{Result, anyhow};
use glam::DVec3;
use jawkit_capture::types::{Landmarks, from_yaml};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, ParamSpec, Stage, StageSpec};
use jawkit_geometry::Mesh;
use jawkit_learn::NlpcaConfig;
use jawkit_model::rig::{RefineConfig, RefinedParams, RefinedRig, Rig, RigParams};
use jawkit_table::{Batch, TableBuilder, col_binary, col_bool, col_f64, col_i64, col_str};

use super::nlpca::{RIG_K, read_models};

/// The stage.
pub struct Reduction;

static SPEC: StageSpec = StageSpec {
    name: "reduction",
    version: 5,
    doc: "D23/D45 reduction to the three-parameter rig (Eq. 5) plus a refined rig",
    inputs: &[
        InputSpec {
            name: "se3",
            doc: "se(3) vectors",
            optional: false,
        },
        InputSpec {
            name: "models",
            doc: "NLPCA networks",
            optional: false,
        },
        InputSpec {
            name: "meshes",
            doc: "meshes (name, obj)",
            optional: false,
        },
        InputSpec {
            name: "truth",
            doc: "truth texts (landmarks) of a synthetic actor",
            optional: true,
        },
    ],
    params: &[
        ParamSpec {
            name: "part_iterations",
            default: "3000",
            doc: "optimiser iterations of the two one-component NLPCAs (D23, D45)",
        },
        ParamSpec {
            name: "refine_hidden",
            default: "24",
            doc: "hidden units of the refined rig's residual decoder",
        },
        ParamSpec {
            name: "refine_nu",
            default: "0.000001",
            doc: "weight decay of the residual decoder",
        },
        ParamSpec {
            name: "refine_iterations",
            default: "2000",
            doc: "L-BFGS iterations fitting the residual decoder",
        },
    ],
    outputs: &[
        OutputSpec {
            name: "rig",
            kind: OutputKind::Table,
            doc: "seed, kept, kind (eq5 or refined), params (JSON)",
        },
        OutputSpec {
            name: "params",
            kind: OutputKind::Table,
            doc: "frame, d1 (fraction of the captured opening), d2, d3 (mm of incisal travel left and forwards) under the kept rig",
        },
    ],
};

/// The mesh of the error metric: `mandible` if present, else `lower`.
pub(crate) fn eval_mesh(t: &Batch) -> Result<Mesh> {
    let names = col_str(t, "name")?;
    let objs = col_binary(t, "obj")?;
    let i = names
        .iter()
        .position(|n| n == "mandible")
        .or_else(|| names.iter().position(|n| n == "lower"))
        .ok_or_else(|| {
            anyhow!(
                "the meshes table has no `mandible` or `lower` mesh (it has: {})",
                names.join(", ")
            )
        })?;
    let text = String::from_utf8(objs[i].clone())
        .map_err(|_| anyhow!("mesh `{}` is not UTF-8 OBJ text", names[i]))?;
    Mesh::parse_obj(&text).map_err(|e| anyhow!("mesh `{}`: {e}", names[i]))
}

/// The landmarks of a truth table, when it has them.
pub(crate) fn landmarks(truth: Option<&Batch>) -> Result<Option<Landmarks>> {
    let Some(t) = truth else { return Ok(None) };
    let l = col_str(t, "landmarks_yaml")?;
    match l.first().filter(|s| !s.trim().is_empty()) {
        Some(text) => Ok(Some(from_yaml(text, "truth/landmarks.yaml")?)),
        None => Ok(None),
    }
}

/// The incisal point: the landmark if known, else the mesh's most anterior (−y) vertex.
pub(crate) fn incisal_point(mesh: &Mesh, lm: Option<&Landmarks>) -> DVec3 {
    match lm {
        Some(l) => DVec3::from_array(l.incisal),
        None => mesh
            .positions
            .iter()
            .copied()
            .min_by(|a, b| a.y.total_cmp(&b.y))
            .unwrap_or(DVec3::ZERO),
    }
}

/// One rig row.
pub(crate) struct RigRow {
    pub seed: u64,
    pub kept: bool,
    pub rig: Rig,
}

/// Reads the rig table: every Eq. 5 rig and the refined rig of the kept seed.
pub(crate) fn read_rigs(t: &Batch) -> Result<(Vec<RigRow>, RefinedRig)> {
    let seed = col_i64(t, "seed")?;
    let kept = col_bool(t, "kept")?;
    let kind = col_str(t, "kind")?;
    let params = col_str(t, "params")?;
    let mut rigs = Vec::new();
    let mut refined = None;
    for i in 0..seed.len() {
        if kind[i] == "refined" {
            let p: RefinedParams =
                serde_json::from_str(&params[i]).map_err(|e| anyhow!("rig row {i}: {e}"))?;
            refined = Some(RefinedRig::from_params(&p)?);
        } else {
            let p: RigParams =
                serde_json::from_str(&params[i]).map_err(|e| anyhow!("rig row {i}: {e}"))?;
            rigs.push(RigRow {
                seed: seed[i] as u64,
                kept: kept[i],
                rig: Rig::from_params(&p)?,
            });
        }
    }
    Ok((
        rigs,
        refined.ok_or_else(|| anyhow!("the rig table has no refined rig"))?,
    ))
}

/// Reads the params table: frames and (d1, d2, d3).
pub(crate) fn read_params(t: &Batch) -> Result<(Vec<i64>, Vec<[f64; 3]>)> {
    let f = col_i64(t, "frame")?;
    let (a, b, c) = (col_f64(t, "d1")?, col_f64(t, "d2")?, col_f64(t, "d3")?);
    Ok((f, (0..a.len()).map(|i| [a[i], b[i], c[i]]).collect()))
}

impl Stage for Reduction {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let (frames, xs) = super::log::read_se3(&cx.read_table("se3")?)?;
        let models = read_models(&cx.read_table("models")?)?;
        let mesh = eval_mesh(&cx.read_table("meshes")?)?;
        let truth = if cx.has_input("truth") {
            Some(cx.read_table("truth")?)
        } else {
            None
        };
        let lm = landmarks(truth.as_ref())?;
        let incisal = incisal_point(&mesh, lm.as_ref());
        let generals: Vec<_> = models
            .iter()
            .filter(|m| m.set == "all" && m.k == RIG_K)
            .collect();
        if generals.is_empty() {
            return Err(anyhow!(
                "the nlpca models have no k = {RIG_K} network: the rig needs it"
            ));
        }
        let part_iterations: usize = cx.param("part_iterations")?;
        let built: Vec<Result<RigRow>> = {
            use rayon::prelude::*;
            generals
                .par_iter()
                .with_max_len(1)
                .map(|g| {
                    let part = NlpcaConfig {
                        iterations: part_iterations,
                        seed: g.seed,
                        weight_decay: nu_of(&models, g.seed),
                        column_weights: Some(jawkit_model::metric::se3_weights(g.lever_mm)),
                        ..NlpcaConfig::new(1)
                    };
                    Rig::build(&g.model, &xs, &part, incisal).map(|rig| RigRow {
                        seed: g.seed,
                        kept: false,
                        rig,
                    })
                })
                .collect()
        };
        let mut rigs: Vec<RigRow> = built.into_iter().collect::<Result<_>>()?;
        // The kept rig: the seed whose Eq. 5 rig reconstructs the captured poses best (mean of
        // the mandible metric). Not the NLPCA's lowest objective: that objective cannot see
        // whether the five components add up as Eq. 5 assumes, and after long trainings the
        // lowest objective can come with the worst rig. Every seed's error is reported.
        let fit: Vec<f64> = rigs
            .iter()
            .map(|r| {
                let rec: Vec<jawkit_model::Xi> =
                    xs.iter().map(|x| r.rig.decode(r.rig.encode(x))).collect();
                jawkit_model::Stats::of(&jawkit_model::metric::pose_errors(
                    &mesh.positions,
                    &xs,
                    &rec,
                ))
                .mean
            })
            .collect();
        let best = (0..rigs.len())
            .min_by(|&a, &b| fit[a].total_cmp(&fit[b]))
            .ok_or_else(|| anyhow!("no k = {RIG_K} model"))?;
        rigs[best].kept = true;
        let kept = &rigs[best];
        let cfg = RefineConfig {
            hidden: cx.param("refine_hidden")?,
            weight_decay: cx.param("refine_nu")?,
            iterations: cx.param("refine_iterations")?,
            seed: kept.seed,
        };
        let refined = RefinedRig::fit(&kept.rig, &xs, &cfg)?;
        let d: Vec<[f64; 3]> = xs.iter().map(|x| kept.rig.encode(x)).collect();
        let one_based = |g: &[usize]| g.iter().map(|j| j + 1).collect::<Vec<_>>();
        cx.note(&format!(
            "rigs for {} seeds (kept seed {}): lateral components {:?}, protrusive {:?}",
            rigs.len(),
            kept.seed,
            one_based(&kept.rig.lateral_group),
            one_based(&kept.rig.protrusive_group),
        ));
        let mut seeds: Vec<i64> = rigs.iter().map(|r| r.seed as i64).collect();
        let mut kept_col: Vec<bool> = rigs.iter().map(|r| r.kept).collect();
        let mut kinds: Vec<&str> = vec!["eq5"; rigs.len()];
        let mut params: Vec<String> = rigs
            .iter()
            .map(|r| serde_json::to_string(&r.rig.to_params()))
            .collect::<Result<_, _>>()?;
        seeds.push(kept.seed as i64);
        kept_col.push(true);
        kinds.push("refined");
        params.push(serde_json::to_string(&refined.to_params())?);
        let rig = TableBuilder::new()
            .i64("seed", seeds)
            .bool("kept", kept_col)
            .str("kind", &kinds)
            .str("params", &params)
            .meta("incisal", &format!("{:?}", incisal.to_array()))
            .build()?;
        cx.write_table("rig", &rig)?;
        let p = TableBuilder::new()
            .i64("frame", frames)
            .f64("d1", d.iter().map(|d| d[0]).collect())
            .f64("d2", d.iter().map(|d| d[1]).collect())
            .f64("d3", d.iter().map(|d| d[2]).collect())
            .meta("units", "d1: fraction of the captured opening (0 closed, 1 widest); d2: mm of incisal travel towards the actor's left; d3: mm of incisal travel forwards; d2 = d3 = 0 at the rest pose")
            .build()?;
        cx.write_table("params", &p)
    }
}

/// The ν the k = 5 model of `seed` was trained with (the parts use the same).
fn nu_of(models: &[super::nlpca::ModelRow], seed: u64) -> f64 {
    models
        .iter()
        .find(|m| m.set == "all" && m.k == RIG_K && m.seed == seed)
        .map(|m| m.nu)
        .unwrap_or(0.001)
}
