//! `smoothing`: each jaw's tracked poses smoothed in time, the poses the model is built from.
//!
//! Reads: `poses` (`tracking.poses`, one row per frame and jaw), `meshes` and `mask_files`
//! (capture), `cameras` (calibration), `offsets` (synchronisation) and the capture `folder` as
//! a location. Writes
//! `poses`, the same rows ([`jawkit_tables::tracking`]) with every tracked frame's pose replaced
//! by a local quadratic fit over the tracked frames within `upper` or `lower` frames on each
//! side (`jawkit_track::smooth`, weighted by each frame's mask pixels: a jaw nearly hidden
//! behind the lips counts for little), then every untracked frame (hidden, lost, skipped) given the
//! pose interpolated between the smoothed frames around it (`gap_upper`, `gap_lower`: linear, or
//! a cubic Hermite curve with the velocities next to the gap, `jawkit_track::gaps`; a velocity
//! is taken only from frames fitted to at least `velocity_min_weight` of the jaw's median mask,
//! 0.15 by default, since a fit to a sliver between the lips slides; a lower jaw's gap over
//! frames where neither jaw has `bite_below_px` mask pixels, the lips closed, runs through
//! the bite at rest at the middle of those frames, since the lower teeth vanish when the jaw
//! closes: `jawkit_track::gaps::BITE_BELOW_PX`). Before that, a
//! tracked fit the masks fixed less firmly than `min_curvature_upper` (0.4) or
//! `min_curvature_lower` (0.25) of its jaw's median curvature is flagged `hidden` and filled
//! as one: a fit to the few teeth the lips leave slides along the motion they leave free, and
//! on actor-a such fits were most of the frames over 2 mm. Then a lower jaw within
//! `bite_snap_mm` (1.5 mm) of the bite is scored at the bite too and moved there where the
//! bite's paper energy is lower ([`snap_to_bite`], `jawkit_track::gaps::BITE_SNAP_MM`: a jaw
//! resting at the bite shows its lower teeth only below the upper incisors, and their fit
//! slides). Last, every row is scored at
//! its own pose: the paper energy (with `lambda`, which the pipeline takes from
//! `params.tracking.lambda`) and area error on the frame's masks, each camera at its exposure
//! ([`score_requests`]), so that a row's numbers are those of the pose the model and the user get
//! (actor-a's mean area error is 2.54 % at these poses, 2.76 % at the tracking stage's fits
//! and fills, the floor at the true poses 2.40 %; actor-b's 4.62 %, 4.18 % and 4.01 %: its
//! fills score worse than the fits they replace); flags, iterations, mask pixels and
//! curvatures stay those of the frame's own fit, whose numbers `tracking.poses` keeps.
//!
//! Why: the masks' segmentation noise is independent from frame to frame while the jaws move
//! smoothly, so averaging a frame's fit with its neighbours' removes much of the noise that
//! each fit keeps; the upper teeth move with the head, far slower than the mandible, so their
//! window is wider. The windows, ±30 upper and ±2 lower, were ±15 and ±4 until the tracker saw
//! each camera at its exposure (session 12): its fits' errors then lost most of their
//! correlation in time, which a wide lower window had averaged over at the cost of bending
//! the mandible's fast motion. On actor-a (`relative_mm` median / p95, mm): ±15/±4 0.327 /
//! 2.05, ±15/±2 0.302 / 2.08, ±30/±2 0.275 / 1.97, ±40/±2 0.266 / 1.99, ±60/±2 0.259 / 2.02;
//! the synthetic heads move in 0.5–3 slow cycles over the motion script, so a real head that
//! nods faster wants a smaller `upper`. It is its own stage, after `tracking`, so that changing a window re-smooths
//! in seconds (the scoring, about 3 s on actor-a's 833 frames, 2 cores) and re-tracks nothing, and re-tracking frame m changes only the smoothed rows
//! within a window of m.

use anyhow::Result;
use jawkit_capture::types::Jaw;
use jawkit_engine::{
    Context, Field, InputSpec, OutputKind, OutputSpec, ParamSet, Params, Range, Stage, StageSpec,
};
use jawkit_geometry::Pose;
use jawkit_render::CpuRasteriser;
use jawkit_tables::tracking::{self, PoseRow};
use jawkit_track::energy::Energy;
use jawkit_track::gaps::{BITE_SNAP_MM, Gap, GapRule, VELOCITY_FRAMES, from_bite_mm};
use jawkit_track::smooth::{SmoothParams, smooth_frames};
use jawkit_track::tracker::{fill_hidden_pair, undetermined_fits};
use jawkit_track::{Flag, JawFrame, JawModel, Tracker};
use rayon::prelude::*;

use crate::tracked::score_pose;
use serde::{Deserialize, Serialize};

/// The stage.
pub struct SmoothingStage;

/// The parameters of `smoothing`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmoothingParams {
    /// half window (frames) of the upper jaw's local quadratic; 0: its poses as tracked
    pub upper: u32,
    /// half window (frames) of the lower jaw's local quadratic; 0: its poses as tracked
    pub lower: u32,
    /// how the upper jaw's untracked frames are filled: `linear` or `hermite`
    pub gap_upper: String,
    /// how the lower jaw's untracked frames are filled: `linear` or `hermite`
    pub gap_lower: String,
    /// frames next to a gap that give a Hermite fill its end velocities
    pub velocity_frames: u32,
    /// fill the lower jaw relative to the upper (true) or in the world (false)
    pub lower_relative: bool,
    /// the fewest mask pixels (fraction of the jaw's median) of a frame whose velocity a Hermite fill takes
    pub velocity_min_weight: f64,
    /// an upper jaw's tracked frame whose fit's curvature is below this fraction of the jaw's median is filled as a hidden one
    pub min_curvature_upper: f64,
    /// the same for the lower jaw
    pub min_curvature_lower: f64,
    /// λ of each row's energy E_SP + λ·E_BND at its pose (the pipeline sets it to `params.tracking.lambda`)
    pub lambda: f64,
    /// a lower jaw's gap over frames where neither jaw has this many mask pixels (the lips closed) runs through the bite; 0: never
    pub bite_below_px: u32,
    /// a lower jaw within this distance (mm) of the bite is moved to the bite where the masks fit it better; 0: never
    pub bite_snap_mm: f64,
}

impl SmoothingParams {
    /// The gap rule these parameters name (the ranges have been checked).
    pub fn gap_rule(&self) -> GapRule {
        let gap = |name: &str| match name {
            "hermite" => Gap::Hermite(self.velocity_frames as usize),
            _ => Gap::Linear,
        };
        GapRule {
            upper: gap(&self.gap_upper),
            lower: gap(&self.gap_lower),
            lower_relative: self.lower_relative,
            velocity_min_weight: self.velocity_min_weight,
            bite_below_px: u64::from(self.bite_below_px),
        }
    }
}

impl Default for SmoothingParams {
    fn default() -> Self {
        let rule = GapRule::default();
        let name = |g: Gap| match g {
            Gap::Linear => "linear",
            Gap::Hermite(_) => "hermite",
        };
        SmoothingParams {
            upper: 30,
            lower: 2,
            gap_upper: name(rule.upper).into(),
            gap_lower: name(rule.lower).into(),
            velocity_frames: VELOCITY_FRAMES as u32,
            lower_relative: rule.lower_relative,
            velocity_min_weight: rule.velocity_min_weight,
            min_curvature_upper: 0.4,
            min_curvature_lower: 0.25,
            lambda: jawkit_track::Params::default().lambda,
            bite_below_px: u32::try_from(rule.bite_below_px).unwrap_or(u32::MAX),
            bite_snap_mm: BITE_SNAP_MM,
        }
    }
}

impl ParamSet for SmoothingParams {
    fn fields() -> Vec<Field> {
        vec![
            Field::new(
                "upper",
                Range::between(0.0, 100.0),
                "half window (frames) of the upper jaw's local quadratic in time (the head moves slowly); 0: its poses as tracked",
            ),
            Field::new(
                "lower",
                Range::between(0.0, 100.0),
                "half window (frames) of the lower jaw's local quadratic in time; 0: its poses as tracked",
            ),
            Field::new(
                "gap_upper",
                Range::OneOf(&["linear", "hermite"]),
                "how the upper jaw's untracked frames (hidden, lost, skipped) are filled between the smoothed frames around them: `linear` (centroid straight, rotation by slerp) or `hermite` (a cubic with the ends' velocities)",
            ),
            Field::new(
                "gap_lower",
                Range::OneOf(&["linear", "hermite"]),
                "the same for the lower jaw",
            ),
            Field::new(
                "velocity_frames",
                Range::between(1.0, 20.0),
                "frames next to each end of a gap over which a `hermite` fill takes the end's velocity",
            ),
            Field::new(
                "lower_relative",
                Range::Any,
                "fill the lower jaw's gaps in its pose relative to the upper jaw (true) or in the world (false)",
            ),
            Field::new(
                "velocity_min_weight",
                Range::between(0.0, 1.0),
                "a `hermite` fill takes a velocity only from frames fitted to at least this fraction of the jaw's median mask pixels (0: all tracked frames): a fit to a sliver between the lips slides, and the curve would carry the slide across the gap",
            ),
            Field::new(
                "min_curvature_upper",
                Range::between(0.0, 1.0),
                "an upper jaw's tracked frame whose fit the masks fix less firmly than this fraction of the jaw's median (the `curvature` column: the data cost's weakest curvature) is reported `hidden` and filled between its neighbours (0: none): a fit to a sliver under the lip slides along the motion the masks leave free",
            ),
            Field::new(
                "min_curvature_lower",
                Range::between(0.0, 1.0),
                "the same for the lower jaw",
            ),
            Field::new(
                "lambda",
                Range::at_least(0.0),
                "λ of each row's energy E_SP + λ·E_BND, scored at the row's pose; the pipeline sets it to `params.tracking.lambda`",
            ),
            Field::new(
                "bite_below_px",
                Range::at_least(0.0),
                "a frame where neither jaw has this many mask pixels (all cameras) has the lips closed; a lower jaw's gap over such frames is filled through the bite (the arches as scanned, at rest) at their middle, not by a curve from its open ends (`jawkit_track::gaps::BITE_BELOW_PX`); 0: never",
            ),
            Field::new(
                "bite_snap_mm",
                Range::between(0.0, 10.0),
                "a lower jaw whose smoothed or filled pose is within this distance (mm, its largest vertex distance) of the bite is also scored at the bite, and moved there where the bite's paper energy is lower and the masks show it (`jawkit_track::gaps::BITE_SNAP_MM`): a jaw resting at the bite shows its teeth only below the upper incisors, and their fit slides; 0: never",
            ),
        ]
    }
}

const fn input(name: &'static str, doc: &'static str) -> InputSpec {
    InputSpec {
        name,
        doc,
        optional: false,
    }
}

static SPEC: StageSpec = StageSpec {
    name: "smoothing",
    version: 5,
    doc: "each jaw's tracked poses smoothed in time (local quadratic), untracked frames interpolated",
    inputs: &[
        input("poses", "tracking.poses"),
        input("meshes", "capture.meshes"),
        input(
            "mask_files",
            "capture.mask_files (the rows are scored on them)",
        ),
        input("cameras", "calibration.cameras"),
        input("offsets", "synchronisation.offsets"),
        input("folder", "the capture folder (location only)"),
    ],
    params: Params::of::<SmoothingParams>(),
    outputs: &[OutputSpec {
        name: "poses",
        kind: OutputKind::Table,
        doc: "tracking.poses with the smoothed and filled poses, each row's energy and area error at its pose (flags and iterations of each frame's own fit)",
    }],
};

/// Each row's jaw index (0 upper, 1 lower) and its tracker frame: what the smoother reads.
fn frames_of(rows: &[PoseRow], jaw: Jaw) -> Result<(Vec<usize>, Vec<JawFrame>)> {
    let mut at = Vec::new();
    let mut frames = Vec::new();
    for (i, r) in rows.iter().enumerate().filter(|(_, r)| r.jaw == jaw) {
        at.push(i);
        frames.push(crate::tracked::jaw_frame(r)?);
    }
    Ok((at, frames))
}

impl Stage for SmoothingStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let prm = cx.params::<SmoothingParams>()?;
        let rows = tracking::read(&cx.read_table("poses")?)?;
        let meshes = cx.read_table("meshes")?;
        let jaws = JawModel::pair(
            jawkit_tables::meshes::read(&meshes, "upper")?,
            jawkit_tables::meshes::read(&meshes, "lower")?,
        );
        let fractions = [prm.min_curvature_upper, prm.min_curvature_lower];
        let (rows, weak) = hide_undetermined(rows, fractions)?;
        let rows = smooth_rows(rows, &jaws, [prm.upper, prm.lower], &prm.gap_rule())?;
        let scorer = Scorer::open(cx, prm.lambda)?;
        let (rows, snapped) = snap_to_bite(cx, &scorer, rows, &jaws, prm.bite_snap_mm)?;
        let rows = score_rows(cx, &scorer, rows, &jaws)?;
        cx.note(&format!(
            "{} rows smoothed over ±{} (upper) and ±{} (lower) frames; {weak} fits the masks did not fix filled as hidden; {snapped} lower jaws moved to the bite",
            rows.len(),
            prm.upper,
            prm.lower
        ));
        cx.write_table("poses", &tracking::write(&rows)?)
    }
}

/// The rows with each jaw's undetermined fits ([`undetermined_fits`] at the jaw's fraction,
/// upper then lower) flagged `hidden`, and how many there were.
fn hide_undetermined(mut rows: Vec<PoseRow>, fractions: [f64; 2]) -> Result<(Vec<PoseRow>, usize)> {
    let mut n = 0;
    for (jaw, fraction) in Jaw::BOTH.into_iter().zip(fractions) {
        let (at, frames) = frames_of(&rows, jaw)?;
        for (i, weak) in at.into_iter().zip(undetermined_fits(&frames, fraction)) {
            if weak {
                rows[i].flag = Flag::Hidden.as_str().into();
                n += 1;
            }
        }
    }
    Ok((rows, n))
}

/// The rows with each jaw's tracked poses smoothed over `windows[jaw]` frames on each side
/// (0: as tracked) and its untracked frames filled between the smoothed ones by `rule`.
fn smooth_rows(
    mut rows: Vec<PoseRow>,
    jaws: &[JawModel; 2],
    windows: [u32; 2],
    rule: &GapRule,
) -> Result<Vec<PoseRow>> {
    let mut at = Vec::new();
    let mut frames = Vec::new();
    for ((jaw, model), window) in Jaw::BOTH.iter().zip(jaws).zip(windows) {
        let (a, mut f) = frames_of(&rows, *jaw)?;
        let p = SmoothParams {
            half_window: window as usize,
            ..SmoothParams::default()
        };
        smooth_frames(&mut f, model, &p);
        at.push(a);
        frames.push(f);
    }
    let [upper, lower] = &mut frames[..] else {
        unreachable!("two jaws")
    };
    if upper.len() != lower.len() {
        anyhow::bail!(
            "tracking.poses has {} upper rows and {} lower rows: one of each per frame expected",
            upper.len(),
            lower.len()
        );
    }
    fill_hidden_pair([upper, lower], [&jaws[0], &jaws[1]], rule);
    for (a, f) in at.into_iter().zip(&frames) {
        for (i, f) in a.into_iter().zip(f) {
            rows[i].pose = f.pose;
        }
    }
    Ok(rows)
}

/// The rows with each one's paper energy and area error at its own pose, on the frame's
/// masks ([`score_requests`]); the frames are scored in parallel (reading the masks is most
/// of the work), each row by itself, so the result does not depend on the threads.
fn score_rows(
    cx: &Context<'_>,
    scorer: &Scorer,
    mut rows: Vec<PoseRow>,
    jaws: &[JawModel; 2],
) -> Result<Vec<PoseRow>> {
    let requests = score_requests(&rows);
    let by_frame = by_frame(&requests);
    let bar = cx.progress("scoring the poses", by_frame.len() as u64);
    let scored: Vec<Vec<(usize, Option<Energy>)>> = by_frame
        .par_iter()
        .map(|frame| {
            let m = scorer.masks.load(frame[0].frame)?;
            let out = frame
                .iter()
                .map(|r| Ok((r.row, scorer.at(&jaws[r.jaw], &m[r.jaw], r, &r.pose)?)))
                .collect::<Result<Vec<_>>>();
            bar.inc(1);
            out
        })
        .collect::<Result<_>>()?;
    for (i, e) in scored.into_iter().flatten() {
        if let Some(e) = e {
            rows[i].energy = e.energy;
            rows[i].area_error_pct = e.area_error_pct();
        }
    }
    Ok(rows)
}

/// The frames' masks and a tracker that scores poses on them with the stage's λ.
struct Scorer {
    masks: crate::tracked::FrameMasks,
    tracker: Tracker,
}

impl Scorer {
    /// The masks of the capture `folder` by synchronised frame (`cameras`, `offsets`).
    fn open(cx: &Context<'_>, lambda: f64) -> Result<Scorer> {
        let masks = crate::tracked::FrameMasks::open(
            cx.input_path("folder")?,
            &cx.read_table("cameras")?,
            &cx.read_table("offsets")?,
        )?;
        let params = jawkit_track::Params {
            lambda,
            ..Default::default()
        };
        let tracker = Tracker::new(
            masks.cameras.clone(),
            params,
            Box::new(CpuRasteriser::new()),
        );
        Ok(Scorer { masks, tracker })
    }

    /// The paper energy of `jaw` at `pose` on the frame's `masks`, with `r`'s motion.
    fn at(
        &self,
        jaw: &JawModel,
        masks: &[Option<jawkit_render::Mask>],
        r: &Request,
        pose: &Pose,
    ) -> Result<Option<Energy>> {
        score_pose(
            &self.tracker,
            jaw,
            masks,
            (r.frame, pose),
            r.motion.as_ref(),
        )
    }
}

/// The rows with each lower jaw within `within_mm` of the bite ([`from_bite_mm`] from its
/// frame's upper row) moved to the bite where the masks fit it better: its paper energy there
/// is lower, each camera at its exposure with the motion from the frame before, over at least
/// the tracker's `min_mask_px` mask pixels (so that the masks can say); and how many moved.
/// Each candidate is decided by itself, on the rows as smoothed, so the result does not
/// depend on the order or the threads.
fn snap_to_bite(
    cx: &Context<'_>,
    scorer: &Scorer,
    mut rows: Vec<PoseRow>,
    jaws: &[JawModel; 2],
    within_mm: f64,
) -> Result<(Vec<PoseRow>, usize)> {
    let candidates = bite_candidates(&rows, &jaws[1], within_mm);
    let min_px = jawkit_track::tracker::LostParams::default().min_mask_px;
    let bar = cx.progress("trying the bite", candidates.len() as u64);
    let moved: Vec<Option<(usize, Pose)>> = candidates
        .par_iter()
        .map(|(r, bite)| {
            let m = scorer.masks.load(r.frame)?;
            let here = scorer.at(&jaws[1], &m[1], r, &r.pose)?;
            let there = scorer.at(&jaws[1], &m[1], r, bite)?;
            bar.inc(1);
            Ok(bite_fits_better(here, there, min_px).then_some((r.row, *bite)))
        })
        .collect::<Result<_>>()?;
    let moved: Vec<(usize, Pose)> = moved.into_iter().flatten().collect();
    for (i, bite) in &moved {
        rows[*i].pose = *bite;
    }
    Ok((rows, moved.len()))
}

/// Whether the masks fit a jaw better at the bite (`there`) than where it is (`here`): a lower
/// paper energy over at least `min_px` mask pixels; not where a camera is missing either.
fn bite_fits_better(here: Option<Energy>, there: Option<Energy>, min_px: u64) -> bool {
    match (here, there) {
        (Some(h), Some(t)) => t.mask >= min_px && t.energy < h.energy,
        _ => false,
    }
}

/// The lower rows within `within_mm` of the bite (none where it is 0), each with its pose at
/// the bite: its frame's upper pose (the arches as scanned).
fn bite_candidates(rows: &[PoseRow], lower: &JawModel, within_mm: f64) -> Vec<(Request, Pose)> {
    if within_mm <= 0.0 {
        return Vec::new();
    }
    let upper: std::collections::HashMap<i64, Pose> = rows
        .iter()
        .filter(|r| r.jaw == Jaw::Upper)
        .map(|r| (r.frame, r.pose))
        .collect();
    score_requests(rows)
        .into_iter()
        .filter(|r| r.jaw == 1)
        .filter_map(|r| {
            let bite = *upper.get(&r.frame)?;
            (from_bite_mm(&lower.mesh, &bite, &r.pose) < within_mm).then_some((r, bite))
        })
        .collect()
}

/// The requests in runs of one frame each (rows come frame by frame).
fn by_frame(requests: &[Request]) -> Vec<Vec<&Request>> {
    let mut out: Vec<Vec<&Request>> = Vec::new();
    for r in requests {
        match out.last_mut() {
            Some(f) if f[0].frame == r.frame => f.push(r),
            _ => out.push(vec![r]),
        }
    }
    out
}

/// What one row is scored with.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Request {
    /// Index of the row.
    row: usize,
    frame: i64,
    /// 0 upper, 1 lower.
    jaw: usize,
    pose: Pose,
    /// The jaw's motion from the frame before (its row's pose there), which the cameras'
    /// exposures see; none for a first frame or after a frame without a row.
    motion: Option<Pose>,
}

/// Per row, in row order, what it is scored with. The tracking stage scores each fit at its
/// own pose, and a filled frame at its fill; smoothing moves both, so the rows that the model
/// and the user get are scored again: on actor-a the filled lower jaw-frames scored 22 % at
/// the tracking stage's fill and 13.5 % at the smoothing's (1.4 mm from the truth, median,
/// against 2.4).
fn score_requests(rows: &[PoseRow]) -> Vec<Request> {
    let mut previous: [Option<(i64, Pose)>; 2] = [None, None];
    rows.iter()
        .enumerate()
        .map(|(i, row)| {
            let jaw = usize::from(row.jaw == Jaw::Lower);
            let motion = previous[jaw]
                .filter(|(k, _)| *k == row.frame - 1)
                .map(|(_, before)| row.pose.compose(&before.inverse()));
            previous[jaw] = Some((row.frame, row.pose));
            Request {
                row: i,
                frame: row.frame,
                jaw,
                pose: row.pose,
                motion,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, DVec3};
    use jawkit_geometry::{Mesh, Pose, max_vertex_distance};

    fn model(name: &str) -> JawModel {
        let positions = vec![
            DVec3::new(-20.0, 0.0, 0.0),
            DVec3::new(20.0, 0.0, 0.0),
            DVec3::new(0.0, -30.0, 5.0),
        ];
        JawModel::new(
            name,
            Mesh {
                positions,
                triangles: vec![[0, 1, 2]],
                ..Mesh::default()
            },
        )
    }

    /// The true pose of frame k: a rotation about the model's centroid by an angle quadratic
    /// in time, and a quadratic drift of the centroid (what the smoother follows exactly).
    fn truth(k: i64) -> Pose {
        let c = model("upper").centroid;
        let t = k as f64 / 10.0;
        let r = DQuat::from_rotation_x(0.02 * t + 0.01 * t * t);
        Pose::new(r, c - r * c + DVec3::new(t, 0.5 * t * t, 0.0))
    }

    /// Deterministic ±0.3 mm / ±0.3° "noise" alternating in sign.
    fn noisy(k: i64) -> Pose {
        let s = if k % 2 == 0 { 1.0 } else { -1.0 };
        let p = truth(k);
        Pose::new(
            p.rotation * DQuat::from_rotation_y(s * 0.3f64.to_radians()),
            p.translation + DVec3::new(0.0, 0.0, s * 0.3),
        )
    }

    fn rows(pose: impl Fn(i64) -> Pose, lost: i64) -> Vec<PoseRow> {
        let row = |k: i64, jaw: Jaw| PoseRow {
            frame: k,
            jaw,
            pose: pose(k),
            energy: 1.0,
            area_error_pct: 1.0,
            iterations: 3,
            flag: if k == lost { "lost" } else { "ok" }.into(),
            cameras: vec!["cam0".into()],
            mask_px: 1000,
            curvature: 200.0,
        };
        (0..30)
            .flat_map(|k| [row(k, Jaw::Upper), row(k, Jaw::Lower)])
            .collect()
    }

    #[test]
    fn every_row_is_scored_at_its_pose_with_the_motion_from_the_frame_before() {
        let slide = |k: i64| Pose::new(DQuat::IDENTITY, DVec3::new(k as f64, 0.0, 0.0));
        let mut rows = rows(slide, -1);
        rows.retain(|r| r.frame != 3 || r.jaw == Jaw::Upper); // no lower row at frame 3
        let req = score_requests(&rows);
        assert_eq!(req.len(), rows.len());
        let find = |frame, jaw| {
            req.iter()
                .find(|r| (r.frame, r.jaw) == (frame, jaw))
                .unwrap()
        };
        let motion = |frame, jaw| find(frame, jaw).motion.map(|m| m.translation.x);
        // Frame 0 has no frame before; the lower jaw at frame 4 has none either (no row at 3).
        assert_eq!((motion(0, 0), motion(0, 1)), (None, None));
        assert_eq!((motion(4, 0), motion(4, 1)), (Some(1.0), None));
        assert_eq!(motion(5, 1), Some(1.0));
        // Scored frame by frame: one run per frame, the upper jaw alone at frame 3.
        let runs = by_frame(&req);
        assert_eq!(runs.len(), 30);
        assert_eq!(runs[3].len(), 1);
        assert!(runs.iter().all(|f| f.iter().all(|r| r.frame == f[0].frame)));
        for r in &req {
            assert_eq!(rows[r.row].frame, r.frame);
            assert_eq!(r.pose, rows[r.row].pose, "each row at its own pose");
            assert_eq!(r.jaw, usize::from(rows[r.row].jaw == Jaw::Lower));
        }
    }

    fn worst(rows: &[PoseRow], m: &JawModel) -> f64 {
        rows.iter()
            .filter(|r| r.frame >= 5 && r.frame < 25)
            .map(|r| max_vertex_distance(&m.mesh, &r.pose, &truth(r.frame)))
            .fold(0.0, f64::max)
    }

    #[test]
    fn smoothing_removes_frame_to_frame_noise_and_keeps_a_quadratic_motion() {
        let jaws = [model("upper"), model("lower")];
        let exact = smooth_rows(rows(truth, -1), &jaws, [15, 4], &GapRule::default()).unwrap();
        assert!(
            worst(&exact, &jaws[0]) < 1e-6,
            "a quadratic passes unchanged"
        );
        let raw = rows(noisy, -1);
        let before = worst(&raw, &jaws[0]);
        let after = smooth_rows(raw.clone(), &jaws, [15, 4], &GapRule::default()).unwrap();
        assert!(
            worst(&after, &jaws[0]) < 0.2 * before,
            "{} vs {before}",
            worst(&after, &jaws[0])
        );
        assert!(worst(&after, &jaws[1]) < 0.5 * before);
        // Flags, energies and area errors are the fits' own.
        for (a, b) in after.iter().zip(&raw) {
            assert_eq!(
                (a.frame, a.jaw, &a.flag, a.energy),
                (b.frame, b.jaw, &b.flag, b.energy)
            );
        }
        // Window 0: the poses as tracked.
        assert_eq!(
            smooth_rows(raw.clone(), &jaws, [0, 0], &GapRule::default()).unwrap(),
            raw
        );
    }

    #[test]
    fn a_lower_gap_where_no_tooth_shows_is_filled_through_the_bite() {
        let jaws = [model("upper"), model("lower")];
        // the lower jaw 8 mm below the upper, hidden over frames 10..=18; over 13..=15 neither
        // jaw has a mask pixel (the lips closed)
        let below = Pose::new(DQuat::IDENTITY, DVec3::new(0.0, -8.0, 0.0));
        let mut rows = rows(truth, -1);
        for r in &mut rows {
            if r.jaw == Jaw::Lower {
                r.pose = truth(r.frame).compose(&below);
            }
            let closed = (13..=15).contains(&r.frame);
            if closed || (r.jaw == Jaw::Lower && (10..=18).contains(&r.frame)) {
                r.flag = "hidden".into();
                r.mask_px = if closed { 0 } else { 30 };
            }
        }
        let at_14 = |rule: &GapRule| {
            let out = smooth_rows(rows.clone(), &jaws, [0, 0], rule).unwrap();
            let get = |jaw| {
                out.iter()
                    .find(|r| (r.frame, r.jaw) == (14, jaw))
                    .unwrap()
                    .pose
            };
            max_vertex_distance(&jaws[1].mesh, &get(Jaw::Lower), &get(Jaw::Upper))
        };
        // at the bite the lower jaw's pose is the upper jaw's (the arches as scanned)
        assert!(
            at_14(&GapRule::default()) < 1e-9,
            "{}",
            at_14(&GapRule::default())
        );
        let never = SmoothingParams {
            bite_below_px: 0,
            ..SmoothingParams::default()
        };
        assert!(
            at_14(&never.gap_rule()) > 7.0,
            "{}",
            at_14(&never.gap_rule())
        );
    }

    #[test]
    fn the_lower_rows_near_the_bite_are_tried_there_at_their_frame_s_upper_pose() {
        let jaws = [model("upper"), model("lower")];
        // the lower jaw k/10 mm below the upper at frame k
        let mut rows = rows(truth, -1);
        for r in &mut rows {
            if r.jaw == Jaw::Lower {
                let drop = Pose::new(
                    DQuat::IDENTITY,
                    DVec3::new(0.0, -(r.frame as f64) / 10.0, 0.0),
                );
                r.pose = truth(r.frame).compose(&drop);
            }
        }
        let c = bite_candidates(&rows, &jaws[1], 1.5);
        let frames: Vec<i64> = c.iter().map(|(r, _)| r.frame).collect();
        assert_eq!(
            frames,
            (0..15).collect::<Vec<_>>(),
            "within 1.5 mm: frames 0..=14"
        );
        for (r, bite) in &c {
            assert_eq!(r.jaw, 1);
            assert_eq!(rows[r.row].jaw, Jaw::Lower);
            assert_eq!(*bite, truth(r.frame), "the bite is the upper jaw's pose");
            assert_eq!(r.pose, rows[r.row].pose);
        }
        // the motion from the frame before is the lower jaw's own, as when it is scored
        assert!(c[0].0.motion.is_none() && c[1].0.motion.is_some());
        assert!(bite_candidates(&rows, &jaws[1], 0.0).is_empty());
    }

    #[test]
    fn the_bite_is_kept_only_where_its_energy_is_lower_over_enough_mask() {
        let e = |energy: f64, mask: u64| {
            Some(Energy {
                energy,
                mask,
                ..Energy::default()
            })
        };
        assert!(bite_fits_better(e(300.0, 6000), e(250.0, 6000), 50));
        assert!(
            !bite_fits_better(e(250.0, 6000), e(250.0, 6000), 50),
            "a tie keeps the pose"
        );
        assert!(!bite_fits_better(e(300.0, 6000), e(350.0, 6000), 50));
        assert!(
            !bite_fits_better(e(300.0, 40), e(250.0, 40), 50),
            "too few pixels to say"
        );
        assert!(!bite_fits_better(None, e(250.0, 6000), 50));
        assert!(!bite_fits_better(e(300.0, 6000), None, 50));
    }

    #[test]
    fn a_lost_frame_takes_the_pose_between_its_smoothed_neighbours() {
        let jaws = [model("upper"), model("lower")];
        let far = |k: i64| {
            if k == 12 {
                Pose::new(DQuat::IDENTITY, DVec3::new(50.0, 0.0, 0.0))
            } else {
                truth(k)
            }
        };
        let out = smooth_rows(rows(far, 12), &jaws, [0, 0], &GapRule::default()).unwrap();
        let r = out.iter().find(|r| r.frame == 12).unwrap();
        assert_eq!(r.flag, "lost");
        // Linear between frames 11 and 13 of a quadratic: within the curvature's 0.005 mm.
        assert!(max_vertex_distance(&jaws[0].mesh, &r.pose, &truth(12)) < 0.05);
    }

    #[test]
    fn a_fit_the_masks_did_not_fix_is_hidden_and_filled_between_its_neighbours() {
        let jaws = [model("upper"), model("lower")];
        let slid = |k: i64| {
            if k == 12 {
                Pose::new(DQuat::IDENTITY, DVec3::new(0.0, 30.0, 0.0))
            } else {
                truth(k)
            }
        };
        let mut raw = rows(slid, -1);
        for r in raw.iter_mut().filter(|r| r.frame == 12) {
            r.curvature = 3.0; // against 200 in every other frame
        }
        let (kept, n) = hide_undetermined(raw.clone(), [0.0, 0.0]).unwrap();
        assert_eq!((kept, n), (raw.clone(), 0), "0: nothing is hidden");
        let (one, n) = hide_undetermined(raw.clone(), [0.0, 0.05]).unwrap();
        assert_eq!(n, 1, "the lower jaw's fraction serves the lower jaw only");
        assert!(
            one.iter()
                .all(|r| (r.flag == "hidden") == (r.frame == 12 && r.jaw == Jaw::Lower))
        );
        let (marked, n) = hide_undetermined(raw, [0.05, 0.05]).unwrap();
        assert_eq!(n, 2, "frame 12 of both jaws");
        let out = smooth_rows(marked, &jaws, [0, 0], &GapRule::default()).unwrap();
        for r in out.iter().filter(|r| r.frame == 12) {
            assert_eq!(r.flag, "hidden");
            assert!(max_vertex_distance(&jaws[0].mesh, &r.pose, &truth(12)) < 0.05);
        }
    }

    #[test]
    fn the_parameters_name_the_gap_rule_and_the_defaults_are_the_library_s() {
        let p = SmoothingParams {
            gap_upper: "hermite".into(),
            velocity_frames: 5,
            lower_relative: true,
            velocity_min_weight: 0.25,
            bite_below_px: 120,
            ..SmoothingParams::default()
        };
        let want = GapRule {
            upper: Gap::Hermite(5),
            lower: Gap::Hermite(5),
            lower_relative: true,
            velocity_min_weight: 0.25,
            bite_below_px: 120,
        };
        assert_eq!(p.gap_rule(), want);
        assert_eq!(SmoothingParams::default().gap_rule(), GapRule::default());
    }
}
