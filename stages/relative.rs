//! `relative`: the relative jaw pose T = T_upper⁻¹ T_lower per frame (Eq. 1–3).
//!
//! Reads: `poses` (frame, jaw, qw qx qy qz tx ty tz = T_world_from_mesh; truth or tracking).
//! Writes: `relative` (frame, qw qx qy qz tx ty tz of T, mapping lower-teeth into upper-teeth
//! coordinates, mm). Work: `jawkit_model::poses`.

use anyhow::Result;
use glam::{DQuat, DVec3};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Stage, StageSpec};
use jawkit_geometry::Pose;
use jawkit_model::poses::{WorldPose, relative_from_rows, relative_from_world};
use jawkit_table::{Batch, TableBuilder, col_f64, col_i64, col_str};

/// The stage.
pub struct Relative;

static SPEC: StageSpec = StageSpec {
    name: "relative",
    version: 2,
    doc: "the relative jaw pose T = T_upper^-1 T_lower per frame (Eq. 1-3)",
    inputs: &[InputSpec {
        name: "poses",
        doc: "T_world_from_mesh per frame and jaw",
        optional: false,
    }],
    params: &[],
    outputs: &[OutputSpec {
        name: "relative",
        kind: OutputKind::Table,
        doc: "frame, qw qx qy qz tx ty tz of T (lower-teeth to upper-teeth frame, mm)",
    }],
};

/// Quaternions (qw, qx, qy, qz) and translations of a pose table.
pub(crate) type Columns = (Vec<[f64; 4]>, Vec<[f64; 3]>);

/// The columns of a pose table as quaternions and translations.
pub(crate) fn pose_columns(t: &Batch) -> Result<Columns> {
    let c = |n: &str| col_f64(t, n);
    let (qw, qx, qy, qz) = (c("qw")?, c("qx")?, c("qy")?, c("qz")?);
    let (tx, ty, tz) = (c("tx")?, c("ty")?, c("tz")?);
    let q = (0..qw.len())
        .map(|i| [qw[i], qx[i], qy[i], qz[i]])
        .collect();
    let t = (0..tx.len()).map(|i| [tx[i], ty[i], tz[i]]).collect();
    Ok((q, t))
}

/// Reads a relative-pose table (frame, qw..tz); errors name the row.
pub(crate) fn read_relative(t: &Batch) -> Result<Vec<(i64, Pose)>> {
    let (q, tr) = pose_columns(t)?;
    relative_from_rows(&col_i64(t, "frame")?, &q, &tr)
}

/// Writes (frame, T) rows as a relative-pose table.
pub(crate) fn relative_table(rows: &[(i64, Pose)]) -> Result<Batch> {
    let g = |f: &dyn Fn(&Pose) -> f64| rows.iter().map(|(_, p)| f(p)).collect::<Vec<f64>>();
    TableBuilder::new()
        .i64("frame", rows.iter().map(|r| r.0).collect())
        .f64("qw", g(&|p| p.rotation.w))
        .f64("qx", g(&|p| p.rotation.x))
        .f64("qy", g(&|p| p.rotation.y))
        .f64("qz", g(&|p| p.rotation.z))
        .f64("tx", g(&|p| p.translation.x))
        .f64("ty", g(&|p| p.translation.y))
        .f64("tz", g(&|p| p.translation.z))
        .meta(
            "pose",
            "T = T_upper^-1 T_lower: lower-teeth frame to upper-teeth frame; mm",
        )
        .build()
}

/// Relative poses (frame order) from a world-pose table (frame, jaw, qw..tz).
pub(crate) fn relative_from_world_table(t: &Batch) -> Result<Vec<(i64, Pose)>> {
    let frames = col_i64(t, "frame")?;
    let jaws = col_str(t, "jaw")?;
    let (q, tr) = pose_columns(t)?;
    let rows: Vec<WorldPose<'_>> = (0..frames.len())
        .map(|i| WorldPose {
            frame: frames[i],
            jaw: jaws[i].as_str(),
            pose: Pose::new(
                DQuat::from_xyzw(q[i][1], q[i][2], q[i][3], q[i][0]),
                DVec3::from_array(tr[i]),
            ),
        })
        .collect();
    relative_from_world(&rows)
}

impl Stage for Relative {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let t = cx.read_table("poses")?;
        let rel = relative_from_world_table(&t)?;
        cx.note(&format!("{} frames", rel.len()));
        cx.write_table("relative", &relative_table(&rel)?)
    }
}
