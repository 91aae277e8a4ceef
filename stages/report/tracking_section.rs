//! The tracking section of the actor report, for a tracked actor: `poses.parquet` (the
//! `tracking.poses` table, copied for users), the figures `tracking_area` (area error per
//! frame, and the floor where truth exists) and `tracking_error` (the relative pose error per
//! frame, mm, occluded frames marked), and `summary.json`'s `tracking`; and, where the report
//! has the capture's files, the overlays of a few frames ([`crate::overlays`]: the worst and the
//! best by area error and [`EVEN_FRAMES`] evenly spaced), linked from the area-error plot.

use std::collections::BTreeMap;

use anyhow::Result;
use jawkit_engine::Context;
use jawkit_report::{Mark, html, palette};
use jawkit_tables::tracking::{self, FrameRow, PoseRow};
use jawkit_tables::tracking_truth::{self, SummaryRow, TruthFrame};
use serde_json::{Value, json};

use super::{Doc, integer_chart, series};
use crate::overlays::{Scene, SceneTables, frame_name, pick_frames, tracked_by_frame};

/// Evenly spaced frames overlaid besides the worst and the best.
pub(super) const EVEN_FRAMES: usize = 4;

/// What the report reads of the tracking.
pub(super) struct TrackingInputs {
    /// `tracking.poses`, as rows and as the file's bytes.
    poses: Vec<PoseRow>,
    pub(super) poses_parquet: Vec<u8>,
    /// `tracking.frames`.
    frames: Vec<FrameRow>,
    /// `tracking_truth.frames` and `.summary`, where truth exists.
    truth: Option<(Vec<TruthFrame>, Vec<SummaryRow>)>,
    /// What the overlays are drawn from, where the report has the capture's files.
    scene: Option<Scene>,
}

/// The scene of the overlays, when every input it needs is bound.
fn read_scene(cx: &Context<'_>, poses: &[PoseRow]) -> Result<Option<Scene>> {
    let t = |n: &str| cx.read_optional_table(n);
    let (Some(c), Some(o), Some(m), Some(v), Some(k)) = (
        t("tracking_cameras")?,
        t("tracking_offsets")?,
        t("meshes")?,
        t("video_files")?,
        t("mask_files")?,
    ) else {
        return Ok(None);
    };
    let tables = SceneTables {
        cameras: &c,
        offsets: &o,
        meshes: &m,
        video_files: &v,
        mask_files: &k,
    };
    Ok(Some(Scene::read(
        cx.input_path("capture_folder")?,
        &tables,
        poses,
    )?))
}

impl TrackingInputs {
    /// None for an actor that was not tracked.
    pub(super) fn read(cx: &Context<'_>) -> Result<Option<TrackingInputs>> {
        let Some(poses) = cx.read_optional_table("tracking_poses")? else {
            return Ok(None);
        };
        let frames = match cx.read_optional_table("tracking_frames")? {
            Some(t) => tracking::read_frames(&t)?,
            None => Vec::new(),
        };
        let truth = match (
            cx.read_optional_table("tracking_truth_frames")?,
            cx.read_optional_table("tracking_truth_summary")?,
        ) {
            (Some(f), Some(s)) => Some((
                tracking_truth::read_frames(&f)?,
                tracking_truth::read_summary(&s)?,
            )),
            _ => None,
        };
        let poses = tracking::read(&poses)?;
        Ok(Some(TrackingInputs {
            scene: read_scene(cx, &poses)?,
            poses,
            poses_parquet: std::fs::read(cx.input_path("tracking_poses")?)?,
            frames,
            truth,
        }))
    }
}

fn finite_mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    v.iter().sum::<f64>() / v.len() as f64
}

/// `{"median", "p95"}` of one summary row, null where absent.
fn spread(rows: &[SummaryRow], measure: &str, subset: &str) -> Value {
    summary_row(rows, measure, subset)
        .map_or(Value::Null, |r| json!({"median": r.median, "p95": r.p95}))
}

/// The summary row of `measure` over `subset`, if any.
fn summary_row<'r>(rows: &'r [SummaryRow], measure: &str, subset: &str) -> Option<&'r SummaryRow> {
    rows.iter()
        .find(|r| r.measure == measure && r.subset == subset)
}

/// The truth part of `summary.json`'s `tracking` for one subset of the frames.
fn vs_truth(rows: &[SummaryRow], subset: &str) -> Value {
    let jaw = |j: &str| {
        json!({
            "rotation_deg": spread(rows, &format!("rotation_deg.{j}"), subset),
            "translation_mm": spread(rows, &format!("translation_mm.{j}"), subset),
        })
    };
    let frames = rows
        .iter()
        .find(|r| r.subset == subset)
        .map_or(0, |r| r.frames);
    let mean = |m: &str| summary_row(rows, m, subset).map_or(f64::NAN, |r| r.mean);
    json!({
        "frames": frames,
        "vs_truth": {"upper": jaw("upper"), "lower": jaw("lower")},
        "relative_mm": spread(rows, "relative_mm", subset),
        "gap_floor_mm": spread(rows, "gap_floor_mm", subset),
        "area_error_pct": mean("area_error_pct"),
        "floor_area_error_pct": mean("floor_area_error_pct"),
    })
}

/// The wall time per frame, both passes together: the items' mean over the forward items'
/// count (every frame has one; the backward repair's items add their time to the frames').
fn ms_per_frame(frames: &[FrameRow]) -> f64 {
    let timed: Vec<&FrameRow> = frames.iter().filter(|f| f.wall_ms.is_finite()).collect();
    let forward = timed
        .iter()
        .filter(|f| f.pass != tracking::PASS_BACKWARD)
        .count();
    if forward == 0 {
        return f64::NAN;
    }
    timed.iter().map(|f| f.wall_ms).sum::<f64>() / forward as f64
}

/// The re-tracked items of the latest run (a frame of each pass), grouped by reason (the
/// backward repair's marked `backward pass:`): `[{"frames", "reason"}]`.
fn retracked(frames: &[FrameRow]) -> Vec<Value> {
    let mut by_reason: BTreeMap<String, Vec<i64>> = BTreeMap::new();
    for f in frames.iter().filter(|f| f.retracked) {
        let reason = match f.pass == tracking::PASS_BACKWARD {
            true => format!("backward pass: {}", f.reason),
            false => f.reason.clone(),
        };
        by_reason.entry(reason).or_default().push(f.frame);
    }
    let mut out: Vec<(i64, Value)> = by_reason
        .into_iter()
        .map(|(reason, mut fs)| {
            fs.sort_unstable();
            let v = json!({"frames": tracking::compact_ranges(&fs), "reason": reason});
            (fs[0], v)
        })
        .collect();
    out.sort_by_key(|(first, _)| *first);
    out.into_iter().map(|(_, v)| v).collect()
}

/// `summary.json`'s `tracking`.
fn summary(t: &TrackingInputs) -> Value {
    let mut flags: BTreeMap<&str, usize> = BTreeMap::new();
    for r in &t.poses {
        *flags.entry(r.flag.as_str()).or_default() += 1;
    }
    let mut s = json!({
        "frames": t.poses.len() / 2,
        "ms_per_frame": ms_per_frame(&t.frames),
        "area_error_pct": finite_mean(t.poses.iter().map(|r| r.area_error_pct)),
        "jaw_frames": flags,
        "retracked": {
            "frames": t.frames.iter().filter(|f| f.retracked).count(),
            "why": retracked(&t.frames),
        },
    });
    if let Some((_, rows)) = &t.truth {
        let all = vs_truth(rows, "all");
        s["floor_area_error_pct"] = all["floor_area_error_pct"].clone();
        s["vs_truth"] = all["vs_truth"].clone();
        s["relative_mm"] = all["relative_mm"].clone();
        s["gap_floor_mm"] = all["gap_floor_mm"].clone();
        s["occluded"] = vs_truth(rows, "occluded");
        s["clear"] = vs_truth(rows, "clear");
    }
    s
}

/// Area error per frame and jaw (with the floor where truth exists), the overlaid frames
/// marked.
fn area_figure(t: &TrackingInputs, picked: &[(i64, String)], doc: &mut Doc) -> Result<()> {
    let mut s = Vec::new();
    let colors = [palette::UPPER, palette::LOWER];
    for (j, jaw) in ["upper", "lower"].iter().enumerate() {
        let pts = t
            .poses
            .iter()
            .filter(|r| r.jaw.as_str() == *jaw)
            .map(|r| (r.frame as f64, r.area_error_pct))
            .collect();
        s.push(series(
            &format!("{jaw}, tracked"),
            pts,
            Mark::Line,
            colors[j],
        ));
    }
    if let Some((frames, _)) = &t.truth {
        for (j, jaw) in ["upper", "lower"].iter().enumerate() {
            let pts = frames
                .iter()
                .map(|f| (f.frame as f64, f.floor_area_error_pct[j]))
                .collect();
            s.push(series(
                &format!("{jaw}, at the true pose"),
                pts,
                Mark::Dashed,
                colors[j],
            ));
        }
    }
    let by_frame = tracked_by_frame(&t.poses);
    let marks: Vec<(f64, f64)> = picked
        .iter()
        .filter_map(|(k, _)| {
            by_frame
                .get(k)
                .map(|b| (*k as f64, b.area_error_pct[0].max(b.area_error_pct[1])))
        })
        .collect();
    if !marks.is_empty() {
        s.push(series(
            "overlaid below",
            marks,
            Mark::Points,
            palette::TRUTH,
        ));
    }
    doc.chart(&integer_chart(
        "tracking_area",
        "Tracking: area error per frame (E_SP / mask pixels)",
        "synchronised frame",
        "area error (%)",
        s,
    ))?;
    doc.figure(
        "tracking_area",
        &format!("Area error in % (mask pixels no model covers, over the mask pixels, all cameras) per synchronised frame and jaw over the {} tracked frames (solid){}; black dots: the frames overlaid below", t.poses.len() / 2, if t.truth.is_some() { ", and at the true poses, the floor (dashed)" } else { "" }),
    );
    Ok(())
}

/// The overlays of the picked frames, each a picture with its caption, after a list of links.
fn overlay_figures(scene: &Scene, picked: &[(i64, String)], doc: &mut Doc) -> Result<()> {
    let links: Vec<String> = picked
        .iter()
        .map(|(k, why)| {
            format!(
                "<a href=\"#{}\">frame {k}</a> ({})",
                frame_name(*k),
                html::escape(why)
            )
        })
        .collect();
    doc.body
        .push_str(&format!("<p>Overlays: {}.</p>\n", links.join(", ")));
    for (k, why) in picked {
        let f = scene.overlay(*k)?;
        doc.picture(f, &format!("Synchronised frame {k} ({why}): per camera, the video frame in grey, cropped to the teeth, with the outline of both masks and the silhouettes of the upper and lower models at the tracked poses (filled translucent, outlined); `jawkit show tracking --frame {k} --out DIR` writes the same picture"));
    }
    Ok(())
}

/// The relative pose error per frame, occluded frames marked.
fn error_figure(frames: &[TruthFrame], doc: &mut Doc) -> Result<()> {
    let all = frames
        .iter()
        .map(|f| (f.frame as f64, f.relative_mm))
        .collect();
    let occluded = frames
        .iter()
        .filter(|f| f.occluded)
        .map(|f| (f.frame as f64, f.relative_mm))
        .collect();
    let gap = frames
        .iter()
        .map(|f| (f.frame as f64, f.gap_floor_mm))
        .collect();
    doc.chart(&integer_chart(
        "tracking_error",
        "Tracking against the truth: relative pose error per frame",
        "synchronised frame",
        "max mandible vertex distance (mm)",
        vec![
            series("relative error", all, Mark::Line, palette::FINAL),
            series("gap floor", gap, Mark::Line, palette::GAP),
            series("occluded frames", occluded, Mark::Points, palette::NLPCA),
        ],
    ))?;
    doc.figure(
        "tracking_error",
        &format!("Relative pose error T_upper⁻¹ T_lower in mm per synchronised frame (largest mandible-vertex distance to the truth) over the {} frames with truth; dots: occluded frames; gap floor: the true poses filled over the frames where a jaw was hidden, by the same rule (0 where both jaws were seen)", frames.len()),
    );
    Ok(())
}

/// The section: figures, a paragraph and `summary.json`'s `tracking`.
pub(super) fn section(t: &TrackingInputs, doc: &mut Doc) -> Result<()> {
    let s = summary(t);
    doc.h2("Tracking");
    let mut text = format!(
        "{} frames tracked; mean area error {:.3} %; {:.1} ms per frame (wall, when tracked); {} frames re-tracked in the latest run. The poses are in poses.parquet.",
        s["frames"],
        s["area_error_pct"].as_f64().unwrap_or(f64::NAN),
        s["ms_per_frame"].as_f64().unwrap_or(f64::NAN),
        s["retracked"]["frames"]
    );
    if let Some(r) = s["relative_mm"].as_object() {
        let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
        text.push_str(&format!(
            " Against the truth: relative pose error median {:.3} mm, p95 {:.3} mm; floor (area error at the true poses) {:.3} %; gap floor (the true poses filled over the frames where a jaw was hidden, as the tracker fills them) median {:.3} mm, p95 {:.3} mm.",
            f(&r["median"]),
            f(&r["p95"]),
            f(&s["floor_area_error_pct"]),
            f(&s["gap_floor_mm"]["median"]),
            f(&s["gap_floor_mm"]["p95"]),
        ));
    }
    doc.para(&text);
    let picked = match &t.scene {
        Some(sc) => pick_frames(&sc.tracked, EVEN_FRAMES),
        None => Vec::new(),
    };
    area_figure(t, &picked, doc)?;
    if let Some(sc) = &t.scene {
        overlay_figures(sc, &picked, doc)?;
    }
    if let Some((frames, _)) = &t.truth {
        error_figure(frames, doc)?;
    }
    doc.insert("tracking", s);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(k: i64, retracked: bool, reason: &str) -> FrameRow {
        FrameRow {
            frame: k,
            pass: "forward".into(),
            wall_ms: 2.0,
            retracked,
            reason: reason.into(),
        }
    }

    #[test]
    fn retracked_frames_are_grouped_by_reason_in_frame_order() {
        let f = [
            frame(1, false, ""),
            frame(2, true, "`mask cam0 lower` changed"),
            frame(3, true, "`start pose lower` changed"),
            frame(4, true, "`start pose lower` changed"),
            frame(9, true, "`mask cam0 lower` changed"),
        ];
        let r = retracked(&f);
        assert_eq!(r.len(), 2);
        assert_eq!(r[0]["frames"], "2, 9");
        assert_eq!(r[1]["frames"], "3-4");
        assert_eq!(r[1]["reason"], "`start pose lower` changed");
    }
}
