//! `pca`: the PCA baseline on the se(3) vectors (paper §3.2.1).
//!
//! Reads: `se3`. Writes: `pca`, one row for the mean and one per component (`pc1`..`pc6`), with
//! the six values (wx..vz), the raw singular value σ of the centred n × 6 data matrix and the
//! standard deviation σ/√(n − 1) along the component. The paper lists 10.38, 0.73, 0.44, 0.34,
//! 0.25, 0.07 without saying which normalisation; the report shows both. Work: `jawkit_learn::Pca`.

use anyhow::{Result, anyhow};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Stage, StageSpec};
use jawkit_learn::Pca;
use jawkit_table::{Batch, TableBuilder, col_f64, col_str};

use super::log::SE3_COLUMNS;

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
    params: &[],
    outputs: &[OutputSpec {
        name: "pca",
        kind: OutputKind::Table,
        doc: "rows mean, pc1..pc6: wx..vz, singular_value (raw), std (sigma/sqrt(n-1))",
    }],
};

/// Writes a PCA model as a table.
pub(crate) fn pca_table(p: &Pca) -> Result<Batch> {
    let mut names = vec!["mean".to_string()];
    let mut rows = vec![p.mean.clone()];
    let mut sv = vec![f64::NAN];
    let mut sd = vec![f64::NAN];
    let stds = p.standard_deviations();
    for (i, c) in p.components.iter().enumerate() {
        names.push(format!("pc{}", i + 1));
        rows.push(c.clone());
        sv.push(p.singular_values[i]);
        sd.push(stds[i]);
    }
    let mut b = TableBuilder::new().str("row", &names);
    for (j, c) in SE3_COLUMNS.iter().enumerate() {
        b = b.f64(c, rows.iter().map(|r| r[j]).collect());
    }
    b.f64("singular_value", sv)
        .f64("std", sd)
        .meta("samples", &p.samples.to_string())
        .meta(
            "normalisation",
            "singular_value: raw sigma of the centred n x 6 matrix; std: sigma / sqrt(n - 1)",
        )
        .build()
}

/// Reads a PCA table back.
pub(crate) fn read_pca(t: &Batch) -> Result<Pca> {
    let names = col_str(t, "row")?;
    let cols: Vec<Vec<f64>> = SE3_COLUMNS
        .iter()
        .map(|c| col_f64(t, c))
        .collect::<Result<_>>()?;
    let sv = col_f64(t, "singular_value")?;
    let sd = col_f64(t, "std")?;
    let samples: usize = jawkit_table::meta(t, "samples")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| anyhow!("pca table: no `samples` metadata"))?;
    let row = |i: usize| (0..6).map(|j| cols[j][i]).collect::<Vec<f64>>();
    let mut p = Pca {
        mean: vec![],
        components: vec![],
        singular_values: vec![],
        explained_variance: vec![],
        samples,
    };
    for (i, n) in names.iter().enumerate() {
        if n == "mean" {
            p.mean = row(i);
        } else {
            p.components.push(row(i));
            p.singular_values.push(sv[i]);
            p.explained_variance.push(sd[i] * sd[i]);
        }
    }
    Ok(p)
}

impl Stage for PcaStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let (_, xs) = super::log::read_se3(&cx.read_table("se3")?)?;
        let p = Pca::fit(&xs).map_err(|e| anyhow!("PCA of the se(3) vectors: {e}"))?;
        cx.note(&format!(
            "singular values {:?}",
            p.singular_values
                .iter()
                .map(|v| (v * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        ));
        cx.write_table("pca", &pca_table(&p)?)
    }
}
