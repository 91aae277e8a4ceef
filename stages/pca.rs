//! `pca`: the PCA baseline on the se(3) vectors (paper §3.2.1).
//!
//! Reads: `se3`. Writes: `pca`, one row for the mean and one per component (`pc1`..`pc6`), with
//! the six values (wx..vz), the raw singular value σ of the centred n × 6 data matrix and the
//! standard deviation σ/√(n − 1) along the component. The paper lists 10.38, 0.73, 0.44, 0.34,
//! 0.25, 0.07 without saying which normalisation; the report shows both. Work: `jawkit_learn::Pca`.

use anyhow::{Result, anyhow};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_learn::Pca;

/// The stage.
pub struct PcaStage;

static SPEC: StageSpec = StageSpec {
    name: "pca",
    version: 2,
    doc: "the PCA baseline on the se(3) vectors: mean, six components, singular values",
    inputs: &[InputSpec {
        name: "se3",
        doc: "se(3) vectors",
        optional: false,
    }],
    params: Params::NONE,
    outputs: &[OutputSpec {
        name: "pca",
        kind: OutputKind::Table,
        doc: "rows mean, pc1..pc6: wx..vz, singular_value (raw), std (sigma/sqrt(n-1))",
    }],
};

impl Stage for PcaStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let xs = jawkit_tables::se3::read(&cx.read_table("se3")?)?.xs;
        let p = Pca::fit(&xs).map_err(|e| anyhow!("PCA of the se(3) vectors: {e}"))?;
        cx.note(&format!(
            "singular values {:?}",
            p.singular_values
                .iter()
                .map(|v| (v * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        ));
        cx.write_table("pca", &jawkit_tables::pca::write(&p)?)
    }
}
