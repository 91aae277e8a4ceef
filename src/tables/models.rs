//! `models` and `nu_selection` (written by `nlpca`).
//!
//! `models`: one row per trained network: set (`all`, or `opening` for the opening passage's
//! NLPCA-1), k, seed, ν, kept, objective, hierarchical error, iterations, the rotation lever
//! (mm per radian) and the weights as JSON `jawkit_learn::NlpcaWeights`.
//! `nu_selection`: k, ν, held-out and training mean error (mm), chosen (per k).

use anyhow::{Result, anyhow};
use jawkit_learn::Nlpca;
use jawkit_model::training::{NuScore, Trained};
use jawkit_table::{Batch, TableBuilder, col_bool, col_f64, col_i64, col_str};

/// The set of the networks trained on all frames.
pub const ALL: &str = "all";
/// The set of the opening passage's NLPCA-1.
pub const OPENING: &str = "opening";
/// The set of the rig's networks where they are trained apart from `all` (a chained plan).
pub const RIG: &str = "rig";

/// The networks the rig is reduced from: set `rig` where there is one, else the k-component
/// networks of set `all` (every seed).
pub fn for_rig(rows: &[ModelRow], k: usize) -> Vec<&ModelRow> {
    let set = if rows.iter().any(|r| r.set == RIG) {
        RIG
    } else {
        ALL
    };
    rows.iter().filter(|r| r.set == set && r.k == k).collect()
}

/// One row of the models table.
#[derive(Clone, Debug)]
pub struct ModelRow {
    /// `all` or `opening`.
    pub set: String,
    /// Components.
    pub k: usize,
    /// Training seed.
    pub seed: u64,
    /// Weight decay.
    pub nu: f64,
    /// Whether it is the kept network of its set and k.
    pub kept: bool,
    /// The training objective.
    pub objective: f64,
    /// The rotation lever (mm per radian) the model was trained with.
    pub lever_mm: f64,
    /// The network.
    pub model: Nlpca,
}

/// Writes the models table: each trained network with its set, all with one rotation lever.
pub fn write(rows: &[(String, Trained)], lever: f64) -> Result<Batch> {
    let g = |f: &dyn Fn(&Trained) -> f64| rows.iter().map(|(_, t)| f(t)).collect::<Vec<f64>>();
    let params: Vec<String> = rows
        .iter()
        .map(|(_, t)| serde_json::to_string(&t.model.to_params()))
        .collect::<Result<_, _>>()?;
    TableBuilder::new()
        .str(
            "set",
            &rows.iter().map(|r| r.0.as_str()).collect::<Vec<_>>(),
        )
        .i64("k", rows.iter().map(|(_, t)| t.k as i64).collect())
        .i64("seed", rows.iter().map(|(_, t)| t.seed as i64).collect())
        .f64("nu", g(&|t| t.nu))
        .bool("kept", rows.iter().map(|(_, t)| t.kept).collect())
        .f64("objective", g(&|t| t.model.report.objective))
        .f64(
            "hierarchical_error",
            g(&|t| t.model.report.hierarchical_error),
        )
        .i64(
            "iterations",
            rows.iter()
                .map(|(_, t)| t.model.report.iterations as i64)
                .collect(),
        )
        .f64("lever_mm", vec![lever; rows.len()])
        .str("params", &params)
        .build()
}

/// Reads the models table.
pub fn read(t: &Batch) -> Result<Vec<ModelRow>> {
    let set = col_str(t, "set")?;
    let k = col_i64(t, "k")?;
    let seed = col_i64(t, "seed")?;
    let kept = col_bool(t, "kept")?;
    let nu = col_f64(t, "nu")?;
    let objective = col_f64(t, "objective")?;
    let params = col_str(t, "params")?;
    let lever = col_f64(t, "lever_mm")?;
    (0..k.len())
        .map(|i| {
            let p: jawkit_learn::NlpcaWeights = serde_json::from_str(&params[i])
                .map_err(|e| anyhow!("models row {i}: weights JSON: {e}"))?;
            Ok(ModelRow {
                set: set[i].clone(),
                k: k[i] as usize,
                seed: seed[i] as u64,
                nu: nu[i],
                kept: kept[i],
                objective: objective[i],
                lever_mm: lever[i],
                model: Nlpca::from_params(&p).map_err(|e| anyhow!("models row {i}: {e}"))?,
            })
        })
        .collect()
}

/// The kept model of a set and k.
pub fn kept<'a>(rows: &'a [ModelRow], set: &str, k: usize) -> Result<&'a ModelRow> {
    rows.iter()
        .find(|r| r.set == set && r.k == k && r.kept)
        .ok_or_else(|| anyhow!("the nlpca models have no kept k = {k} model of set `{set}`"))
}

/// One row of `nu_selection`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NuRow {
    /// The number of components the candidate was scored at.
    pub k: usize,
    /// The candidate ν.
    pub nu: f64,
    /// Mean held-out error (mm).
    pub heldout: f64,
    /// Mean training error (mm).
    pub train: f64,
    /// Whether it was chosen (for its k).
    pub chosen: bool,
}

/// Writes `nu_selection`: each candidate's scores at each k it was scored at, `chosen` where
/// it won that k.
pub fn write_nu(scores: &[NuScore]) -> Result<Batch> {
    TableBuilder::new()
        .i64("k", scores.iter().map(|s| s.k as i64).collect())
        .f64("nu", scores.iter().map(|s| s.nu).collect())
        .f64("heldout", scores.iter().map(|s| s.heldout).collect())
        .f64("train", scores.iter().map(|s| s.train).collect())
        .bool("chosen", scores.iter().map(|s| s.chosen).collect())
        .build()
}

/// Reads `nu_selection`.
pub fn read_nu(t: &Batch) -> Result<Vec<NuRow>> {
    let (k, nu, h, tr, c) = (
        col_i64(t, "k")?,
        col_f64(t, "nu")?,
        col_f64(t, "heldout")?,
        col_f64(t, "train")?,
        col_bool(t, "chosen")?,
    );
    Ok((0..nu.len())
        .map(|i| NuRow {
            k: k[i] as usize,
            nu: nu[i],
            heldout: h[i],
            train: tr[i],
            chosen: c[i],
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nu_selection_round_trips_and_marks_the_chosen() {
        let s = [
            NuScore {
                k: 4,
                nu: 0.01,
                chosen: false,
                heldout: 1.5,
                train: 1.0,
            },
            NuScore {
                k: 5,
                nu: 0.001,
                chosen: true,
                heldout: 1.2,
                train: 0.9,
            },
        ];
        let r = read_nu(&write_nu(&s).unwrap()).unwrap();
        assert_eq!(r.len(), 2);
        assert!(!r[0].chosen && r[1].chosen);
        assert_eq!((r[0].k, r[1].k), (4, 5));
        assert_eq!((r[1].heldout, r[1].train), (1.2, 0.9));
    }
}
