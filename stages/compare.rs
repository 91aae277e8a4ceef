//! `compare`: the cross-actor report (`reports/index.html`): PCA versus NLPCA errors per actor
//! side by side, the final and refined models, and overlaid histograms of the final errors.
//!
//! Reads: `errors.<actor>` (each actor's `evaluation.errors`). Writes: the folder `report`
//! (index.html with, per actor and k, which of PCA and NLPCA wins and by how much;
//! compare_k, compare_final, and Fig. 12b/12c with every actor overlaid, compare_fig12b and
//! compare_fig12c, each as PNG and SVG), published to `reports/`.

use std::collections::BTreeMap;

use anyhow::Result;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_model::Stats;
use jawkit_report::{
    Chart, Histogram, Mark, Series, Shape, html, palette, render_chart, render_histogram,
};

/// The stage.
pub struct CompareStage;

static SPEC: StageSpec = StageSpec {
    name: "compare",
    version: 2,
    doc: "the cross-actor report: PCA versus NLPCA errors per actor and overlaid histograms",
    inputs: &[
        InputSpec {
            name: "errors",
            doc: "errors.<actor>: each actor's evaluation errors",
            optional: false,
        },
        InputSpec {
            name: "metrics",
            doc: "metrics.<actor>: each actor's evaluation metrics (E_H of NLPCA-k and PCA-k)",
            optional: true,
        },
    ],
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

/// Which model wins at each k for one actor, and by how much: the lower mean error, the
/// difference in mm and as a share of the loser's mean.
fn winner_rows(a: &str, e: &BTreeMap<String, Vec<f64>>) -> Vec<Vec<String>> {
    let mean = |key: String| e.get(&key).map(|v| Stats::of(v).mean);
    (1..=6)
        .filter_map(|k| {
            let (p, n) = (mean(format!("pca-{k}"))?, mean(format!("nlpca-{k}"))?);
            let (who, by, of) = match n.total_cmp(&p) {
                std::cmp::Ordering::Less => ("NLPCA", p - n, p),
                std::cmp::Ordering::Greater => ("PCA", n - p, n),
                std::cmp::Ordering::Equal => ("tie", 0.0, p),
            };
            let share = if of > 0.0 { 100.0 * by / of } else { 0.0 };
            Some(vec![
                a.to_string(),
                k.to_string(),
                format!("{p:.3}"),
                format!("{n:.3}"),
                who.to_string(),
                format!("{by:.3} mm ({share:.0} %)"),
            ])
        })
        .collect()
}

/// E_H, Scholz's hierarchical error, of NLPCA-k and of PCA's projection on the same terms,
/// per k, for one actor (rows only where the evaluation measured both).
fn hierarchy_rows(a: &str, m: &BTreeMap<String, f64>) -> Vec<Vec<String>> {
    (1..=6)
        .filter_map(|k| {
            let n = m.get(&format!("hierarchy.nlpca.k{k}"))?;
            let p = m.get(&format!("hierarchy.pca.k{k}"))?;
            Some(vec![
                a.to_string(),
                k.to_string(),
                format!("{n:.4}"),
                format!("{p:.4}"),
            ])
        })
        .collect()
}

/// Fig. 12b and 12c with every actor overlaid: the errors of PCA-5 and NLPCA-5, and of the
/// final (Eq. 5) and refined rigs, one series per actor and model.
fn fig12_overlays(
    per_actor: &[(String, BTreeMap<String, Vec<f64>>)],
) -> Result<[jawkit_report::Figure; 2]> {
    let one_actor = per_actor.len() == 1;
    let pick = |keys: &[(&str, &str, usize)]| -> Vec<(String, Vec<f64>, usize)> {
        let sets: Vec<(String, Vec<f64>, usize)> = per_actor
            .iter()
            .flat_map(|(a, e)| {
                keys.iter().filter_map(move |(key, label, model)| {
                    e.get(*key)
                        .map(|v| (format!("{a} {label}"), v.clone(), *model))
                })
            })
            .collect();
        series_colours(sets, one_actor)
    };
    let b = render_histogram(&Histogram {
        name: "compare_fig12b".into(),
        title: "Fig. 12b across actors: PCA-5 and NLPCA-5 errors".into(),
        x_label: "error (mm)".into(),
        series: pick(&[
            ("pca-5", "PCA-5", palette::PCA),
            ("nlpca-5", "NLPCA-5", palette::NLPCA),
        ]),
        bins: 40,
    })?;
    let c = render_histogram(&Histogram {
        name: "compare_fig12c".into(),
        title: "Fig. 12c across actors: the 3-parameter rigs' errors".into(),
        x_label: "error (mm)".into(),
        series: pick(&[
            ("final", "Eq. 5", palette::FINAL),
            ("refined", "refined", palette::REFINED),
        ]),
        bins: 40,
    })?;
    Ok([b, c])
}

/// The colours of overlaid histograms of (actor, model) sets: each model's colour when there
/// is one actor, else one colour per set (the actors' colours in set order), so that no two
/// sets share one.
fn series_colours(
    sets: Vec<(String, Vec<f64>, usize)>,
    one_actor: bool,
) -> Vec<(String, Vec<f64>, usize)> {
    sets.into_iter()
        .enumerate()
        .map(|(i, (l, v, model))| {
            let c = if one_actor { model } else { palette::actor(i) };
            (l, v, c)
        })
        .collect()
}

/// One actor's mean error by k: PCA dashed and NLPCA solid, each in its model's colour (the
/// same as in every actor report), with the actor's marker shape at every k.
fn actor_lines(a: &str, actor: usize, e: &BTreeMap<String, Vec<f64>>) -> Vec<Series> {
    [
        ("pca", Mark::Dashed, palette::PCA),
        ("nlpca", Mark::Line, palette::NLPCA),
    ]
    .into_iter()
    .map(|(fam, mark, color)| Series {
        label: format!("{a} {}", fam.to_uppercase()),
        points: (1..=6)
            .filter_map(|k| {
                e.get(&format!("{fam}-{k}"))
                    .map(|v| (k as f64, Stats::of(v).mean))
            })
            .collect(),
        mark,
        color,
        marker: Some(Shape::nth(actor)),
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
        let mut wins = Vec::new();
        let mut hier = Vec::new();
        let mut per_actor = Vec::new();
        for (ai, a) in actors.iter().enumerate() {
            let e =
                jawkit_tables::evaluation::read_errors(&cx.read_table(&format!("errors.{a}"))?)?;
            rows.extend(actor_rows(a, &e));
            lines.extend(actor_lines(a, ai, &e));
            wins.extend(winner_rows(a, &e));
            let key = format!("metrics.{a}");
            if cx.has_input(&key) {
                let m = jawkit_tables::evaluation::read_metrics(&cx.read_table(&key)?)?;
                hier.extend(hierarchy_rows(a, &m));
            }
            if let Some(v) = e.get("final") {
                finals.push((a.clone(), v.clone(), palette::actor(ai)));
            }
            per_actor.push((a.clone(), e));
        }
        let overlays = fig12_overlays(&per_actor)?;
        let k = render_chart(&Chart {
            name: "compare_k".into(),
            title: "Mean reconstruction error by k (PCA dashed, NLPCA solid)".into(),
            x_label: "components k".into(),
            y_label: "mean error (mm)".into(),
            series: lines,
            equal_aspect: false,
            log_y: false,
            integer_x: true,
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
        body.push_str("<h2>PCA or NLPCA: which wins, per actor and k</h2>\n");
        body.push_str(&html::para(
            "The model with the lower mean error wins; the margin is the difference in mm and as a share of the losing model's mean.",
        ));
        body.push_str(&html::table(
            &["actor", "k", "PCA mean", "NLPCA mean", "wins", "by"],
            &wins,
        ));
        if !hier.is_empty() {
            body.push_str(&html::para(
                "Scholz's hierarchical error E_H = Σ_j E_{1..j} + 0.01 E_{2..k} (scaled units, no weight decay) of NLPCA-k and of PCA's projection on the same terms: NLPCA minimises it, so it is lower for NLPCA at every k even where PCA's k-component reconstruction is closer (the hierarchy weighs the first components most).",
            ));
            body.push_str(&html::table(&["actor", "k", "E_H NLPCA", "E_H PCA"], &hier));
        }
        let poses: Vec<String> = per_actor
            .iter()
            .map(|(a, e)| format!("{a}: {}", e.get("final").map_or(0, Vec::len)))
            .collect();
        let poses = format!("captured poses per actor: {}", poses.join(", "));
        let shapes: Vec<String> = actors
            .iter()
            .enumerate()
            .map(|(i, a)| format!("{a} {:?}", Shape::nth(i)).to_lowercase())
            .collect();
        body.push_str(&html::figure(
            "compare_k",
            &format!("Mean reconstruction error in mm (largest mandible-vertex distance) of PCA-k (dashed, blue) and NLPCA-k (solid, vermillion) for k = 1..6; one marker shape per actor ({}); {poses}", shapes.join(", ")),
        ));
        body.push_str(&html::figure(
            "compare_final",
            &format!("Histograms of the final model's (Eq. 5) errors in mm, overlaid, one colour per actor; the y axis counts poses; {poses}"),
        ));
        body.push_str(&html::figure(
            "compare_fig12b",
            &format!("Fig. 12b across actors: histograms of the PCA-5 and NLPCA-5 errors in mm of every actor, overlaid, one colour per actor and model; the y axis counts poses; {poses}"),
        ));
        body.push_str(&html::figure(
            "compare_fig12c",
            &format!("Fig. 12c across actors: histograms of the Eq. 5 and refined rigs' errors in mm of every actor, overlaid, one colour per actor and model; the y axis counts poses; {poses}"),
        ));
        body.push_str("<h2>Actor reports</h2>\n<ul>\n");
        for a in &actors {
            let a = html::escape(a);
            body.push_str(&format!("<li><a href=\"{a}/index.html\">{a}</a></li>\n"));
        }
        body.push_str("</ul>\n");
        let w = cx.folder_writer("report")?;
        for f in [&k, &h, &overlays[0], &overlays[1]] {
            w.add(&format!("{}.png", f.name), &f.png)?;
            if let Some(svg) = &f.svg {
                w.add(&format!("{}.svg", f.name), svg.as_bytes())?;
            }
        }
        w.add(
            "index.html",
            html::page("jawkit: actors compared", &body).as_bytes(),
        )?;
        cx.finish_folder("report", w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlaid_sets_never_share_a_colour_and_models_keep_theirs_alone() {
        let sets = || {
            vec![
                ("a PCA-5".to_string(), vec![1.0], palette::PCA),
                ("a NLPCA-5".to_string(), vec![1.0], palette::NLPCA),
                ("b PCA-5".to_string(), vec![1.0], palette::PCA),
            ]
        };
        let alone: Vec<usize> = series_colours(sets(), true).iter().map(|s| s.2).collect();
        assert_eq!(alone, [palette::PCA, palette::NLPCA, palette::PCA]);
        let many: Vec<usize> = series_colours(sets(), false).iter().map(|s| s.2).collect();
        assert!(many[0] != many[1] && many[1] != many[2] && many[0] != many[2]);
        let mut e = BTreeMap::new();
        e.insert("pca-1".to_string(), vec![2.0]);
        e.insert("nlpca-1".to_string(), vec![1.0]);
        let l = actor_lines("b", 1, &e);
        assert_eq!((l[0].color, l[1].color), (palette::PCA, palette::NLPCA));
        assert_eq!(l[0].marker, Some(Shape::Square));
        assert_eq!((l[0].mark, l[1].mark), (Mark::Dashed, Mark::Line));
    }

    #[test]
    fn the_winner_is_the_lower_mean_and_the_margin_its_share_of_the_loser() {
        let mut e = BTreeMap::new();
        e.insert("pca-1".to_string(), vec![4.0, 4.0]);
        e.insert("nlpca-1".to_string(), vec![3.0, 3.0]);
        e.insert("pca-2".to_string(), vec![1.0]);
        e.insert("nlpca-2".to_string(), vec![2.0]);
        e.insert("pca-3".to_string(), vec![1.0]);
        let rows = winner_rows("x", &e);
        assert_eq!(rows.len(), 2, "k = 3 has no NLPCA row");
        assert_eq!(rows[0][4], "NLPCA");
        assert_eq!(rows[0][5], "1.000 mm (25 %)");
        assert_eq!(rows[1][4], "PCA");
        assert_eq!(rows[1][5], "1.000 mm (50 %)");
    }
}
