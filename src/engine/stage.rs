//! What a stage declares, and the context it runs in.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, anyhow, bail};
use jawkit_table::Batch as RecordBatch;

use crate::hash::{Hash, KeyHasher};
use crate::params::{ParamSet, ParamSpec, Params};
use crate::progress::Bar;
use crate::run::Engine;
use crate::store::{Artefact, ItemRan, RunRecord, TreeWriter};

/// A stage: a declared interface and a function that does the work.
pub trait Stage: Send + Sync {
    /// The declaration: name, version, inputs, parameters, outputs.
    fn spec(&self) -> &'static StageSpec;
    /// Reads the inputs, does the work, writes every declared output.
    fn run(&self, cx: &mut Context<'_>) -> Result<()>;
}

/// A stage's declaration.
#[derive(Debug)]
pub struct StageSpec {
    /// Stage name, unique in a workflow.
    pub name: &'static str,
    /// An explicit override, part of every key; rarely needed. A change to the code a stage runs
    /// reruns it without a bump, through the node's code fingerprint ([`crate::Node::code`]).
    /// Bump it only for what the key does not track (README, "What a key tracks"): the stage's
    /// outputs came to depend on something outside its inputs, parameters and code, such as a
    /// file read at run time or the build's target features, and the artefacts already stored
    /// must not be served again. It stays, rather than goes, as the one deliberate lever that
    /// invalidates one stage's cache without a code change.
    pub version: u32,
    /// One line on what the stage does.
    pub doc: &'static str,
    /// Inputs the stage reads.
    pub inputs: &'static [InputSpec],
    /// The typed parameters: declarations (with defaults and ranges) and their check, made
    /// from the stage's parameter struct by [`Params::of`].
    pub params: Params,
    /// Outputs it writes.
    pub outputs: &'static [OutputSpec],
}

/// A declared input.
#[derive(Debug)]
pub struct InputSpec {
    /// Name used to bind and to read it.
    pub name: &'static str,
    /// What it is.
    pub doc: &'static str,
    /// Whether a workflow may leave it unbound.
    pub optional: bool,
}

impl StageSpec {
    /// The declared parameters (name, default, doc, range), in declaration order.
    pub fn declared_params(&self) -> Vec<ParamSpec> {
        (self.params.declared)()
    }

    /// Checks resolved parameters; the error names `params.<stage>.<key>` and the range.
    pub fn check_params(&self, v: &serde_json::Value) -> Result<()> {
        (self.params.validate)(v)
            .map_err(|e| anyhow!("params.{}.{e}; fix it in workflow.yaml", self.name))
    }
}

/// What kind of artefact an output is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputKind {
    /// A Parquet table.
    Table,
    /// A folder of files.
    Folder,
}

/// A declared output.
#[derive(Debug)]
pub struct OutputSpec {
    /// Name.
    pub name: &'static str,
    /// Table or folder.
    pub kind: OutputKind,
    /// What it holds.
    pub doc: &'static str,
}

/// Why an item ran: the parts of its key that differ from the same item in the node's previous
/// run `prev`; where none does, `own` (what changed in the node itself: parameters, code,
/// version), or a result missing from the cache.
fn item_reason(
    prev: Option<&RunRecord>,
    id: &str,
    parts: &BTreeMap<String, String>,
    own: Vec<String>,
) -> String {
    let Some(prev) = prev else {
        return "no earlier run of this node".into();
    };
    let Some(old) = prev.item_parts.get(id) else {
        return "a new item (not in the previous run)".into();
    };
    let names: std::collections::BTreeSet<&String> = old.keys().chain(parts.keys()).collect();
    let changed: Vec<String> = names
        .into_iter()
        .filter_map(|n| match (old.get(n), parts.get(n)) {
            (Some(a), Some(b)) if a != b => Some(format!("`{n}` changed")),
            (None, Some(_)) => Some(format!("`{n}` is new")),
            (Some(_), None) => Some(format!("`{n}` is gone")),
            _ => None,
        })
        .collect();
    if !changed.is_empty() {
        changed.join(", ")
    } else if !own.is_empty() {
        own.join("; ")
    } else {
        "its result was not in the cache (removed by gc, or an unnamed part changed)".into()
    }
}

/// One unit of per-item work: an id for messages and a hash of everything the item depends on.
#[derive(Clone, Debug)]
pub struct Item {
    /// Human-readable id (e.g. `frame 000123`).
    pub id: String,
    /// Hash of the item's own inputs; the engine adds the stage, version and parameters.
    pub key: Hash,
}

pub(crate) struct ResolvedInput {
    pub hash: Option<Hash>,
    pub content_hash: Hash,
    pub path: PathBuf,
    pub kind: InputKind,
    /// The manifest of a keyed external folder, kept from hashing it for the key.
    pub tree: Option<Vec<crate::store::TreeEntry>>,
    /// Whether the input is an artefact of the store (rather than an external path).
    pub stored: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum InputKind {
    Table,
    Folder,
    File,
}

/// Everything a running stage may touch.
pub struct Context<'a> {
    pub(crate) engine: &'a Engine,
    pub(crate) node_id: String,
    pub(crate) spec: &'static StageSpec,
    pub(crate) params: serde_json::Value,
    pub(crate) inputs: BTreeMap<String, ResolvedInput>,
    pub(crate) outputs: BTreeMap<String, Artefact>,
    pub(crate) items_used: Vec<Hash>,
    pub(crate) items_ran: usize,
    pub(crate) items_cached: usize,
    /// The node's code fingerprint, part of every item key.
    pub(crate) code: BTreeMap<String, Hash>,
    /// The node's latest run before this one, read at the first item with parts.
    pub(crate) previous: Option<Option<RunRecord>>,
    /// The items with parts that ran, and why.
    pub(crate) items_ran_why: Vec<ItemRan>,
    /// The named key parts of every item with parts (short hashes).
    pub(crate) item_parts: BTreeMap<String, BTreeMap<String, String>>,
    /// Warnings about the inputs ([`Context::warn`]), kept in the run record.
    pub(crate) warnings: Vec<String>,
}

impl<'a> Context<'a> {
    /// The node id, for messages.
    pub fn node_id(&self) -> &str {
        &self.node_id
    }

    /// The parameters as the stage's typed struct (checked when the workflow was loaded).
    pub fn params<P: ParamSet>(&self) -> Result<P> {
        crate::params::parse(&self.params).map_err(|e| {
            anyhow!(
                "stage `{}`: parameters {}: {e}",
                self.spec.name,
                self.params
            )
        })
    }

    /// All parameters as JSON (defaults merged with the user's values).
    pub fn params_json(&self) -> &serde_json::Value {
        &self.params
    }

    /// Whether an optional input is bound.
    pub fn has_input(&self, name: &str) -> bool {
        self.inputs.contains_key(name)
    }

    fn input(&self, name: &str) -> Result<&ResolvedInput> {
        self.inputs
            .get(name)
            .ok_or_else(|| anyhow!("stage `{}`: input `{name}` is not bound", self.spec.name))
    }

    /// The keys bound to a keyed-family input (`name.KEY`), sorted: e.g. the actors of a
    /// cross-actor stage. Read each with `name.KEY` as the input name.
    pub fn input_keys(&self, name: &str) -> Vec<String> {
        self.inputs
            .keys()
            .filter_map(|k| {
                k.strip_prefix(name)
                    .and_then(|r| r.strip_prefix('.'))
                    .map(str::to_string)
            })
            .collect()
    }

    /// The path of an input: a Parquet file, a folder, or an external file.
    pub fn input_path(&self, name: &str) -> Result<&Path> {
        Ok(&self.input(name)?.path)
    }

    /// The content hash of an input (whether or not it is keyed), for building item keys.
    pub fn input_hash(&self, name: &str) -> Result<Hash> {
        Ok(self.input(name)?.content_hash)
    }

    /// The files of a folder input (path, content hash, size), sorted by path.
    pub fn input_tree(&self, name: &str) -> Result<Vec<crate::store::TreeEntry>> {
        let i = self.input(name)?;
        if i.kind != InputKind::Folder {
            bail!("input `{name}` of `{}` is not a folder", self.spec.name);
        }
        match (&i.tree, i.stored) {
            (Some(t), _) => Ok(t.clone()),
            (None, true) => self.engine.store.tree_manifest(&i.content_hash),
            (None, false) => self.engine.store.external_tree(&i.path),
        }
    }

    /// Reads an optional table input: None when it is not bound.
    pub fn read_optional_table(&self, name: &str) -> Result<Option<RecordBatch>> {
        if !self.has_input(name) {
            return Ok(None);
        }
        self.read_table(name).map(Some)
    }

    /// Reads a table input.
    pub fn read_table(&self, name: &str) -> Result<RecordBatch> {
        let i = self.input(name)?;
        if i.kind == InputKind::Folder {
            bail!("input `{name}` is a folder, not a table");
        }
        if !i.stored {
            return jawkit_table::read_parquet(&i.path)
                .with_context(|| format!("stage `{}`, input `{name}`", self.spec.name));
        }
        read_verified(&i.path, &i.content_hash)
            .with_context(|| format!("stage `{}`, input `{name}`", self.spec.name))
    }

    fn declared_output(&self, name: &str, kind: OutputKind) -> Result<()> {
        match self.spec.outputs.iter().find(|o| o.name == name) {
            Some(o) if o.kind == kind => Ok(()),
            Some(o) => bail!("output `{name}` of `{}` is a {:?}", self.spec.name, o.kind),
            None => bail!("stage `{}` declares no output `{name}`", self.spec.name),
        }
    }

    /// Writes a table output.
    pub fn write_table(&mut self, name: &str, batch: &RecordBatch) -> Result<()> {
        self.declared_output(name, OutputKind::Table)?;
        let bytes = jawkit_table::to_parquet_bytes(batch)?;
        let hash = self.engine.store.put_object(&bytes)?;
        self.outputs.insert(
            name.to_string(),
            Artefact {
                kind: OutputKind::Table,
                hash,
            },
        );
        Ok(())
    }

    /// Starts a folder output; add files, then [`Context::finish_folder`].
    pub fn folder_writer(&self, name: &str) -> Result<TreeWriter> {
        self.declared_output(name, OutputKind::Folder)?;
        self.engine.store.tree_writer()
    }

    /// Stores a finished folder output.
    pub fn finish_folder(&mut self, name: &str, w: TreeWriter) -> Result<()> {
        self.declared_output(name, OutputKind::Folder)?;
        let hash = self.engine.store.put_tree(w)?;
        self.outputs.insert(
            name.to_string(),
            Artefact {
                kind: OutputKind::Folder,
                hash,
            },
        );
        Ok(())
    }

    /// A progress bar for long work that is not split into items.
    pub fn progress(&self, what: &str, total: u64) -> Bar {
        self.engine
            .reporter
            .bar(&format!("{} {what}", self.node_id), total)
    }

    /// Prints a line (kept out of the way of progress bars).
    pub fn note(&self, msg: &str) {
        self.engine
            .reporter
            .line(&format!("{}: {msg}", self.node_id));
    }

    /// A warning about the inputs (e.g. parts of an input folder that are missing): printed even when quiet,
    /// kept in the run record, and printed again whenever the node is served from the cache,
    /// so a rerun does not hide it.
    pub fn warn(&mut self, msg: &str) {
        self.engine
            .reporter
            .warn(&format!("{}: {msg}", self.node_id));
        self.warnings.push(msg.to_string());
    }

    /// The cache key of an item: the stage name and version, the node's code fingerprint, the
    /// parameters and `item.key`. The code counts as in the node key: an item computed by
    /// other code is not served again.
    fn item_key(&self, item: &Item) -> Result<Hash> {
        let params = serde_json::to_string(&self.params)?;
        let mut h = KeyHasher::new("jawkit-engine/item/2");
        h.str(self.spec.name)
            .part(&self.spec.version.to_le_bytes())
            .part(&(self.code.len() as u64).to_le_bytes());
        for (component, hash) in &self.code {
            h.str(component).hash(hash);
        }
        Ok(h.str(&params).hash(&item.key).finish())
    }

    /// [`Context::item`] for an item whose key is made of named `parts` (e.g. `mask cam0`,
    /// `start`; the stage hashes them into `item.key` as it likes): the run record keeps the
    /// parts, and when the item runs, the reason is recorded (and returned): which parts
    /// changed since the same item id in the node's previous run, or, where none did, what
    /// else did (parameters, code), or that there is no earlier run. Returns the result and
    /// `Some(reason)` when `work` ran, `None` when the item was cached.
    pub fn item_with_parts<F>(
        &mut self,
        item: &Item,
        parts: &[(String, Hash)],
        work: F,
    ) -> Result<(RecordBatch, Option<String>)>
    where
        F: FnOnce() -> Result<RecordBatch>,
    {
        let short: BTreeMap<String, String> = parts
            .iter()
            .map(|(n, h)| (n.clone(), h.hex()[..16].to_string()))
            .collect();
        let (batch, ran) = self.item(item, work)?;
        let reason = if ran {
            if self.previous.is_none() {
                self.previous = Some(self.engine.store.latest(&self.node_id));
            }
            let prev = self.previous.as_ref().and_then(Option::as_ref);
            let own = prev.map(|p| {
                crate::status::own_reasons(p, self.spec.version, &self.code, &self.params)
            });
            let r = item_reason(prev, &item.id, &short, own.unwrap_or_default());
            self.items_ran_why.push(ItemRan {
                item: item.id.clone(),
                reason: r.clone(),
            });
            Some(r)
        } else {
            None
        };
        self.item_parts.insert(item.id.clone(), short);
        Ok((batch, reason))
    }

    /// One item at a time, for chains in which an item's key depends on the result of the item
    /// before (e.g. a frame that starts where the previous frame ended): returns the item's
    /// result table and whether `work` ran (false: it was cached). The result is stored the
    /// moment it is done, so a killed run resumes after the last finished item.
    pub fn item<F>(&mut self, item: &Item, work: F) -> Result<(RecordBatch, bool)>
    where
        F: FnOnce() -> Result<RecordBatch>,
    {
        let key = self.item_key(item)?;
        let store = &self.engine.store;
        if let Some(h) = store.cached_item(&key) {
            self.items_cached += 1;
            self.items_used.push(key);
            return Ok((read_verified(&store.object_path(&h), &h)?, false));
        }
        let batch = work().with_context(|| format!("{}: {}", self.node_id, item.id))?;
        let h = store.put_object(&jawkit_table::to_parquet_bytes(&batch)?)?;
        store.record_item(&key, &h)?;
        self.items_ran += 1;
        self.items_used.push(key);
        Ok((batch, true))
    }

    /// Runs `work(index, item)` on every item that has no cached result, in parallel, storing
    /// each result the moment it is done; returns the result tables' paths in item order.
    ///
    /// An item's cache key hashes the stage name and version, the parameters, and `item.key`:
    /// the item key must cover every input the item reads.
    pub fn items<F>(&mut self, items: &[Item], work: F) -> Result<Vec<PathBuf>>
    where
        F: Fn(usize, &Item) -> Result<RecordBatch> + Sync,
    {
        use rayon::prelude::*;
        let keys = items
            .iter()
            .map(|it| self.item_key(it))
            .collect::<Result<Vec<Hash>>>()?;
        let store = &self.engine.store;
        let cached: Vec<Option<Hash>> = keys
            .par_iter()
            .map(|k| store.cached_item(k))
            .collect::<Vec<_>>();
        let todo: Vec<usize> = (0..items.len()).filter(|&i| cached[i].is_none()).collect();
        let n_cached = items.len() - todo.len();
        let bar = self
            .engine
            .reporter
            .bar(&format!("{} items", self.node_id), items.len() as u64);
        bar.inc(n_cached as u64);
        let fresh: Vec<(usize, Result<Hash>)> = todo
            .par_iter()
            .map(|&i| {
                let r = (|| {
                    let batch = work(i, &items[i])
                        .with_context(|| format!("{}: {}", self.node_id, items[i].id))?;
                    let bytes = jawkit_table::to_parquet_bytes(&batch)?;
                    let h = store.put_object(&bytes)?;
                    store.record_item(&keys[i], &h)?;
                    Ok(h)
                })();
                bar.inc(1);
                (i, r)
            })
            .collect();
        bar.finish();
        let mut out: Vec<Option<Hash>> = cached;
        let mut first_err = None;
        for (i, r) in fresh {
            match r {
                Ok(h) => out[i] = Some(h),
                Err(e) => {
                    if first_err.is_none() {
                        first_err = Some(e)
                    }
                }
            }
        }
        self.items_ran += todo.len();
        self.items_cached += n_cached;
        if let Some(e) = first_err {
            return Err(e);
        }
        self.items_used.extend(keys.iter().copied());
        Ok(out
            .into_iter()
            .map(|h| store.object_path(&h.expect("every item done")))
            .collect())
    }
}

/// Reads a stored table, checking that the bytes read are the bytes its hash names, so a
/// table damaged after its run was verified is never used.
fn read_verified(path: &std::path::Path, hash: &Hash) -> Result<RecordBatch> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    if Hash::of_bytes(&bytes) != *hash {
        bail!(
            "the stored table {} no longer matches its hash (damaged on disk): run again and it is recomputed",
            path.display()
        );
    }
    jawkit_table::from_parquet_bytes(&bytes).with_context(|| format!("reading {}", path.display()))
}
