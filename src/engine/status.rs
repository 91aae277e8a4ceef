//! Which nodes are up to date, and why the others are not.

use std::collections::BTreeMap;

use anyhow::Result;
use serde::Serialize;

use crate::graph::Graph;
use crate::hash::Hash;
use crate::key::{canonical, node_key, resolve_inputs};
use crate::store::{Artefact, ItemRan, RunRecord, Store};

/// A node's state.
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(tag = "state", content = "reasons", rename_all = "snake_case")]
pub enum Staleness {
    /// A run with the current key exists and its artefacts verify.
    UpToDate,
    /// It would run; the reasons say why.
    Stale(Vec<String>),
}

/// One node's status.
#[derive(Clone, Debug, Serialize)]
pub struct NodeState {
    /// Node id.
    pub node: String,
    /// Group (actor).
    pub group: String,
    /// Stage.
    pub stage: String,
    /// Up to date or stale, with reasons.
    pub state: Staleness,
    /// The current key, where it can be computed (all inputs known).
    pub key: Option<Hash>,
    /// The key of the latest run, if any.
    pub latest_key: Option<Hash>,
}

/// The status of every node, computed without running anything.
pub fn status(store: &Store, graph: &Graph) -> Result<Vec<NodeState>> {
    let mut done: BTreeMap<String, BTreeMap<String, Artefact>> = BTreeMap::new();
    let mut out = Vec::new();
    for node in graph.order()? {
        let latest = store.latest(&node.id);
        let mut st = NodeState {
            node: node.id.clone(),
            group: node.group.clone(),
            stage: node.stage_name().to_string(),
            state: Staleness::UpToDate,
            key: None,
            latest_key: latest.as_ref().map(|r| r.key),
        };
        let params = match node.resolved_params() {
            Ok(p) => p,
            Err(e) => {
                st.state = Staleness::Stale(vec![format!("{e:#}")]);
                out.push(st);
                continue;
            }
        };
        let inputs = match resolve_inputs(store, node, &done) {
            Ok(Ok(i)) => i,
            Ok(Err(up)) => {
                // Its own changes still show, ahead of the wait on `up`.
                let own = latest.as_ref().map(|l| {
                    let version = node.stage.spec().version;
                    own_reasons(l, version, &node.code, &params)
                });
                let mut r = own.unwrap_or_default();
                r.push(format!(
                    "it reads from `{up}`, which is stale: it reruns if `{up}`'s outputs change"
                ));
                st.state = Staleness::Stale(r);
                out.push(st);
                continue;
            }
            Err(e) => {
                st.state = Staleness::Stale(vec![format!("{e:#}")]);
                out.push(st);
                continue;
            }
        };
        let key = node_key(node, &params, &inputs);
        st.key = Some(key);
        let rec = store.run_record(&key);
        let record_exists = rec.is_some();
        let intact = rec
            .as_ref()
            .is_some_and(|r| r.outputs.values().all(|a| store.verify(a)));
        if let (Some(r), true) = (rec, intact) {
            done.insert(node.id.clone(), r.outputs);
        } else {
            let inputs: BTreeMap<String, Hash> = inputs
                .iter()
                .filter_map(|(n, i)| i.hash.map(|h| (n.clone(), h)))
                .collect();
            let now = Current {
                version: node.stage.spec().version,
                code: &node.code,
                params: &params,
                inputs: &inputs,
            };
            st.state = Staleness::Stale(reasons(record_exists, latest.as_ref(), &now));
        }
        out.push(st);
    }
    Ok(out)
}

/// What the key of a node is made of now, to compare with its latest run.
struct Current<'a> {
    version: u32,
    code: &'a BTreeMap<String, Hash>,
    params: &'a serde_json::Value,
    inputs: &'a BTreeMap<String, Hash>,
}

fn reasons(record_exists: bool, latest: Option<&RunRecord>, now: &Current<'_>) -> Vec<String> {
    if record_exists {
        return vec!["a stored artefact is missing or no longer matches its hash".into()];
    }
    let Some(l) = latest else {
        return vec!["it has never run in this store".into()];
    };
    let mut r = own_reasons(l, now.version, now.code, now.params);
    r.extend(input_reasons(&l.inputs, now.inputs));
    if r.is_empty() {
        r.push("its key changed for a reason not recorded (an older store format?)".into());
    }
    r
}

/// What changed in the node itself since its latest run: declared version, code, parameters.
pub(crate) fn own_reasons(
    l: &RunRecord,
    version: u32,
    code: &BTreeMap<String, Hash>,
    params: &serde_json::Value,
) -> Vec<String> {
    let mut r = Vec::new();
    if l.version != version {
        r.push(format!(
            "the stage's declared version changed ({} → {version})",
            l.version
        ));
    }
    r.extend(code_reasons(&l.code, code));
    r.extend(param_reasons(&l.params, params));
    r
}

/// `code changed: NAME` for every component whose hash differs, is new or is gone.
fn code_reasons(old: &BTreeMap<String, Hash>, new: &BTreeMap<String, Hash>) -> Vec<String> {
    if old.is_empty() && !new.is_empty() {
        return vec!["code changed: the latest run predates code fingerprints".into()];
    }
    let names: std::collections::BTreeSet<&String> = old.keys().chain(new.keys()).collect();
    names
        .into_iter()
        .filter_map(|n| match (old.get(n), new.get(n)) {
            (Some(a), Some(b)) if a != b => Some(format!("code changed: {n}")),
            (None, Some(_)) => Some(format!("code changed: {n} (a new dependency)")),
            (Some(_), None) => Some(format!("code changed: {n} (no longer a dependency)")),
            _ => None,
        })
        .collect()
}

fn param_reasons(old: &serde_json::Value, new: &serde_json::Value) -> Vec<String> {
    let empty = serde_json::Map::new();
    let old = old.as_object().unwrap_or(&empty);
    let new = new.as_object().unwrap_or(&empty);
    let names: std::collections::BTreeSet<&String> = old.keys().chain(new.keys()).collect();
    let show = |v: Option<&serde_json::Value>| v.map(canonical).unwrap_or_else(|| "(unset)".into());
    names
        .into_iter()
        .filter(|n| old.get(*n) != new.get(*n))
        .map(|n| {
            format!(
                "parameter `{n}` changed: {} → {}",
                show(old.get(n)),
                show(new.get(n))
            )
        })
        .collect()
}

fn input_reasons(old: &BTreeMap<String, Hash>, new: &BTreeMap<String, Hash>) -> Vec<String> {
    let names: std::collections::BTreeSet<&String> = old.keys().chain(new.keys()).collect();
    names
        .into_iter()
        .filter_map(|n| match (old.get(n), new.get(n)) {
            (Some(a), Some(b)) if a != b => Some(format!(
                "input `{n}` changed (content {} → {})",
                a.short(),
                b.short()
            )),
            (None, Some(_)) => Some(format!("input `{n}` is new")),
            (Some(_), None) => Some(format!("input `{n}` is no longer bound")),
            _ => None,
        })
        .collect()
}

/// A detailed explanation of one node's state, as lines of text.
pub fn explain(store: &Store, graph: &Graph, node: &str) -> Result<Vec<String>> {
    let all = status(store, graph)?;
    let Some(st) = all.iter().find(|s| s.node == node) else {
        anyhow::bail!("no node `{node}` in this workflow");
    };
    let mut lines = vec![format!("{}: stage `{}`", st.node, st.stage)];
    match &st.state {
        Staleness::UpToDate => lines.push(
            "up to date: a cached run with the current key exists and its artefacts verify".into(),
        ),
        Staleness::Stale(rs) => {
            lines.push("stale, because:".into());
            lines.extend(rs.iter().map(|r| format!("  - {r}")));
        }
    }
    if let Some(k) = st.key {
        lines.push(format!("current key: {}", k.hex()));
    }
    if let Some(n) = graph.node(node).filter(|n| !n.code.is_empty()) {
        let names: Vec<&str> = n.code.keys().map(String::as_str).collect();
        lines.push(format!(
            "code: {} components: {}",
            names.len(),
            names.join(", ")
        ));
    }
    match st.latest_key {
        Some(k) => {
            lines.push(format!("latest run:  {}", k.hex()));
            if let Some(r) = store.run_record(&k) {
                lines.push(format!(
                    "  took {:.2} s; parameters {}",
                    r.seconds,
                    canonical(&r.params)
                ));
                for (n, a) in &r.outputs {
                    lines.push(format!(
                        "  output `{n}` → {}",
                        store.artefact_path(a).display()
                    ));
                }
                if !r.items_ran.is_empty() {
                    lines.push(format!(
                        "  items run in it: {} of {}, because:",
                        r.items_ran.len(),
                        r.items.len()
                    ));
                    lines.extend(
                        group_reasons(&r.items_ran)
                            .iter()
                            .map(|l| format!("    {l}")),
                    );
                }
            }
        }
        None => lines.push("no earlier run in this store".into()),
    }
    Ok(lines)
}

/// The items that ran, one line per run of consecutive items with the same reason:
/// `frame 000003 … frame 000010 (8): reason`, or `frame 000012: reason` for one.
pub fn group_reasons(items: &[ItemRan]) -> Vec<String> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < items.len() {
        let mut j = i;
        while j + 1 < items.len() && items[j + 1].reason == items[i].reason {
            j += 1;
        }
        out.push(if i == j {
            format!("{}: {}", items[i].item, items[i].reason)
        } else {
            format!(
                "{} … {} ({}): {}",
                items[i].item,
                items[j].item,
                j - i + 1,
                items[i].reason
            )
        });
        i = j + 1;
    }
    out
}
