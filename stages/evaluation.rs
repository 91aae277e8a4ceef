//! `evaluation`: reconstruction and synthesis errors in mm, against the truth, and the anatomy
//! of the opening modes (paper §5, Fig. 5, 6, 12, 13).
//!
//! Reads: `se3`, `pca`, `models`, `rig`, `params`, `bounds`, `meshes`; optionally `truth_poses`
//! and `truth` of a synthetic actor. Error metric: both poses applied to the mandible mesh, the
//! largest vertex distance (mm).
//! Writes:
//! - `errors` (model, frame, error_mm) for `pca-1..6`, `nlpca-1..6` (kept networks), `final`
//!   (Eq. 5, kept seed), `refined`, `final-seed-S` (Eq. 5 of every seed), and where truth exists
//!   `final-vs-truth` and the opening passage's `opening-pca1` and `opening-nlpca1` (models fitted
//!   on that passage only);
//! - `synthesis` (bounded, d1 d2 d3, nearest_frame, nearest_mm): poses synthesised by the rig
//!   with and without the d1-dependent bounds, and the distance to the closest captured pose;
//! - `paths` (figure, series, point, frame, t, x y z in the upper-teeth frame, gap): the points
//!   the report draws (Fig. 5 opening modes with condyles, Fig. 6 lateral and protrusive modes)
//!   with each condyle's signed gap to the eminence (mm, NaN if unknown), and, where truth
//!   exists, the eminence itself (figure `eminence`: the true condyle centres the gaps are
//!   measured to);
//! - `figure_poses` (figure, series, t, frame, se(3) vector, gaps): the poses the report renders
//!   as pictures of the mandible: [`FIGURE_VALUES`] values of PCA-1 and NLPCA-1 (Fig. 5), of d2
//!   and d3 (Fig. 6), evenly over each mode's captured range, and the final model's worst pose,
//!   captured and reconstructed (Fig. 12d);
//! - `metrics` (key, value): the anatomy gap statistics, and the hierarchical error E_H of every
//!   kept NLPCA-k and of PCA on the same terms (`hierarchy.nlpca.k{k}`, `hierarchy.pca.k{k}`).

use std::collections::BTreeMap;

use anyhow::{Result, anyhow};
use glam::DVec3;
use jawkit_engine::{
    Context, Field, InputSpec, OutputKind, OutputSpec, ParamSet, Params, Range, Stage, StageSpec,
};
use jawkit_geometry::{Mesh, se3};
use jawkit_learn::{Nlpca, Pca};
use jawkit_model::anatomy::{
    Condyles, GapStats, SampledEminence, condyle_positions, incisal_point, mode_gaps,
};
use jawkit_model::metric::{Nearest, pose_errors};
use jawkit_model::{Bounds, Rig, Stats, Xi, bounds};
use jawkit_tables::evaluation::{self as tables, Errors, FigurePose, Key, Paths, SynthRow};
use jawkit_tables::models::{self, ModelRow};
use jawkit_tables::rig::Rigs;
use jawkit_tables::se3::{self as se3_table, Se3};
use jawkit_tables::{meshes, pca, relative, rig, truth};
use serde::{Deserialize, Serialize};

/// The stage.
pub struct EvaluationStage;

/// The parameters of `evaluation`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationParams {
    /// random rig poses synthesised with and without bounds (Fig. 13)
    pub synthesis_poses: usize,
    /// seed of the synthesis draws
    pub synthesis_seed: u64,
    /// samples along each mode drawn in Fig. 5 and Fig. 6
    pub mode_steps: usize,
}

impl Default for EvaluationParams {
    fn default() -> Self {
        EvaluationParams {
            synthesis_poses: 1000,
            synthesis_seed: 1,
            mode_steps: 41,
        }
    }
}

impl ParamSet for EvaluationParams {
    fn fields() -> Vec<Field> {
        vec![
            Field::new(
                "synthesis_poses",
                Range::at_least(1.0),
                "random rig poses synthesised with and without bounds (Fig. 13)",
            ),
            Field::new("synthesis_seed", Range::Any, "seed of the synthesis draws"),
            Field::new(
                "mode_steps",
                Range::at_least(2.0),
                "samples along each mode drawn in Fig. 5 and Fig. 6",
            ),
        ]
    }
}

static SPEC: StageSpec = StageSpec {
    name: "evaluation",
    version: 3,
    doc: "reconstruction and synthesis errors in mm, against the truth, and condyle gaps",
    inputs: &[
        InputSpec {
            name: "se3",
            doc: "se(3) vectors",
            optional: false,
        },
        InputSpec {
            name: "pca",
            doc: "PCA model",
            optional: false,
        },
        InputSpec {
            name: "models",
            doc: "NLPCA networks",
            optional: false,
        },
        InputSpec {
            name: "rig",
            doc: "rigs",
            optional: false,
        },
        InputSpec {
            name: "params",
            doc: "(d1, d2, d3) per pose",
            optional: false,
        },
        InputSpec {
            name: "bounds",
            doc: "alpha-shape bounds",
            optional: false,
        },
        InputSpec {
            name: "meshes",
            doc: "meshes (name, obj)",
            optional: false,
        },
        InputSpec {
            name: "truth_poses",
            doc: "true world poses of a synthetic actor",
            optional: true,
        },
        InputSpec {
            name: "truth",
            doc: "truth texts of a synthetic actor",
            optional: true,
        },
    ],
    params: Params::of::<EvaluationParams>(),
    outputs: &[
        OutputSpec {
            name: "errors",
            kind: OutputKind::Table,
            doc: "model, frame, error_mm",
        },
        OutputSpec {
            name: "synthesis",
            kind: OutputKind::Table,
            doc: "bounded, d1, d2, d3, nearest_frame, nearest_mm",
        },
        OutputSpec {
            name: "paths",
            kind: OutputKind::Table,
            doc: "figure, series, point, frame, t, x, y, z, gap",
        },
        OutputSpec {
            name: "figure_poses",
            kind: OutputKind::Table,
            doc: "figure, series, t, frame, se(3) vector, condyle gaps: the poses the report renders",
        },
        OutputSpec {
            name: "metrics",
            kind: OutputKind::Table,
            doc: "key, value",
        },
    ],
};

/// Everything the evaluation reads, parsed.
struct Inputs {
    se3: Se3,
    pca: Pca,
    models: Vec<ModelRow>,
    rigs: Rigs,
    /// The index of the kept rig in `rigs.rigs`.
    kept: usize,
    /// (d1, d2, d3) of every captured pose under the kept rig.
    d: Vec<[f64; 3]>,
    shapes: Bounds,
    mesh: Mesh,
    /// The true relative poses by frame (synthetic actors).
    truth_xi: Option<BTreeMap<i64, Xi>>,
    /// The frame ranges of the opening passage (synthetic actors).
    opening: Option<Vec<(i64, i64)>>,
    incisal: DVec3,
    condyles: Option<Condyles>,
}

impl Inputs {
    fn read(cx: &Context<'_>) -> Result<Inputs> {
        let se3 = se3_table::read(&cx.read_table("se3")?)?;
        let d = rig::read_params(&cx.read_table("params")?)?.d;
        let shapes = jawkit_tables::bounds::read(&cx.read_table("bounds")?)?.shapes(&d)?;
        let mesh = meshes::read_metric(&cx.read_table("meshes")?)?;
        let truth = truth::read_optional(cx.read_optional_table("truth")?.as_ref())?;
        let lm = truth.landmarks()?;
        let rigs = rig::read(&cx.read_table("rig")?)?;
        let truth_xi = match cx.read_optional_table("truth_poses")? {
            Some(t) if t.num_rows() > 0 => Some(
                relative::read_world(&t)?
                    .iter()
                    .map(|(f, p)| (*f, se3::log(p)))
                    .collect(),
            ),
            _ => None,
        };
        Ok(Inputs {
            pca: pca::read(&cx.read_table("pca")?)?.pca,
            models: models::read(&cx.read_table("models")?)?,
            kept: rigs.kept()?,
            rigs,
            d,
            shapes,
            incisal: incisal_point(&mesh.positions, lm.as_ref().map(|l| l.incisal)),
            condyles: lm.as_ref().map(|l| {
                [
                    DVec3::from_array(l.condyle_left),
                    DVec3::from_array(l.condyle_right),
                ]
            }),
            mesh,
            truth_xi,
            opening: truth.opening_frames()?,
            se3,
        })
    }

    fn final_rig(&self) -> &Rig {
        &self.rigs.rigs[self.kept].rig
    }
}

/// The final model's reconstruction and errors, and each seed's mean error.
struct FinalFit {
    rec: Vec<Xi>,
    err: Vec<f64>,
    seed_means: Vec<f64>,
}

fn sweep(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect()
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    })
}

fn to_xi(v: Vec<f64>) -> Xi {
    v.try_into().expect("six values")
}

/// PCA-k, NLPCA-k (kept networks), Eq. 5 of the kept seed (`final`), the refined rig, and Eq. 5
/// of every seed (`final-seed-S`).
fn reconstruction_errors(inp: &Inputs, errors: &mut Errors) -> Result<FinalFit> {
    let (frames, xs, pts) = (&inp.se3.frames, &inp.se3.xs, &inp.mesh.positions);
    for k in 1..=inp.pca.components.len() {
        let rec: Vec<Xi> = xs
            .iter()
            .map(|x| to_xi(inp.pca.reconstruct(x, k).expect("k ≤ 6")))
            .collect();
        errors.add(&format!("pca-{k}"), frames, pose_errors(pts, xs, &rec));
    }
    let mut ks: Vec<usize> = inp
        .models
        .iter()
        .filter(|m| m.set == models::ALL)
        .map(|m| m.k)
        .collect();
    ks.dedup();
    for k in ks {
        let m = &models::kept(&inp.models, models::ALL, k)?.model;
        let rec: Vec<Xi> = xs
            .iter()
            .map(|x| to_xi(m.reconstruct(x).expect("d = 6")))
            .collect();
        errors.add(&format!("nlpca-{k}"), frames, pose_errors(pts, xs, &rec));
    }
    let seed_recs: Vec<Vec<Xi>> = inp
        .rigs
        .rigs
        .iter()
        .map(|r| xs.iter().map(|x| r.rig.decode(r.rig.encode(x))).collect())
        .collect();
    let seed_errs: Vec<Vec<f64>> = seed_recs
        .iter()
        .map(|rec| pose_errors(pts, xs, rec))
        .collect();
    errors.add("final", frames, seed_errs[inp.kept].clone());
    let refined = &inp.rigs.refined;
    let refined_rec: Vec<Xi> = xs
        .iter()
        .map(|x| refined.decode(refined.encode(x)))
        .collect();
    errors.add("refined", frames, pose_errors(pts, xs, &refined_rec));
    for (r, e) in inp.rigs.rigs.iter().zip(&seed_errs) {
        errors.add(&format!("final-seed-{}", r.seed), frames, e.clone());
    }
    Ok(FinalFit {
        seed_means: seed_errs.iter().map(|e| Stats::of(e).mean).collect(),
        rec: seed_recs[inp.kept].clone(),
        err: seed_errs[inp.kept].clone(),
    })
}

/// The kept rig is the seed whose Eq. 5 rig fits best (`reduction`); when the median seed is
/// far worse, the rig depends on the seed, which a user must hear (seen after very long
/// trainings: the components of some seeds interact and do not add up).
fn seed_warning(seed_means: &[f64], kept: usize) -> Option<String> {
    if seed_means.len() < 3 {
        return None;
    }
    let mut sorted = seed_means.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let kept_mean = seed_means[kept];
    (median > 2.0 * kept_mean).then(|| format!(
        "warning: the rig depends on the seed: the kept Eq. 5 rig has a mean error of {kept_mean:.2} mm, the median over seeds {median:.2} mm (the other seeds' NLPCA components do not add up as Eq. 5 assumes); try fewer params.nlpca.iterations or more seeds"
    ))
}

/// `final-vs-truth`: the final model against the true poses of the frames that have them.
fn truth_errors(inp: &Inputs, fit: &FinalFit, errors: &mut Errors) {
    let Some(tx) = &inp.truth_xi else { return };
    let (mut fr, mut a, mut b) = (Vec::new(), Vec::new(), Vec::new());
    for (i, f) in inp.se3.frames.iter().enumerate() {
        if let Some(t) = tx.get(f) {
            fr.push(*f);
            a.push(*t);
            b.push(fit.rec[i]);
        }
    }
    errors.add(
        "final-vs-truth",
        &fr,
        pose_errors(&inp.mesh.positions, &a, &b),
    );
}

/// Writes the points the report draws: the incisal point and both condyles of every pose, with
/// their gaps to the eminence where it is known.
struct Figures<'a> {
    paths: Paths,
    poses: Vec<FigurePose>,
    incisal: DVec3,
    condyles: Option<&'a Condyles>,
    eminence: Option<SampledEminence>,
}

impl Figures<'_> {
    /// The incisal point and both condyles of every pose, with gaps where an eminence is known.
    fn pose_points(&mut self, figure: &str, series: &str, frames: &[i64], ts: &[f64], xs: &[Xi]) {
        let gaps = match (self.condyles, &self.eminence) {
            (Some(c), Some(e)) => Some(mode_gaps(xs, c, e)),
            _ => None,
        };
        let key = |point| Key {
            figure,
            series,
            point,
        };
        for (i, x) in xs.iter().enumerate() {
            let p = se3::exp(*x);
            let inc = p.transform_point(self.incisal);
            self.paths
                .push(key("incisal"), frames[i], ts[i], inc, f64::NAN);
            if let Some(c) = self.condyles {
                for (s, name) in ["condyle_left", "condyle_right"].iter().enumerate() {
                    let g = gaps.as_ref().map(|g| g[i][s]).unwrap_or(f64::NAN);
                    let q = p.transform_point(c[s]);
                    self.paths.push(key(name), frames[i], ts[i], q, g);
                }
            }
        }
    }

    /// The eminence samples the gaps are measured to (figure `eminence`, series `truth`): both
    /// condyle centres at every true pose, `frames` being the true poses' frames in the order
    /// the samples were taken.
    fn eminence_points(&mut self, frames: Option<Vec<i64>>) {
        let (Some(e), Some(frames)) = (&self.eminence, frames) else {
            return;
        };
        for (point, side) in [("condyle_left", &e.left), ("condyle_right", &e.right)] {
            let key = Key {
                figure: "eminence",
                series: "truth",
                point,
            };
            for (f, q) in frames.iter().zip(side) {
                self.paths.push(key, *f, 0.0, *q, 0.0);
            }
        }
    }

    /// A one-parameter mode drawn as a curve of `steps` samples over `ts`.
    fn mode(&mut self, figure: &str, series: &str, ts: &[f64], mode: &[Xi]) {
        let nf = vec![-1i64; ts.len()];
        self.pose_points(figure, series, &nf, ts, mode);
    }

    /// Poses to render, each with its condyle gaps where an eminence is known.
    fn render_poses(&mut self, figure: &str, series: &str, frames: &[i64], ts: &[f64], xs: &[Xi]) {
        let gaps = match (self.condyles, &self.eminence) {
            (Some(c), Some(e)) => mode_gaps(xs, c, e),
            _ => vec![[f64::NAN; 2]; xs.len()],
        };
        for (i, x) in xs.iter().enumerate() {
            self.poses.push(FigurePose {
                figure: figure.into(),
                series: series.into(),
                t: ts[i],
                frame: frames[i],
                xi: *x,
                gap: gaps[i],
                condyles: self
                    .condyles
                    .map_or([DVec3::NAN; 2], |c| condyle_positions(x, c)),
            });
        }
    }

    /// A mode rendered at [`FIGURE_VALUES`] values (from `mode_at`) evenly over `[lo, hi]`.
    fn render_mode(
        &mut self,
        figure: &str,
        series: &str,
        (lo, hi): (f64, f64),
        mode_at: impl Fn(f64) -> Xi,
    ) {
        let ts = sweep(lo, hi, FIGURE_VALUES);
        let xs: Vec<Xi> = ts.iter().map(|&t| mode_at(t)).collect();
        self.render_poses(figure, series, &[-1; FIGURE_VALUES], &ts, &xs);
    }
}

/// How many values of each mode the report renders (the paper's Fig. 5 shows four).
pub const FIGURE_VALUES: usize = 4;

/// The opening models of Fig. 5: PCA-1 and NLPCA-1 fitted on the opening passage alone (or on
/// all poses when the actor has no known opening passage).
struct OpeningModels {
    frames: Vec<i64>,
    xs: Vec<Xi>,
    pca1: Pca,
    nl1: Nlpca,
}

fn opening_models(inp: &Inputs) -> Result<OpeningModels> {
    Ok(
        match (&inp.opening, models::kept(&inp.models, models::OPENING, 1)) {
            (Some(r), Ok(m)) => {
                let o = se3_table::select(&inp.se3, r);
                let p =
                    Pca::fit(&o.xs).map_err(|e| anyhow!("PCA-1 of the opening passage: {e}"))?;
                OpeningModels {
                    frames: o.frames,
                    xs: o.xs,
                    pca1: p,
                    nl1: m.model.clone(),
                }
            }
            _ => OpeningModels {
                frames: inp.se3.frames.clone(),
                xs: inp.se3.xs.clone(),
                pca1: inp.pca.clone(),
                nl1: models::kept(&inp.models, models::ALL, 1)?.model.clone(),
            },
        },
    )
}

/// The hierarchical error E_H (Scholz's objective, no weight decay) of every kept NLPCA-k
/// and of PCA's projection on the same terms (the NLPCA-k's k, mean and scale):
/// `hierarchy.nlpca.k{k}` and `hierarchy.pca.k{k}`, so a reader sees what each model trades.
fn hierarchy_metrics(inp: &Inputs) -> Result<Vec<(String, f64)>> {
    let mut out = Vec::new();
    let mut ks: Vec<usize> = inp
        .models
        .iter()
        .filter(|m| m.set == models::ALL)
        .map(|m| m.k)
        .collect();
    ks.dedup();
    for k in ks {
        let m = &models::kept(&inp.models, models::ALL, k)?.model;
        let own = m.hierarchy(&inp.se3.xs)?;
        let lin = m.hierarchy_of(&inp.se3.xs, |x, kept| inp.pca.reconstruct_subset(x, kept))?;
        out.push((format!("hierarchy.nlpca.k{k}"), own.hierarchical_error));
        out.push((format!("hierarchy.pca.k{k}"), lin.hierarchical_error));
    }
    Ok(out)
}

/// The condyle-gap statistics of the PCA-1 and NLPCA-1 reconstructions of the opening.
fn gap_metrics(figs: &Figures<'_>, recs: [(&str, &[Xi]); 2]) -> Vec<(String, f64)> {
    let mut metrics = Vec::new();
    let (Some(c), Some(e)) = (figs.condyles, &figs.eminence) else {
        return metrics;
    };
    for (name, rec) in recs {
        let g: Vec<f64> = mode_gaps(rec, c, e).into_iter().flatten().collect();
        let s = GapStats::of(&g);
        for (stat, v) in [
            ("mean_abs", s.mean_abs),
            ("max_abs", s.max_abs),
            ("max_above", s.max_above),
            ("max_below", s.max_below),
        ] {
            metrics.push((format!("anatomy.condyle_gap_mm.{name}.{stat}"), v));
        }
    }
    metrics
}

/// A one-component model's mode as a curve: `steps` codes evenly over the range that `encode`
/// gives the poses `xs`, and their decoded poses.
fn mode_curve(
    xs: &[Xi],
    steps: usize,
    encode: impl Fn(&Xi) -> f64,
    decode: impl Fn(f64) -> Vec<f64>,
) -> (Vec<f64>, Vec<Xi>) {
    let (lo, hi) = range(xs.iter().map(encode));
    let ts = sweep(lo, hi, steps);
    let mode = ts.iter().map(|&t| to_xi(decode(t))).collect();
    (ts, mode)
}

/// Fig. 5: the captured opening poses and the PCA-1 and NLPCA-1 modes as curves over their code
/// range; the opening models' errors where the passage is known; the condyle-gap metrics.
fn opening_figure(
    inp: &Inputs,
    figs: &mut Figures<'_>,
    errors: &mut Errors,
    steps: usize,
) -> Result<Vec<(String, f64)>> {
    let o = opening_models(inp)?;
    let pts = &inp.mesh.positions;
    let rec_p: Vec<Xi> =
        o.xs.iter()
            .map(|x| to_xi(o.pca1.reconstruct(x, 1).expect("k = 1")))
            .collect();
    let rec_n: Vec<Xi> =
        o.xs.iter()
            .map(|x| to_xi(o.nl1.reconstruct(x).expect("d = 6")))
            .collect();
    if inp.opening.is_some() {
        errors.add("opening-pca1", &o.frames, pose_errors(pts, &o.xs, &rec_p));
        errors.add("opening-nlpca1", &o.frames, pose_errors(pts, &o.xs, &rec_n));
    }
    figs.pose_points("fig5", "captured", &o.frames, &vec![0.0; o.xs.len()], &o.xs);
    let metrics = gap_metrics(figs, [("pca", &rec_p), ("nlpca", &rec_n)]);
    let pca_code = |x: &Xi| o.pca1.encode(x).expect("d = 6")[0];
    let pca_pose = |t: f64| to_xi(o.pca1.decode(&[t]).expect("k = 1"));
    let (ts, mode) = mode_curve(&o.xs, steps, pca_code, |t| pca_pose(t).to_vec());
    figs.mode("fig5", "pca1", &ts, &mode);
    figs.render_mode("fig5", "pca1", range(o.xs.iter().map(pca_code)), pca_pose);
    let nl_code = |x: &Xi| o.nl1.encode(x).expect("d = 6")[0];
    let nl_pose = |t: f64| to_xi(o.nl1.decode(&[t]).expect("k = 1"));
    let (ts, mode) = mode_curve(&o.xs, steps, nl_code, |t| nl_pose(t).to_vec());
    figs.mode("fig5", "nlpca1", &ts, &mode);
    figs.render_mode("fig5", "nlpca1", range(o.xs.iter().map(nl_code)), nl_pose);
    Ok(metrics)
}

/// Fig. 6: the rig's lateral excursion and protrusion, T(d1*, d2, 0) and T(d1*, 0, d3), each
/// at the opening d1* where the bounds allow the widest d2 (or d3) range (sampled at 41
/// openings), over that range: every pose drawn is one the rig allows. Without bounds there,
/// the closed jaw over the captured range. Returns the metrics `fig6_lateral_d1` and
/// `fig6_protrusive_d1` (the openings used).
fn side_modes_figure(inp: &Inputs, figs: &mut Figures<'_>, steps: usize) -> Vec<(String, f64)> {
    let mut metrics = Vec::new();
    for (j, name) in [(1usize, "lateral"), (2, "protrusive")] {
        let (d1, (lo, hi)) = widest_opening(&inp.shapes, j)
            .unwrap_or_else(|| (0.0, range(inp.d.iter().map(|d| d[j]))));
        let pose = |t: f64| {
            let mut dd = [d1, 0.0, 0.0];
            dd[j] = t;
            inp.final_rig().decode(dd)
        };
        let ts = sweep(lo, hi, steps);
        let mode: Vec<Xi> = ts.iter().map(|&t| pose(t)).collect();
        figs.mode("fig6", name, &ts, &mode);
        figs.render_mode("fig6", name, (lo, hi), pose);
        metrics.push((format!("fig6_{name}_d1"), d1));
    }
    metrics
}

/// The opening d1, of 41 evenly over the bounds' d1 range, at which the valid range of d2
/// (`j` = 1) or d3 (`j` = 2) is widest, with that range ([`closed_range`] at each opening).
fn widest_opening(shapes: &Bounds, j: usize) -> Option<(f64, (f64, f64))> {
    let (lo, hi) = shapes.d1_range();
    (0..=40)
        .map(|i| lo + (hi - lo) * f64::from(i) / 40.0)
        .filter_map(|d1| {
            let valid = if j == 1 {
                shapes.d2_range(d1)
            } else {
                shapes.d3_range(d1)
            };
            closed_range(&valid).map(|r| (d1, r))
        })
        .max_by(|a, b| (a.1.1 - a.1.0).total_cmp(&(b.1.1 - b.1.0)))
}

/// The interval of `valid` that holds 0 (the rest pose), else the widest; None if empty.
fn closed_range(valid: &[(f64, f64)]) -> Option<(f64, f64)> {
    let holds = valid.iter().find(|(lo, hi)| *lo <= 0.0 && 0.0 <= *hi);
    holds
        .or_else(|| {
            valid
                .iter()
                .max_by(|a, b| (a.1 - a.0).total_cmp(&(b.1 - b.0)))
        })
        .copied()
}

/// Fig. 12d: the final model's worst pose, captured and reconstructed (the error in `t`).
fn worst_pose_figure(inp: &Inputs, fit: &FinalFit, figs: &mut Figures<'_>) {
    let err = &fit.err;
    let worst = (0..err.len())
        .max_by(|&a, &b| err[a].total_cmp(&err[b]).then(b.cmp(&a)))
        .expect("poses");
    let frame = [inp.se3.frames[worst]];
    for (series, x) in [("captured", inp.se3.xs[worst]), ("final", fit.rec[worst])] {
        figs.render_poses("fig12d", series, &frame, &[err[worst]], &[x]);
    }
}

/// Fig. 13: `n` rig poses drawn with and without the bounds, each with its closest captured
/// pose.
fn synthesis(inp: &Inputs, n: usize, seed: u64) -> Result<Vec<SynthRow>> {
    let (with, without) = bounds::draw(&inp.shapes, &inp.d, n, seed)?;
    let nn = Nearest::new(&inp.mesh.positions, &inp.se3.xs);
    let mut rows = Vec::new();
    for (bounded, set) in [(true, &with), (false, &without)] {
        let poses: Vec<Xi> = set.iter().map(|d| inp.final_rig().decode(*d)).collect();
        for (dd, (i, dist)) in set.iter().zip(nn.nearest_many(&poses)) {
            rows.push(SynthRow {
                bounded,
                d: *dd,
                nearest_frame: inp.se3.frames[i],
                nearest_mm: dist,
            });
        }
    }
    Ok(rows)
}

impl Stage for EvaluationStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let prm = cx.params::<EvaluationParams>()?;
        let inp = Inputs::read(cx)?;
        let t0 = std::time::Instant::now();
        let mut errors = Errors::default();
        let fit = reconstruction_errors(&inp, &mut errors)?;
        if let Some(w) = seed_warning(&fit.seed_means, inp.kept) {
            cx.note(&w);
        }
        truth_errors(&inp, &fit, &mut errors);
        let eminence = match (&inp.truth_xi, &inp.condyles) {
            (Some(tx), Some(c)) => Some(SampledEminence::from_truth(
                &tx.values().copied().collect::<Vec<_>>(),
                c,
            )),
            _ => None,
        };
        let mut figs = Figures {
            paths: Paths::default(),
            poses: Vec::new(),
            incisal: inp.incisal,
            condyles: inp.condyles.as_ref(),
            eminence,
        };
        figs.eminence_points(inp.truth_xi.as_ref().map(|t| t.keys().copied().collect()));
        let mut metrics = opening_figure(&inp, &mut figs, &mut errors, prm.mode_steps)?;
        metrics.extend(hierarchy_metrics(&inp)?);
        metrics.extend(side_modes_figure(&inp, &mut figs, prm.mode_steps));
        worst_pose_figure(&inp, &fit, &mut figs);
        let synth = synthesis(&inp, prm.synthesis_poses, prm.synthesis_seed)?;
        cx.note(&format!(
            "evaluation maths in {:.2} s",
            t0.elapsed().as_secs_f64()
        ));
        cx.write_table("errors", &errors.write()?)?;
        cx.write_table("synthesis", &tables::write_synthesis(&synth)?)?;
        cx.write_table("paths", &figs.paths.write()?)?;
        cx.write_table("figure_poses", &tables::write_figure_poses(&figs.poses)?)?;
        cx.write_table("metrics", &tables::write_metrics(&metrics)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_side_modes_sweep_the_interval_of_the_rest_pose() {
        assert_eq!(
            closed_range(&[(-3.0, -1.0), (-0.5, 2.0), (3.0, 9.0)]),
            Some((-0.5, 2.0))
        );
        assert_eq!(closed_range(&[(1.0, 2.0), (3.0, 9.0)]), Some((3.0, 9.0)));
        assert_eq!(closed_range(&[]), None);
    }

    #[test]
    fn a_seed_warning_needs_three_seeds_and_a_median_twice_the_kept() {
        assert!(seed_warning(&[1.0, 5.0], 0).is_none());
        assert!(seed_warning(&[1.0, 1.5, 1.9], 0).is_none());
        let w = seed_warning(&[1.0, 2.5, 3.0], 0).unwrap();
        assert!(w.contains("1.00 mm") && w.contains("2.50 mm"), "{w}");
    }

    #[test]
    fn sweeps_span_the_range() {
        assert_eq!(sweep(0.0, 1.0, 3), [0.0, 0.5, 1.0]);
        assert_eq!(sweep(2.0, 4.0, 1), [2.0, 4.0]);
        assert_eq!(range([3.0, -1.0, 2.0].into_iter()), (-1.0, 3.0));
    }
}
