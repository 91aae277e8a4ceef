//! Running a graph: what is stale runs, in dependency order; what is cached is checked and reused.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::Instant;

use anyhow::{Result, anyhow};
use serde::Serialize;

use crate::graph::{Graph, Node};
use crate::key::{node_key, resolve_inputs};
use crate::lock::{StoreLock, WhenBusy, lock};
use crate::progress::Reporter;
use crate::stage::Context;
use crate::store::{Artefact, ItemRan, RunRecord, Store};

/// A store opened for running, with its lock held.
pub struct Engine {
    /// The content store.
    pub store: Store,
    /// Progress and messages.
    pub reporter: Reporter,
    _lock: Option<StoreLock>,
}

/// What happened to a node.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeStatus {
    /// It ran.
    Ran,
    /// Its cached artefacts were verified and reused.
    Cached,
    /// It failed.
    Failed,
    /// It could not run because something before it failed.
    Skipped,
}

/// One line of a run's summary.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// Node id.
    pub node: String,
    /// Group (actor).
    pub group: String,
    /// Stage name.
    pub stage: String,
    /// What happened.
    pub status: NodeStatus,
    /// Items computed in this run.
    pub items_ran: usize,
    /// Items taken from the cache.
    pub items_cached: usize,
    /// Wall time.
    pub seconds: f64,
    /// The items run with named key parts, and why each ran
    /// ([`crate::Context::item_with_parts`]); empty for a cached node.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub reruns: Vec<ItemRan>,
    /// Warnings about the node's inputs, from this run or (for a cached node) the stored one.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// The error, for failed and skipped nodes.
    pub error: Option<String>,
}

/// Which nodes to run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Run only these node ids (and nothing else); `None` runs all.
    pub only: Option<BTreeSet<String>>,
}

impl Engine {
    /// Opens a store and takes its lock (waiting, or failing, if another process holds it).
    pub fn open(root: &Path, reporter: Reporter, when_busy: WhenBusy) -> Result<Engine> {
        if root.exists() && !root.is_dir() {
            return Err(anyhow!(
                "the store path {} is a file, not a folder: point the workflow's `store:` at a folder (it is created if missing)",
                root.display()
            ));
        }
        std::fs::create_dir_all(root)
            .map_err(|e| anyhow!("creating the store folder {}: {e}", root.display()))?;
        let l = lock(root, when_busy, |m| reporter.warn(m))?;
        Ok(Engine {
            store: Store::open(root)?,
            reporter,
            _lock: Some(l),
        })
    }

    /// Opens a store without its lock, for read-only questions (status, explain).
    pub fn open_read_only(root: &Path, reporter: Reporter) -> Result<Engine> {
        Ok(Engine {
            store: Store::open(root)?,
            reporter,
            _lock: None,
        })
    }

    /// Runs the graph (or the selected nodes) and returns one summary per node run.
    pub fn run(&self, graph: &Graph, opts: &RunOptions) -> Result<Vec<RunSummary>> {
        let order = graph.order()?;
        let mut done: BTreeMap<String, BTreeMap<String, Artefact>> = BTreeMap::new();
        let mut failed: BTreeMap<String, String> = BTreeMap::new();
        let mut out = Vec::new();
        for node in order {
            if opts.only.as_ref().is_some_and(|s| !s.contains(&node.id)) {
                continue;
            }
            let t0 = Instant::now();
            let mut line = RunSummary {
                node: node.id.clone(),
                group: node.group.clone(),
                stage: node.stage_name().to_string(),
                status: NodeStatus::Skipped,
                items_ran: 0,
                items_cached: 0,
                seconds: 0.0,
                reruns: Vec::new(),
                warnings: Vec::new(),
                error: None,
            };
            match self.run_node(node, &done) {
                Ok(NodeOutcome::Done {
                    outputs,
                    cached,
                    items_ran,
                    items_cached,
                    reruns,
                    warnings,
                }) => {
                    line.reruns = reruns;
                    line.warnings = warnings;
                    line.status = if cached {
                        NodeStatus::Cached
                    } else {
                        NodeStatus::Ran
                    };
                    line.items_ran = items_ran;
                    line.items_cached = items_cached;
                    done.insert(node.id.clone(), outputs);
                }
                Ok(NodeOutcome::Blocked(up)) => {
                    let why = failed
                        .get(&up)
                        .cloned()
                        .unwrap_or_else(|| "was not run".into());
                    line.error = Some(format!("skipped: `{up}` {why}"));
                    failed.insert(node.id.clone(), format!("was skipped ({up})"));
                }
                Err(e) => {
                    line.status = NodeStatus::Failed;
                    line.error = Some(format!("{e:#}"));
                    failed.insert(node.id.clone(), "failed".into());
                    self.reporter.warn(&format!("{} failed: {e:#}", node.id));
                }
            }
            line.seconds = t0.elapsed().as_secs_f64();
            if line.status == NodeStatus::Ran {
                self.reporter
                    .line(&format!("{}: ran in {:.2} s", node.id, line.seconds));
            }
            out.push(line);
        }
        self.store.flush()?;
        Ok(out)
    }

    fn run_node(
        &self,
        node: &Node,
        done: &BTreeMap<String, BTreeMap<String, Artefact>>,
    ) -> Result<NodeOutcome> {
        let spec = node.stage.spec();
        let params = node.resolved_params()?;
        let inputs = match resolve_inputs(&self.store, node, done)? {
            Ok(i) => i,
            Err(up) => return Ok(NodeOutcome::Blocked(up)),
        };
        let key = node_key(node, &params, &inputs);
        if let Some(rec) = self.store.run_record(&key) {
            let complete = spec
                .outputs
                .iter()
                .all(|o| rec.outputs.contains_key(o.name));
            let damaged: Vec<&String> = rec
                .outputs
                .iter()
                .filter(|(_, a)| !self.store.verify(a))
                .map(|(n, _)| n)
                .collect();
            if complete && damaged.is_empty() {
                self.store.set_latest(&node.id, &key)?;
                for w in &rec.warnings {
                    self.reporter.warn(&format!("{}: {w}", node.id));
                }
                return Ok(NodeOutcome::Done {
                    outputs: rec.outputs,
                    cached: true,
                    items_ran: 0,
                    items_cached: 0,
                    reruns: Vec::new(),
                    warnings: rec.warnings,
                });
            }
            for n in damaged {
                self.reporter.warn(&format!(
                    "{}: the stored artefact `{n}` no longer matches its hash; recomputing it",
                    node.id
                ));
            }
            self.store.forget_run(&key);
        }
        let t0 = Instant::now();
        let mut cx = Context {
            engine: self,
            node_id: node.id.clone(),
            spec,
            params: params.clone(),
            inputs,
            outputs: BTreeMap::new(),
            items_used: Vec::new(),
            items_ran: 0,
            items_cached: 0,
            code: node.code.clone(),
            previous: None,
            items_ran_why: Vec::new(),
            item_parts: BTreeMap::new(),
            warnings: Vec::new(),
        };
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| node.stage.run(&mut cx)));
        match r {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                return Err(anyhow!("stage `{}` panicked: {msg}", spec.name));
            }
        }
        for o in spec.outputs {
            if !cx.outputs.contains_key(o.name) {
                return Err(anyhow!(
                    "stage `{}` did not write its output `{}`",
                    spec.name,
                    o.name
                ));
            }
        }
        let rec = RunRecord {
            key,
            node: node.id.clone(),
            stage: spec.name.to_string(),
            version: spec.version,
            code: node.code.clone(),
            params,
            inputs: cx
                .inputs
                .iter()
                .filter_map(|(n, i)| i.hash.map(|h| (n.clone(), h)))
                .collect(),
            outputs: cx.outputs.clone(),
            items: cx.items_used.clone(),
            items_ran: cx.items_ran_why.clone(),
            item_parts: std::mem::take(&mut cx.item_parts),
            warnings: cx.warnings.clone(),
            seconds: t0.elapsed().as_secs_f64(),
        };
        self.store.write_run_record(&rec)?;
        self.store.set_latest(&node.id, &key)?;
        Ok(NodeOutcome::Done {
            outputs: rec.outputs,
            cached: false,
            items_ran: cx.items_ran,
            items_cached: cx.items_cached,
            reruns: rec.items_ran,
            warnings: rec.warnings,
        })
    }
}

enum NodeOutcome {
    Done {
        outputs: BTreeMap<String, Artefact>,
        cached: bool,
        items_ran: usize,
        items_cached: usize,
        reruns: Vec<ItemRan>,
        warnings: Vec<String>,
    },
    Blocked(String),
}
