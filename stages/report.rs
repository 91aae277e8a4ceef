//! `report`: the actor report: every figure (PNG and SVG), `index.html` and `summary.json`.
//!
//! Reads only artefacts: `pca`, `models`, `nu_selection`, `params`, `bounds`, `errors`,
//! `synthesis`, `paths`, `figure_poses`, `metrics`, `meshes`. Writes the folder `report`
//! (published to `reports/<actor>/`): `index.html`, `summary.json`, and the figures: singular
//! values, Fig. 5 (pictures of the mandible along PCA-1 and NLPCA-1 with condyle zooms, the
//! condyle paths, and the condyle gaps), Fig. 6 (pictures along d2 and d3, and their paths),
//! Fig. 7 (alpha shapes with the data), Fig. 12 (reconstruction errors by k, histograms, the
//! worst pose as a picture), Fig. 13 (synthesis with and without bounds). Plots are PNG and
//! SVG (`jawkit_report`), pictures of the jaw PNG ([`jaw_figures`]); every figure has a
//! caption saying what it shows, in which units, over how many poses. For a
//! tracked actor also `poses.parquet` and the tracking section ([`tracking_section`]), from the
//! optional inputs `tracking_poses`, `tracking_frames` and, where truth exists,
//! `tracking_truth_frames` and `tracking_truth_summary`; the overlays of a few tracked frames
//! from `tracking_cameras`, `tracking_offsets`, `video_files`, `mask_files` and the
//! `capture_folder`.

use std::collections::BTreeMap;

use anyhow::Result;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_model::Stats;
use jawkit_render::shade::OrthoView;
use jawkit_report::palette;
use jawkit_report::{
    Chart, Figure, Histogram, Mark, Series, Shape, html, render_chart, render_histogram,
};
use jawkit_tables::bounds::BoundsTable;
use jawkit_tables::evaluation::{Axis, FigurePose, Key, Paths, SynthRow};
use jawkit_tables::models::{ModelRow, NuRow};
use jawkit_tables::pca::PcaTable;
use jawkit_tables::vs_truth::{CalibrationSummary, SynchronisationSummary};
use jawkit_tables::{bounds, evaluation, models, pca, rig, vs_truth};
use serde_json::{Value, json};

mod jaw_figures;
#[cfg(test)]
mod tests;
mod tracking_section;

use jaw_figures::{JawMeshes, ModeSpec};

/// The stage.
pub struct ReportStage;

static SPEC: StageSpec = StageSpec {
    name: "report",
    version: 4,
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
            name: "figure_poses",
            doc: "poses the pictures of the jaw show",
            optional: false,
        },
        InputSpec {
            name: "metrics",
            doc: "anatomy metrics",
            optional: false,
        },
        InputSpec {
            name: "meshes",
            doc: "mandible, and skull or upper teeth, for the pictures",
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
            name: "tracking_cameras",
            doc: "calibration.cameras (tracked actors), for the overlays",
            optional: true,
        },
        InputSpec {
            name: "tracking_offsets",
            doc: "synchronisation.offsets (tracked actors), for the overlays",
            optional: true,
        },
        InputSpec {
            name: "video_files",
            doc: "capture.video_files (tracked actors), for the overlays",
            optional: true,
        },
        InputSpec {
            name: "mask_files",
            doc: "capture.mask_files (tracked actors), for the overlays",
            optional: true,
        },
        InputSpec {
            name: "capture_folder",
            doc: "the capture folder (location only; its files are keyed by video_files and mask_files)",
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
        marker: None,
    }
}

/// A series drawn as a line with a marker at every point.
fn marked(label: &str, points: Vec<(f64, f64)>, mark: Mark, color: usize, shape: Shape) -> Series {
    Series {
        marker: Some(shape),
        ..series(label, points, mark, color)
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
        integer_x: false,
    }
}

/// A chart whose x axis counts (k, a component, a frame): integer ticks.
fn integer_chart(name: &str, title: &str, x: &str, y: &str, s: Vec<Series>) -> Chart {
    Chart {
        integer_x: true,
        ..chart(name, title, x, y, s, false)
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

    /// A rendered picture (PNG only) with its caption.
    fn picture(&mut self, f: Figure, caption: &str) {
        self.body.push_str(&html::picture(&f.name, caption));
        self.figs.push(f);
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
    figure_poses: Vec<FigurePose>,
    metrics: BTreeMap<String, f64>,
    meshes: JawMeshes,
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
            figure_poses: evaluation::read_figure_poses(&cx.read_table("figure_poses")?)?,
            metrics: evaluation::read_metrics(&cx.read_table("metrics")?)?,
            meshes: JawMeshes::read(&cx.read_table("meshes")?)?,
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

    /// How many poses were captured.
    fn poses(&self) -> usize {
        self.d.len()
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
    let mut c = integer_chart(
        "singular_values",
        "PCA of the se(3) vectors: singular values",
        "component",
        "value (log scale)",
        vec![
            marked(
                "raw singular value",
                by_component(sv),
                Mark::Line,
                palette::PCA,
                Shape::Dot,
            ),
            marked(
                "std = sigma / sqrt(n-1)",
                by_component(sd),
                Mark::Dashed,
                palette::SECOND,
                Shape::Square,
            ),
        ],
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
    doc.figure("singular_values", &format!("PCA singular values per component (1 to 6; log scale, rotations in rad and translations in mm mixed): raw (line with dots) and divided by sqrt(n - 1) (dashed with squares), over the {samples} captured poses"));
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
    let worst = inp
        .figure_poses
        .iter()
        .find(|p| p.figure == "fig12d")
        .map(|p| p.frame);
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
    doc.chart(&integer_chart(
        "fig12a",
        "Fig. 12a: reconstruction error by number of components",
        "components k",
        "error (mm)",
        vec![
            marked("PCA mean", pca_mean, Mark::Line, palette::PCA, Shape::Dot),
            marked(
                "NLPCA mean",
                nl_mean,
                Mark::Line,
                palette::NLPCA,
                Shape::Dot,
            ),
            marked(
                "PCA max",
                pca_max,
                Mark::Dashed,
                palette::PCA,
                Shape::Square,
            ),
            marked(
                "NLPCA max",
                nl_max,
                Mark::Dashed,
                palette::NLPCA,
                Shape::Square,
            ),
        ],
    ))?;
    doc.figure(
        "fig12a",
        &format!("Fig. 12a: mean (solid, dots) and max (dashed, squares) reconstruction error in mm (largest mandible-vertex distance) of PCA-k and NLPCA-k for k = 1..6, over the {} captured poses", inp.poses()),
    );
    error_histograms(inp, doc)?;
    worst_pose_figure(inp, doc)
}

/// Fig. 12b and 12c: error histograms of PCA-5 against NLPCA-5, and of the 3-parameter models.
fn error_histograms(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let hist = |name: &str, title: &str, sets: &[(&str, &str, usize)]| Histogram {
        name: name.into(),
        title: title.into(),
        x_label: "error (mm)".into(),
        series: sets
            .iter()
            .filter_map(|(label, key, c)| {
                inp.errors
                    .get(*key)
                    .map(|v| (label.to_string(), v.clone(), *c))
            })
            .collect(),
        bins: 40,
    };
    doc.histogram(&hist(
        "fig12b",
        "Fig. 12b: PCA versus NLPCA, k = 5",
        &[
            ("PCA k = 5", "pca-5", palette::PCA),
            ("NLPCA k = 5", "nlpca-5", palette::NLPCA),
        ],
    ))?;
    let n = inp.poses();
    doc.figure(
        "fig12b",
        &format!("Fig. 12b: histograms of the reconstruction error in mm (largest mandible-vertex distance) of PCA and NLPCA with five components; the y axis counts poses, of {n} captured"),
    );
    doc.histogram(&hist(
        "fig12c",
        "Fig. 12c: the 3-parameter models",
        &[
            ("Eq. 5", "final", palette::FINAL),
            ("refined", "refined", palette::REFINED),
        ],
    ))?;
    doc.figure(
        "fig12c",
        &format!("Fig. 12c: histograms of the reconstruction error in mm of the final model (Eq. 5) and of the refined model; the y axis counts poses, of {n} captured"),
    );
    Ok(())
}

/// Fig. 12d: the final model's worst pose, captured and reconstructed, as a picture.
fn worst_pose_figure(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    if let Some(f) = jaw_figures::worst_pose_picture(&inp.meshes, &inp.figure_poses)? {
        doc.picture(f, &format!("Fig. 12d: the pose of the {} captured with the largest error of the final model (Eq. 5): the captured mandible (grey) and its reconstruction (green), translucent with outlines, from the left and from the front; where only one colour shows, the two differ in place", inp.poses()));
    }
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

/// Fig. 5 and Fig. 6: the modes as pictures of the mandible, and as paths.
fn modes_section(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    doc.h2("Modes");
    opening_pictures(inp, doc)?;
    opening_modes_figure(inp, doc)?;
    side_mode_pictures(inp, doc)?;
    side_modes_figure(inp, doc)
}

/// Fig. 5a and 5b: the mandible at four values of PCA-1 and of NLPCA-1, with condyle zooms.
fn opening_pictures(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let context = inp.meshes.context.as_ref().map_or("", |(n, _)| *n);
    for (name, series, model, color) in [
        ("fig5a", "pca1", "PCA-1", palette::PCA),
        ("fig5b", "nlpca1", "NLPCA-1", palette::NLPCA),
    ] {
        let label = |t: f64| format!("{model} code {t:.3}");
        let spec = ModeSpec {
            name,
            title: format!(
                "Fig. 5{}: opening along {model}, from the actor's left",
                &name[4..]
            ),
            key: ("fig5", series),
            view: OrthoView::SIDE,
            color,
            label: &label,
            ends: ("← anterior", "posterior →"),
            zoom: Some(("fig5", series)),
        };
        let f = jaw_figures::mode_picture(&inp.meshes, &inp.figure_poses, &inp.paths, &spec)?;
        doc.picture(f, &format!("Fig. 5{}: the mandible at four values of the {model} code, evenly over the code range of the opening poses, seen from the actor's left (anterior on the left){}; below, where the condyles are known, a zoom (20 mm across) on the left condyle: {}, the mode's condyle path and this pose's condyle centre (black dot){}", &name[4..], if context.is_empty() { String::new() } else { format!(", with the {context} translucent") }, zoom_what(inp), zoom_gap(inp)));
    }
    Ok(())
}

/// What a condyle zoom draws as the eminence, for the captions.
fn zoom_what(inp: &Inputs) -> String {
    let n = inp
        .paths
        .select(
            Key {
                figure: "eminence",
                series: "truth",
                point: "condyle_left",
            },
            Axis::Y,
            Axis::Z,
        )
        .len();
    if n == 0 {
        "the captured condyle centres of the opening poses (grey dots; without truth there is no eminence to measure a gap to)".into()
    } else {
        format!(
            "the eminence as `anatomy` samples it, the true left-condyle centres of all {n} frames (grey dots; the CT skull mesh stops short of the joint, so no bone is drawn there)"
        )
    }
}

/// How a condyle zoom shows the gap, for the captions.
fn zoom_gap(inp: &Inputs) -> &'static str {
    if inp.paths.first_frame("eminence").is_some() {
        ", its gap to the eminence (purple line to the nearest eminence point) and the gap in mm (the distance to that point, negative when below it: sunk in), the penetration depth Fig. 5d plots"
    } else {
        ""
    }
}

/// Fig. 5c: the incisal point and the left condyle along the PCA-1 and NLPCA-1 opening modes,
/// with the captured opening poses; Fig. 5d: the left condyle's gap along each mode.
fn opening_modes_figure(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let mut s5 = Vec::new();
    let mut captured = 0;
    for (series_name, label, col) in [
        ("captured", "captured", palette::CAPTURED),
        ("pca1", "PCA-1 mode", palette::PCA),
        ("nlpca1", "NLPCA-1 mode", palette::NLPCA),
    ] {
        for pt in ["incisal", "condyle_left"] {
            let p = inp.path("fig5", series_name, pt, Axis::Y, Axis::Z);
            if p.is_empty() {
                continue;
            }
            let mark = if series_name == "captured" {
                captured = p.len();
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
        "Fig. 5c: opening, PCA-1 versus NLPCA-1 (side view)",
        "y (mm, anterior is negative)",
        "z (mm)",
        s5,
        true,
    ))?;
    doc.figure("fig5", &format!("Fig. 5c: paths in mm (upper-teeth frame, side view) of the incisal point (front) and the left condyle centre (back) along the PCA-1 and NLPCA-1 opening modes (lines), with the {captured} captured opening poses (grey dots)"));
    let gp = gap_by_opening(inp, "pca1");
    if gp.iter().any(|p| p.1.is_finite()) {
        let gn = gap_by_opening(inp, "nlpca1");
        let steps = gp.len();
        doc.chart(&chart(
            "fig5_gap",
            "Fig. 5d: left condyle gap to the eminence along each mode",
            "opening: incisal point below its highest captured position (mm)",
            "gap (mm, + lifted off)",
            vec![
                series("PCA-1", gp, Mark::Line, palette::PCA),
                series("NLPCA-1", gn, Mark::Line, palette::NLPCA),
            ],
            false,
        ))?;
        doc.figure("fig5_gap", &format!("Fig. 5d: signed gap in mm of the left condyle centre to the eminence (sampled by the true condyle centres; positive: lifted off, negative: sunk in) along the PCA-1 and NLPCA-1 opening modes, {steps} samples each over the code range of the opening poses, against the opening they give (the two codes have different scales, so the x axis is the incisal point's drop in mm, 0 at the highest captured opening pose)"));
    }
    Ok(())
}

/// (opening, gap) along a Fig. 5 mode: the incisal point's drop in mm below its highest
/// captured position, and the left condyle's gap, row by row (the mode's points of one code
/// are written together).
fn gap_by_opening(inp: &Inputs, series: &str) -> Vec<(f64, f64)> {
    let top = inp
        .path("fig5", "captured", "incisal", Axis::T, Axis::Z)
        .iter()
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max);
    let z = inp.path("fig5", series, "incisal", Axis::T, Axis::Z);
    let gap = inp.path("fig5", series, "condyle_left", Axis::T, Axis::Gap);
    z.iter().zip(&gap).map(|(a, g)| (top - a.1, g.1)).collect()
}

/// Fig. 6a and 6b as pictures: the mandible at four values of d2 (from the front) and of d3
/// (from the left, with condyle zooms).
fn side_mode_pictures(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let d2 = |t: f64| {
        let side = if t < 0.0 {
            "to the actor's right"
        } else {
            "to the actor's left"
        };
        format!("d2 = {t:.2} mm ({side})")
    };
    let d3 = |t: f64| {
        let side = if t < 0.0 { "backwards" } else { "forwards" };
        format!("d3 = {t:.2} mm ({side})")
    };
    let specs = [
        ModeSpec {
            name: "fig6a",
            title: "Fig. 6a: lateral excursion along d2, from the front".into(),
            key: ("fig6", "lateral"),
            view: OrthoView::FRONT,
            color: palette::FINAL,
            label: &d2,
            ends: ("← actor's right", "actor's left →"),
            zoom: None,
        },
        ModeSpec {
            name: "fig6b",
            title: "Fig. 6b: protrusion and retrusion along d3, from the actor's left".into(),
            key: ("fig6", "protrusive"),
            view: OrthoView::SIDE,
            color: palette::FINAL,
            label: &d3,
            ends: ("← forwards (anterior)", "backwards →"),
            zoom: Some(("fig6", "protrusive")),
        },
    ];
    let (l1, p1) = (
        side_opening(inp, "lateral"),
        side_opening(inp, "protrusive"),
    );
    let captions = [
        format!(
            "Fig. 6a: the mandible placed by the final rig at T(d1, d2, 0) for four values of d2 (mm of incisal travel to the actor's left; negative is to the right), evenly over the valid d2 range at the opening where the bounds allow the widest one ({l1}), seen from the front: the actor's left is on the right of each panel; the black line is the skull's midline"
        ),
        format!(
            "Fig. 6b: the mandible placed by the final rig at T(d1, 0, d3) for four values of d3 (mm of incisal travel forwards; negative is backwards), evenly over the valid d3 range at the opening where the bounds allow the widest one ({p1}), seen from the actor's left (anterior on the left); below, where the condyles are known, a zoom on the left condyle as in Fig. 5"
        ),
    ];
    for (spec, caption) in specs.iter().zip(captions) {
        let f = jaw_figures::mode_picture(&inp.meshes, &inp.figure_poses, &inp.paths, spec)?;
        doc.picture(f, &caption);
    }
    Ok(())
}

/// The opening Fig. 6's `lateral` or `protrusive` poses are drawn at, for the captions.
fn side_opening(inp: &Inputs, mode: &str) -> String {
    inp.metrics
        .get(&format!("fig6_{mode}_d1"))
        .map_or("the closed jaw".into(), |d1| format!("d1 = {d1:.2}"))
}

/// Fig. 6c and 6d: the lateral (top view) and protrusive (side view) paths of the rig.
fn side_modes_figure(inp: &Inputs, doc: &mut Doc) -> Result<()> {
    let line = |label: &str, mode: &str, pt: &str, a: Axis, b: Axis, col: usize| {
        series(label, inp.path("fig6", mode, pt, a, b), Mark::Line, col)
    };
    let steps = inp
        .path("fig6", "lateral", "incisal", Axis::X, Axis::Y)
        .len();
    let (inc, left, right) = (palette::FINAL, palette::NLPCA, palette::PCA);
    doc.chart(&chart(
        "fig6a_paths",
        "Fig. 6c: lateral mode (top view)",
        "x (mm, actor's left is positive)",
        "y (mm, anterior is negative)",
        vec![
            line("incisal", "lateral", "incisal", Axis::X, Axis::Y, inc),
            line(
                "left condyle",
                "lateral",
                "condyle_left",
                Axis::X,
                Axis::Y,
                left,
            ),
            line(
                "right condyle",
                "lateral",
                "condyle_right",
                Axis::X,
                Axis::Y,
                right,
            ),
        ],
        true,
    ))?;
    doc.chart(&chart(
        "fig6b_paths",
        "Fig. 6d: protrusive mode (side view)",
        "y (mm, anterior is negative)",
        "z (mm)",
        vec![
            line("incisal", "protrusive", "incisal", Axis::Y, Axis::Z, inc),
            line(
                "left condyle",
                "protrusive",
                "condyle_left",
                Axis::Y,
                Axis::Z,
                left,
            ),
        ],
        true,
    ))?;
    doc.figure(
        "fig6a_paths",
        &format!("Fig. 6c: paths in mm (upper-teeth frame, seen from above: the actor's left is +x, anterior is -y) of the incisal point and both condyle centres along the lateral excursion T(d1, d2, 0), {steps} samples over the valid d2 range at {}", side_opening(inp, "lateral")),
    );
    doc.figure(
        "fig6b_paths",
        &format!("Fig. 6d: paths in mm (side view, anterior is -y) of the incisal point and the left condyle centre along the protrusion T(d1, 0, d3), {steps} samples over the valid d3 range at {}", side_opening(inp, "protrusive")),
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
        let points = inp.d.iter().map(|d| (d[0], d[j])).collect();
        let loops = inp.bounds.loops.get(sh).cloned().unwrap_or_default();
        doc.chart(&fig7_chart(name, ylab, alpha, points, loops))?;
    }
    doc.h2("Bounds");
    doc.para(&format!("Alpha shapes (alpha radius {alpha}, with each axis divided by its captured span) of the captured parameters; the valid range of d2 or d3 at an opening d1 is where the vertical line cuts the shape. d1 is the opening as a fraction of the captured range; d2 and d3 are millimetres of incisal-point travel to the left and forwards, 0 at the rest pose."));
    let n = inp.poses();
    doc.figure("fig7a", &format!("Fig. 7a: (d1, d2) of the {n} captured poses (grey dots; d1 a fraction, d2 in mm) with the boundary of their alpha shape (line)"));
    doc.figure("fig7b", &format!("Fig. 7b: (d1, d3) of the {n} captured poses (grey dots; d1 a fraction, d3 in mm) with the boundary of their alpha shape (line)"));
    Ok(())
}

/// One chart of Fig. 7: the captured (d1, d2 or d3) as grey dots, the alpha shape's boundary
/// loops as lines.
fn fig7_chart(
    name: &str,
    ylab: &str,
    alpha: f64,
    points: Vec<(f64, f64)>,
    loops: Vec<Vec<(f64, f64)>>,
) -> Chart {
    let mut s = vec![series(
        "captured poses",
        points,
        Mark::Points,
        palette::CAPTURED,
    )];
    for (i, l) in loops.into_iter().enumerate() {
        s.push(series(
            if i == 0 { "alpha shape" } else { "" },
            l,
            Mark::Polygon,
            palette::BOUNDS,
        ));
    }
    chart(
        name,
        &format!("Fig. 7: bounds of {ylab} against d1 (alpha = {alpha})"),
        "d1: opening (0 closed, 1 widest captured)",
        ylab,
        s,
        false,
    )
}

/// Fig. 13: the distances to the closest captured pose of poses synthesised with and without
/// the bounds, as overlaid histograms.
fn fig13_histogram(with: Vec<f64>, without: Vec<f64>) -> Histogram {
    Histogram {
        name: "fig13".into(),
        title: "Fig. 13: synthesised poses, distance to the closest captured pose".into(),
        x_label: "distance (mm)".into(),
        series: vec![
            ("with bounds".into(), with, palette::FINAL),
            ("without bounds".into(), without, palette::UNBOUNDED),
        ],
        bins: 40,
    }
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
    doc.histogram(&fig13_histogram(with, without))?;
    doc.h2("Synthesis");
    doc.table(&["draws", "poses", "mean (mm)", "max (mm)"], &rows);
    doc.figure("fig13", &format!("Fig. 13: histograms of the distance in mm (largest mandible-vertex distance) of each synthesised pose to its closest captured pose (of {}), for {} random rig parameters drawn with and {} without the d1-dependent bounds; the y axis counts synthesised poses", inp.poses(), rows[0][1], rows[1][1]));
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
        modes_section(&inp, &mut doc)?;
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
            if let Some(svg) = &f.svg {
                w.add(&format!("{}.svg", f.name), svg.as_bytes())?;
            }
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
