//! `pca` (written by `pca`): rows `mean`, `pc1..pc6` with the six se(3) columns, the raw
//! singular value and std = σ / √(n − 1) of each component (NaN on the mean row), and the
//! number of samples as metadata.

use anyhow::{Result, anyhow};
use jawkit_learn::Pca;
use jawkit_table::{Batch, TableBuilder, col_f64, col_str};

use crate::se3::COLUMNS;

/// What the table holds: the model and the standard deviations as written.
#[derive(Clone, Debug)]
pub struct PcaTable {
    /// The model (explained variances are std²).
    pub pca: Pca,
    /// σ / √(n − 1) of each component, as written.
    pub stds: Vec<f64>,
}

/// Writes the table.
pub fn write(p: &Pca) -> Result<Batch> {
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
    for (j, c) in COLUMNS.iter().enumerate() {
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

/// Reads the table.
pub fn read(t: &Batch) -> Result<PcaTable> {
    let names = col_str(t, "row")?;
    let cols: Vec<Vec<f64>> = COLUMNS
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
    let mut stds = Vec::new();
    for (i, n) in names.iter().enumerate() {
        if n == "mean" {
            p.mean = row(i);
        } else {
            p.components.push(row(i));
            p.singular_values.push(sv[i]);
            p.explained_variance.push(sd[i] * sd[i]);
            stds.push(sd[i]);
        }
    }
    Ok(PcaTable { pca: p, stds })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let xs: Vec<[f64; 6]> = (0..20)
            .map(|i| {
                let t = i as f64;
                [t.sin(), t.cos(), 0.1 * t, t * t * 0.01, -t, 0.5 * t.sin()]
            })
            .collect();
        let p = Pca::fit(&xs).unwrap();
        let back = read(&write(&p).unwrap()).unwrap();
        assert_eq!(back.pca.mean, p.mean);
        assert_eq!(back.pca.components, p.components);
        assert_eq!(back.pca.singular_values, p.singular_values);
        assert_eq!(back.pca.samples, 20);
        assert_eq!(back.stds, p.standard_deviations());
    }
}
