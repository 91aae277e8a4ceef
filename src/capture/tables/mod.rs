//! The tables that the capture side writes and the stages before tracking read: the meshes, the
//! truth texts and the errors against the truth. They live here rather than in `jawkit-tables`
//! so that the capture, calibration and synchronisation stages need none of the model crates
//! (their code fingerprints, and so their keys, do not change with `jawkit-learn`);
//! `jawkit-tables` re-exports them beside the model side's tables.

pub mod meshes;
pub mod truth;
pub mod vs_truth;
