//! `compare`: the cross-actor report (`reports/index.html`): PCA versus NLPCA errors per actor
//! side by side, the final and refined models, and overlaid histograms of the final errors.
//!
//! Reads: `errors.<actor>` (each actor's `evaluation.errors`). Writes: the folder `report`
//! (index.html, compare_k.png/svg, compare_final.png/svg), published to `reports/`.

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
            let st = |k: &str| e.get(k).map(|v| Stats::of(v));
            let cell = |s: Option<Stats>| {
                s.map(|s| format!("{:.3} / {:.3}", s.mean, s.max))
                    .unwrap_or_else(|| "-".into())
            };
            for k in 1..=6 {
                rows.push(vec![
                    a.clone(),
                    k.to_string(),
                    cell(st(&format!("pca-{k}"))),
                    cell(st(&format!("nlpca-{k}"))),
                    String::new(),
                ]);
            }
            rows.push(vec![
                a.clone(),
                "Eq. 5".into(),
                String::new(),
                String::new(),
                cell(st("final")),
            ]);
            rows.push(vec![
                a.clone(),
                "refined".into(),
                String::new(),
                String::new(),
                cell(st("refined")),
            ]);
            for (fam, off) in [("pca", 0usize), ("nlpca", 1)] {
                let pts: Vec<(f64, f64)> = (1..=6)
                    .filter_map(|k| st(&format!("{fam}-{k}")).map(|s| (k as f64, s.mean)))
                    .collect();
                lines.push(Series {
                    label: format!("{a} {}", fam.to_uppercase()),
                    points: pts,
                    mark: if off == 0 { Mark::Points } else { Mark::Line },
                    color: ai,
                });
            }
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
