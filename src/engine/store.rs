//! The content store: artefacts by hash, run records by key, item records, and folders.
//!
//! ```text
//! <store>/objects/ab/<hash>.parquet     tables, named by the BLAKE3 hash of their bytes
//! <store>/trees/<hash>/...              folders, named by the hash of their manifest
//! <store>/trees/<hash>.json             a folder's manifest: path, hash, size of every file
//! <store>/runs/<key>.json               a node run: its key, inputs, parameters, outputs
//! <store>/items/ab/<key>                an item's result hash
//! <store>/latest/<node>.json            the key of each node's latest run (for status, explain, gc)
//! <store>/tmp/                          work in progress; anything here is garbage
//! <store>/lock                          held by the running process
//! ```
//! Records are written after the artefacts they name, each atomically, so whatever a killed run
//! leaves is either complete or ignored.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result, bail};
use jawkit_table::write_atomic;
use serde::{Deserialize, Serialize};

use crate::hash::{Hash, KeyHasher};
use crate::stage::OutputKind;

/// A stored artefact.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Artefact {
    /// Table or folder.
    pub kind: OutputKind,
    /// Content hash.
    pub hash: Hash,
}

/// What a node run produced, saved under its key.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    /// The node key.
    pub key: Hash,
    /// Node id.
    pub node: String,
    /// Stage name.
    pub stage: String,
    /// The stage's declared version (an explicit override, see [`crate::StageSpec::version`]).
    pub version: u32,
    /// The code fingerprint the run was made with ([`crate::Node::code`]); empty in records
    /// written before fingerprints existed.
    #[serde(default)]
    pub code: BTreeMap<String, Hash>,
    /// Resolved parameters.
    pub params: serde_json::Value,
    /// Keyed inputs and their content hashes.
    pub inputs: BTreeMap<String, Hash>,
    /// Outputs by name.
    pub outputs: BTreeMap<String, Artefact>,
    /// Item keys used (kept alive by gc).
    pub items: Vec<Hash>,
    /// The items that ran in this run (in order) and why, for the items a stage ran with
    /// named key parts ([`crate::Context::item_with_parts`]); empty for other stages.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub items_ran: Vec<ItemRan>,
    /// Per item id, its named key parts (part → the first 16 hex digits of its hash), so that
    /// the next run can say which part of a re-run item changed.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub item_parts: BTreeMap<String, BTreeMap<String, String>>,
    /// Warnings the stage gave about its inputs ([`crate::Context::warn`]), repeated when the
    /// run is served from the cache.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// Wall time of the run.
    pub seconds: f64,
}

/// An item that ran, and why.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ItemRan {
    /// The item's id ([`crate::Item::id`]).
    pub item: String,
    /// Why it ran: which named parts of its key changed since the node's previous run, or
    /// what else did (parameters, code, no earlier run, a result missing from the cache).
    pub reason: String,
}

/// One file of a folder artefact.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TreeEntry {
    /// Path relative to the folder, `/`-separated.
    pub path: String,
    /// Content hash.
    pub hash: Hash,
    /// Size in bytes.
    pub size: u64,
}

/// Writes the files of a folder artefact into a private temporary folder.
pub struct TreeWriter {
    dir: PathBuf,
    entries: Mutex<BTreeMap<String, TreeEntry>>,
}

impl TreeWriter {
    /// Adds one file (parent folders are created). Safe to call from several threads.
    pub fn add(&self, rel: &str, bytes: &[u8]) -> Result<()> {
        check_rel(rel)?;
        let p = self.dir.join(rel);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::write(&p, bytes).with_context(|| format!("writing {}", p.display()))?;
        let e = TreeEntry {
            path: rel.to_string(),
            hash: Hash::of_bytes(bytes),
            size: bytes.len() as u64,
        };
        self.entries.lock().unwrap().insert(rel.to_string(), e);
        Ok(())
    }

    /// Where the files go, for reading back what was just written.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

fn check_rel(rel: &str) -> Result<()> {
    if rel.is_empty() || rel.starts_with('/') || rel.split('/').any(|c| c == ".." || c.is_empty()) {
        bail!("`{rel}` is not a plain relative path");
    }
    Ok(())
}

/// The hash of a folder from its manifest.
pub fn tree_hash(entries: &[TreeEntry]) -> Hash {
    let mut h = KeyHasher::new("jawkit-engine/tree/1");
    for e in entries {
        h.str(&e.path).hash(&e.hash);
    }
    h.finish()
}

/// A content-addressed store in one folder.
pub struct Store {
    root: PathBuf,
    stat_cache: Mutex<StatCache>,
}

static TMP_SEQ: AtomicU64 = AtomicU64::new(0);

impl Store {
    /// Opens (creating if needed) a store.
    pub fn open(root: &Path) -> Result<Store> {
        if root.exists() && !root.is_dir() {
            bail!(
                "the store path {} is a file, not a folder: point the workflow's `store:` at a folder (it is created if missing)",
                root.display()
            );
        }
        for d in ["objects", "trees", "runs", "items", "latest", "tmp"] {
            std::fs::create_dir_all(root.join(d))
                .with_context(|| format!("creating the store folder {}", root.join(d).display()))?;
        }
        let stat_cache = StatCache::load(&root.join("statcache.json"));
        Ok(Store {
            root: root.to_path_buf(),
            stat_cache: Mutex::new(stat_cache),
        })
    }

    /// The store's folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Where a table artefact lives.
    pub fn object_path(&self, h: &Hash) -> PathBuf {
        let hex = h.hex();
        self.root
            .join("objects")
            .join(&hex[..2])
            .join(format!("{hex}.parquet"))
    }

    /// Stores bytes under their hash (no-op if already there and intact).
    pub fn put_object(&self, bytes: &[u8]) -> Result<Hash> {
        let h = Hash::of_bytes(bytes);
        let p = self.object_path(&h);
        if !self.verify_object(&h) {
            write_atomic(&p, bytes)?;
        }
        Ok(h)
    }

    /// Whether the object exists and its bytes still hash to its name.
    pub fn verify_object(&self, h: &Hash) -> bool {
        matches!(Hash::of_file(&self.object_path(h)), Ok(x) if x == *h)
    }

    /// Where a folder artefact lives.
    pub fn tree_path(&self, h: &Hash) -> PathBuf {
        self.root.join("trees").join(h.hex())
    }

    fn tree_manifest_path(&self, h: &Hash) -> PathBuf {
        self.root.join("trees").join(format!("{}.json", h.hex()))
    }

    /// A fresh temporary folder inside the store.
    pub fn tmp_dir(&self) -> Result<PathBuf> {
        let d = self.root.join("tmp").join(format!(
            "{}-{}",
            std::process::id(),
            TMP_SEQ.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&d)?;
        Ok(d)
    }

    /// Starts writing a folder artefact.
    pub fn tree_writer(&self) -> Result<TreeWriter> {
        Ok(TreeWriter {
            dir: self.tmp_dir()?,
            entries: Mutex::new(BTreeMap::new()),
        })
    }

    /// Finishes a folder: syncs its files, moves it to `trees/<hash>`, writes its manifest.
    pub fn put_tree(&self, w: TreeWriter) -> Result<Hash> {
        let entries: Vec<TreeEntry> = w.entries.into_inner().unwrap().into_values().collect();
        for e in &entries {
            std::fs::File::open(w.dir.join(&e.path))?.sync_all()?;
        }
        let h = tree_hash(&entries);
        let dest = self.tree_path(&h);
        if self.verify_tree(&h) {
            std::fs::remove_dir_all(&w.dir).ok();
            return Ok(h);
        }
        if dest.exists() {
            std::fs::remove_dir_all(&dest)
                .with_context(|| format!("removing the damaged folder {}", dest.display()))?;
        }
        std::fs::rename(&w.dir, &dest)
            .with_context(|| format!("moving a finished folder to {}", dest.display()))?;
        write_atomic(
            &self.tree_manifest_path(&h),
            &serde_json::to_vec_pretty(&entries)?,
        )?;
        Ok(h)
    }

    /// A folder's manifest.
    pub fn tree_manifest(&self, h: &Hash) -> Result<Vec<TreeEntry>> {
        let p = self.tree_manifest_path(h);
        let bytes = std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
        Ok(serde_json::from_slice(&bytes)?)
    }

    /// Whether a folder is intact: manifest present and hashing to its name, every file present
    /// with its recorded content (re-hashed when its size or modification time changed).
    pub fn verify_tree(&self, h: &Hash) -> bool {
        let Ok(entries) = self.tree_manifest(h) else {
            return false;
        };
        if tree_hash(&entries) != *h {
            return false;
        }
        let root = self.tree_path(h);
        entries.iter().all(|e| {
            let p = root.join(&e.path);
            matches!(self.file_hash(&p), Ok(x) if x == e.hash)
        })
    }

    /// Whether an artefact is intact.
    pub fn verify(&self, a: &Artefact) -> bool {
        match a.kind {
            OutputKind::Table => self.verify_object(&a.hash),
            OutputKind::Folder => self.verify_tree(&a.hash),
        }
    }

    /// Where an artefact lives.
    pub fn artefact_path(&self, a: &Artefact) -> PathBuf {
        match a.kind {
            OutputKind::Table => self.object_path(&a.hash),
            OutputKind::Folder => self.tree_path(&a.hash),
        }
    }

    /// A file's content hash, cached by (size, modification time, inode).
    pub fn file_hash(&self, p: &Path) -> Result<Hash> {
        let md = std::fs::metadata(p).map_err(|e| unreadable(p, e))?;
        let stamp = Stamp::of(&md);
        let key = p.to_string_lossy().to_string();
        if let Some((s, h)) = self.stat_cache.lock().unwrap().map.get(&key)
            && *s == stamp
        {
            return Ok(*h);
        }
        let h = Hash::of_file(p)?;
        let mut c = self.stat_cache.lock().unwrap();
        c.map.insert(key, (stamp, h));
        c.dirty = true;
        Ok(h)
    }

    /// The manifest of an external folder (every file, sorted, hidden files skipped).
    pub fn external_tree(&self, root: &Path) -> Result<Vec<TreeEntry>> {
        let mut files = Vec::new();
        walk(root, root, &mut files)?;
        files.sort();
        use rayon::prelude::*;
        files
            .par_iter()
            .map(|rel| {
                let p = root.join(rel);
                let size = std::fs::metadata(&p).map_err(|e| unreadable(&p, e))?.len();
                Ok(TreeEntry {
                    path: rel.clone(),
                    hash: self.file_hash(&p)?,
                    size,
                })
            })
            .collect()
    }

    /// Saves the stat cache if it changed.
    pub fn flush(&self) -> Result<()> {
        let mut c = self.stat_cache.lock().unwrap();
        if c.dirty {
            write_atomic(
                &self.root.join("statcache.json"),
                &serde_json::to_vec(&c.map)?,
            )?;
            c.dirty = false;
        }
        Ok(())
    }

    fn run_path(&self, key: &Hash) -> PathBuf {
        self.root.join("runs").join(format!("{}.json", key.hex()))
    }

    /// The record of a run, if any.
    pub fn run_record(&self, key: &Hash) -> Option<RunRecord> {
        let bytes = std::fs::read(self.run_path(key)).ok()?;
        serde_json::from_slice(&bytes).ok()
    }

    /// Saves a run record (after its artefacts).
    pub fn write_run_record(&self, r: &RunRecord) -> Result<()> {
        write_atomic(&self.run_path(&r.key), &serde_json::to_vec_pretty(r)?)
    }

    /// Removes a run record (its artefacts stay until gc).
    pub fn forget_run(&self, key: &Hash) {
        let _ = std::fs::remove_file(self.run_path(key));
    }

    fn item_path(&self, key: &Hash) -> PathBuf {
        let hex = key.hex();
        self.root.join("items").join(&hex[..2]).join(hex)
    }

    /// An item's result, if recorded and intact.
    pub fn cached_item(&self, key: &Hash) -> Option<Hash> {
        let s = std::fs::read_to_string(self.item_path(key)).ok()?;
        let h = Hash::from_hex(s.trim())?;
        self.verify_object(&h).then_some(h)
    }

    /// Records an item's result (after its artefact).
    pub fn record_item(&self, key: &Hash, out: &Hash) -> Result<()> {
        write_atomic(&self.item_path(key), out.hex().as_bytes())
    }

    fn latest_path(&self, node: &str) -> PathBuf {
        self.root
            .join("latest")
            .join(format!("{}.json", node.replace('/', "__")))
    }

    /// The latest run record of a node, if any.
    pub fn latest(&self, node: &str) -> Option<RunRecord> {
        let s = std::fs::read_to_string(self.latest_path(node)).ok()?;
        self.run_record(&Hash::from_hex(s.trim())?)
    }

    /// Marks a run as a node's latest.
    pub fn set_latest(&self, node: &str, key: &Hash) -> Result<()> {
        write_atomic(&self.latest_path(node), key.hex().as_bytes())
    }

    /// Deletes everything that the latest run of some node does not reference: other run
    /// records, their items, unreferenced tables and folders, and temporary files.
    pub fn gc(&self) -> Result<GcReport> {
        let mut live_runs = BTreeSet::new();
        let mut live_objects = BTreeSet::new();
        let mut live_trees = BTreeSet::new();
        let mut live_items = BTreeSet::new();
        for e in std::fs::read_dir(self.root.join("latest"))? {
            let s = std::fs::read_to_string(e?.path())?;
            let Some(k) = Hash::from_hex(s.trim()) else {
                continue;
            };
            let Some(r) = self.run_record(&k) else {
                continue;
            };
            live_runs.insert(k);
            for a in r.outputs.values() {
                match a.kind {
                    OutputKind::Table => live_objects.insert(a.hash),
                    OutputKind::Folder => live_trees.insert(a.hash),
                };
            }
            for i in &r.items {
                live_items.insert(*i);
                if let Some(h) = std::fs::read_to_string(self.item_path(i))
                    .ok()
                    .and_then(|s| Hash::from_hex(s.trim()))
                {
                    live_objects.insert(h);
                }
            }
        }
        let mut rep = GcReport::default();
        for e in std::fs::read_dir(self.root.join("runs"))? {
            let p = e?.path();
            let k = p
                .file_stem()
                .and_then(|s| Hash::from_hex(&s.to_string_lossy()));
            if !k.is_some_and(|k| live_runs.contains(&k)) {
                std::fs::remove_file(&p)?;
                rep.runs += 1;
            }
        }
        for (dir, live, ext) in [
            ("items", &live_items, ""),
            ("objects", &live_objects, ".parquet"),
        ] {
            for sub in std::fs::read_dir(self.root.join(dir))? {
                let sub = sub?.path();
                for e in std::fs::read_dir(&sub)? {
                    let p = e?.path();
                    let name = p.file_name().unwrap().to_string_lossy().to_string();
                    let h = Hash::from_hex(name.trim_end_matches(ext));
                    if !h.is_some_and(|h| live.contains(&h)) {
                        rep.bytes += std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
                        std::fs::remove_file(&p)?;
                        if dir == "items" {
                            rep.items += 1
                        } else {
                            rep.objects += 1
                        }
                    }
                }
            }
        }
        for e in std::fs::read_dir(self.root.join("trees"))? {
            let p = e?.path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            let h = Hash::from_hex(name.trim_end_matches(".json"));
            if !h.is_some_and(|h| live_trees.contains(&h)) {
                if p.is_dir() {
                    std::fs::remove_dir_all(&p)?;
                    rep.trees += 1;
                } else {
                    std::fs::remove_file(&p)?;
                }
            }
        }
        for e in std::fs::read_dir(self.root.join("tmp"))? {
            let p = e?.path();
            if p.is_dir() {
                std::fs::remove_dir_all(&p)?
            } else {
                std::fs::remove_file(&p)?
            }
        }
        Ok(rep)
    }
}

/// What gc removed.
#[derive(Debug, Default, Serialize)]
pub struct GcReport {
    /// Run records.
    pub runs: usize,
    /// Item records.
    pub items: usize,
    /// Tables.
    pub objects: usize,
    /// Folders.
    pub trees: usize,
    /// Bytes of tables and items freed.
    pub bytes: u64,
}

/// The error for a file that cannot be read, naming it, and saying so where it is a symbolic
/// link whose target is missing.
fn unreadable(p: &Path, e: std::io::Error) -> anyhow::Error {
    match std::fs::read_link(p) {
        Ok(to) => anyhow::anyhow!(
            "{} is a symbolic link to {}, which cannot be read ({e}): restore the file or remove the link",
            p.display(),
            to.display()
        ),
        Err(_) => anyhow::anyhow!("cannot read {}: {e}", p.display()),
    }
}

fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) -> Result<()> {
    let rd = std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))?;
    for e in rd {
        let e = e?;
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with('.') {
            continue;
        }
        let p = e.path();
        if e.file_type()?.is_dir() {
            walk(root, &p, out)?;
        } else {
            let rel = p.strip_prefix(root).unwrap();
            out.push(
                rel.components()
                    .map(|c| c.as_os_str().to_string_lossy())
                    .collect::<Vec<_>>()
                    .join("/"),
            );
        }
    }
    Ok(())
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct Stamp {
    size: u64,
    mtime_ns: i128,
    ino: u64,
    /// The inode's change time, which every write and every `touch` moves and no program can
    /// set back (unlike the modification time), so an edit that keeps size and mtime is still
    /// seen and the file re-hashed.
    #[serde(default)]
    ctime_ns: i128,
}

impl Stamp {
    fn of(md: &std::fs::Metadata) -> Stamp {
        use std::os::unix::fs::MetadataExt;
        Stamp {
            size: md.len(),
            mtime_ns: md.mtime() as i128 * 1_000_000_000 + md.mtime_nsec() as i128,
            ino: md.ino(),
            ctime_ns: md.ctime() as i128 * 1_000_000_000 + md.ctime_nsec() as i128,
        }
    }
}

#[derive(Default)]
struct StatCache {
    map: BTreeMap<String, (Stamp, Hash)>,
    dirty: bool,
}

impl StatCache {
    fn load(p: &Path) -> StatCache {
        let map = std::fs::read(p)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        StatCache { map, dirty: false }
    }
}
