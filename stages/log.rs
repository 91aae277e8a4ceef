//! `log`: the se(3) logarithm of every relative pose.
//!
//! Reads: `relative`. Writes: `se3` (frame, wx wy wz in rad, vx vy vz in mm: the layout of the
//! authors' public pose data). Work: `jawkit_geometry::se3::log_many` (closed form of Murray, Li
//! and Sastry, Taylor terms near θ = 0, quaternion angle near π); the time it takes is noted.

use anyhow::{Result, bail};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Stage, StageSpec};
use jawkit_geometry::{Pose, se3};
use jawkit_model::Xi;
use jawkit_table::{Batch, TableBuilder, col_f64, col_i64};

/// The stage.
pub struct Log;

static SPEC: StageSpec = StageSpec {
    name: "log",
    version: 2,
    doc: "the se(3) logarithm of every relative pose",
    inputs: &[InputSpec {
        name: "relative",
        doc: "relative poses",
        optional: false,
    }],
    params: &[],
    outputs: &[OutputSpec {
        name: "se3",
        kind: OutputKind::Table,
        doc: "frame, wx wy wz (rad), vx vy vz (mm)",
    }],
};

/// The se(3) column names, in order.
pub(crate) const SE3_COLUMNS: [&str; 6] = ["wx", "wy", "wz", "vx", "vy", "vz"];

/// Reads an se(3) table: frames and vectors.
pub(crate) fn read_se3(t: &Batch) -> Result<(Vec<i64>, Vec<Xi>)> {
    let frames = col_i64(t, "frame")?;
    let cols: Vec<Vec<f64>> = SE3_COLUMNS
        .iter()
        .map(|c| col_f64(t, c))
        .collect::<Result<_>>()?;
    let xs: Vec<Xi> = (0..frames.len())
        .map(|i| std::array::from_fn(|j| cols[j][i]))
        .collect();
    if xs.is_empty() {
        bail!("the se(3) table has no rows");
    }
    Ok((frames, xs))
}

/// An se(3) table.
pub(crate) fn se3_table(frames: &[i64], xs: &[Xi]) -> Result<Batch> {
    let mut b = TableBuilder::new().i64("frame", frames.to_vec());
    for (j, c) in SE3_COLUMNS.iter().enumerate() {
        b = b.f64(c, xs.iter().map(|x| x[j]).collect());
    }
    b.meta(
        "units",
        "wx wy wz: rotation vector (rad); vx vy vz: translational part (mm)",
    )
    .build()
}

impl Stage for Log {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let rel = super::relative::read_relative(&cx.read_table("relative")?)?;
        let poses: Vec<Pose> = rel.iter().map(|r| r.1).collect();
        let t0 = std::time::Instant::now();
        let xs = se3::log_many(&poses);
        let dt = t0.elapsed();
        cx.note(&format!(
            "log map of {} poses: {:.3} ms",
            poses.len(),
            dt.as_secs_f64() * 1e3
        ));
        let frames: Vec<i64> = rel.iter().map(|r| r.0).collect();
        cx.write_table("se3", &se3_table(&frames, &xs)?)
    }
}
