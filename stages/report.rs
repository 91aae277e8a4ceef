//! `report`: the actor report: every figure (PNG and SVG), `index.html` and `summary.json`.
//!
//! Reads only artefacts: `pca`, `models`, `nu_selection`, `params`, `bounds`, `errors`,
//! `synthesis`, `paths`, `metrics`. Writes the folder `report` (published to `reports/<actor>/`):
//! `index.html`, `summary.json`, and the figures: singular values, Fig. 5 (PCA versus NLPCA
//! opening with condyle paths, and the condyle gaps), Fig. 6 (lateral and protrusive modes),
//! Fig. 7 (alpha shapes with the data), Fig. 12 (reconstruction errors by k, histograms, worst
//! pose), Fig. 13 (synthesis with and without bounds). Drawing: `jawkit_report`.

use std::collections::BTreeMap;

use anyhow::Result;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Stage, StageSpec};
use jawkit_model::Stats;
use jawkit_report::{Chart, Figure, Histogram, Mark, Series, html, render_chart, render_histogram};
use jawkit_table::{Batch, col_bool, col_f64, col_i64, col_str};
use serde_json::{Value, json};

/// The stage.
pub struct Report;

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
    ],
    params: &[],
    outputs: &[OutputSpec {
        name: "report",
        kind: OutputKind::Folder,
        doc: "index.html, figures (PNG and SVG), summary.json",
    }],
};

/// Errors per model name, in frame order.
pub(crate) fn errors_by_model(t: &Batch) -> Result<BTreeMap<String, Vec<f64>>> {
    let m = col_str(t, "model")?;
    let e = col_f64(t, "error_mm")?;
    let mut out: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (m, e) in m.into_iter().zip(e) {
        out.entry(m).or_default().push(e);
    }
    Ok(out)
}

fn stats_json(s: Stats) -> Value {
    json!({ "mean": s.mean, "max": s.max })
}

fn mm(v: f64) -> String {
    format!("{v:.3}")
}

struct Points {
    figure: Vec<String>,
    series: Vec<String>,
    point: Vec<String>,
    frame: Vec<i64>,
    t: Vec<f64>,
    xyz: Vec<[f64; 3]>,
    gap: Vec<f64>,
}

impl Points {
    fn read(t: &Batch) -> Result<Points> {
        let (x, y, z) = (col_f64(t, "x")?, col_f64(t, "y")?, col_f64(t, "z")?);
        Ok(Points {
            figure: col_str(t, "figure")?,
            series: col_str(t, "series")?,
            point: col_str(t, "point")?,
            frame: col_i64(t, "frame")?,
            t: col_f64(t, "t")?,
            xyz: (0..x.len()).map(|i| [x[i], y[i], z[i]]).collect(),
            gap: col_f64(t, "gap")?,
        })
    }

    /// (a, b) of the selected rows, where a and b index xyz (or 3 = t, 4 = gap).
    fn select(
        &self,
        figure: &str,
        series: &str,
        point: &str,
        a: usize,
        b: usize,
    ) -> Vec<(f64, f64)> {
        let get = |i: usize, j: usize| match j {
            3 => self.t[i],
            4 => self.gap[i],
            _ => self.xyz[i][j],
        };
        (0..self.t.len())
            .filter(|&i| {
                self.figure[i] == figure && self.series[i] == series && self.point[i] == point
            })
            .map(|i| (get(i, a), get(i, b)))
            .collect()
    }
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

impl Stage for Report {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let pca = cx.read_table("pca")?;
        let models = cx.read_table("models")?;
        let nu_sel = cx.read_table("nu_selection")?;
        let (_, d) = super::reduction::read_params(&cx.read_table("params")?)?;
        let bounds = cx.read_table("bounds")?;
        let errors = errors_by_model(&cx.read_table("errors")?)?;
        let synth = cx.read_table("synthesis")?;
        let paths = Points::read(&cx.read_table("paths")?)?;
        let metrics_t = cx.read_table("metrics")?;
        let metrics: BTreeMap<String, f64> = col_str(&metrics_t, "key")?
            .into_iter()
            .zip(col_f64(&metrics_t, "value")?)
            .collect();
        let st = |name: &str| errors.get(name).map(|v| Stats::of(v));

        let mut figs: Vec<Figure> = Vec::new();
        let mut body = String::new();
        let mut summary = serde_json::Map::new();

        // Singular values.
        let names = col_str(&pca, "row")?;
        let sv: Vec<f64> = col_f64(&pca, "singular_value")?
            .into_iter()
            .zip(&names)
            .filter(|(_, n)| *n != "mean")
            .map(|(v, _)| v)
            .collect();
        let sd: Vec<f64> = col_f64(&pca, "std")?
            .into_iter()
            .zip(&names)
            .filter(|(_, n)| *n != "mean")
            .map(|(v, _)| v)
            .collect();
        let samples = jawkit_table::meta(&pca, "samples").unwrap_or_default();
        summary.insert(
            "pca".into(),
            json!({
                "singular_values": sv,
                "standard_deviations": sd,
                "normalisation": "singular_values: raw singular values of the centred n x 6 matrix of se(3) vectors (rad and mm mixed); standard_deviations: singular value / sqrt(n - 1)",
                "samples": samples.parse::<i64>().unwrap_or(0),
            }),
        );
        let mut c = chart(
            "singular_values",
            "PCA of the se(3) vectors: singular values",
            "component",
            "value (log scale)",
            vec![
                series(
                    "raw singular value",
                    sv.iter()
                        .enumerate()
                        .map(|(i, v)| (i as f64 + 1.0, *v))
                        .collect(),
                    Mark::Line,
                    0,
                ),
                series(
                    "std = sigma / sqrt(n-1)",
                    sd.iter()
                        .enumerate()
                        .map(|(i, v)| (i as f64 + 1.0, *v))
                        .collect(),
                    Mark::Line,
                    1,
                ),
            ],
            false,
        );
        c.log_y = true;
        figs.push(render_chart(&c)?);
        body.push_str("<h2>PCA baseline</h2>\n");
        body.push_str(&html::para(&format!(
            "Singular values of the centred {samples} x 6 matrix of se(3) vectors (rotations in rad, translations in mm): raw, and divided by sqrt(n - 1) (the standard deviation along each component). The paper lists 10.38, 0.73, 0.44, 0.34, 0.25, 0.07 without naming its normalisation."
        )));
        body.push_str(&html::table(
            &["component", "singular value", "std"],
            &sv.iter()
                .zip(&sd)
                .enumerate()
                .map(|(i, (a, b))| vec![(i + 1).to_string(), format!("{a:.4}"), format!("{b:.4}")])
                .collect::<Vec<_>>(),
        ));
        body.push_str(&html::figure("singular_values", "PCA singular values"));

        // NLPCA training.
        let nu_v = col_f64(&nu_sel, "nu")?;
        let nu_h = col_f64(&nu_sel, "heldout")?;
        let nu_t = col_f64(&nu_sel, "train")?;
        let nu_c = col_bool(&nu_sel, "chosen")?;
        let nu = nu_v
            .iter()
            .zip(&nu_c)
            .find(|(_, c)| **c)
            .map(|(v, _)| *v)
            .unwrap_or(f64::NAN);
        summary.insert(
            "nlpca".into(),
            json!({
                "nu": nu,
                "nu_selection": nu_v.iter().zip(&nu_h).zip(&nu_t).map(|((v, h), t)| json!({"nu": v, "heldout_mm": h, "train_mm": t})).collect::<Vec<_>>(),
            }),
        );
        body.push_str("<h2>NLPCA training</h2>\n");
        body.push_str(&html::para("The weight decay nu is chosen by the reconstruction error (k = 5, mean mandible-vertex metric in mm) on held-out frames (every 5th frame by default) of a training on the others. The kept network of each k is the seed with the lowest training objective, never the lowest test error."));
        body.push_str(&html::table(
            &["nu", "held-out mean (mm)", "training mean (mm)", "chosen"],
            &(0..nu_v.len())
                .map(|i| {
                    vec![
                        format!("{}", nu_v[i]),
                        mm(nu_h[i]),
                        mm(nu_t[i]),
                        if nu_c[i] { "yes" } else { "" }.to_string(),
                    ]
                })
                .collect::<Vec<_>>(),
        ));
        let m_set = col_str(&models, "set")?;
        let m_k = col_i64(&models, "k")?;
        let m_seed = col_i64(&models, "seed")?;
        let m_kept = col_bool(&models, "kept")?;
        let m_obj = col_f64(&models, "objective")?;
        body.push_str(&html::table(
            &["set", "k", "seed", "objective", "kept"],
            &(0..m_k.len())
                .map(|i| {
                    vec![
                        m_set[i].clone(),
                        m_k[i].to_string(),
                        m_seed[i].to_string(),
                        format!("{:.5}", m_obj[i]),
                        if m_kept[i] { "yes" } else { "" }.to_string(),
                    ]
                })
                .collect::<Vec<_>>(),
        ));

        // Reconstruction.
        let mut rec = serde_json::Map::new();
        let mut rows = Vec::new();
        let (mut pca_mean, mut nl_mean, mut pca_max, mut nl_max) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for fam in ["pca", "nlpca"] {
            let mut m = serde_json::Map::new();
            for k in 1..=6 {
                if let Some(s) = st(&format!("{fam}-{k}")) {
                    m.insert(k.to_string(), stats_json(s));
                    let (mean, max) = if fam == "pca" {
                        (&mut pca_mean, &mut pca_max)
                    } else {
                        (&mut nl_mean, &mut nl_max)
                    };
                    mean.push((k as f64, s.mean));
                    max.push((k as f64, s.max));
                }
            }
            rec.insert(fam.into(), Value::Object(m));
        }
        for k in 1..=6 {
            let p = st(&format!("pca-{k}"));
            let n = st(&format!("nlpca-{k}"));
            let f = |s: Option<Stats>| {
                s.map(|s| (mm(s.mean), mm(s.max)))
                    .unwrap_or(("-".into(), "-".into()))
            };
            let (a, b) = f(p);
            let (c2, d2) = f(n);
            rows.push(vec![k.to_string(), a, b, c2, d2]);
        }
        let fin = st("final");
        let refined = st("refined");
        if let Some(s) = fin {
            rec.insert("final".into(), stats_json(s));
        }
        if let Some(s) = refined {
            rec.insert("refined".into(), stats_json(s));
        }
        let final_err = errors.get("final").cloned().unwrap_or_default();
        let worst = paths
            .frame
            .iter()
            .zip(&paths.figure)
            .find(|(_, f)| *f == "fig12d")
            .map(|(f, _)| *f);
        if let (Some(w), Some(s)) = (worst, fin) {
            rec.insert("worst".into(), json!({ "frame": w, "error_mm": s.max }));
        }
        summary.insert("reconstruction_mm".into(), Value::Object(rec));
        body.push_str("<h2>Reconstruction errors</h2>\n");
        body.push_str(&html::para("Error metric (the paper's): both poses applied to the mandible mesh, the largest vertex distance, mm, over every captured pose."));
        body.push_str(&html::table(
            &["k", "PCA mean", "PCA max", "NLPCA mean", "NLPCA max"],
            &rows,
        ));
        let mut frows = Vec::new();
        for (label, key) in [
            ("final 3-parameter model (Eq. 5)", "final"),
            ("refined 3-parameter model", "refined"),
            ("final model against the truth", "final-vs-truth"),
        ] {
            if let Some(s) = st(key) {
                frows.push(vec![label.to_string(), mm(s.mean), mm(s.max)]);
            }
        }
        body.push_str(&html::table(&["model", "mean (mm)", "max (mm)"], &frows));
        figs.push(render_chart(&chart(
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
        ))?);
        body.push_str(&html::figure("fig12a", "Fig. 12a: mean (lines) and max (dots) reconstruction error of PCA and NLPCA for k = 1..6"));
        let hist = |name: &str, title: &str, sets: &[(&str, &str)]| -> Result<Figure> {
            render_histogram(&Histogram {
                name: name.into(),
                title: title.into(),
                x_label: "error (mm)".into(),
                series: sets
                    .iter()
                    .filter_map(|(label, key)| {
                        errors.get(*key).map(|v| (label.to_string(), v.clone()))
                    })
                    .collect(),
                bins: 40,
            })
        };
        figs.push(hist(
            "fig12b",
            "Fig. 12b: PCA versus NLPCA, k = 5",
            &[("PCA k = 5", "pca-5"), ("NLPCA k = 5", "nlpca-5")],
        )?);
        body.push_str(&html::figure(
            "fig12b",
            "Fig. 12b: reconstruction errors of PCA and NLPCA with five components",
        ));
        figs.push(hist(
            "fig12c",
            "Fig. 12c: the 3-parameter models",
            &[("Eq. 5", "final"), ("refined", "refined")],
        )?);
        body.push_str(&html::figure(
            "fig12c",
            "Fig. 12c: reconstruction errors of the final model (Eq. 5) and of the refined model",
        ));
        let cap: Vec<(f64, f64)> = paths.select("fig12d", "captured", "vertex", 1, 2);
        let fin_v: Vec<(f64, f64)> = paths.select("fig12d", "final", "vertex", 1, 2);
        figs.push(render_chart(&chart(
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
        ))?);
        body.push_str(&html::figure("fig12d", "Fig. 12d: mandible vertices (side view) of the worst pose, captured and reconstructed by Eq. 5"));

        // Seeds.
        let mut seeds: Vec<(i64, Stats)> = errors
            .iter()
            .filter_map(|(k, v)| {
                k.strip_prefix("final-seed-")
                    .and_then(|s| s.parse().ok())
                    .map(|s| (s, Stats::of(v)))
            })
            .collect();
        seeds.sort_by_key(|s| s.0);
        let means: Vec<f64> = seeds.iter().map(|s| s.1.mean).collect();
        summary.insert("seeds".into(), json!(means));
        summary.insert(
            "seeds_detail".into(),
            json!(seeds.iter().map(|(s, st)| json!({"seed": s, "final_mean_mm": st.mean, "final_max_mm": st.max})).collect::<Vec<_>>()),
        );
        body.push_str("<h2>Stability over seeds</h2>\n");
        let spread = if means.is_empty() {
            f64::NAN
        } else {
            means.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                - means.iter().cloned().fold(f64::INFINITY, f64::min)
        };
        body.push_str(&html::para(&format!("Final model (Eq. 5) built from the k = 5 network of each seed; spread of the mean error over seeds: {spread:.3} mm.")));
        body.push_str(&html::table(
            &["seed", "mean (mm)", "max (mm)"],
            &seeds
                .iter()
                .map(|(s, st)| vec![s.to_string(), mm(st.mean), mm(st.max)])
                .collect::<Vec<_>>(),
        ));

        // Truth and opening.
        if let Some(s) = st("final-vs-truth") {
            summary.insert(
                "truth".into(),
                json!({ "final_vs_truth_mm": stats_json(s) }),
            );
        }
        if let (Some(p), Some(n)) = (st("opening-pca1"), st("opening-nlpca1")) {
            summary.insert(
                "opening".into(),
                json!({ "pca1": stats_json(p), "nlpca1": stats_json(n) }),
            );
            body.push_str("<h2>Opening passage (Fig. 5 quantified)</h2>\n");
            body.push_str(&html::para("PCA-1 and NLPCA-1 fitted to the opening passage of truth/generator.yaml alone, errors on that passage."));
            body.push_str(&html::table(
                &["model", "mean (mm)", "max (mm)"],
                &[
                    vec!["PCA-1".into(), mm(p.mean), mm(p.max)],
                    vec!["NLPCA-1".into(), mm(n.mean), mm(n.max)],
                ],
            ));
        }
        let gap = |m: &str| -> Option<Value> {
            let g = |k: &str| {
                metrics
                    .get(&format!("anatomy.condyle_gap_mm.{m}.{k}"))
                    .copied()
            };
            Some(
                json!({ "mean_abs": g("mean_abs")?, "max_abs": g("max_abs")?, "max_above": g("max_above")?, "max_below": g("max_below")? }),
            )
        };
        if let (Some(p), Some(n)) = (gap("pca"), gap("nlpca")) {
            body.push_str(&html::para("Condyle gap: signed distance (mm) of the mode's condyle centres to the eminence surface (sampled by the true condyle centres), over the opening passage; above = lifted off, below = sunk in."));
            let row = |name: &str, v: &Value| {
                vec![
                    name.to_string(),
                    mm(v["mean_abs"].as_f64().unwrap_or(f64::NAN)),
                    mm(v["max_abs"].as_f64().unwrap_or(f64::NAN)),
                    mm(v["max_above"].as_f64().unwrap_or(f64::NAN)),
                    mm(v["max_below"].as_f64().unwrap_or(f64::NAN)),
                ]
            };
            body.push_str(&html::table(
                &["mode", "mean |gap|", "max |gap|", "max above", "max below"],
                &[row("PCA-1", &p), row("NLPCA-1", &n)],
            ));
            summary.insert(
                "anatomy".into(),
                json!({ "condyle_gap_mm": { "pca": p, "nlpca": n } }),
            );
        }
        let mut s5 = Vec::new();
        for (series_name, label, col) in [
            ("captured", "captured", 7usize),
            ("pca1", "PCA-1 mode", 0),
            ("nlpca1", "NLPCA-1 mode", 1),
        ] {
            for (pt, suffix) in [("incisal", "incisal"), ("condyle_left", "left condyle")] {
                let p = paths.select("fig5", series_name, pt, 1, 2);
                if p.is_empty() {
                    continue;
                }
                let mark = if series_name == "captured" {
                    Mark::Points
                } else {
                    Mark::Line
                };
                let lab = if pt == "incisal" {
                    label.to_string()
                } else {
                    String::new()
                };
                let _ = suffix;
                s5.push(series(&lab, p, mark, col));
            }
        }
        figs.push(render_chart(&chart(
            "fig5",
            "Fig. 5: opening, PCA-1 versus NLPCA-1 (side view)",
            "y (mm, anterior is negative)",
            "z (mm)",
            s5,
            true,
        ))?);
        body.push_str("<h2>Modes</h2>\n");
        body.push_str(&html::figure("fig5", "Fig. 5: paths of the incisal point (front) and the left condyle (back) along the PCA-1 and NLPCA-1 opening modes, with the captured opening poses"));
        let gp = paths.select("fig5", "pca1", "condyle_left", 3, 4);
        if gp.iter().any(|p| p.1.is_finite()) {
            figs.push(render_chart(&chart(
                "fig5_gap",
                "Fig. 5b: left condyle gap to the eminence along each mode",
                "mode parameter",
                "gap (mm, + lifted off)",
                vec![
                    series("PCA-1", gp, Mark::Line, 0),
                    series(
                        "NLPCA-1",
                        paths.select("fig5", "nlpca1", "condyle_left", 3, 4),
                        Mark::Line,
                        1,
                    ),
                ],
                false,
            ))?);
            body.push_str(&html::figure("fig5_gap", "Fig. 5b: signed gap of the left condyle to the eminence along the PCA-1 and NLPCA-1 opening modes"));
        }
        figs.push(render_chart(&chart(
            "fig6a",
            "Fig. 6a: lateral mode (top view)",
            "x (mm, actor's left is positive)",
            "y (mm)",
            vec![
                series(
                    "incisal",
                    paths.select("fig6", "lateral", "incisal", 0, 1),
                    Mark::Line,
                    0,
                ),
                series(
                    "left condyle",
                    paths.select("fig6", "lateral", "condyle_left", 0, 1),
                    Mark::Line,
                    1,
                ),
                series(
                    "right condyle",
                    paths.select("fig6", "lateral", "condyle_right", 0, 1),
                    Mark::Line,
                    2,
                ),
            ],
            true,
        ))?);
        figs.push(render_chart(&chart(
            "fig6b",
            "Fig. 6b: protrusive mode (side view)",
            "y (mm, anterior is negative)",
            "z (mm)",
            vec![
                series(
                    "incisal",
                    paths.select("fig6", "protrusive", "incisal", 1, 2),
                    Mark::Line,
                    0,
                ),
                series(
                    "left condyle",
                    paths.select("fig6", "protrusive", "condyle_left", 1, 2),
                    Mark::Line,
                    1,
                ),
            ],
            true,
        ))?);
        body.push_str(&html::figure(
            "fig6a",
            "Fig. 6a: the lateral part Phi2(d2) over the captured d2 range",
        ));
        body.push_str(&html::figure(
            "fig6b",
            "Fig. 6b: the protrusive part Phi3(d3) over the captured d3 range",
        ));

        // Fig. 7.
        let shape = col_str(&bounds, "shape")?;
        let lp = col_i64(&bounds, "loop")?;
        let bx = col_f64(&bounds, "x")?;
        let by = col_f64(&bounds, "y")?;
        let alpha = jawkit_table::meta(&bounds, "alpha").unwrap_or_default();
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
                d.iter().map(|d| (d[0], d[j])).collect(),
                Mark::Points,
                7,
            )];
            let mut loops: BTreeMap<i64, Vec<(f64, f64)>> = BTreeMap::new();
            for i in 0..shape.len() {
                if shape[i] == sh {
                    loops.entry(lp[i]).or_default().push((bx[i], by[i]));
                }
            }
            for (i, (_, l)) in loops.into_iter().enumerate() {
                s.push(series(
                    if i == 0 { "alpha shape" } else { "" },
                    l,
                    Mark::Polygon,
                    1,
                ));
            }
            figs.push(render_chart(&chart(
                name,
                &format!("Fig. 7: bounds of {ylab} against d1 (alpha = {alpha})"),
                "d1: opening (0 closed, 1 widest captured)",
                ylab,
                s,
                false,
            ))?);
        }
        body.push_str("<h2>Bounds</h2>\n");
        body.push_str(&html::para(&format!("Alpha shapes (alpha radius {alpha}, with each axis divided by its captured span) of the captured parameters; the valid range of d2 or d3 at an opening d1 is where the vertical line cuts the shape. d1 is the opening as a fraction of the captured range; d2 and d3 are millimetres of incisal-point travel to the left and forwards, 0 at the rest pose.")));
        body.push_str(&html::figure(
            "fig7a",
            "Fig. 7a: (d1, d2) with its alpha shape",
        ));
        body.push_str(&html::figure(
            "fig7b",
            "Fig. 7b: (d1, d3) with its alpha shape",
        ));

        // Fig. 13.
        let bounded = col_bool(&synth, "bounded")?;
        let near = col_f64(&synth, "nearest_mm")?;
        let with: Vec<f64> = near
            .iter()
            .zip(&bounded)
            .filter(|(_, b)| **b)
            .map(|(v, _)| *v)
            .collect();
        let without: Vec<f64> = near
            .iter()
            .zip(&bounded)
            .filter(|(_, b)| !**b)
            .map(|(v, _)| *v)
            .collect();
        let (sw, so) = (Stats::of(&with), Stats::of(&without));
        summary.insert("synthesis".into(), json!({ "with_bounds": stats_json(sw), "without_bounds": stats_json(so), "poses": with.len() }));
        figs.push(render_histogram(&Histogram {
            name: "fig13".into(),
            title: "Fig. 13: synthesised poses, distance to the closest captured pose".into(),
            x_label: "distance (mm)".into(),
            series: vec![
                ("with bounds".into(), with.clone()),
                ("without bounds".into(), without.clone()),
            ],
            bins: 40,
        })?);
        body.push_str("<h2>Synthesis</h2>\n");
        body.push_str(&html::table(
            &["draws", "poses", "mean (mm)", "max (mm)"],
            &[
                vec![
                    "with bounds".into(),
                    with.len().to_string(),
                    mm(sw.mean),
                    mm(sw.max),
                ],
                vec![
                    "without bounds".into(),
                    without.len().to_string(),
                    mm(so.mean),
                    mm(so.max),
                ],
            ],
        ));
        body.push_str(&html::figure("fig13", "Fig. 13: random rig parameters with and without the d1-dependent bounds; distance of each synthesised pose to its closest captured pose"));
        let _ = final_err;

        let (calib, sync) = vs_truth(cx)?;
        if let Some(c) = &calib {
            summary.insert("calibration".into(), json!({ "vs_truth": c }));
        }
        if let Some(v) = &sync {
            summary.insert("synchronisation".into(), json!({ "vs_truth": v }));
        }
        if calib.is_some() || sync.is_some() {
            body.push_str("<h2>Calibration and synchronisation against the truth</h2>");
            body.push_str(&html::para(&format!(
                "Calibration: {}. Synchronisation: {}.",
                calib.as_ref().map_or("not measured".into(), |c| format!(
                    "intrinsics within {:.3}% of the truth, camera rotations within {:.4}°, camera centres within {:.3} mm",
                    c["intrinsics_rel_err_max"].as_f64().unwrap_or(f64::NAN) * 100.0,
                    c["rotation_deg_max"].as_f64().unwrap_or(f64::NAN),
                    c["centre_mm_max"].as_f64().unwrap_or(f64::NAN)
                )),
                sync.as_ref().map_or("not measured".into(), |v| format!(
                    "integer offsets {}, largest sub-frame error {:.3} frame",
                    if v["offsets_exact"].as_bool() == Some(true) { "exact" } else { "NOT exact" },
                    v["subframe_err_max"].as_f64().unwrap_or(f64::NAN)
                ))
            )));
        }

        let w = cx.folder_writer("report")?;
        for f in &figs {
            w.add(&format!("{}.png", f.name), &f.png)?;
            w.add(&format!("{}.svg", f.name), f.svg.as_bytes())?;
        }
        w.add(
            "summary.json",
            serde_json::to_string_pretty(&Value::Object(summary))?.as_bytes(),
        )?;
        w.add(
            "index.html",
            html::page(
                &format!(
                    "jawkit report: {}",
                    cx.node_id().split('/').next().unwrap_or("actor")
                ),
                &body,
            )
            .as_bytes(),
        )?;
        cx.finish_folder("report", w)
    }
}

/// The `calibration.vs_truth` and `synchronisation.vs_truth` entries of summary.json.
fn vs_truth(cx: &Context<'_>) -> Result<(Option<Value>, Option<Value>)> {
    let max = |v: Vec<f64>| {
        v.into_iter()
            .filter(|x| x.is_finite())
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    let calib = if cx.has_input("calibration_vs_truth") {
        let t = cx.read_table("calibration_vs_truth")?;
        (t.num_rows() > 0)
            .then(|| -> Result<Value> {
                Ok(json!({
                    "intrinsics_rel_err_max": max(col_f64(&t, "intrinsics_rel_err")?),
                    "rotation_deg_max": max(col_f64(&t, "rotation_deg")?),
                    "centre_mm_max": max(col_f64(&t, "centre_mm")?),
                }))
            })
            .transpose()?
    } else {
        None
    };
    let sync = if cx.has_input("synchronisation_vs_truth") {
        let t = cx.read_table("synchronisation_vs_truth")?;
        (t.num_rows() > 0)
            .then(|| -> Result<Value> {
                Ok(json!({
                    "offsets_exact": col_bool(&t, "exact")?.iter().all(|&e| e),
                    "subframe_err_max": max(col_f64(&t, "subframe_err")?),
                }))
            })
            .transpose()?
    } else {
        None
    };
    Ok((calib, sync))
}
