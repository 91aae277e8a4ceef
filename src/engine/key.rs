//! Node keys and input resolution, shared by `run` and `status`.

use std::collections::BTreeMap;

use anyhow::{Context as _, Result, anyhow};

use crate::graph::{Node, Source};
use crate::hash::{Hash, KeyHasher};
use crate::stage::{InputKind, OutputKind, ResolvedInput};
use crate::store::{Artefact, Store, tree_hash};

/// The key of a node run: stage name, declared version, code fingerprint (every component's
/// name and hash, counted), canonical parameters, keyed input hashes.
pub(crate) fn node_key(
    node: &Node,
    params: &serde_json::Value,
    inputs: &BTreeMap<String, ResolvedInput>,
) -> Hash {
    let spec = node.stage.spec();
    let mut h = KeyHasher::new("jawkit-engine/node/2");
    h.str(spec.name).part(&spec.version.to_le_bytes());
    h.part(&(node.code.len() as u64).to_le_bytes());
    for (component, hash) in &node.code {
        h.str(component).hash(hash);
    }
    h.str(&canonical(params));
    for (name, i) in inputs {
        if let Some(ih) = &i.hash {
            h.str(name).hash(ih);
        }
    }
    h.finish()
}

/// JSON with sorted object keys and no whitespace (serde_json's map is ordered).
pub fn canonical(v: &serde_json::Value) -> String {
    serde_json::to_string(v).expect("JSON values always serialise")
}

/// Resolves a node's inputs given the outputs of the nodes already done.
/// `Ok(None)` means an upstream node has no outputs yet (it failed, or is stale in `status`).
pub(crate) fn resolve_inputs(
    store: &Store,
    node: &Node,
    done: &BTreeMap<String, BTreeMap<String, Artefact>>,
) -> Result<Result<BTreeMap<String, ResolvedInput>, String>> {
    let mut out = BTreeMap::new();
    for (name, b) in &node.inputs {
        let r = match &b.source {
            Source::Output { node: up, output } => {
                let Some(outs) = done.get(up) else {
                    return Ok(Err(up.clone()));
                };
                let a = outs
                    .get(output)
                    .ok_or_else(|| anyhow!("node `{up}` did not produce output `{output}`"))?;
                ResolvedInput {
                    hash: b.keyed.then_some(a.hash),
                    content_hash: a.hash,
                    path: store.artefact_path(a),
                    kind: match a.kind {
                        OutputKind::Table => InputKind::Table,
                        OutputKind::Folder => InputKind::Folder,
                    },
                    tree: None,
                    stored: true,
                }
            }
            Source::External(p) => {
                let md = std::fs::metadata(p).with_context(|| {
                    format!(
                        "node `{}`: input `{name}`: {} does not exist",
                        node.id,
                        p.display()
                    )
                })?;
                let (kind, content, tree) = if !b.keyed {
                    let kind = if md.is_dir() {
                        InputKind::Folder
                    } else {
                        InputKind::File
                    };
                    (kind, Hash::of_bytes(p.to_string_lossy().as_bytes()), None)
                } else if md.is_dir() {
                    let tree = store.external_tree(p)?;
                    (InputKind::Folder, tree_hash(&tree), Some(tree))
                } else {
                    (InputKind::File, store.file_hash(p)?, None)
                };
                ResolvedInput {
                    hash: b.keyed.then_some(content),
                    content_hash: content,
                    path: p.clone(),
                    kind,
                    tree,
                    stored: false,
                }
            }
        };
        out.insert(name.clone(), r);
    }
    Ok(Ok(out))
}
