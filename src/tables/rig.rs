//! `rig` and `params` (written by `reduction`).
//!
//! `rig`: one row per network set: seed, kept, kind (`eq5` for every seed's Eq. 5 rig,
//! `refined` for the kept seed's refined rig) and the JSON weights; the incisal point as
//! metadata. `params`: frame, d1 (fraction of the captured opening), d2, d3 (mm of incisal
//! travel left and forwards) of every captured pose under the kept rig.

use anyhow::{Result, anyhow};
use glam::DVec3;
use jawkit_model::rig::{RefinedParams, RefinedRig, Rig, RigParams};
use jawkit_table::{Batch, TableBuilder, col_bool, col_f64, col_i64, col_str};

/// One Eq. 5 rig.
#[derive(Clone, Debug)]
pub struct RigRow {
    /// The seed of its k = 5 network.
    pub seed: u64,
    /// Whether it is the kept rig.
    pub kept: bool,
    /// The rig.
    pub rig: Rig,
}

/// What the rig table holds.
#[derive(Clone, Debug)]
pub struct Rigs {
    /// Every seed's Eq. 5 rig.
    pub rigs: Vec<RigRow>,
    /// The refined rig of the kept seed.
    pub refined: RefinedRig,
}

impl Rigs {
    /// The index of the kept rig.
    pub fn kept(&self) -> Result<usize> {
        self.rigs
            .iter()
            .position(|r| r.kept)
            .ok_or_else(|| anyhow!("the rig table has no kept rig"))
    }
}

/// Writes the rig table: the Eq. 5 rigs, then the refined rig under the kept seed.
pub fn write(rigs: &[RigRow], refined: &RefinedRig, incisal: DVec3) -> Result<Batch> {
    let kept = rigs
        .iter()
        .find(|r| r.kept)
        .ok_or_else(|| anyhow!("no kept rig to write"))?;
    let mut seeds: Vec<i64> = rigs.iter().map(|r| r.seed as i64).collect();
    let mut kept_col: Vec<bool> = rigs.iter().map(|r| r.kept).collect();
    let mut kinds: Vec<&str> = vec!["eq5"; rigs.len()];
    let mut params: Vec<String> = rigs
        .iter()
        .map(|r| serde_json::to_string(&r.rig.to_params()))
        .collect::<Result<_, _>>()?;
    seeds.push(kept.seed as i64);
    kept_col.push(true);
    kinds.push("refined");
    params.push(serde_json::to_string(&refined.to_params())?);
    TableBuilder::new()
        .i64("seed", seeds)
        .bool("kept", kept_col)
        .str("kind", &kinds)
        .str("params", &params)
        .meta("incisal", &format!("{:?}", incisal.to_array()))
        .build()
}

/// Reads the rig table: every Eq. 5 rig and the refined rig of the kept seed.
pub fn read(t: &Batch) -> Result<Rigs> {
    let seed = col_i64(t, "seed")?;
    let kept = col_bool(t, "kept")?;
    let kind = col_str(t, "kind")?;
    let params = col_str(t, "params")?;
    let mut rigs = Vec::new();
    let mut refined = None;
    for i in 0..seed.len() {
        if kind[i] == "refined" {
            let p: RefinedParams =
                serde_json::from_str(&params[i]).map_err(|e| anyhow!("rig row {i}: {e}"))?;
            refined = Some(RefinedRig::from_params(&p)?);
        } else {
            let p: RigParams =
                serde_json::from_str(&params[i]).map_err(|e| anyhow!("rig row {i}: {e}"))?;
            rigs.push(RigRow {
                seed: seed[i] as u64,
                kept: kept[i],
                rig: Rig::from_params(&p)?,
            });
        }
    }
    Ok(Rigs {
        rigs,
        refined: refined.ok_or_else(|| anyhow!("the rig table has no refined rig"))?,
    })
}

/// The rig parameters of the captured poses.
#[derive(Clone, Debug, PartialEq)]
pub struct RigParamsTable {
    /// Frame numbers.
    pub frames: Vec<i64>,
    /// (d1, d2, d3) per frame.
    pub d: Vec<[f64; 3]>,
}

/// Writes the `params` table.
pub fn write_params(frames: &[i64], d: &[[f64; 3]]) -> Result<Batch> {
    TableBuilder::new()
        .i64("frame", frames.to_vec())
        .f64("d1", d.iter().map(|d| d[0]).collect())
        .f64("d2", d.iter().map(|d| d[1]).collect())
        .f64("d3", d.iter().map(|d| d[2]).collect())
        .meta("units", "d1: fraction of the captured opening (0 closed, 1 widest); d2: mm of incisal travel towards the actor's left; d3: mm of incisal travel forwards; d2 = d3 = 0 at the rest pose")
        .build()
}

/// Reads the `params` table.
pub fn read_params(t: &Batch) -> Result<RigParamsTable> {
    let frames = col_i64(t, "frame")?;
    let (a, b, c) = (col_f64(t, "d1")?, col_f64(t, "d2")?, col_f64(t, "d3")?);
    Ok(RigParamsTable {
        frames,
        d: (0..a.len()).map(|i| [a[i], b[i], c[i]]).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_round_trip() {
        let d = vec![[0.0, 1.0, -2.0], [0.5, 0.25, 3.0]];
        let back = read_params(&write_params(&[1, 2], &d).unwrap()).unwrap();
        assert_eq!(back.frames, [1, 2]);
        assert_eq!(back.d, d);
    }
}
