//! `nlpca`: hierarchical nonlinear PCA (Scholz) with k = 1..6 components; k = 5 feeds the rig.
//!
//! Reads: `se3`, `meshes` (the mandible: ν is chosen by the held-out error in mm); optionally `truth` (synthetic actors), whose `generator.yaml` names the opening
//! passage, on which a separate NLPCA-1 is trained for the Fig. 5 comparison with PCA-1.
//! Starts (`start`): `chain` (default) trains k = 1 from PCA's solution and grows each k + 1
//! from k (`jawkit_learn::Nlpca::grow`) with ν = `chain_nu`, and beside it the rig's k = 5
//! networks from Scholz's random starts, every seed, ν chosen on held-out frames (set `rig`);
//! `pca` and `random` train every k on its own from PCA's solution or random weights.
//! Bounds (`bound`): `pca` (default) minimises E_H subject to every nested error E_{1..j}
//! staying at or below PCA's E_{1..j} (`jawkit_learn::nlpca::constrained`), `none` is E_H alone.
//! `rig_start` says where the chain's rig networks start (`chain`: grown from its k = 4).
//! `grow_last` says how the chain grows its k = 6 model, where PCA gives no bound: `new`
//! (default) trains the new component alone, keeping the k = 5 model's sub-networks exactly.
//! `refine_iterations` and `refine_slack`: each chained model with 2 ≤ k ≤ 6 under `bound: pca`
//! ends with a refinement phase (`jawkit_learn::Nlpca::refine`) that minimises its full
//! reconstruction with every term of E_H held within the slack of its trained value.
//! `input_map` is the training metric: `moments` (default) maps the se(3) vectors so that the
//! squared error is the mean squared displacement of the mandible's vertices, cross terms
//! included (`jawkit_model::metric::displacement_map`); `lever` weighs the columns alone.
//! Writes: `models` (one row per trained network: set `all`, `rig` or `opening`, k, seed, ν, kept, the
//! training report and the weights as JSON `jawkit_learn::NlpcaWeights`) and `nu_selection` (the held-out
//! error of each ν candidate). Work: `jawkit_model::training` on `jawkit_learn::Nlpca`
//! ([6, 2+2k, k, 2+2k, 6], tanh hidden layers, E_H with the 0.01 tail term, weights in
//! [−0.1, 0.1], the se(3) vectors mapped by the mandible's displacement map (`input_map:
//! moments`) or their rotations weighed by the `rotation_lever` in mm per radian (`lever`), then
//! the data scaled by 0.1 / max std). All trainings run in parallel and are seeded.

use anyhow::Result;
use jawkit_engine::{
    Context, Field, InputSpec, OutputKind, OutputSpec, ParamSet, Params, Range, Stage, StageSpec,
};
use jawkit_learn::{Bound, Grow, NlpcaConfig, Optimiser};
use jawkit_model::Xi;
use jawkit_model::rig::RIG_K;
use jawkit_model::training::{Plan, RigStart, Start, Trained};
use jawkit_tables::{meshes, models, se3, truth};
use serde::{Deserialize, Serialize};

/// The stage.
pub struct NlpcaStage;

/// The parameters of `nlpca`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NlpcaParams {
    /// models k = 1..max_k are trained (Fig. 12); k = 5 is kept for the rig
    pub max_k: usize,
    /// seeds of the k = 5 trainings; the lowest training objective is the kept NLPCA-5 (Fig. 12), and `reduction` keeps the seed whose Eq. 5 rig fits the poses best
    pub seeds: Vec<u64>,
    /// how many of `seeds` the other k use
    pub other_k_seeds: usize,
    /// weight decays tried; the one with the lowest held-out error (k = 5, mean mandible-vertex metric in mm) is used
    pub nu_candidates: Vec<f64>,
    /// every n-th frame is held out when choosing nu
    pub holdout_every: usize,
    /// optimiser iterations per training
    pub iterations: usize,
    /// mm per radian weighing the rotation part of the se(3) vectors in the training error: `mesh` is the RMS distance of the mandible's vertices from the origin, so the error is a squared displacement in mm; 1 is the paper's raw vectors (1 rad counted as 1 mm)
    pub rotation_lever: RotationLever,
    /// `lbfgs` (reaches a lower E_H) or `cg` (Scholz's conjugate gradient with golden-section line search)
    pub optimiser: OptimiserName,
    /// where the trainings start: `chain` (k = 1 at PCA's solution, each k + 1 grown from k, nu = `chain_nu`; the rig's k = 5 networks from random starts beside it), `pca` (every k at PCA's solution) or `random` (Scholz's random weights)
    pub start: StartName,
    /// weight decay of the chained models k = 1..6 (`start: chain`); one nu serves every k (README)
    pub chain_nu: f64,
    /// `pca` (every training that starts at PCA's solution or grows from a smaller model minimises E_H subject to each nested error E_1..j staying at or below PCA's: never worse than PCA at any level; random starts are unbounded) or `none` (Scholz's E_H alone)
    pub bound: BoundName,
    /// the training metric: `moments` (the se(3) error mapped so that its square is the mean squared displacement of the mandible's vertices, rotation–translation cross terms included: the Cholesky factor of their second moments) or `lever` (one lever arm per column, `rotation_lever`, no cross terms)
    pub input_map: InputMapName,
    /// where the rig's k = 5 networks start with `start: chain`: `random` (Scholz's random weights, nu chosen on held-out frames: the best Eq. 5 fit, README), `chain` (grown from the chain's k = 4, one per seed, nu = `chain_nu`) or `pca` (PCA's solution, nu chosen on held-out frames)
    pub rig_start: RigStartName,
    /// how the chain grows its k = 6 model (the full se(3), where PCA is exact and gives no bound): `new` trains only the new component's weights, so every sub-network of the k = 5 model is kept exactly and the full reconstruction can only improve on it (NLPCA-6 ≤ NLPCA-5), `all` trains every weight as for k < 6
    pub grow_last: GrowLastName,
    /// iterations of the final refinement phase of the chained models with 2 ≤ k ≤ 6 under `bound: pca` (0: none): each one's full reconstruction E_1..k minimised with every term of E_H held within `refine_slack` of the trained value and at or below PCA's
    pub refine_iterations: usize,
    /// how far (relative) each term of E_H may rise in the refinement phase
    pub refine_slack: f64,
}

impl Default for NlpcaParams {
    fn default() -> Self {
        NlpcaParams {
            max_k: 6,
            seeds: vec![1, 2, 3, 4, 5],
            other_k_seeds: 1,
            nu_candidates: vec![0.01, 0.001, 0.0001],
            holdout_every: 5,
            iterations: 3000,
            rotation_lever: RotationLever::Mesh(MeshWord::Mesh),
            optimiser: OptimiserName::Lbfgs,
            start: StartName::Chain,
            chain_nu: 1e-4,
            bound: BoundName::Pca,
            rig_start: RigStartName::Random,
            input_map: InputMapName::Moments,
            grow_last: GrowLastName::New,
            refine_iterations: 1000,
            refine_slack: 0.02,
        }
    }
}

impl ParamSet for NlpcaParams {
    fn fields() -> Vec<Field> {
        vec![
            Field::new(
                "max_k",
                Range::between(1.0, 6.0),
                "models k = 1..max_k are trained (Fig. 12); k = 5 is kept for the rig",
            ),
            Field::new(
                "seeds",
                Range::each(Range::Any),
                "seeds of the k = 5 trainings; the lowest training objective is the kept NLPCA-5 (Fig. 12), and `reduction` keeps the seed whose Eq. 5 rig fits the poses best",
            ),
            Field::new(
                "other_k_seeds",
                Range::at_least(1.0),
                "how many of `seeds` the other k use",
            ),
            Field::new(
                "nu_candidates",
                Range::each(Range::at_least(0.0)),
                "weight decays tried; the one with the lowest held-out error (k = 5, mean mandible-vertex metric in mm) is used",
            ),
            Field::new(
                "holdout_every",
                Range::at_least(2.0),
                "every n-th frame is held out when choosing nu",
            ),
            Field::new(
                "iterations",
                Range::at_least(1.0),
                "optimiser iterations per training",
            ),
            Field::new(
                "rotation_lever",
                Range::OneOf(&["mesh"]).or(Range::positive()),
                "mm per radian weighing the rotation part of the se(3) vectors in the training error: `mesh` is the RMS distance of the mandible's vertices from the origin, so the error is a squared displacement in mm; 1 is the paper's raw vectors (1 rad counted as 1 mm)",
            ),
            Field::new(
                "optimiser",
                Range::OneOf(&["lbfgs", "cg"]),
                "`lbfgs` (reaches a lower E_H) or `cg` (Scholz's conjugate gradient with golden-section line search)",
            ),
            Field::new(
                "start",
                Range::OneOf(&["chain", "pca", "random"]),
                "where the trainings start: `chain` (k = 1 at PCA's solution, each k + 1 grown from k, nu = `chain_nu`; the rig's k = 5 networks from random starts beside it), `pca` (every k at PCA's solution) or `random` (Scholz's random weights)",
            ),
            Field::new(
                "chain_nu",
                Range::at_least(0.0),
                "weight decay of the chained models k = 1..6 (`start: chain`); one nu serves every k (README)",
            ),
            Field::new(
                "bound",
                Range::OneOf(&["pca", "none"]),
                "`pca` (every training that starts at PCA's solution or grows from a smaller model minimises E_H subject to each nested error E_1..j staying at or below PCA's: never worse than PCA at any level; random starts are unbounded) or `none` (Scholz's E_H alone)",
            ),
            Field::new(
                "input_map",
                Range::OneOf(&["moments", "lever"]),
                "the training metric: `moments` (the se(3) error mapped so that its square is the mean squared displacement of the mandible's vertices, rotation–translation cross terms included: the Cholesky factor of their second moments) or `lever` (one lever arm per column, `rotation_lever`, no cross terms)",
            ),
            Field::new(
                "rig_start",
                Range::OneOf(&["random", "chain", "pca"]),
                "where the rig's k = 5 networks start with `start: chain`: `random` (Scholz's random weights, nu chosen on held-out frames: the best Eq. 5 fit, README), `chain` (grown from the chain's k = 4, one per seed, nu = `chain_nu`) or `pca` (PCA's solution, nu chosen on held-out frames)",
            ),
            Field::new(
                "grow_last",
                Range::OneOf(&["new", "all"]),
                "how the chain grows its k = 6 model (the full se(3), where PCA is exact and gives no bound): `new` trains only the new component's weights, so every sub-network of the k = 5 model is kept exactly and the full reconstruction can only improve on it (NLPCA-6 ≤ NLPCA-5), `all` trains every weight as for k < 6",
            ),
            Field::new(
                "refine_iterations",
                Range::at_least(0.0),
                "iterations of the final refinement phase of the chained models with 2 ≤ k ≤ 6 under `bound: pca` (0: none): each one's full reconstruction E_1..k minimised with every term of E_H held within `refine_slack` of the trained value and at or below PCA's",
            ),
            Field::new(
                "refine_slack",
                Range::at_least(0.0),
                "how far (relative) each term of E_H may rise in the refinement phase",
            ),
        ]
    }
}

static SPEC: StageSpec = StageSpec {
    name: "nlpca",
    version: 9,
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
    params: Params::of::<NlpcaParams>(),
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

/// The `rotation_lever` parameter: `"mesh"` or a number of mm per radian.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RotationLever {
    /// The RMS distance of the mandible's vertices from the origin.
    Mesh(MeshWord),
    /// Millimetres per radian (1 = the paper's raw se(3) vectors).
    Mm(f64),
}

impl RotationLever {
    /// The lever in mm per radian for this mandible.
    pub fn mm(self, mandible: &[glam::DVec3]) -> f64 {
        match self {
            RotationLever::Mesh(_) => jawkit_model::metric::lever_arm(mandible),
            RotationLever::Mm(l) => l,
        }
    }
}

/// The word `mesh` of [`RotationLever`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshWord {
    /// `"mesh"`.
    Mesh,
}

/// The `optimiser` parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimiserName {
    /// L-BFGS (reaches a lower E_H).
    Lbfgs,
    /// Scholz's conjugate gradient with golden-section line search.
    Cg,
}

impl OptimiserName {
    /// The learner's optimiser.
    pub fn optimiser(self) -> Optimiser {
        match self {
            OptimiserName::Lbfgs => NlpcaConfig::DEFAULT_OPTIMISER,
            OptimiserName::Cg => Optimiser::ConjugateGradient,
        }
    }
}

/// The `start` parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StartName {
    /// k = 1 at PCA's solution, each k + 1 grown from the kept k, ν per k.
    Chain,
    /// Every k at PCA's solution.
    Pca,
    /// Scholz's random weights.
    Random,
}

impl StartName {
    /// The plan's start.
    pub fn start(self) -> Start {
        match self {
            StartName::Chain => Start::Chain,
            StartName::Pca => Start::Pca,
            StartName::Random => Start::Random,
        }
    }
}

/// The `bound` parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoundName {
    /// Each nested error at or below PCA's.
    Pca,
    /// Scholz's E_H alone.
    None,
}

impl BoundName {
    /// The learner's bound.
    pub fn bound(self) -> Bound {
        match self {
            BoundName::Pca => Bound::Pca,
            BoundName::None => Bound::None,
        }
    }
}

/// The `input_map` parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InputMapName {
    /// The mandible vertices' second moments (`jawkit_model::metric::displacement_map`).
    Moments,
    /// One lever arm per column (`rotation_lever`).
    Lever,
}

impl InputMapName {
    /// The plan's input map for the mandible `points`.
    pub fn map(self, points: &[glam::DVec3]) -> Result<Option<Vec<f64>>> {
        match self {
            InputMapName::Lever => Ok(None),
            InputMapName::Moments => jawkit_model::metric::displacement_map(points)
                .map(Some)
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "the mandible's vertices lie on a line (or there are none): \
                         their second moments give no input map; set \
                         params.nlpca.input_map=lever"
                    )
                }),
        }
    }
}

/// The `grow_last` parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GrowLastName {
    /// Only the new component's weights ([`Grow::NewOnly`]).
    New,
    /// Every weight ([`Grow::All`]).
    All,
}

impl GrowLastName {
    /// The plan's way of growing the last level.
    pub fn grow(self) -> Grow {
        match self {
            GrowLastName::New => Grow::NewOnly,
            GrowLastName::All => Grow::All,
        }
    }
}

/// The `rig_start` parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RigStartName {
    /// Grown from the chain's k = 4.
    Chain,
    /// PCA's solution.
    Pca,
    /// Scholz's random weights.
    Random,
}

impl RigStartName {
    /// The plan's rig start.
    pub fn rig(self) -> RigStart {
        match self {
            RigStartName::Chain => RigStart::Chain,
            RigStartName::Pca => RigStart::Pca,
            RigStartName::Random => RigStart::Random,
        }
    }
}

impl Stage for NlpcaStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let se3 = se3::read(&cx.read_table("se3")?)?;
        let mesh = meshes::read_metric(&cx.read_table("meshes")?)?;
        let truth = truth::read_optional(cx.read_optional_table("truth")?.as_ref())?;
        let prm = cx.params::<NlpcaParams>()?;
        let lever = prm.rotation_lever.mm(&mesh.positions);
        let plan = Plan {
            max_k: prm.max_k,
            select_k: RIG_K,
            seeds: prm.seeds,
            other_k_seeds: prm.other_k_seeds,
            nu_candidates: prm.nu_candidates,
            holdout_every: prm.holdout_every,
            iterations: prm.iterations,
            optimiser: prm.optimiser.optimiser(),
            lever_mm: Some(lever),
            input_map: prm.input_map.map(&mesh.positions)?,
            start: prm.start.start(),
            chain_nu: prm.chain_nu,
            bound: prm.bound.bound(),
            rig: prm.rig_start.rig(),
            grow_last: prm.grow_last.grow(),
            refine: jawkit_learn::Refine {
                iterations: prm.refine_iterations,
                slack: prm.refine_slack,
            },
        };
        let t0 = std::time::Instant::now();
        let score = |a: &Xi, b: &Xi| jawkit_model::metric::pose_error(&mesh.positions, a, b);
        let bar = cx.progress("NLPCA trainings", plan.trainings() as u64);
        let out = plan.run_with_progress(&se3.xs, &score, &|| bar.inc(1))?;
        bar.finish();
        let mut rows: Vec<(String, Trained)> = out
            .models
            .iter()
            .cloned()
            .map(|t| (models::ALL.to_string(), t))
            .chain(
                out.rig
                    .iter()
                    .cloned()
                    .map(|t| (models::RIG.to_string(), t)),
            )
            .collect();
        // The opening passage's own NLPCA-1, for the comparison with PCA-1 (Fig. 5).
        if let Some(ranges) = truth.opening_frames()? {
            let open = se3::select(&se3, &ranges);
            if let Some(trained) = plan.train_passage(&open.xs, out.nu)? {
                rows.extend(
                    trained
                        .into_iter()
                        .map(|t| (models::OPENING.to_string(), t)),
                );
            }
        }
        let nus: Vec<String> = (1..=plan.max_k)
            .filter_map(|k| out.kept(k).map(|t| format!("{}", t.nu)))
            .collect();
        cx.note(&format!(
            "{} NLPCA trainings in {:.2} s; nu per k = [{}]; rotation lever {lever:.1} mm/rad; input map {}",
            plan.trainings() + rows.len() - out.models.len() - out.rig.len(),
            t0.elapsed().as_secs_f64(),
            nus.join(", "),
            if plan.input_map.is_some() { "moments" } else { "none" }
        ));
        cx.write_table("models", &models::write(&rows, lever)?)?;
        cx.write_table("nu_selection", &models::write_nu(&out.nu_scores)?)
    }
}
