//! `log`: the se(3) logarithm of every relative pose.
//!
//! Reads: `relative`. Writes: `se3` (frame, wx wy wz in rad, vx vy vz in mm: the layout of the
//! authors' public pose data). Work: `jawkit_geometry::se3::log_many` (closed form of Murray, Li
//! and Sastry, Taylor terms near θ = 0, quaternion angle near π); the time it takes is noted.

use anyhow::Result;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_geometry::{Pose, se3};

/// The stage.
pub struct LogStage;

static SPEC: StageSpec = StageSpec {
    name: "log",
    version: 2,
    doc: "the se(3) logarithm of every relative pose",
    inputs: &[InputSpec {
        name: "relative",
        doc: "relative poses",
        optional: false,
    }],
    params: Params::NONE,
    outputs: &[OutputSpec {
        name: "se3",
        kind: OutputKind::Table,
        doc: "frame, wx wy wz (rad), vx vy vz (mm)",
    }],
};

impl Stage for LogStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let rel = jawkit_tables::relative::read(&cx.read_table("relative")?)?;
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
        cx.write_table("se3", &jawkit_tables::se3::write(&frames, &xs)?)
    }
}
