//! `tracking`: per frame, the upper and lower teeth poses fitted to the masks by silhouette rendering.
//!
//! Declared now so that workflows and `jawkit status` know it; the tracking issue implements it.

use anyhow::Result;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};

/// The stage.
pub struct TrackingStage;

static SPEC: StageSpec = StageSpec {
    name: "tracking",
    version: 1,
    doc: "per frame, the upper and lower teeth poses fitted to the masks by silhouette rendering",
    inputs: &[
        InputSpec {
            name: "mask_files",
            doc: "capture.mask_files",
            optional: false,
        },
        InputSpec {
            name: "meshes",
            doc: "capture.meshes",
            optional: false,
        },
        InputSpec {
            name: "init",
            doc: "capture.init",
            optional: false,
        },
        InputSpec {
            name: "cameras",
            doc: "calibration.cameras",
            optional: false,
        },
        InputSpec {
            name: "offsets",
            doc: "synchronisation.offsets",
            optional: false,
        },
        InputSpec {
            name: "folder",
            doc: "the capture folder (location only)",
            optional: false,
        },
    ],
    params: Params::NONE,
    outputs: &[OutputSpec {
        name: "poses",
        kind: OutputKind::Table,
        doc: "T_world_from_mesh per frame and jaw",
    }],
};

impl Stage for TrackingStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, _cx: &mut Context<'_>) -> Result<()> {
        Err(anyhow::anyhow!(
            "stage `tracking` is not implemented yet (the tracking issue); for a synthetic actor set `poses: truth` in workflow.yaml to skip it"
        ))
    }
}
