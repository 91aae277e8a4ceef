//! `compare`: the cross-actor report (`reports/index.html`): PCA versus NLPCA errors per actor
//! side by side, the final and refined models, and overlaid histograms of the final errors.
//!
//! Reads: `errors.<actor>` (each actor's `evaluation.errors`). Writes: the folder `report`
//! (index.html, compare_k.png/svg, compare_final.png/svg), published to `reports/`.

use std::collections::BTreeMap;

use anyhow::Result;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_model::Stats;
use jawkit_report::{Chart, Histogram, Mark, Series, html, render_chart, render_histogram};

/// The stage.
pub struct CompareStage;

static SPEC: StageSpec = StageSpec {
    name: "compare",
    version: 1,
    doc: "the cross-actor report: PCA versus NLPCA errors per actor and overlaid histograms",
    inputs: &[InputSpec {
        name: "errors",
        doc: "errors.<actor>: each actor's evaluation errors",
        optional: false,
    }],
    params: Params::NONE,
    outputs: &[OutputSpec {
        name: "report",
        kind: OutputKind::Folder,
        doc: "index.html and figures (PNG and SVG)",
    }],
};

/// One actor's rows of the comparison table: PCA-k and NLPCA-k, then the 3-parameter models.
fn actor_rows(a: &str, e: &BTreeMap<String, Vec<f64>>) -> Vec<Vec<String>> {
    let st = |k: &str| e.get(k).map(|v| Stats::of(v));
    let cell = |s: Option<Stats>| {
        s.map(|s| format!("{:.3} / {:.3}", s.mean, s.max))
            .unwrap_or_else(|| "-".into())
    };
    let mut rows: Vec<Vec<String>> = (1..=6)
        .map(|k| {
            vec![
                a.to_string(),
                k.to_string(),
                cell(st(&format!("pca-{k}"))),
                cell(st(&format!("nlpca-{k}"))),
                String::new(),
            ]
        })
        .collect();
    for (label, key) in [("Eq. 5", "final"), ("refined", "refined")] {
        rows.push(vec![
            a.to_string(),
            label.into(),
            String::new(),
            String::new(),
            cell(st(key)),
        ]);
    }
    rows
}

/// One actor's mean error by k: PCA as dots, NLPCA as a line, in the actor's colour.
fn actor_lines(a: &str, color: usize, e: &BTreeMap<String, Vec<f64>>) -> Vec<Series> {
    [("pca", Mark::Points), ("nlpca", Mark::Line)]
        .into_iter()
        .map(|(fam, mark)| Series {
            label: format!("{a} {}", fam.to_uppercase()),
            points: (1..=6)
                .filter_map(|k| {
                    e.get(&format!("{fam}-{k}"))
                        .map(|v| (k as f64, Stats::of(v).mean))
                })
                .collect(),
            mark,
            color,
        })
        .collect()
}

impl Stage for CompareStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let actors = cx.input_keys("errors");
        let mut rows = Vec::new();
        let mut lines = Vec::new();
        let mut finals = Vec::new();
        for (ai, a) in actors.iter().enumerate() {
            let e =
                jawkit_tables::evaluation::read_errors(&cx.read_table(&format!("errors.{a}"))?)?;
            rows.extend(actor_rows(a, &e));
            lines.extend(actor_lines(a, ai, &e));
            if let Some(v) = e.get("final") {
                finals.push((a.clone(), v.clone()));
            }
        }
        let k = render_chart(&Chart {
            name: "compare_k".into(),
            title: "Mean reconstruction error by k (PCA dots, NLPCA lines)".into(),
            x_label: "components k".into(),
            y_label: "mean error (mm)".into(),
            series: lines,
            equal_aspect: false,
            log_y: false,
        })?;
        let h = render_histogram(&Histogram {
            name: "compare_final".into(),
            title: "Final model (Eq. 5) errors per actor".into(),
            x_label: "error (mm)".into(),
            series: finals,
            bins: 40,
        })?;
        let mut body = html::para(
            "Errors are the largest mandible-vertex distance (mm) over every captured pose of each actor; cells give mean / max.",
        );
        body.push_str(&html::table(
            &[
                "actor",
                "k",
                "PCA mean / max",
                "NLPCA mean / max",
                "3-parameter mean / max",
            ],
            &rows,
        ));
        body.push_str(&html::figure(
            "compare_k",
            "Mean reconstruction error of PCA and NLPCA per actor",
        ));
        body.push_str(&html::figure(
            "compare_final",
            "Histograms of the final model's errors, overlaid per actor",
        ));
        body.push_str("<h2>Actor reports</h2>\n<ul>\n");
        for a in &actors {
            let a = html::escape(a);
            body.push_str(&format!("<li><a href=\"{a}/index.html\">{a}</a></li>\n"));
        }
        body.push_str("</ul>\n");
        let w = cx.folder_writer("report")?;
        for f in [&k, &h] {
            w.add(&format!("{}.png", f.name), &f.png)?;
            w.add(&format!("{}.svg", f.name), f.svg.as_bytes())?;
        }
        w.add(
            "index.html",
            html::page("jawkit: actors compared", &body).as_bytes(),
        )?;
        cx.finish_folder("report", w)
    }
}
