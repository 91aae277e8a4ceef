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
//! the rest pose). The three parts' decoders (Φ1 its own, starting as Φ_gen(c1, 0, 0, 0, 0))
//! are then fitted together to the poses (`parts_fit_iterations`:
//! `jawkit_model::rig::Rig::fit_parts`), Eq. 5 fitted as the additive model it is.

use anyhow::{Result, anyhow};
use jawkit_engine::{
    Context, Field, InputSpec, OutputKind, OutputSpec, ParamSet, Params, Range, Stage, StageSpec,
};
use jawkit_learn::NlpcaConfig;
use jawkit_model::anatomy::incisal_point;
use jawkit_model::rig::{RIG_K, RefineConfig, RefinedRig, Rig, kept_rig};
use jawkit_tables::models::{self, ModelRow};
use jawkit_tables::rig::{self, RigRow};
use jawkit_tables::{meshes, se3, truth};
use serde::{Deserialize, Serialize};

/// The stage.
pub struct ReductionStage;

/// The parameters of `reduction`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReductionParams {
    /// optimiser iterations of the two one-component NLPCAs (D23, D45)
    pub part_iterations: usize,
    /// hidden units of the refined rig's residual decoder
    pub refine_hidden: usize,
    /// weight decay of the residual decoder
    pub refine_nu: f64,
    /// L-BFGS iterations fitting the residual decoder
    pub refine_iterations: usize,
    /// L-BFGS iterations fitting Eq. 5's three part decoders together to the poses (codes held); 0: the parts as trained
    pub parts_fit_iterations: usize,
    /// tanh units each of Eq. 5's part decoders is widened to before that fit (the new units start at zero output); at most its own: none added
    pub parts_fit_hidden: usize,
    /// weight decay of that fit (ν Σ w² over the three decoders, in the k = 5 network's scaled units)
    pub parts_fit_nu: f64,
}

impl Default for ReductionParams {
    fn default() -> Self {
        ReductionParams {
            part_iterations: 3000,
            refine_hidden: 24,
            refine_nu: 0.000001,
            refine_iterations: 2000,
            parts_fit_iterations: 1000,
            parts_fit_hidden: 12,
            parts_fit_nu: 0.0,
        }
    }
}

impl ParamSet for ReductionParams {
    fn fields() -> Vec<Field> {
        vec![
            Field::new(
                "part_iterations",
                Range::at_least(1.0),
                "optimiser iterations of the two one-component NLPCAs (D23, D45)",
            ),
            Field::new(
                "refine_hidden",
                Range::at_least(1.0),
                "hidden units of the refined rig's residual decoder",
            ),
            Field::new(
                "refine_nu",
                Range::at_least(0.0),
                "weight decay of the residual decoder",
            ),
            Field::new(
                "refine_iterations",
                Range::at_least(1.0),
                "L-BFGS iterations fitting the residual decoder",
            ),
            Field::new(
                "parts_fit_iterations",
                Range::at_least(0.0),
                "L-BFGS iterations fitting Eq. 5's three part decoders together to the poses (codes held); 0: the parts as trained",
            ),
            Field::new(
                "parts_fit_hidden",
                Range::at_least(0.0),
                "tanh units each of Eq. 5's part decoders is widened to before that fit (the new units start at zero output); at most its own: none added",
            ),
            Field::new(
                "parts_fit_nu",
                Range::at_least(0.0),
                "weight decay of that fit (ν Σ w² over the three decoders, in the k = 5 network's scaled units)",
            ),
        ]
    }
}

static SPEC: StageSpec = StageSpec {
    name: "reduction",
    version: 7,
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
    params: Params::of::<ReductionParams>(),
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

impl Stage for ReductionStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let prm = cx.params::<ReductionParams>()?;
        let se3 = se3::read(&cx.read_table("se3")?)?;
        let models = models::read(&cx.read_table("models")?)?;
        let mesh = meshes::read_metric(&cx.read_table("meshes")?)?;
        let truth = truth::read_optional(cx.read_optional_table("truth")?.as_ref())?;
        let landmark = truth.landmarks()?.map(|l| l.incisal);
        let incisal = incisal_point(&mesh.positions, landmark);
        let mut rigs = build_rigs(&models, &se3.xs, &prm, incisal)?;
        let all: Vec<&Rig> = rigs.iter().map(|r| &r.rig).collect();
        let best = kept_rig(&all, &se3.xs, &mesh.positions)
            .ok_or_else(|| anyhow!("no k = {RIG_K} model"))?;
        rigs[best].kept = true;
        let kept = &rigs[best];
        let cfg = RefineConfig {
            hidden: prm.refine_hidden,
            weight_decay: prm.refine_nu,
            iterations: prm.refine_iterations,
            seed: kept.seed,
        };
        let refined = RefinedRig::fit(&kept.rig, &se3.xs, &cfg)?;
        let d: Vec<[f64; 3]> = se3.xs.iter().map(|x| kept.rig.encode(x)).collect();
        let one_based = |g: &[usize]| g.iter().map(|j| j + 1).collect::<Vec<_>>();
        cx.note(&format!(
            "rigs for {} seeds (kept seed {}): lateral components {:?}, protrusive {:?}",
            rigs.len(),
            kept.seed,
            one_based(&kept.rig.lateral_group),
            one_based(&kept.rig.protrusive_group),
        ));
        cx.write_table("rig", &rig::write(&rigs, &refined, incisal)?)?;
        cx.write_table("params", &rig::write_params(&se3.frames, &d)?)
    }
}

/// The Eq. 5 rig of every seed's k = 5 network, in parallel (none kept yet). The two
/// one-component parts of a rig are trained with the ν and the training metric of the network
/// they split (the documented rule): its input map where it has one, else its rotation lever
/// (every row of the models table carries ν and the lever, the weights the map); then they
/// are fitted together with Φ1 (`Rig::fit_parts`, with `parts_fit_nu`).
fn build_rigs(
    models: &[ModelRow],
    xs: &[jawkit_model::Xi],
    prm: &ReductionParams,
    incisal: glam::DVec3,
) -> Result<Vec<RigRow>> {
    use rayon::prelude::*;
    let generals: Vec<&ModelRow> = models::for_rig(models, RIG_K);
    if generals.is_empty() {
        return Err(anyhow!(
            "the nlpca models have no k = {RIG_K} network: the rig needs it"
        ));
    }
    generals
        .par_iter()
        .with_max_len(1)
        .map(|g| {
            let part = NlpcaConfig {
                iterations: prm.part_iterations,
                seed: g.seed,
                weight_decay: g.nu,
                column_weights: match g.model.input_map() {
                    Some(_) => None,
                    None => Some(jawkit_model::metric::se3_weights(g.lever_mm)),
                },
                input_map: g.model.input_map().map(<[f64]>::to_vec),
                ..NlpcaConfig::new(1)
            };
            let mut rig = Rig::build(&g.model, xs, &part, incisal)?;
            let nu = prm.parts_fit_nu;
            rig.fit_parts(
                xs,
                prm.parts_fit_iterations,
                prm.parts_fit_hidden,
                nu,
                incisal,
            )?;
            Ok(RigRow {
                seed: g.seed,
                kept: false,
                rig,
            })
        })
        .collect()
}
