//! The code fingerprint of every stage, computed by `build.rs` and compiled in (README, "What a
//! key tracks"): for each stage, the components of the code it runs (its module under `stages/`,
//! the root modules every stage shares, the workspace crates it depends on, `Cargo.lock`, the
//! workspace manifest and the compiler) with the BLAKE3 hash of each. `pipeline::Builder::node`
//! attaches it to every node, so that a change to any of them reruns the stage.

use jawkit_engine::Hash;

mod generated {
    include!(concat!(env!("OUT_DIR"), "/code_fingerprint.rs"));
}

pub use generated::Components;

/// The stages that have a fingerprint, with their components.
pub fn table() -> impl Iterator<Item = (&'static str, Components)> {
    generated::STAGES.iter().copied()
}

/// Every file the fingerprint read when this build was made (path relative to the workspace
/// root, BLAKE3 of its bytes): what a test compares with the files on disk to know that this
/// build is of them (`tests/code_fingerprint_e2e.rs`).
pub fn sources() -> impl Iterator<Item = (&'static str, Hash)> {
    generated::SOURCES.iter().map(|(p, h)| (*p, Hash(*h)))
}

/// The code fingerprint of `stage`, as the engine's [`jawkit_engine::Node::with_code`] takes it.
///
/// # Panics
/// If build.rs found no stage of that name: every stage of `stages::all()` has one (a test
/// checks), so this is a build bug and must not give a node an empty fingerprint.
pub fn of(stage: &str) -> Vec<(String, Hash)> {
    let (_, comps) = table().find(|(s, _)| *s == stage).unwrap_or_else(|| {
        panic!(
            "stage `{stage}` has no code fingerprint: build.rs found no `StageSpec {{ name: \"{stage}\", … }}` under stages/"
        )
    });
    comps
        .iter()
        .map(|(c, h)| (c.to_string(), Hash(*h)))
        .collect()
}
