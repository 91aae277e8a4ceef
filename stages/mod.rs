//! The pipeline's stages, one file each. A stage file declares what the stage reads, which
//! parameters it takes and what it writes, and calls into the crates under `src/` for the work.
//! [`crate::pipeline`] wires them into a graph per actor.

use std::sync::Arc;

use jawkit_engine::Stage;

pub mod bounds;
pub mod calibration;
pub mod capture;
pub mod compare;
pub mod evaluation;
pub mod import;
pub mod log;
pub mod nlpca;
pub mod pca;
pub mod reduction;
pub mod relative;
pub mod report;
pub mod simulate;
pub mod synchronisation;
pub mod tracking;

/// Every stage, in pipeline order.
pub fn all() -> Vec<Arc<dyn Stage>> {
    vec![
        Arc::new(simulate::Simulate),
        Arc::new(capture::CaptureStage),
        Arc::new(calibration::Calibration),
        Arc::new(synchronisation::Synchronisation),
        Arc::new(tracking::Tracking),
        Arc::new(import::Import),
        Arc::new(relative::Relative),
        Arc::new(log::Log),
        Arc::new(pca::PcaStage),
        Arc::new(nlpca::NlpcaStage),
        Arc::new(reduction::Reduction),
        Arc::new(bounds::Bounds),
        Arc::new(evaluation::Evaluation),
        Arc::new(report::Report),
        Arc::new(compare::Compare),
    ]
}

/// The error of a stage that a later issue fills.
pub(crate) fn not_implemented(stage: &str, issue: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "stage `{stage}` is not implemented yet ({issue}); for a synthetic actor set `poses: truth` in workflow.yaml to skip it"
    )
}

/// One text column of `capture.truth` (e.g. `cameras_yaml`), or an empty string when the
/// optional `truth` input is not bound or the capture has no truth (a real capture).
pub(crate) fn truth_text(cx: &jawkit_engine::Context<'_>, column: &str) -> anyhow::Result<String> {
    if !cx.has_input("truth") {
        return Ok(String::new());
    }
    Ok(jawkit_table::col_str(&cx.read_table("truth")?, column)?.swap_remove(0))
}
