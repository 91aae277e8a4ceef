//! The pipeline's tables. Each module owns one table (or one family of tables written by the
//! same stage): its schema, its writer and its reader, so that a stage reads and writes typed
//! rows and no stage needs another stage's code to read what that stage wrote.
//!
//! | module | table(s) | written by | read by |
//! |---|---|---|---|
//! | [`meshes`] | `meshes` | capture, import | nlpca, reduction, evaluation |
//! | [`truth`] | `truth` | capture | calibration, synchronisation, nlpca, reduction, evaluation |
//! | [`relative`] | `relative`, and world poses (`truth_poses`, `tracking.poses`) read as relative | relative, import | log, evaluation |
//! | [`se3`] | `se3` | log | pca, nlpca, reduction, evaluation |
//! | [`pca`] | `pca` | pca | evaluation, report |
//! | [`models`] | `models`, `nu_selection` | nlpca | reduction, evaluation, report |
//! | [`rig`] | `rig`, `params` | reduction | bounds, evaluation, report |
//! | [`bounds`] | `bounds` | bounds | evaluation, report |
//! | [`cameras`] | `calibration.cameras`, `synchronisation.offsets` (readers only) | calibration, synchronisation | tracking, `jawkit bench tracking` |
//! | [`evaluation`] | `errors`, `synthesis`, `paths`, `figure_poses`, `metrics` | evaluation | report, compare |
//! | [`tracking`] | `tracking.poses` (and its per-frame item results), `tracking.frames` | tracking | relative (as world poses), tracking_truth, report |
//! | [`tracking_truth`] | `tracking_truth.frames`, `tracking_truth.summary` | tracking_truth | report |
//! | [`vs_truth`] | `calibration.vs_truth`, `synchronisation.vs_truth` | calibration, synchronisation | report |

pub mod bounds;
pub mod cameras;
pub mod evaluation;
pub mod models;
pub mod pca;
pub mod relative;
pub mod rig;
pub mod se3;
pub mod tracking;
pub mod tracking_truth;

pub use jawkit_capture::tables::{meshes, truth, vs_truth};
pub use jawkit_table::Batch;
