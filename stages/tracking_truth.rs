//! `tracking_truth`: the tracked poses measured against the true ones (actors whose capture
//! has a `truth/` folder).
//!
//! Reads: `poses` (smoothing: the tracked poses the model uses), `truth_poses`, `meshes`, `mask_files` (capture), `cameras`
//! (calibration), `offsets` (synchronisation) and the capture `folder` as a location. Writes
//! `frames` and `summary` ([`jawkit_tables::tracking_truth`]): per tracked frame, the per-jaw
//! rotation and translation errors, the relative pose error (largest mandible-vertex
//! distance), the floor (the area error at the true poses, with the calibrated cameras, each
//! seeing the jaws where they are at its exposure, the synchronisation's sub-frame offset of
//! the true motion: what a perfect tracker would score) and whether the frame is occluded (lips or tongue hide more
//! than three quarters of a jaw's clean silhouette at the true poses), and the gap floor
//! ([`jawkit_track::measure::gap_floor`]: the relative error left by filling the frames a jaw
//! was hidden or had no mask, from the true poses around them, as the tracker fills them from
//! its own); and their median, p95 and mean
//! over all frames, the occluded ones and the clear ones. Work: `jawkit_track::measure`. It is
//! its own stage so that the tracking stage never reads the truth.

use anyhow::{Result, bail};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_geometry::{Mesh, Pose};
use jawkit_render::{CpuRasteriser, Mask};
use jawkit_tables::tracking_truth::{self, SummaryRow, TruthFrame};
use jawkit_tables::{meshes, relative, tracking};
use jawkit_track::gaps::GapRule;
use jawkit_track::measure::{
    Spread, exposed_at_truth, floor_frame_exposed, gap_floor, mean, relative_error_mm,
    rotation_error_deg, translation_error_mm,
};
use jawkit_track::{Flag, JawModel, Tracker};

/// The stage.
pub struct TrackingTruthStage;

const fn input(name: &'static str, doc: &'static str) -> InputSpec {
    InputSpec {
        name,
        doc,
        optional: false,
    }
}

static SPEC: StageSpec = StageSpec {
    name: "tracking_truth",
    version: 3,
    doc: "the tracked poses against the truth: pose errors, relative error, the floors and occlusion per frame",
    inputs: &[
        input("poses", "smoothing.poses (the smoothed tracked poses)"),
        input("truth_poses", "capture.truth_poses"),
        input("meshes", "capture.meshes"),
        input("mask_files", "capture.mask_files"),
        input("cameras", "calibration.cameras"),
        input("offsets", "synchronisation.offsets"),
        input("folder", "the capture folder (location only)"),
    ],
    params: Params::NONE,
    outputs: &[
        OutputSpec {
            name: "frames",
            kind: OutputKind::Table,
            doc: "per frame: rotation and translation error per jaw, relative error (mm), the tracked and the floor area error, occluded, the gap floor (mm)",
        },
        OutputSpec {
            name: "summary",
            kind: OutputKind::Table,
            doc: "median, p95 and mean of each error over all, occluded and clear frames",
        },
    ],
};

/// One tracked frame that has true poses.
struct Pair {
    frame: i64,
    /// Tracked `[upper, lower]`.
    got: [Pose; 2],
    /// True `[upper, lower]`.
    truth: [Pose; 2],
    /// The true poses of the frames before and after, where the truth has them (the motion
    /// that the cameras' exposures see, [`exposed_at_truth`]).
    around: [Option<[Pose; 2]>; 2],
    /// Per jaw, whether the tracker saw it (not hidden, not skipped).
    seen: [bool; 2],
    /// Per jaw, the tracked row's area error (%).
    area_error_pct: [f64; 2],
    /// Per jaw, the tracked row's mask pixels (all cameras), `None` where it was skipped (no
    /// camera had a mask).
    mask_px: [Option<u64>; 2],
}

fn pairs(cx: &Context<'_>) -> Result<Vec<Pair>> {
    let rows = tracking::read(&cx.read_table("poses")?)?;
    let truth: std::collections::BTreeMap<i64, [Pose; 2]> =
        relative::read_world_pairs(&cx.read_table("truth_poses")?)?
            .into_iter()
            .collect();
    let seen = |flag: &str| -> Result<bool> {
        Ok(!matches!(Flag::parse(flag)?, Flag::Hidden | Flag::Skipped))
    };
    let mut out = Vec::new();
    for r in rows.chunks(2) {
        let [u, l] = r else {
            bail!("the tracked poses have an odd number of rows");
        };
        if let Some(t) = truth.get(&u.frame) {
            out.push(Pair {
                frame: u.frame,
                got: [u.pose, l.pose],
                truth: *t,
                around: [-1, 1].map(|d| truth.get(&(u.frame + d)).copied()),
                seen: [seen(&u.flag)?, seen(&l.flag)?],
                area_error_pct: [u.area_error_pct, l.area_error_pct],
                mask_px: [mask_px(u)?, mask_px(l)?],
            });
        }
    }
    Ok(out)
}

/// A tracked row's mask pixels, `None` where the frame was skipped.
fn mask_px(row: &tracking::PoseRow) -> Result<Option<u64>> {
    Ok((Flag::parse(&row.flag)? != Flag::Skipped).then_some(row.mask_px.max(0) as u64))
}

/// Per pair, the gap floor (mm): [`gap_floor`] against the truth, by the default rule (the
/// smoothing stage's default, [`GapRule::default`]), through the bite where the tracked
/// rows' masks say the lips are closed (`jawkit_track::gaps::lips_closed`).
fn gap_floors(mandible: &Mesh, jaws: [&JawModel; 2], pairs: &[Pair]) -> Vec<f64> {
    let truth: Vec<[Pose; 2]> = pairs.iter().map(|p| p.truth).collect();
    let seen: Vec<[bool; 2]> = pairs.iter().map(|p| p.seen).collect();
    let rule = GapRule::default();
    let px: Vec<[Option<u64>; 2]> = pairs.iter().map(|p| p.mask_px).collect();
    let filled = gap_floor(&truth, &seen, &px, jaws, &rule);
    truth
        .iter()
        .zip(filled)
        .map(|(t, f)| relative_error_mm(mandible, *t, f))
        .collect()
}

/// One frame's errors; `floor` at the true poses with the frame's masks.
fn measure_frame(
    mandible: &Mesh,
    p: &Pair,
    floor: jawkit_track::measure::FloorFrame,
    gap_floor_mm: f64,
) -> TruthFrame {
    TruthFrame {
        frame: p.frame,
        relative_mm: relative_error_mm(mandible, p.truth, p.got),
        rotation_deg: [0, 1].map(|j| rotation_error_deg(&p.truth[j], &p.got[j])),
        translation_mm: [0, 1].map(|j| translation_error_mm(&p.truth[j], &p.got[j])),
        area_error_pct: p.area_error_pct,
        floor_area_error_pct: floor.area_error_pct,
        visible_fraction: floor.visible_fraction,
        occluded: floor.occluded,
        gap_floor_mm,
    }
}

/// Median, p95 and mean of each measure over all, occluded and clear frames.
pub fn summarise(frames: &[TruthFrame]) -> Vec<SummaryRow> {
    type Measure = (&'static str, fn(&TruthFrame) -> Vec<f64>);
    let measures: [Measure; 8] = [
        ("relative_mm", |f| vec![f.relative_mm]),
        ("gap_floor_mm", |f| vec![f.gap_floor_mm]),
        ("rotation_deg.upper", |f| vec![f.rotation_deg[0]]),
        ("rotation_deg.lower", |f| vec![f.rotation_deg[1]]),
        ("translation_mm.upper", |f| vec![f.translation_mm[0]]),
        ("translation_mm.lower", |f| vec![f.translation_mm[1]]),
        ("area_error_pct", |f| f.area_error_pct.to_vec()),
        ("floor_area_error_pct", |f| f.floor_area_error_pct.to_vec()),
    ];
    let mut out = Vec::new();
    for (subset, keep) in [
        ("all", None),
        ("occluded", Some(true)),
        ("clear", Some(false)),
    ] {
        let chosen: Vec<&TruthFrame> = frames
            .iter()
            .filter(|f| keep.is_none_or(|k| f.occluded == k))
            .collect();
        for (name, values) in &measures {
            let v: Vec<f64> = chosen.iter().flat_map(|f| values(f)).collect();
            let s = Spread::of(&v);
            out.push(SummaryRow {
                measure: name.to_string(),
                subset: subset.to_string(),
                frames: chosen.len() as i64,
                mean: mean(&v),
                median: s.median,
                p95: s.p95,
            });
        }
    }
    out
}

impl Stage for TrackingTruthStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let pairs = pairs(cx)?;
        let m = cx.read_table("meshes")?;
        let jaws = JawModel::pair(meshes::read(&m, "upper")?, meshes::read(&m, "lower")?);
        let mandible = meshes::read_metric(&m)?;
        let masks = crate::tracked::FrameMasks::open(
            cx.input_path("folder")?,
            &cx.read_table("cameras")?,
            &cx.read_table("offsets")?,
        )?;
        let cams = &masks.cameras;
        let counter = Tracker::new(
            cams.clone(),
            jawkit_track::Params::default(),
            Box::new(CpuRasteriser::new()),
        );
        let gaps = gap_floors(&mandible, [&jaws[0], &jaws[1]], &pairs);
        let mut frames = Vec::new();
        for (p, gap) in pairs.iter().zip(gaps) {
            let frame_masks = masks.load(p.frame)?;
            let refs: [Vec<Option<&Mask>>; 2] =
                [0, 1].map(|j| frame_masks[j].iter().map(Option::as_ref).collect());
            let exposed = exposed_at_truth(cams, p.around[0], p.truth, p.around[1]);
            let floor = floor_frame_exposed(
                &counter,
                [&jaws[0], &jaws[1]],
                [&refs[0], &refs[1]],
                p.truth,
                &exposed,
            )?;
            frames.push(measure_frame(&mandible, p, floor, gap));
        }
        let summary = summarise(&frames);
        if let [r, g, ..] = &summary[..] {
            cx.note(&format!(
                "{} frames against the truth: relative error median {:.3} mm, p95 {:.3} mm (gap floor: p95 {:.3} mm, mean {:.3} mm)",
                r.frames, r.median, r.p95, g.p95, g.mean
            ));
        }
        cx.write_table("frames", &tracking_truth::write_frames(&frames)?)?;
        cx.write_table("summary", &tracking_truth::write_summary(&summary)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(k: i64, rel: f64, occluded: bool) -> TruthFrame {
        TruthFrame {
            frame: k,
            relative_mm: rel,
            rotation_deg: [0.1, 0.2],
            translation_mm: [0.3, 0.4],
            area_error_pct: [1.5, f64::NAN],
            floor_area_error_pct: [0.5, f64::NAN],
            visible_fraction: [0.9, 0.9],
            occluded,
            gap_floor_mm: rel / 4.0,
        }
    }

    #[test]
    fn the_summary_splits_occluded_and_clear_frames() {
        let f = [
            frame(0, 1.0, false),
            frame(1, 2.0, true),
            frame(2, 3.0, false),
        ];
        let s = summarise(&f);
        let get = |m: &str, sub: &str| {
            s.iter()
                .find(|r| r.measure == m && r.subset == sub)
                .unwrap()
                .clone()
        };
        let all = get("relative_mm", "all");
        assert_eq!(
            (all.frames, all.median, all.p95, all.mean),
            (3, 2.0, 3.0, 2.0)
        );
        assert_eq!(get("relative_mm", "occluded").median, 2.0);
        let clear = get("relative_mm", "clear");
        assert_eq!((clear.frames, clear.mean), (2, 2.0));
        // NaN (no mask) is left out of the floor.
        assert_eq!(get("floor_area_error_pct", "all").mean, 0.5);
        assert_eq!(get("area_error_pct", "clear").mean, 1.5);
        assert_eq!(get("gap_floor_mm", "all").mean, 0.5);
        assert_eq!(s.len(), 24);
    }
}
