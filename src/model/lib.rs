//! jawkit-model: the jaw-specific maths of the kinematics model (Yang et al. 2019, §3.1–3.2, §5).
//!
//! The generic learning pieces (PCA, hierarchical NLPCA, alpha shapes) live in `jawkit_learn`;
//! this crate knows what a jaw pose is and puts them together the way the paper does:
//!
//! - [`poses`]: relative poses T = T_upper⁻¹ T_lower (Eq. 1–3) and the pose-file readers of
//!   pose-only actors (Parquet rows or se(3) text), with errors that name the line.
//! - [`metric`]: the paper's error metric (largest mandible-vertex distance, mm) and
//!   `{mean, max}` statistics, plus an exact pruned nearest-pose search for Fig. 13.
//! - [`training`]: the NLPCA trainings of the stage: ν chosen on held-out frames, k = 1..6,
//!   several seeds, the kept model chosen by training error (never by test error).
//! - [`rig`]: the D23/D45 reduction to the three-parameter rig of Eq. 5, sign orientation of
//!   (d1, d2, d3), and the refined rig that adds the parts' interaction.
//! - [`bounds`]: d1-dependent bounds of d2 and d3 from alpha shapes (Fig. 7) and sampling.
//! - [`anatomy`]: condyle paths of a mode and their gap to the eminence (Fig. 5 as a number).
//!
//! Units: rotations in radians, translations in mm; se(3) vectors are (ω, v). The rig
//! parameters are d1, a fraction of the captured opening, and d2, d3, millimetres of incisal
//! travel to the left and forwards (see [`rig`]).

pub mod anatomy;
pub mod bounds;
pub mod metric;
pub mod poses;
pub mod rig;
pub mod training;

pub use bounds::Bounds;
pub use metric::Stats;
pub use rig::{RefinedRig, Rig};

/// An se(3) vector (ωx, ωy, ωz, vx, vy, vz): rotation in radians, then translation in mm.
pub type Xi = [f64; 6];

#[cfg(test)]
pub(crate) mod testutil;
