//! jawkit-rig: the learned rig in use (paper §5; issue 11).
//!
//! The model stages leave each actor a three-parameter rig: d = (d1, d2, d3), the opening as a
//! fraction of the captured range and the incisal point's travel to the left and forwards in
//! mm, decoded to a relative jaw pose T(d) (lower-teeth frame to upper-teeth frame), valid
//! within the d1-dependent alpha-shape bounds. This crate puts it to work:
//!
//! - [`store`]: the actor's latest up-to-date rig from the content store (or a clear error that
//!   names the `jawkit run` command that builds it);
//! - [`model`]: the rig with its bounds and meshes, T(d), the bounds check;
//! - [`project`]: moving d onto the bounds (`--clamp`, the IK's projection), on [`region`]'s
//!   fast index of the bounds;
//! - [`ik`]: Eq. 10 by Gauss–Newton through the decoder and by the paper's dense sampling;
//! - [`validate`]: is a pose within the model, and how far from it;
//! - [`animate`] and [`glb`]: keyframes interpolated to per-frame poses, written as Parquet or
//!   as a glTF 2.0 binary with the mandible's animation;
//! - [`export`]: the rig as JSON for other tools (`docs/rig-export.md`);
//! - [`serve`]: the interactive three-slider viewer with drag IK and keyframes (`rig serve`);
//! - [`cmd`]: the `jawkit rig` commands' answers.

pub mod animate;
pub mod cmd;
pub mod export;
pub mod glb;
pub mod ik;
pub mod model;
pub mod project;
pub mod region;
pub mod serve;
pub mod store;
pub mod validate;

pub use model::{Decoder, RigModel};

use anyhow::Result;
use jawkit_geometry::Pose;
use jawkit_table::{Batch, TableBuilder};

/// The per-frame table of an animation: frame, t (s), d1, d2, d3 and the relative pose
/// (qw, qx, qy, qz, tx, ty, tz), the columns `rig validate` and a pose-only actor read.
pub fn frames_table(frames: &[animate::Frame], poses: &[Pose]) -> Result<Batch> {
    let g = |f: &dyn Fn(&Pose) -> f64| poses.iter().map(f).collect::<Vec<f64>>();
    let d = |j: usize| frames.iter().map(|f| f.d[j]).collect::<Vec<f64>>();
    TableBuilder::new()
        .i64("frame", frames.iter().map(|f| f.frame).collect())
        .f64("t", frames.iter().map(|f| f.t).collect())
        .f64("d1", d(0))
        .f64("d2", d(1))
        .f64("d3", d(2))
        .f64("qw", g(&|p| p.rotation.w))
        .f64("qx", g(&|p| p.rotation.x))
        .f64("qy", g(&|p| p.rotation.y))
        .f64("qz", g(&|p| p.rotation.z))
        .f64("tx", g(&|p| p.translation.x))
        .f64("ty", g(&|p| p.translation.y))
        .f64("tz", g(&|p| p.translation.z))
        .meta(
            "pose",
            "T = T_upper^-1 T_lower: lower-teeth frame to upper-teeth frame; mm",
        )
        .build()
}

#[cfg(test)]
pub(crate) mod testutil;
