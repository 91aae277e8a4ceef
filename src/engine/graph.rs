//! The workflow graph: nodes, what their inputs are bound to, and the order to run them in.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Result, bail};

use crate::hash::Hash;
use crate::stage::Stage;

/// Where an input comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// An output of another node of the graph.
    Output {
        /// The producing node's id.
        node: String,
        /// The output's name in the producing stage's spec.
        output: String,
    },
    /// A file or folder outside the store (a capture folder, a user's pose file).
    External(PathBuf),
}

/// An input binding. A *keyed* input's content hash enters the node's key; an unkeyed one is a
/// location only (the node still runs after its producer, but does not rerun when it changes).
#[derive(Clone, Debug, PartialEq)]
pub struct Binding {
    /// Where the input comes from.
    pub source: Source,
    /// Whether its content hash enters the key.
    pub keyed: bool,
}

impl Binding {
    /// A keyed binding to another node's output.
    pub fn output(node: &str, output: &str) -> Self {
        Binding {
            source: Source::Output {
                node: node.into(),
                output: output.into(),
            },
            keyed: true,
        }
    }

    /// A keyed binding to an external file or folder.
    pub fn external(path: impl Into<PathBuf>) -> Self {
        Binding {
            source: Source::External(path.into()),
            keyed: true,
        }
    }

    /// The same binding, as a location only.
    pub fn unkeyed(mut self) -> Self {
        self.keyed = false;
        self
    }
}

/// One stage run in the graph.
#[derive(Clone)]
pub struct Node {
    /// Unique id, e.g. `"actor-a/pca"`.
    pub id: String,
    /// A group label for display (jawkit uses the actor's name).
    pub group: String,
    /// The stage it runs.
    pub stage: Arc<dyn Stage>,
    /// Parameters given by the user; the stage's declared defaults fill the rest.
    pub params: serde_json::Map<String, serde_json::Value>,
    /// Input name (as declared by the stage) → binding.
    pub inputs: BTreeMap<String, Binding>,
    /// The fingerprint of the code the stage runs: component name (a source file, a library,
    /// the lock file, the compiler; whatever the caller tracks) → the hash of its contents.
    /// Part of the key and of the run record, so that a changed component reruns the node and
    /// `status` names it. The engine attaches no meaning to the names.
    pub code: BTreeMap<String, Hash>,
}

impl Node {
    /// A node with no parameters or inputs yet.
    pub fn new(group: &str, stage: Arc<dyn Stage>) -> Self {
        Node {
            id: format!("{group}/{}", stage.spec().name),
            group: group.to_string(),
            stage,
            params: Default::default(),
            inputs: BTreeMap::new(),
            code: BTreeMap::new(),
        }
    }

    /// Sets the code fingerprint ([`Node::code`]); a component named twice keeps the last hash.
    pub fn with_code(mut self, code: impl IntoIterator<Item = (String, Hash)>) -> Self {
        self.code = code.into_iter().collect();
        self
    }

    /// Binds an input.
    pub fn input(mut self, name: &str, b: Binding) -> Self {
        self.inputs.insert(name.to_string(), b);
        self
    }

    /// Sets the user parameters.
    pub fn with_params(mut self, p: serde_json::Map<String, serde_json::Value>) -> Self {
        self.params = p;
        self
    }

    /// The stage name.
    pub fn stage_name(&self) -> &'static str {
        self.stage.spec().name
    }

    /// The parameters with the stage's defaults filled in, checked against the stage's
    /// parameter struct: an unknown name, a wrong type or an out-of-range value is an error
    /// that names the key and its range.
    pub fn resolved_params(&self) -> Result<serde_json::Value> {
        let spec = self.stage.spec();
        let mut out = serde_json::Map::new();
        for p in spec.declared_params() {
            out.insert(p.name.to_string(), p.default);
        }
        for (k, v) in &self.params {
            if !out.contains_key(k) {
                let known: Vec<&str> = spec.declared_params().iter().map(|p| p.name).collect();
                bail!(
                    "params.{}.{k} is not a parameter of stage `{}` (its parameters: {})",
                    spec.name,
                    spec.name,
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                );
            }
            out.insert(k.clone(), v.clone());
        }
        let v = serde_json::Value::Object(out);
        spec.check_params(&v)?;
        Ok(v)
    }
}

/// Whether a bound input name belongs to a declared input: the name itself, or `name.KEY` for
/// an input that takes one binding per key (e.g. `summary.actor-a`, `summary.actor-b`).
pub fn input_matches(bound: &str, declared: &str) -> bool {
    bound == declared
        || bound
            .strip_prefix(declared)
            .is_some_and(|r| r.starts_with('.') && r.len() > 1)
}

/// A set of nodes with acyclic bindings.
#[derive(Clone, Default)]
pub struct Graph {
    nodes: Vec<Node>,
}

impl Graph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a node; ids must be unique.
    pub fn add(&mut self, node: Node) -> Result<()> {
        if self.nodes.iter().any(|n| n.id == node.id) {
            bail!("two nodes are called `{}`", node.id);
        }
        self.nodes.push(node);
        Ok(())
    }

    /// The nodes in insertion order.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// A node by id.
    pub fn node(&self, id: &str) -> Option<&Node> {
        self.nodes.iter().find(|n| n.id == id)
    }

    /// Checks every binding against the stages' declarations and returns the nodes in an order
    /// where each comes after the nodes it reads from (stable: ties keep insertion order).
    pub fn order(&self) -> Result<Vec<&Node>> {
        for n in &self.nodes {
            let spec = n.stage.spec();
            for i in spec.inputs {
                if !i.optional && !n.inputs.keys().any(|k| input_matches(k, i.name)) {
                    bail!(
                        "node `{}`: input `{}` of stage `{}` is not bound",
                        n.id,
                        i.name,
                        spec.name
                    );
                }
            }
            for (name, b) in &n.inputs {
                if !spec.inputs.iter().any(|i| input_matches(name, i.name)) {
                    bail!(
                        "node `{}`: stage `{}` declares no input `{name}`",
                        n.id,
                        spec.name
                    );
                }
                if let Source::Output { node, output } = &b.source {
                    let Some(p) = self.node(node) else {
                        bail!(
                            "node `{}`: input `{name}` reads from unknown node `{node}`",
                            n.id
                        );
                    };
                    if !p.stage.spec().outputs.iter().any(|o| o.name == output) {
                        bail!("node `{}`: node `{node}` has no output `{output}`", n.id);
                    }
                }
            }
        }
        let mut done: BTreeSet<&str> = BTreeSet::new();
        let mut out = Vec::new();
        while out.len() < self.nodes.len() {
            let before = out.len();
            for n in &self.nodes {
                if done.contains(n.id.as_str()) {
                    continue;
                }
                let ready = n.inputs.values().all(|b| match &b.source {
                    Source::Output { node, .. } => done.contains(node.as_str()),
                    Source::External(_) => true,
                });
                if ready {
                    done.insert(&n.id);
                    out.push(n);
                }
            }
            if out.len() == before {
                bail!("the workflow graph has a cycle");
            }
        }
        Ok(out)
    }

    /// The ids of `id` and of every node that reads from it, directly or not.
    pub fn downstream(&self, id: &str) -> BTreeSet<String> {
        let mut set = BTreeSet::from([id.to_string()]);
        loop {
            let before = set.len();
            for n in &self.nodes {
                if n.inputs
                    .values()
                    .any(|b| matches!(&b.source, Source::Output { node, .. } if set.contains(node)))
                {
                    set.insert(n.id.clone());
                }
            }
            if set.len() == before {
                return set;
            }
        }
    }

    /// The ids of `id` and of every node it reads from, directly or not.
    pub fn upstream(&self, id: &str) -> BTreeSet<String> {
        let mut set = BTreeSet::from([id.to_string()]);
        loop {
            let before = set.len();
            for n in &self.nodes {
                if set.contains(&n.id) {
                    for b in n.inputs.values() {
                        if let Source::Output { node, .. } = &b.source {
                            set.insert(node.clone());
                        }
                    }
                }
            }
            if set.len() == before {
                return set;
            }
        }
    }
}
