//! A content-addressed stage engine. It knows nothing of jaws.
//!
//! A workflow is a graph of [`Node`]s. Each node runs one [`Stage`] with its parameters and
//! its inputs bound to files, folders or other nodes' outputs. Outputs are artefacts stored by
//! the hash of their bytes (Parquet tables) or of their contents (folders).
//!
//! - **Keys.** A node's key is a BLAKE3 hash over the stage's name, its declared version, the
//!   fingerprint of the code it runs ([`Node::code`], components named by the caller), its
//!   canonical parameters and the content hashes of its keyed inputs ([`key`]).
//! - **Reruns.** A key that has a run record whose artefacts verify is not run again. Because keys
//!   hash *contents*, a stage that reruns and produces the same bytes leaves everything after it
//!   cached (early cutoff).
//! - **Items.** A stage may split its work into items ([`Context::items`]), each cached under its
//!   own key and recorded the moment it finishes, so a killed run resumes where it stopped.
//! - **Safety.** Every write is atomic (temporary file, fsync, rename); a record is written only
//!   after its artefacts; an artefact is re-hashed when used from the cache; one process at a time
//!   holds the store ([`lock`]).

pub mod graph;
pub mod hash;
mod key;
pub mod lock;
pub mod params;
pub mod progress;
pub mod run;
pub mod stage;
pub mod status;
pub mod store;

pub use graph::{Binding, Graph, Node, Source};
pub use hash::Hash;
pub use params::{Field, NoParams, ParamSet, ParamSpec, Params, Range};
pub use progress::Reporter;
pub use run::{Engine, NodeStatus, RunOptions, RunSummary};
pub use stage::{Context, InputSpec, Item, OutputKind, OutputSpec, Stage, StageSpec};
pub use status::{Staleness, explain, group_reasons, status};
pub use store::{ItemRan, Store};
