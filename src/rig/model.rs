//! The rig of one actor as the model stages left it: the kept Eq. 5 rig and its refinement
//! (`reduction.rig`), the captured (d1, d2, d3) (`reduction.params`), the alpha-shape bounds
//! (`bounds.bounds`, rebuilt exactly from the params and α as the evaluation does) and the
//! meshes (`capture.meshes` or `import.meshes`).

use std::fmt;
use std::str::FromStr;

use anyhow::{Context, Result, anyhow, bail};
use glam::DVec3;
use jawkit_geometry::{Mesh, Pose, se3};
use jawkit_model::rig::{RefinedRig, Rig};
use jawkit_model::{Bounds, Xi};
use jawkit_table::Batch;
use jawkit_tables::{bounds as bounds_table, meshes, rig as rig_table};

use crate::region::Region;

/// Which decoder of the rig turns d into a pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decoder {
    /// The paper's rig, Φ(d) = Φ1(d1) + Φ2(d2) + Φ3(d3) − 2 o (the evaluation's `final`).
    Eq5,
    /// Eq. 5 plus the residual decoder R(d) (the evaluation's `refined`): the same d and
    /// bounds, the most accurate of the two.
    Refined,
}

impl FromStr for Decoder {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "eq5" | "final" => Ok(Decoder::Eq5),
            "refined" => Ok(Decoder::Refined),
            _ => Err(format!(
                "`{s}` is not a rig decoder: use `refined` (the default) or `eq5`"
            )),
        }
    }
}

impl fmt::Display for Decoder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Decoder::Eq5 => "eq5",
            Decoder::Refined => "refined",
        })
    }
}

/// The tables the rig is read from (each the latest up-to-date output of its stage).
pub struct RigTables {
    /// `reduction.rig`.
    pub rig: Batch,
    /// `reduction.params`.
    pub params: Batch,
    /// `bounds.bounds`.
    pub bounds: Batch,
    /// The actor's `meshes`.
    pub meshes: Batch,
}

/// One actor's rig, ready to use.
#[derive(Clone, Debug)]
pub struct RigModel {
    /// The actor.
    pub actor: String,
    /// The kept seed's Eq. 5 rig.
    pub eq5: Rig,
    /// Its refined rig.
    pub refined: RefinedRig,
    /// Which of the two [`RigModel::xi`] uses.
    pub decoder: Decoder,
    /// The alpha-shape bounds of (d1, d2) and (d1, d3).
    pub bounds: Bounds,
    /// The same bounds for fast queries (the solvers').
    pub region: Region,
    /// The alpha radius they were built with.
    pub alpha: f64,
    /// Frames of the captured poses.
    pub frames: Vec<i64>,
    /// (d1, d2, d3) of every captured pose.
    pub captured: Vec<[f64; 3]>,
    /// Per parameter, the captured span (max − min; 1 where it is zero).
    pub span: [f64; 3],
    /// The mandible (the error metric's mesh), lower-teeth frame.
    pub mandible: Mesh,
    /// The fixed part: the skull where the capture has one, else the upper teeth (none for a
    /// pose-only actor), upper-teeth frame.
    pub skull: Option<Mesh>,
    /// The incisal point in the lower-teeth frame (the reduction's, from the rig table).
    pub incisal: DVec3,
}

fn parse_incisal(t: &Batch) -> Result<DVec3> {
    let text = jawkit_table::meta(t, "incisal")
        .ok_or_else(|| anyhow!("the rig table has no `incisal` metadata"))?;
    let v: [f64; 3] = serde_json::from_str(&text)
        .with_context(|| format!("the rig table's `incisal` metadata `{text}`"))?;
    Ok(DVec3::from_array(v))
}

/// The captured span of each parameter (1 where it is zero or not finite).
pub fn spans(d: &[[f64; 3]]) -> [f64; 3] {
    std::array::from_fn(|j| {
        let (lo, hi) = d
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), d| {
                (a.min(d[j]), b.max(d[j]))
            });
        let s = hi - lo;
        if s > 0.0 && s.is_finite() { s } else { 1.0 }
    })
}

impl RigModel {
    /// Reads the rig from its tables.
    pub fn from_tables(actor: &str, t: &RigTables, decoder: Decoder) -> Result<RigModel> {
        let rigs = rig_table::read(&t.rig)?;
        let kept = rigs.kept()?;
        let p = rig_table::read_params(&t.params)?;
        let b = bounds_table::read(&t.bounds)?;
        let mandible = meshes::read_metric(&t.meshes)?;
        let bounds = b.shapes(&p.d)?;
        let skull = meshes::read(&t.meshes, "skull")
            .or_else(|_| meshes::read(&t.meshes, "upper"))
            .ok();
        Ok(RigModel {
            actor: actor.to_string(),
            eq5: rigs.rigs[kept].rig.clone(),
            incisal: parse_incisal(&t.rig)?,
            refined: rigs.refined,
            decoder,
            region: Region::new(&bounds),
            bounds,
            alpha: b.alpha,
            span: spans(&p.d),
            frames: p.frames,
            captured: p.d,
            mandible,
            skull,
        })
    }

    /// The se(3) vector of the relative pose at `d` (no bounds check).
    pub fn xi(&self, d: [f64; 3]) -> Xi {
        match self.decoder {
            Decoder::Eq5 => self.eq5.decode(d),
            Decoder::Refined => self.refined.decode(d),
        }
    }

    /// The relative pose T(d) = exp(Φ(d)): lower-teeth frame to upper-teeth frame, mm.
    pub fn pose(&self, d: [f64; 3]) -> Pose {
        se3::exp(self.xi(d))
    }

    /// (d1, d2, d3) of a relative pose by the rig's encoder.
    pub fn encode(&self, t: &Pose) -> [f64; 3] {
        self.eq5.encode(&se3::log(t))
    }

    /// Fails, naming the value and the valid range, unless `d` is finite and within the
    /// bounds. `what` names where d came from (`--d`, `key 3`).
    pub fn check(&self, d: [f64; 3], what: &str) -> Result<()> {
        if let Some(j) = (0..3).find(|&j| !d[j].is_finite()) {
            bail!("{what}: d{} = {} is not a finite number", j + 1, d[j]);
        }
        if self.bounds.contains(d) {
            return Ok(());
        }
        let (lo, hi) = self.bounds.d1_range();
        if !(lo..=hi).contains(&d[0]) {
            bail!(
                "{what}: d1 = {} is outside the bounds (valid d1: {lo:.4} .. {hi:.4}, a fraction of the captured opening); give a value inside or add --clamp",
                d[0]
            );
        }
        let show = |r: Vec<(f64, f64)>| {
            let v: Vec<String> = r.iter().map(|(a, b)| format!("{a:.3} .. {b:.3}")).collect();
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        bail!(
            "{what}: d = ({}, {}, {}) is outside the bounds: at d1 = {} the valid d2 (mm left) are {} and the valid d3 (mm forwards) are {}; give a value inside or add --clamp",
            d[0],
            d[1],
            d[2],
            d[0],
            show(self.bounds.d2_range(d[0])),
            show(self.bounds.d3_range(d[0]))
        )
    }
}
