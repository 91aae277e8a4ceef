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
//!   the report draws (Fig. 5 opening modes with condyles, Fig. 6 lateral and protrusive modes,
//!   Fig. 12d worst pose) with each condyle's signed gap to the eminence (mm, NaN if unknown);
//! - `metrics` (key, value): the anatomy gap statistics.

use std::collections::BTreeMap;

use anyhow::{Result, anyhow};
use glam::DVec3;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, ParamSpec, Stage, StageSpec};
use jawkit_geometry::se3;
use jawkit_learn::{Nlpca, Pca};
use jawkit_model::anatomy::{Condyles, GapStats, SampledEminence, mode_gaps};
use jawkit_model::metric::{Nearest, pose_errors};
use jawkit_model::{Stats, Xi, bounds};
use jawkit_table::{Batch, TableBuilder};

use super::nlpca::{kept, opening_frames, read_models, select};
use super::reduction::{eval_mesh, incisal_point, landmarks, read_params, read_rigs};

/// The stage.
pub struct Evaluation;

static SPEC: StageSpec = StageSpec {
    name: "evaluation",
    version: 2,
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
    params: &[
        ParamSpec {
            name: "synthesis_poses",
            default: "1000",
            doc: "random rig poses synthesised with and without bounds (Fig. 13)",
        },
        ParamSpec {
            name: "synthesis_seed",
            default: "1",
            doc: "seed of the synthesis draws",
        },
        ParamSpec {
            name: "worst_vertices",
            default: "600",
            doc: "mesh vertices kept for the worst-pose figure (Fig. 12d)",
        },
        ParamSpec {
            name: "mode_steps",
            default: "41",
            doc: "samples along each mode drawn in Fig. 5 and Fig. 6",
        },
    ],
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
            name: "metrics",
            kind: OutputKind::Table,
            doc: "key, value",
        },
    ],
};

#[derive(Default)]
struct Paths {
    figure: Vec<String>,
    series: Vec<String>,
    point: Vec<String>,
    frame: Vec<i64>,
    t: Vec<f64>,
    p: Vec<DVec3>,
    gap: Vec<f64>,
}

impl Paths {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        figure: &str,
        series: &str,
        point: &str,
        frame: i64,
        t: f64,
        p: DVec3,
        gap: f64,
    ) {
        self.figure.push(figure.into());
        self.series.push(series.into());
        self.point.push(point.into());
        self.frame.push(frame);
        self.t.push(t);
        self.p.push(p);
        self.gap.push(gap);
    }

    /// The incisal point and both condyles of every pose, with gaps where an eminence is known.
    #[allow(clippy::too_many_arguments)]
    fn pose_points(
        &mut self,
        figure: &str,
        series: &str,
        frames: &[i64],
        ts: &[f64],
        xs: &[Xi],
        incisal: DVec3,
        condyles: Option<&Condyles>,
        em: Option<&SampledEminence>,
    ) {
        let gaps = match (condyles, em) {
            (Some(c), Some(e)) => Some(mode_gaps(xs, c, e)),
            _ => None,
        };
        for (i, x) in xs.iter().enumerate() {
            let p = se3::exp(*x);
            self.push(
                figure,
                series,
                "incisal",
                frames[i],
                ts[i],
                p.transform_point(incisal),
                f64::NAN,
            );
            if let Some(c) = condyles {
                for (s, name) in ["condyle_left", "condyle_right"].iter().enumerate() {
                    let g = gaps.as_ref().map(|g| g[i][s]).unwrap_or(f64::NAN);
                    self.push(
                        figure,
                        series,
                        name,
                        frames[i],
                        ts[i],
                        p.transform_point(c[s]),
                        g,
                    );
                }
            }
        }
    }

    fn table(&self) -> Result<Batch> {
        TableBuilder::new()
            .str("figure", &self.figure)
            .str("series", &self.series)
            .str("point", &self.point)
            .i64("frame", self.frame.clone())
            .f64("t", self.t.clone())
            .f64("x", self.p.iter().map(|p| p.x).collect())
            .f64("y", self.p.iter().map(|p| p.y).collect())
            .f64("z", self.p.iter().map(|p| p.z).collect())
            .f64("gap", self.gap.clone())
            .meta("frame", "points in the upper-teeth frame, mm; gap: signed condyle distance to the eminence (mm)")
            .build()
    }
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

impl Stage for Evaluation {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let (frames, xs) = super::log::read_se3(&cx.read_table("se3")?)?;
        let pca = super::pca::read_pca(&cx.read_table("pca")?)?;
        let models = read_models(&cx.read_table("models")?)?;
        let (rigs, refined) = read_rigs(&cx.read_table("rig")?)?;
        let (_, d) = read_params(&cx.read_table("params")?)?;
        let shapes = super::bounds::shapes(&cx.read_table("bounds")?, &d)?;
        let mesh = eval_mesh(&cx.read_table("meshes")?)?;
        let pts = &mesh.positions;
        let truth = if cx.has_input("truth") {
            Some(cx.read_table("truth")?)
        } else {
            None
        };
        let lm = landmarks(truth.as_ref())?;
        let incisal = incisal_point(&mesh, lm.as_ref());
        let condyles: Option<Condyles> = lm.as_ref().map(|l| {
            [
                DVec3::from_array(l.condyle_left),
                DVec3::from_array(l.condyle_right),
            ]
        });
        let kept_rig = rigs
            .iter()
            .position(|r| r.kept)
            .ok_or_else(|| anyhow!("the rig table has no kept rig"))?;
        let final_rig = &rigs[kept_rig].rig;

        let mut e_model: Vec<String> = Vec::new();
        let mut e_frame: Vec<i64> = Vec::new();
        let mut e_val: Vec<f64> = Vec::new();
        let mut add = |name: &str, fr: &[i64], errs: Vec<f64>| {
            e_model.extend(std::iter::repeat_n(name.to_string(), errs.len()));
            e_frame.extend_from_slice(fr);
            e_val.extend(errs);
        };
        let t0 = std::time::Instant::now();
        for k in 1..=pca.components.len() {
            let rec: Vec<Xi> = xs
                .iter()
                .map(|x| to_xi(pca.reconstruct(x, k).expect("k ≤ 6")))
                .collect();
            add(&format!("pca-{k}"), &frames, pose_errors(pts, &xs, &rec));
        }
        let mut ks: Vec<usize> = models
            .iter()
            .filter(|m| m.set == "all")
            .map(|m| m.k)
            .collect();
        ks.dedup();
        for k in ks {
            let m = &kept(&models, "all", k)?.model;
            let rec: Vec<Xi> = xs
                .iter()
                .map(|x| to_xi(m.reconstruct(x).expect("d = 6")))
                .collect();
            add(&format!("nlpca-{k}"), &frames, pose_errors(pts, &xs, &rec));
        }
        // Eq. 5 of every seed; the kept seed's is the final model.
        let seed_recs: Vec<Vec<Xi>> = rigs
            .iter()
            .map(|r| xs.iter().map(|x| r.rig.decode(r.rig.encode(x))).collect())
            .collect();
        let seed_errs: Vec<Vec<f64>> = seed_recs
            .iter()
            .map(|rec| pose_errors(pts, &xs, rec))
            .collect();
        let final_rec = &seed_recs[kept_rig];
        let final_err = &seed_errs[kept_rig];
        add("final", &frames, final_err.clone());
        let refined_rec: Vec<Xi> = xs
            .iter()
            .map(|x| refined.decode(refined.encode(x)))
            .collect();
        add("refined", &frames, pose_errors(pts, &xs, &refined_rec));
        for (r, e) in rigs.iter().zip(&seed_errs) {
            add(&format!("final-seed-{}", r.seed), &frames, e.clone());
        }
        let seed_means: Vec<f64> = seed_errs.iter().map(|e| Stats::of(e).mean).collect();
        // The kept rig is the seed whose Eq. 5 rig fits best (`reduction`); when the median seed
        // is far worse, the rig depends on the seed, which a user must hear (seen after very
        // long trainings: the components of some seeds interact and do not add up).
        if seed_means.len() >= 3 {
            let mut sorted = seed_means.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            let kept_mean = seed_means[kept_rig];
            if median > 2.0 * kept_mean {
                cx.note(&format!(
                    "warning: the rig depends on the seed: the kept Eq. 5 rig has a mean error of {kept_mean:.2} mm, the median over seeds {median:.2} mm (the other seeds' NLPCA components do not add up as Eq. 5 assumes); try fewer params.nlpca.iterations or more seeds"
                ));
            }
        }

        // Against the truth.
        let truth_xi: Option<BTreeMap<i64, Xi>> = if cx.has_input("truth_poses") {
            let t = cx.read_table("truth_poses")?;
            if t.num_rows() > 0 {
                let rel = super::relative::relative_from_world_table(&t)?;
                Some(rel.iter().map(|(f, p)| (*f, se3::log(p))).collect())
            } else {
                None
            }
        } else {
            None
        };
        if let Some(tx) = &truth_xi {
            let (mut fr, mut a, mut b) = (Vec::new(), Vec::new(), Vec::new());
            for (i, f) in frames.iter().enumerate() {
                if let Some(t) = tx.get(f) {
                    fr.push(*f);
                    a.push(*t);
                    b.push(final_rec[i]);
                }
            }
            add("final-vs-truth", &fr, pose_errors(pts, &a, &b));
        }

        // The opening passage: PCA-1 and NLPCA-1 fitted on it alone.
        let mut paths = Paths::default();
        let mut metrics: Vec<(String, f64)> = Vec::new();
        let eminence = match (&truth_xi, &condyles) {
            (Some(tx), Some(c)) => Some(SampledEminence::from_truth(
                &tx.values().copied().collect::<Vec<_>>(),
                c,
            )),
            _ => None,
        };
        let opening = match &truth {
            Some(t) => opening_frames(t)?,
            None => None,
        };
        let steps: usize = cx.param("mode_steps")?;
        let (of, ox, pca1, nl1): (Vec<i64>, Vec<Xi>, Pca, Nlpca) =
            match (&opening, kept(&models, "opening", 1)) {
                (Some(r), Ok(m)) => {
                    let (of, ox) = select(&frames, &xs, r);
                    let p =
                        Pca::fit(&ox).map_err(|e| anyhow!("PCA-1 of the opening passage: {e}"))?;
                    (of, ox, p, m.model.clone())
                }
                _ => (
                    frames.clone(),
                    xs.clone(),
                    pca.clone(),
                    kept(&models, "all", 1)?.model.clone(),
                ),
            };
        let rec_p: Vec<Xi> = ox
            .iter()
            .map(|x| to_xi(pca1.reconstruct(x, 1).expect("k = 1")))
            .collect();
        let rec_n: Vec<Xi> = ox
            .iter()
            .map(|x| to_xi(nl1.reconstruct(x).expect("d = 6")))
            .collect();
        if opening.is_some() {
            add("opening-pca1", &of, pose_errors(pts, &ox, &rec_p));
            add("opening-nlpca1", &of, pose_errors(pts, &ox, &rec_n));
        }
        let zeros = vec![0.0; ox.len()];
        paths.pose_points(
            "fig5",
            "captured",
            &of,
            &zeros,
            &ox,
            incisal,
            condyles.as_ref(),
            eminence.as_ref(),
        );
        if let (Some(c), Some(e)) = (&condyles, &eminence) {
            for (name, rec) in [("pca", &rec_p), ("nlpca", &rec_n)] {
                let g: Vec<f64> = mode_gaps(rec, c, e).into_iter().flatten().collect();
                let s = GapStats::of(&g);
                metrics.push((
                    format!("anatomy.condyle_gap_mm.{name}.mean_abs"),
                    s.mean_abs,
                ));
                metrics.push((format!("anatomy.condyle_gap_mm.{name}.max_abs"), s.max_abs));
                metrics.push((
                    format!("anatomy.condyle_gap_mm.{name}.max_above"),
                    s.max_above,
                ));
                metrics.push((
                    format!("anatomy.condyle_gap_mm.{name}.max_below"),
                    s.max_below,
                ));
            }
        }
        // The modes as curves over their code range.
        let w: Vec<f64> = ox
            .iter()
            .map(|x| pca1.encode(x).expect("d = 6")[0])
            .collect();
        let (lo, hi) = range(w.iter().copied());
        let ts = sweep(lo, hi, steps);
        let mode_p: Vec<Xi> = ts
            .iter()
            .map(|t| to_xi(pca1.decode(&[*t]).expect("k = 1")))
            .collect();
        let nf = vec![-1i64; ts.len()];
        paths.pose_points(
            "fig5",
            "pca1",
            &nf,
            &ts,
            &mode_p,
            incisal,
            condyles.as_ref(),
            eminence.as_ref(),
        );
        let c: Vec<f64> = ox
            .iter()
            .map(|x| nl1.encode(x).expect("d = 6")[0])
            .collect();
        let (lo, hi) = range(c.iter().copied());
        let ts = sweep(lo, hi, steps);
        let mode_n: Vec<Xi> = ts
            .iter()
            .map(|t| to_xi(nl1.decode(&[*t]).expect("k = 1")))
            .collect();
        paths.pose_points(
            "fig5",
            "nlpca1",
            &nf,
            &ts,
            &mode_n,
            incisal,
            condyles.as_ref(),
            eminence.as_ref(),
        );

        // Fig. 6: the lateral and protrusive parts of the rig.
        for (j, name) in [(1usize, "lateral"), (2, "protrusive")] {
            let (lo, hi) = range(d.iter().map(|d| d[j]));
            let ts = sweep(lo, hi, steps);
            let mode: Vec<Xi> = ts
                .iter()
                .map(|t| {
                    let mut dd = [0.0; 3];
                    dd[j] = *t;
                    final_rig.parts(dd)[j]
                })
                .collect();
            paths.pose_points(
                "fig6",
                name,
                &nf,
                &ts,
                &mode,
                incisal,
                condyles.as_ref(),
                eminence.as_ref(),
            );
        }

        // Fig. 12d: the worst pose of the final model.
        let worst = (0..final_err.len())
            .max_by(|&a, &b| final_err[a].total_cmp(&final_err[b]).then(b.cmp(&a)))
            .expect("poses");
        let nv: usize = cx.param("worst_vertices")?;
        let stride = pts.len().div_ceil(nv.max(1)).max(1);
        for (series, x) in [("captured", xs[worst]), ("final", final_rec[worst])] {
            let p = se3::exp(x);
            for v in pts.iter().step_by(stride) {
                paths.push(
                    "fig12d",
                    series,
                    "vertex",
                    frames[worst],
                    final_err[worst],
                    p.transform_point(*v),
                    f64::NAN,
                );
            }
        }

        // Fig. 13: synthesis with and without bounds.
        let n: usize = cx.param("synthesis_poses")?;
        let seed: u64 = cx.param("synthesis_seed")?;
        let (with, without) = bounds::draw(&shapes, &d, n, seed)?;
        let nn = Nearest::new(pts, &xs);
        let mut sb = (Vec::new(), Vec::new(), Vec::new());
        for (bounded, set) in [(true, &with), (false, &without)] {
            let poses: Vec<Xi> = set.iter().map(|d| final_rig.decode(*d)).collect();
            for (dd, (i, dist)) in set.iter().zip(nn.nearest_many(&poses)) {
                sb.0.push(bounded);
                sb.1.push((*dd, frames[i]));
                sb.2.push(dist);
            }
        }
        cx.note(&format!(
            "evaluation maths in {:.2} s",
            t0.elapsed().as_secs_f64()
        ));

        cx.write_table(
            "errors",
            &TableBuilder::new()
                .str("model", &e_model)
                .i64("frame", e_frame)
                .f64("error_mm", e_val)
                .build()?,
        )?;
        cx.write_table(
            "synthesis",
            &TableBuilder::new()
                .bool("bounded", sb.0)
                .f64("d1", sb.1.iter().map(|r| r.0[0]).collect())
                .f64("d2", sb.1.iter().map(|r| r.0[1]).collect())
                .f64("d3", sb.1.iter().map(|r| r.0[2]).collect())
                .i64("nearest_frame", sb.1.iter().map(|r| r.1).collect())
                .f64("nearest_mm", sb.2)
                .build()?,
        )?;
        cx.write_table("paths", &paths.table()?)?;
        cx.write_table(
            "metrics",
            &TableBuilder::new()
                .str(
                    "key",
                    &metrics.iter().map(|m| m.0.as_str()).collect::<Vec<_>>(),
                )
                .f64("value", metrics.iter().map(|m| m.1).collect())
                .build()?,
        )
    }
}
