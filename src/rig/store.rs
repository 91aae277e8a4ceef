//! Finding an actor's latest rig in the content store.
//!
//! The rig is the output of two stages: `reduction` (`rig`, `params`) and `bounds` (`bounds`),
//! plus the meshes that `reduction` read (`capture.meshes`, or `import.meshes` of a pose-only
//! actor, found through the graph's binding). Each must be up to date, exactly as
//! `jawkit status` computes it: a run under the node's current key whose artefacts verify. The
//! tables are read from that run, so a stale or missing model is never used; the error says
//! which stage is stale and why, and names the `jawkit run` command that builds it.

use std::path::Path;

use anyhow::{Result, anyhow, bail};
use jawkit_engine::{Graph, Source, Staleness, Store, status::NodeState};
use jawkit_table::Batch;

use crate::model::{Decoder, RigModel, RigTables};

/// The `jawkit run` command that builds `actor`'s rig from `workflow` with the overrides
/// `sets` (`KEY=VALUE`).
pub fn build_command(workflow: &Path, sets: &[String], actor: &str) -> String {
    let sets: String = sets.iter().map(|s| format!(" --set {s}")).collect();
    format!(
        "jawkit run --workflow {}{sets} --actor {actor} --until bounds",
        workflow.display()
    )
}

/// Reads output `output` of the up-to-date run of `node` (`st` is `jawkit_engine::status`'s
/// answer); a stale or missing run is an error that names `hint`, the command that builds it.
pub fn table(
    store: &Store,
    st: &[NodeState],
    node: &str,
    output: &str,
    hint: &str,
) -> Result<Batch> {
    let s = st
        .iter()
        .find(|s| s.node == node)
        .ok_or_else(|| anyhow!("the workflow has no node `{node}`"))?;
    if let Staleness::Stale(why) = &s.state {
        if s.latest_key.is_none() {
            bail!("the rig is not built yet: `{node}` has never run; build it with `{hint}`");
        }
        bail!(
            "the rig is stale: `{node}` would rerun ({}); rebuild it with `{hint}`",
            why.join("; ")
        );
    }
    let rec = s
        .key
        .and_then(|k| store.run_record(&k))
        .ok_or_else(|| anyhow!("`{node}` has no run record; build it with `{hint}`"))?;
    let a = rec
        .outputs
        .get(output)
        .ok_or_else(|| anyhow!("`{node}`'s run has no output `{output}`; rebuild with `{hint}`"))?;
    jawkit_table::read_parquet(&store.artefact_path(a))
}

/// The node and output that `node`'s input `input` is bound to.
fn bound(graph: &Graph, node: &str, input: &str) -> Result<(String, String)> {
    let n = graph
        .node(node)
        .ok_or_else(|| anyhow!("the workflow has no node `{node}`"))?;
    match n.inputs.get(input).map(|b| &b.source) {
        Some(Source::Output { node, output }) => Ok((node.clone(), output.clone())),
        _ => bail!("`{node}`'s input `{input}` is not another stage's output"),
    }
}

/// Where a rig comes from: the workflow file and its overrides (named in the errors), and the
/// actor.
pub struct Origin<'a> {
    /// The workflow file.
    pub workflow: &'a Path,
    /// Its `--set KEY=VALUE` overrides.
    pub sets: &'a [String],
    /// The actor.
    pub actor: &'a str,
}

/// The latest up-to-date rig of an actor (module docs).
pub fn load(
    store: &Store,
    graph: &Graph,
    origin: &Origin<'_>,
    decoder: Decoder,
) -> Result<RigModel> {
    let (actor, workflow) = (origin.actor, origin.workflow);
    let red = format!("{actor}/reduction");
    if graph.node(&red).is_none() {
        let mut actors: Vec<&str> = graph
            .nodes()
            .iter()
            .filter(|n| n.stage_name() == "reduction")
            .map(|n| n.group.as_str())
            .collect();
        actors.dedup();
        bail!(
            "--actor {actor}: {} has no such actor with a rig (actors: {})",
            workflow.display(),
            actors.join(", ")
        );
    }
    let hint = build_command(workflow, origin.sets, actor);
    let st = jawkit_engine::status(store, graph)?;
    let (mesh_node, mesh_output) = bound(graph, &red, "meshes")?;
    let tables = RigTables {
        rig: table(store, &st, &red, "rig", &hint)?,
        params: table(store, &st, &red, "params", &hint)?,
        bounds: table(store, &st, &format!("{actor}/bounds"), "bounds", &hint)?,
        meshes: table(store, &st, &mesh_node, &mesh_output, &hint)?,
    };
    RigModel::from_tables(actor, &tables, decoder)
}
