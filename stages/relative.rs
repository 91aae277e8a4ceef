//! `relative`: the relative jaw pose T = T_upper⁻¹ T_lower per frame (Eq. 1–3).
//!
//! Reads: `poses` (frame, jaw, qw qx qy qz tx ty tz = T_world_from_mesh; truth or tracking).
//! Writes: `relative` (frame, qw qx qy qz tx ty tz of T, mapping lower-teeth into upper-teeth
//! coordinates, mm). Work: `jawkit_model::poses`.

use anyhow::Result;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};

/// The stage.
pub struct RelativeStage;

static SPEC: StageSpec = StageSpec {
    name: "relative",
    version: 2,
    doc: "the relative jaw pose T = T_upper^-1 T_lower per frame (Eq. 1-3)",
    inputs: &[InputSpec {
        name: "poses",
        doc: "T_world_from_mesh per frame and jaw",
        optional: false,
    }],
    params: Params::NONE,
    outputs: &[OutputSpec {
        name: "relative",
        kind: OutputKind::Table,
        doc: "frame, qw qx qy qz tx ty tz of T (lower-teeth to upper-teeth frame, mm)",
    }],
};

impl Stage for RelativeStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let t = cx.read_table("poses")?;
        let rel = jawkit_tables::relative::read_world(&t)?;
        cx.note(&format!("{} frames", rel.len()));
        cx.write_table("relative", &jawkit_tables::relative::write(&rel)?)
    }
}
