//! jawkit builds a person's jaw kinematics model from a multi-camera recording of their teeth,
//! after Yang, Marshak, Sýkora, Ramalingam and Kavan (2019).
//!
//! This crate is the command line and the pipeline's wiring; the work is done by the crates in
//! `src/*/` (see ARCHITECTURE.md). [`workflow`] reads `workflow.yaml`, [`pipeline`] turns it
//! into the engine's graph of [`stages`], and `jawkit_engine` runs what is stale.

pub mod bench;
pub mod cli;
pub mod fingerprint;
pub mod overlays;
pub mod pipeline;
#[path = "../stages/mod.rs"]
pub mod stages;
pub mod tracked;
pub mod workflow;
