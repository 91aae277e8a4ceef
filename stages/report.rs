//! `report`: the actor report: every figure (PNG and SVG), `index.html` and `summary.json`.
//!
//! Reads only artefacts: `pca`, `models`, `nu_selection`, `params`, `bounds`, `errors`,
//! `synthesis`, `paths`, `metrics`. Writes the folder `report` (published to `reports/<actor>/`):
//! `index.html`, `summary.json`, and the figures: singular values, Fig. 5 (PCA versus NLPCA
//! opening with condyle paths, and the condyle gaps), Fig. 6 (lateral and protrusive modes),
//! Fig. 7 (alpha shapes with the data), Fig. 12 (reconstruction errors by k, histograms, worst
//! pose), Fig. 13 (synthesis with and without bounds). Drawing: `jawkit_report`. For a
//! tracked actor also `poses.parquet` and the tracking section ([`tracking_section`]), from the
//! optional inputs `tracking_poses`, `tracking_frames` and, where truth exists,
//! `tracking_truth_frames` and `tracking_truth_summary`.

use std::collections::BTreeMap;

use anyhow::Result;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_model::Stats;
use jawkit_report::{Chart, Figure, Histogram, Mark, Series, html, render_chart, render_histogram};
use jawkit_tables::bounds::BoundsTable;
use jawkit_tables::evaluation::{Axis, Key, Paths, SynthRow};
use jawkit_tables::models::{ModelRow, NuRow};
use jawkit_tables::pca::PcaTable;
use jawkit_tables::vs_truth::{CalibrationSummary, SynchronisationSummary};
use jawkit_tables::{bounds, evaluation, models, pca, rig, vs_truth};
use serde_json::{Value, json};

mod tracking_section;

/// The stage.
pub struct ReportStage;

static SPEC: StageSpec = StageSpec {
    name: "report",
    version: 3,
    doc: "the actor report: figures (PNG and SVG), index.html and summary.json",
    inputs: &[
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
            name: "nu_selection",
            doc: "held-out errors per nu",
            optional: false,
        },
        InputSpec {
            name: "params",
            doc: "(d1, d2, d3) per pose",
            optional: false,
        },
        InputSpec {
            name: "bounds",
            doc: "alpha-shape boundaries",
            optional: false,
        },
        InputSpec {
            name: "errors",
            doc: "per-pose errors",
            optional: false,
        },
        InputSpec {
            name: "synthesis",
            doc: "synthesis distances",
            optional: false,
        },
        InputSpec {
            name: "paths",
            doc: "figure points",
            optional: false,
        },
        InputSpec {
            name: "metrics",
            doc: "anatomy metrics",
            optional: false,
        },
        InputSpec {
            name: "calibration_vs_truth",
            doc: "calibration.vs_truth (synthetic actors)",
            optional: true,
        },
        InputSpec {
            name: "synchronisation_vs_truth",
            doc: "synchronisation.vs_truth (synthetic actors)",
            optional: true,
        },
        InputSpec {
            name: "tracking_poses",
            doc: "smoothing.poses (tracked actors), copied to poses.parquet",
            optional: true,
        },
        InputSpec {
            name: "tracking_frames",
            doc: "tracking.frames (tracked actors)",
            optional: true,
        },
        InputSpec {
            name: "tracking_truth_frames",
            doc: "tracking_truth.frames (tracked actors with truth)",
            optional: true,
        },
        InputSpec {
            name: "tracking_truth_summary",
            doc: "tracking_truth.summary (tracked actors with truth)",
            optional: true,
        },
    ],
    params: Params::NONE,
    outputs: &[OutputSpec {
        name: "report",
        kind: OutputKind::Folder,
        doc: "index.html, figures (PNG and SVG), summary.json",
    }],
};

fn stats_json(s: Stats) -> Value {
    json!({ "mean": s.mean, "max": s.max })
}

fn mm(v: f64) -> String {
    format!("{v:.3}")
}

fn series(label: &str, points: Vec<(f64, f64)>, mark: Mark, color: usize) -> Series {
    Series {
        label: label.to_string(),
        points,
        mark,
        color,
    }
}

fn chart(name: &str, title: &str, x: &str, y: &str, s: Vec<Series>, equal: bool) -> Chart {
    Chart {
        name: name.into(),
        title: title.into(),
        x_label: x.into(),
        y_label: y.into(),
        series: s,
        equal_aspect: equal,
        log_y: false,
    }
}

/// The report being written: its figures, the HTML body and `summary.json`. Each section of
/// the report is one function that adds to it, in page order.
#[derive(Default)]
struct Doc {
    figs: Vec<Figure>,
    body: String,
    summary: serde_json::Map<String, Value>,
}

impl Doc {
    fn h2(&mut self, title: &str) {
        self.body.push_str(&format!("<h2>{title}</h2>\n"));
    }

    fn para(&mut self, text: &str) {
        self.body.push_str(&html::para(text));
    }

    fn table(&mut self, head: &[&str], rows: &[Vec<String>]) {
        self.body.push_str(&html::table(head, rows));
    }

    fn chart(&mut self, c: &Chart) -> Result<()> {
        self.figs.push(render_chart(c)?);
        Ok(())
    }

    fn histogram(&mut self, h: &Histogram) -> Result<()> {
        self.figs.push(render_histogram(h)?);
        Ok(())
    }

    fn figure(&mut self, name: &str, caption: &str) {
        self.body.push_str(&html::figure(name, caption));
    }

    fn insert(&mut self, key: &str, v: Value) {
        self.summary.insert(key.into(), v);
    }
}

/// Everything the report reads, parsed.
struct Inputs {
    pca: PcaTable,
    models: Vec<ModelRow>,
    nu: Vec<NuRow>,
    /// (d1, d2, d3) per captured pose.
    d: Vec<[f64; 3]>,
    bounds: BoundsTable,
    errors: BTreeMap<String, Vec<f64>>,
    synth: Vec<SynthRow>,
    paths: Paths,
    metrics: BTreeMap<String, f64>,
    calib: Option<CalibrationSummary>,
    sync: Option<SynchronisationSummary>,
}

impl Inputs {
    fn read(cx: &Context<'_>) -> Result<Inputs> {
        let optional = |name: &str| cx.read_optional_table(name);
        Ok(Inputs {
            pca: pca::read(&cx.read_table("pca")?)?,
            models: models::read(&cx.read_table("models")?)?,
            nu: models::read_nu(&cx.read_table("nu_selection")?)?,
            d: rig::read_params(&cx.read_table("params")?)?.d,
            bounds: bounds::read(&cx.read_table("bounds")?)?,
            errors: evaluation::read_errors(&cx.read_table("errors")?)?,
            synth: evaluation::read_synthesis(&cx.read_table("synthesis")?)?,
            paths: Paths::read(&cx.read_table("paths")?)?,
            metrics: evaluation::read_metrics(&cx.read_table("metrics")?)?,
            calib: match optional("calibration_vs_truth")? {
                Some(t) => vs_truth::read_calibration(&t)?,
                None => None,
            },
            sync: match optional("synchronisation_vs_truth")? {
                Some(t) => vs_truth::read_synchronisation(&t)?,
                None => None,
            },
        })
    }

    /// The error statistics of one model.
    fn stats(&self, name: &str) -> Option<Stats> {
        self.errors.get(name).map(|v| Stats::of(v))
    }

    /// (a, b) of the rows of `paths` of one figure, series and point.
    fn path(&self, figure: &str, series: &str, point: &str, a: Axis, b: Axis) -> Vec<(f64, f64)> {
        let key = Key {
            figure,
            series,
            point,
        };
        self.paths.select(key, a, b)
    }
}

/// The PCA baseline: singular values and standard deviations.
fn pca_section(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let sv = &inp.pca.pca.singular_values;
    let sd = &inp.pca.stds;
    let samples = inp.pca.pca.samples;
    doc.insert(
        "pca",
        json!({
            "singular_values": sv,
            "standard_deviations": sd,
            "normalisation": "singular_values: raw singular values of the centred n x 6 matrix of se(3) vectors (rad and mm mixed); standard_deviations: singular value / sqrt(n - 1)",
            "samples": samples,
        }),
    );
    let by_component = |v: &[f64]| -> Vec<(f64, f64)> {
        v.iter()
            .enumerate()
            .map(|(i, v)| (i as f64 + 1.0, *v))
            .collect()
    };
    let mut c = chart(
        "singular_values",
        "PCA of the se(3) vectors: singular values",
        "component",
        "value (log scale)",
        vec![
            series("raw singular value", by_component(sv), Mark::Line, 0),
            series("std = sigma / sqrt(n-1)", by_component(sd), Mark::Line, 1),
        ],
        false,
    );
    c.log_y = true;
    doc.chart(&c)?;
    doc.h2("PCA baseline");
    doc.para(&format!(
        "Singular values of the centred {samples} x 6 matrix of se(3) vectors (rotations in rad, translations in mm): raw, and divided by sqrt(n - 1) (the standard deviation along each component). The paper lists 10.38, 0.73, 0.44, 0.34, 0.25, 0.07 without naming its normalisation."
    ));
    doc.table(
        &["component", "singular value", "std"],
        &sv.iter()
            .zip(sd)
            .enumerate()
            .map(|(i, (a, b))| vec![(i + 1).to_string(), format!("{a:.4}"), format!("{b:.4}")])
            .collect::<Vec<_>>(),
    );
    doc.figure("singular_values", "PCA singular values");
    Ok(())
}

/// The NLPCA training: the choice of ν and every trained network.
fn nlpca_section(inp: &Inputs, doc: &mut Doc) {
    let nu = inp
        .nu
        .iter()
        .find(|r| r.chosen)
        .map(|r| r.nu)
        .unwrap_or(f64::NAN);
    doc.insert(
        "nlpca",
        json!({
            "nu": nu,
            "nu_selection": inp.nu.iter().map(|r| json!({"k": r.k, "nu": r.nu, "chosen": r.chosen, "heldout_mm": r.heldout, "train_mm": r.train})).collect::<Vec<_>>(),
        }),
    );
    doc.h2("NLPCA training");
    doc.para("The weight decay nu is chosen by the reconstruction error (k = 5, mean mandible-vertex metric in mm) on held-out frames (every 5th frame by default) of a training on the others. The kept network of each k is the seed with the lowest training objective, never the lowest test error.");
    let yes = |b: bool| if b { "yes" } else { "" }.to_string();
    doc.table(
        &["nu", "held-out mean (mm)", "training mean (mm)", "chosen"],
        &inp.nu
            .iter()
            .map(|r| {
                vec![
                    format!("{}", r.nu),
                    mm(r.heldout),
                    mm(r.train),
                    yes(r.chosen),
                ]
            })
            .collect::<Vec<_>>(),
    );
    doc.table(
        &["set", "k", "seed", "objective", "kept"],
        &inp.models
            .iter()
            .map(|m| {
                vec![
                    m.set.clone(),
                    m.k.to_string(),
                    m.seed.to_string(),
                    format!("{:.5}", m.objective),
                    yes(m.kept),
                ]
            })
            .collect::<Vec<_>>(),
    );
}

/// Mean and max errors of PCA-k and NLPCA-k (k = 1..6), each as (k, value) points.
struct ByK {
    json: serde_json::Map<String, Value>,
    mean: [Vec<(f64, f64)>; 2],
    max: [Vec<(f64, f64)>; 2],
}

fn errors_by_k(inp: &Inputs) -> ByK {
    let mut out = ByK {
        json: serde_json::Map::new(),
        mean: [Vec::new(), Vec::new()],
        max: [Vec::new(), Vec::new()],
    };
    for (f, fam) in ["pca", "nlpca"].into_iter().enumerate() {
        let mut m = serde_json::Map::new();
        for k in 1..=6 {
            if let Some(s) = inp.stats(&format!("{fam}-{k}")) {
                m.insert(k.to_string(), stats_json(s));
                out.mean[f].push((k as f64, s.mean));
                out.max[f].push((k as f64, s.max));
            }
        }
        out.json.insert(fam.into(), Value::Object(m));
    }
    out
}

/// Reconstruction errors: the table by k, the 3-parameter models, and Fig. 12a-d.
fn reconstruction_section(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let by_k = errors_by_k(inp);
    let mut rec = by_k.json;
    let rows: Vec<Vec<String>> = (1..=6)
        .map(|k| {
            let f = |s: Option<Stats>| {
                s.map(|s| (mm(s.mean), mm(s.max)))
                    .unwrap_or(("-".into(), "-".into()))
            };
            let (a, b) = f(inp.stats(&format!("pca-{k}")));
            let (c, d) = f(inp.stats(&format!("nlpca-{k}")));
            vec![k.to_string(), a, b, c, d]
        })
        .collect();
    let fin = inp.stats("final");
    if let Some(s) = fin {
        rec.insert("final".into(), stats_json(s));
    }
    if let Some(s) = inp.stats("refined") {
        rec.insert("refined".into(), stats_json(s));
    }
    let worst = inp.paths.first_frame("fig12d");
    if let (Some(w), Some(s)) = (worst, fin) {
        rec.insert("worst".into(), json!({ "frame": w, "error_mm": s.max }));
    }
    doc.insert("reconstruction_mm", Value::Object(rec));
    doc.h2("Reconstruction errors");
    doc.para("Error metric (the paper's): both poses applied to the mandible mesh, the largest vertex distance, mm, over every captured pose.");
    doc.table(
        &["k", "PCA mean", "PCA max", "NLPCA mean", "NLPCA max"],
        &rows,
    );
    let mut frows = Vec::new();
    for (label, key) in [
        ("final 3-parameter model (Eq. 5)", "final"),
        ("refined 3-parameter model", "refined"),
        ("final model against the truth", "final-vs-truth"),
    ] {
        if let Some(s) = inp.stats(key) {
            frows.push(vec![label.to_string(), mm(s.mean), mm(s.max)]);
        }
    }
    doc.table(&["model", "mean (mm)", "max (mm)"], &frows);
    let [pca_mean, nl_mean] = by_k.mean;
    let [pca_max, nl_max] = by_k.max;
    doc.chart(&chart(
        "fig12a",
        "Fig. 12a: reconstruction error by number of components",
        "components k",
        "error (mm)",
        vec![
            series("PCA mean", pca_mean, Mark::Line, 0),
            series("NLPCA mean", nl_mean, Mark::Line, 1),
            series("PCA max", pca_max, Mark::Points, 0),
            series("NLPCA max", nl_max, Mark::Points, 1),
        ],
        false,
    ))?;
    doc.figure(
        "fig12a",
        "Fig. 12a: mean (lines) and max (dots) reconstruction error of PCA and NLPCA for k = 1..6",
    );
    error_histograms(inp, doc)?;
    worst_pose_figure(inp, doc, worst, fin)
}

/// Fig. 12b and 12c: error histograms of PCA-5 against NLPCA-5, and of the 3-parameter models.
fn error_histograms(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let hist = |name: &str, title: &str, sets: &[(&str, &str)]| Histogram {
        name: name.into(),
        title: title.into(),
        x_label: "error (mm)".into(),
        series: sets
            .iter()
            .filter_map(|(label, key)| inp.errors.get(*key).map(|v| (label.to_string(), v.clone())))
            .collect(),
        bins: 40,
    };
    doc.histogram(&hist(
        "fig12b",
        "Fig. 12b: PCA versus NLPCA, k = 5",
        &[("PCA k = 5", "pca-5"), ("NLPCA k = 5", "nlpca-5")],
    ))?;
    doc.figure(
        "fig12b",
        "Fig. 12b: reconstruction errors of PCA and NLPCA with five components",
    );
    doc.histogram(&hist(
        "fig12c",
        "Fig. 12c: the 3-parameter models",
        &[("Eq. 5", "final"), ("refined", "refined")],
    ))?;
    doc.figure(
        "fig12c",
        "Fig. 12c: reconstruction errors of the final model (Eq. 5) and of the refined model",
    );
    Ok(())
}

/// Fig. 12d: the mandible vertices of the final model's worst pose, captured and reconstructed.
fn worst_pose_figure(
    inp: &Inputs,
    doc: &mut Doc,
    worst: Option<i64>,
    fin: Option<Stats>,
) -> Result<()> {
    let cap = inp.path("fig12d", "captured", "vertex", Axis::Y, Axis::Z);
    let fin_v = inp.path("fig12d", "final", "vertex", Axis::Y, Axis::Z);
    doc.chart(&chart(
        "fig12d",
        &format!(
            "Fig. 12d: worst pose of the final model (frame {}, {:.2} mm)",
            worst.unwrap_or(-1),
            fin.map(|s| s.max).unwrap_or(f64::NAN)
        ),
        "y (mm, anterior is negative)",
        "z (mm)",
        vec![
            series("captured", cap, Mark::Points, 0),
            series("Eq. 5", fin_v, Mark::Points, 1),
        ],
        true,
    ))?;
    doc.figure("fig12d", "Fig. 12d: mandible vertices (side view) of the worst pose, captured and reconstructed by Eq. 5");
    Ok(())
}

/// The final model of every seed: its errors and their spread.
fn seeds_section(inp: &Inputs, doc: &mut Doc) {
    let mut seeds: Vec<(i64, Stats)> = inp
        .errors
        .iter()
        .filter_map(|(k, v)| {
            k.strip_prefix("final-seed-")
                .and_then(|s| s.parse().ok())
                .map(|s| (s, Stats::of(v)))
        })
        .collect();
    seeds.sort_by_key(|s| s.0);
    let means: Vec<f64> = seeds.iter().map(|s| s.1.mean).collect();
    doc.insert("seeds", json!(means));
    doc.insert(
        "seeds_detail",
        json!(
            seeds
                .iter()
                .map(|(s, st)| json!({"seed": s, "final_mean_mm": st.mean, "final_max_mm": st.max}))
                .collect::<Vec<_>>()
        ),
    );
    doc.h2("Stability over seeds");
    let spread = if means.is_empty() {
        f64::NAN
    } else {
        means.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - means.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    doc.para(&format!("Final model (Eq. 5) built from the k = 5 network of each seed; spread of the mean error over seeds: {spread:.3} mm."));
    doc.table(
        &["seed", "mean (mm)", "max (mm)"],
        &seeds
            .iter()
            .map(|(s, st)| vec![s.to_string(), mm(st.mean), mm(st.max)])
            .collect::<Vec<_>>(),
    );
}

/// The final model against the truth, and the opening passage's PCA-1 and NLPCA-1.
fn truth_and_opening_section(inp: &Inputs, doc: &mut Doc) {
    if let Some(s) = inp.stats("final-vs-truth") {
        doc.insert("truth", json!({ "final_vs_truth_mm": stats_json(s) }));
    }
    if let (Some(p), Some(n)) = (inp.stats("opening-pca1"), inp.stats("opening-nlpca1")) {
        doc.insert(
            "opening",
            json!({ "pca1": stats_json(p), "nlpca1": stats_json(n) }),
        );
        doc.h2("Opening passage (Fig. 5 quantified)");
        doc.para("PCA-1 and NLPCA-1 fitted to the opening passage of truth/generator.yaml alone, errors on that passage.");
        doc.table(
            &["model", "mean (mm)", "max (mm)"],
            &[
                vec!["PCA-1".into(), mm(p.mean), mm(p.max)],
                vec!["NLPCA-1".into(), mm(n.mean), mm(n.max)],
            ],
        );
    }
}

/// The condyle-gap statistics of one opening mode (`pca` or `nlpca`), when all four exist.
fn gap_stats(inp: &Inputs, mode: &str) -> Option<Value> {
    let g = |k: &str| {
        inp.metrics
            .get(&format!("anatomy.condyle_gap_mm.{mode}.{k}"))
            .copied()
    };
    Some(
        json!({ "mean_abs": g("mean_abs")?, "max_abs": g("max_abs")?, "max_above": g("max_above")?, "max_below": g("max_below")? }),
    )
}

/// The condyle gaps of the PCA-1 and NLPCA-1 opening modes.
fn condyle_gap_section(inp: &Inputs, doc: &mut Doc) {
    let (Some(p), Some(n)) = (gap_stats(inp, "pca"), gap_stats(inp, "nlpca")) else {
        return;
    };
    doc.para("Condyle gap: signed distance (mm) of the mode's condyle centres to the eminence surface (sampled by the true condyle centres), over the opening passage; above = lifted off, below = sunk in.");
    let row = |name: &str, v: &Value| {
        let f = |k: &str| mm(v[k].as_f64().unwrap_or(f64::NAN));
        vec![
            name.to_string(),
            f("mean_abs"),
            f("max_abs"),
            f("max_above"),
            f("max_below"),
        ]
    };
    doc.table(
        &["mode", "mean |gap|", "max |gap|", "max above", "max below"],
        &[row("PCA-1", &p), row("NLPCA-1", &n)],
    );
    doc.insert(
        "anatomy",
        json!({ "condyle_gap_mm": { "pca": p, "nlpca": n } }),
    );
}

/// Fig. 5: the incisal point and the left condyle along the PCA-1 and NLPCA-1 opening modes,
/// with the captured opening poses; Fig. 5b: the left condyle's gap along each mode.
fn opening_modes_figure(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let mut s5 = Vec::new();
    for (series_name, label, col) in [
        ("captured", "captured", 7usize),
        ("pca1", "PCA-1 mode", 0),
        ("nlpca1", "NLPCA-1 mode", 1),
    ] {
        for pt in ["incisal", "condyle_left"] {
            let p = inp.path("fig5", series_name, pt, Axis::Y, Axis::Z);
            if p.is_empty() {
                continue;
            }
            let mark = if series_name == "captured" {
                Mark::Points
            } else {
                Mark::Line
            };
            let lab = if pt == "incisal" { label } else { "" };
            s5.push(series(lab, p, mark, col));
        }
    }
    doc.chart(&chart(
        "fig5",
        "Fig. 5: opening, PCA-1 versus NLPCA-1 (side view)",
        "y (mm, anterior is negative)",
        "z (mm)",
        s5,
        true,
    ))?;
    doc.h2("Modes");
    doc.figure("fig5", "Fig. 5: paths of the incisal point (front) and the left condyle (back) along the PCA-1 and NLPCA-1 opening modes, with the captured opening poses");
    let gp = inp.path("fig5", "pca1", "condyle_left", Axis::T, Axis::Gap);
    if gp.iter().any(|p| p.1.is_finite()) {
        let gn = inp.path("fig5", "nlpca1", "condyle_left", Axis::T, Axis::Gap);
        doc.chart(&chart(
            "fig5_gap",
            "Fig. 5b: left condyle gap to the eminence along each mode",
            "mode parameter",
            "gap (mm, + lifted off)",
            vec![
                series("PCA-1", gp, Mark::Line, 0),
                series("NLPCA-1", gn, Mark::Line, 1),
            ],
            false,
        ))?;
        doc.figure("fig5_gap", "Fig. 5b: signed gap of the left condyle to the eminence along the PCA-1 and NLPCA-1 opening modes");
    }
    Ok(())
}

/// Fig. 6: the lateral (top view) and protrusive (side view) parts of the rig.
fn side_modes_figure(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let line = |label: &str, mode: &str, pt: &str, a: Axis, b: Axis, col: usize| {
        series(label, inp.path("fig6", mode, pt, a, b), Mark::Line, col)
    };
    doc.chart(&chart(
        "fig6a",
        "Fig. 6a: lateral mode (top view)",
        "x (mm, actor's left is positive)",
        "y (mm)",
        vec![
            line("incisal", "lateral", "incisal", Axis::X, Axis::Y, 0),
            line(
                "left condyle",
                "lateral",
                "condyle_left",
                Axis::X,
                Axis::Y,
                1,
            ),
            line(
                "right condyle",
                "lateral",
                "condyle_right",
                Axis::X,
                Axis::Y,
                2,
            ),
        ],
        true,
    ))?;
    doc.chart(&chart(
        "fig6b",
        "Fig. 6b: protrusive mode (side view)",
        "y (mm, anterior is negative)",
        "z (mm)",
        vec![
            line("incisal", "protrusive", "incisal", Axis::Y, Axis::Z, 0),
            line(
                "left condyle",
                "protrusive",
                "condyle_left",
                Axis::Y,
                Axis::Z,
                1,
            ),
        ],
        true,
    ))?;
    doc.figure(
        "fig6a",
        "Fig. 6a: the lateral part Phi2(d2) over the captured d2 range",
    );
    doc.figure(
        "fig6b",
        "Fig. 6b: the protrusive part Phi3(d3) over the captured d3 range",
    );
    Ok(())
}

/// Fig. 7: the alpha shapes of (d1, d2) and (d1, d3) over the captured parameters.
fn bounds_section(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let alpha = inp.bounds.alpha;
    for (name, sh, j, ylab) in [
        (
            "fig7a",
            "d1d2",
            1usize,
            "d2: incisal travel to the left (mm)",
        ),
        ("fig7b", "d1d3", 2, "d3: incisal travel forwards (mm)"),
    ] {
        let mut s = vec![series(
            "captured poses",
            inp.d.iter().map(|d| (d[0], d[j])).collect(),
            Mark::Points,
            7,
        )];
        let loops = inp.bounds.loops.get(sh).cloned().unwrap_or_default();
        for (i, l) in loops.into_iter().enumerate() {
            s.push(series(
                if i == 0 { "alpha shape" } else { "" },
                l,
                Mark::Polygon,
                1,
            ));
        }
        doc.chart(&chart(
            name,
            &format!("Fig. 7: bounds of {ylab} against d1 (alpha = {alpha})"),
            "d1: opening (0 closed, 1 widest captured)",
            ylab,
            s,
            false,
        ))?;
    }
    doc.h2("Bounds");
    doc.para(&format!("Alpha shapes (alpha radius {alpha}, with each axis divided by its captured span) of the captured parameters; the valid range of d2 or d3 at an opening d1 is where the vertical line cuts the shape. d1 is the opening as a fraction of the captured range; d2 and d3 are millimetres of incisal-point travel to the left and forwards, 0 at the rest pose."));
    doc.figure("fig7a", "Fig. 7a: (d1, d2) with its alpha shape");
    doc.figure("fig7b", "Fig. 7b: (d1, d3) with its alpha shape");
    Ok(())
}

/// Fig. 13: synthesised poses with and without the bounds, by distance to the closest captured
/// pose.
fn synthesis_section(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let near = |b: bool| -> Vec<f64> {
        inp.synth
            .iter()
            .filter(|r| r.bounded == b)
            .map(|r| r.nearest_mm)
            .collect()
    };
    let (with, without) = (near(true), near(false));
    let (sw, so) = (Stats::of(&with), Stats::of(&without));
    doc.insert("synthesis", json!({ "with_bounds": stats_json(sw), "without_bounds": stats_json(so), "poses": with.len() }));
    let row = |label: &str, v: &[f64], s: Stats| {
        vec![label.into(), v.len().to_string(), mm(s.mean), mm(s.max)]
    };
    let rows = [
        row("with bounds", &with, sw),
        row("without bounds", &without, so),
    ];
    doc.histogram(&Histogram {
        name: "fig13".into(),
        title: "Fig. 13: synthesised poses, distance to the closest captured pose".into(),
        x_label: "distance (mm)".into(),
        series: vec![
            ("with bounds".into(), with),
            ("without bounds".into(), without),
        ],
        bins: 40,
    })?;
    doc.h2("Synthesis");
    doc.table(&["draws", "poses", "mean (mm)", "max (mm)"], &rows);
    doc.figure("fig13", "Fig. 13: random rig parameters with and without the d1-dependent bounds; distance of each synthesised pose to its closest captured pose");
    Ok(())
}

/// Calibration and synchronisation against the truth (synthetic actors).
fn vs_truth_section(inp: &Inputs, doc: &mut Doc) {
    if let Some(c) = &inp.calib {
        doc.insert(
            "calibration",
            json!({ "vs_truth": {
                "intrinsics_rel_err_max": c.intrinsics_rel_err_max,
                "rotation_deg_max": c.rotation_deg_max,
                "centre_mm_max": c.centre_mm_max,
            }}),
        );
    }
    if let Some(v) = &inp.sync {
        doc.insert(
            "synchronisation",
            json!({ "vs_truth": {
                "offsets_exact": v.offsets_exact,
                "subframe_err_max": v.subframe_err_max,
            }}),
        );
    }
    if inp.calib.is_none() && inp.sync.is_none() {
        return;
    }
    let nan = f64::NAN;
    doc.body
        .push_str("<h2>Calibration and synchronisation against the truth</h2>");
    doc.para(&format!(
        "Calibration: {}. Synchronisation: {}.",
        inp.calib.as_ref().map_or("not measured".into(), |c| format!(
            "intrinsics within {:.3}% of the truth, camera rotations within {:.4}°, camera centres within {:.3} mm",
            c.intrinsics_rel_err_max.unwrap_or(nan) * 100.0,
            c.rotation_deg_max.unwrap_or(nan),
            c.centre_mm_max.unwrap_or(nan)
        )),
        inp.sync.as_ref().map_or("not measured".into(), |v| format!(
            "integer offsets {}, largest sub-frame error {:.3} frame",
            if v.offsets_exact { "exact" } else { "NOT exact" },
            v.subframe_err_max.unwrap_or(nan)
        ))
    ));
}

impl Stage for ReportStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let inp = Inputs::read(cx)?;
        let mut doc = Doc::default();
        pca_section(&inp, &mut doc)?;
        nlpca_section(&inp, &mut doc);
        reconstruction_section(&inp, &mut doc)?;
        seeds_section(&inp, &mut doc);
        truth_and_opening_section(&inp, &mut doc);
        condyle_gap_section(&inp, &mut doc);
        opening_modes_figure(&inp, &mut doc)?;
        side_modes_figure(&inp, &mut doc)?;
        bounds_section(&inp, &mut doc)?;
        synthesis_section(&inp, &mut doc)?;
        vs_truth_section(&inp, &mut doc);
        let tracked = tracking_section::TrackingInputs::read(cx)?;
        if let Some(t) = &tracked {
            tracking_section::section(t, &mut doc)?;
        }
        let actor = cx
            .node_id()
            .split('/')
            .next()
            .unwrap_or("actor")
            .to_string();
        let w = cx.folder_writer("report")?;
        if let Some(t) = &tracked {
            w.add("poses.parquet", &t.poses_parquet)?;
        }
        for f in &doc.figs {
            w.add(&format!("{}.png", f.name), &f.png)?;
            w.add(&format!("{}.svg", f.name), f.svg.as_bytes())?;
        }
        w.add(
            "summary.json",
            serde_json::to_string_pretty(&Value::Object(doc.summary))?.as_bytes(),
        )?;
        w.add(
            "index.html",
            html::page(&format!("jawkit report: {actor}"), &doc.body).as_bytes(),
        )?;
        cx.finish_folder("report", w)
    }
}
