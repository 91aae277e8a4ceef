//! Computes the code fingerprint of every stage at build time (README, "What a key tracks").
//!
//! For each stage declared under `stages/` it lists the code the stage runs, as components with
//! BLAKE3 hashes of their contents, and writes the table `$OUT_DIR/code_fingerprint.rs`
//! (stage name → [(component, hash)]), which `src/fingerprint.rs` compiles in:
//!
//! - **Root-crate modules**: the stage's own module (`stages/<name>.rs`, with `stages/<name>/`
//!   if it has one), `stages/mod.rs` and `src/lib.rs`, which every stage shares, and every other
//!   module of the root crate that a reached module names (`super::log::…`, `crate::workflow`),
//!   transitively. One component per module, named by its path.
//! - **Workspace crates**: every `jawkit_*` library a reached module names, and what those
//!   depend on through the `[dependencies]` and `[build-dependencies]` of their manifests,
//!   transitively; the members and their manifests come from `cargo metadata`, so a new crate
//!   is picked up with no list to keep. A crate's hash covers its `Cargo.toml`, every `.rs` file
//!   in its folder except the `tests/`, `benches/` and `examples/` targets, and every file its
//!   sources read with `include_bytes!`/`include_str!` (assets, fonts, test data).
//! - **`Cargo.lock`**: its external packages (registry or git), one component for all.
//! - **`Cargo.toml`**: the workspace manifest (shared dependency features, profiles).
//! - **`rustc`**: `rustc -vV` (version, commit, host, LLVM) and the target triple.
//!
//! Every file read is printed as `cargo:rerun-if-changed`, so the script reruns when, and only
//! when, something it hashed or scanned changes. A new module or include always comes with an
//! edit to a file already tracked (its `mod` line or its macro), and a new crate with an edit to
//! the workspace's `members`, so no folder needs watching.

#[path = "build/scan.rs"]
mod scan;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A component's files, hashed in path order with their relative paths.
type Files = BTreeSet<PathBuf>;

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let mut b = Build {
        root: root.clone(),
        tracked: BTreeSet::new(),
        sources: BTreeMap::new(),
        memo: BTreeMap::new(),
    };
    let crates = workspace_crates(&root);
    let units = b.root_units();
    let shared = [root.join("src/lib.rs"), root.join("stages/mod.rs")];
    let mut table = BTreeMap::new();
    for (label, unit) in &units {
        let names = scan::stage_names(&unit.text);
        if names.is_empty() {
            assert!(
                !unit.text.contains("impl Stage for"),
                "build.rs: {label} implements `Stage` but declares no `= StageSpec {{ name: \"…\", … }}` \
                 literal, so its stage has no code fingerprint; declare the spec as such a literal \
                 or teach build/scan.rs's `stage_names` the new form"
            );
            continue;
        }
        let components = b.stage_components(label, &units, &shared, &crates);
        for n in names {
            assert!(
                table.insert(n.clone(), components.clone()).is_none(),
                "build.rs: two stages are called `{n}`"
            );
        }
    }
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it"));
    std::fs::write(out.join("code_fingerprint.rs"), render(&table, &b.sources))
        .expect("writing $OUT_DIR/code_fingerprint.rs");
    for p in &b.tracked {
        println!("cargo:rerun-if-changed={}", p.display());
    }
}

/// One workspace crate (not the root package).
struct Crate {
    /// Package name, e.g. `jawkit-learn`: the component's name.
    name: String,
    /// The folder of its `Cargo.toml`.
    dir: PathBuf,
    /// Source files of other targets (benches, examples, tests) given by path in the manifest.
    other_targets: BTreeSet<PathBuf>,
    /// Library names (`jawkit_geometry`) of the workspace crates it depends on (normal and build).
    deps: BTreeSet<String>,
}

/// The workspace's crates by library name, from `cargo metadata`.
fn workspace_crates(root: &Path) -> BTreeMap<String, Crate> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(&cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .arg("--manifest-path")
        .arg(root.join("Cargo.toml"))
        .output()
        .unwrap_or_else(|e| panic!("build.rs: running `{cargo} metadata`: {e}"));
    assert!(
        out.status.success(),
        "build.rs: `cargo metadata` failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("build.rs: `cargo metadata` printed no JSON");
    let packages = meta["packages"]
        .as_array()
        .expect("metadata lists packages");
    let lib_of_dir: BTreeMap<PathBuf, String> = packages
        .iter()
        .filter_map(|p| Some((manifest_dir(p), lib_name(p)?)))
        .collect();
    let mut crates = BTreeMap::new();
    for p in packages {
        let dir = manifest_dir(p);
        let Some(lib) = lib_name(p).filter(|_| dir != root) else {
            continue;
        };
        let deps = p["dependencies"]
            .as_array()
            .into_iter()
            .flatten()
            .filter(|d| d["kind"].is_null() || d["kind"] == "build")
            .filter_map(|d| lib_of_dir.get(Path::new(d["path"].as_str()?)).cloned())
            .collect();
        let other_targets = p["targets"]
            .as_array()
            .into_iter()
            .flatten()
            .filter(|t| {
                !t["kind"]
                    .as_array()
                    .is_some_and(|k| k.iter().any(|k| k == "lib"))
            })
            .filter(|t| {
                !t["kind"]
                    .as_array()
                    .is_some_and(|k| k.iter().any(|k| k == "custom-build"))
            })
            .filter_map(|t| t["src_path"].as_str().map(PathBuf::from))
            .collect();
        let name = p["name"]
            .as_str()
            .expect("a package has a name")
            .to_string();
        crates.insert(
            lib,
            Crate {
                name,
                dir,
                other_targets,
                deps,
            },
        );
    }
    crates
}

fn manifest_dir(p: &serde_json::Value) -> PathBuf {
    let m = Path::new(
        p["manifest_path"]
            .as_str()
            .expect("a package has a manifest"),
    );
    m.parent().expect("a manifest is in a folder").to_path_buf()
}

fn lib_name(p: &serde_json::Value) -> Option<String> {
    p["targets"].as_array()?.iter().find_map(|t| {
        let lib = t["kind"].as_array()?.iter().any(|k| k == "lib");
        lib.then(|| t["name"].as_str().map(str::to_string))?
    })
}

/// A module of the root crate: its files and their text, comments blanked.
struct Unit {
    files: Files,
    text: String,
    /// Whether it is a child of `stages/` (so `super::x` names a sibling stage module).
    in_stages: bool,
}

struct Build {
    root: PathBuf,
    /// Every file read: printed as `rerun-if-changed`.
    tracked: BTreeSet<PathBuf>,
    /// Every file read, by path relative to the root, with the BLAKE3 hash of its bytes.
    sources: BTreeMap<String, [u8; 32]>,
    /// Component hashes already computed, by component name (stages share most of them).
    memo: BTreeMap<String, [u8; 32]>,
}

impl Build {
    fn read(&mut self, p: &Path) -> Vec<u8> {
        self.tracked.insert(p.to_path_buf());
        let bytes =
            std::fs::read(p).unwrap_or_else(|e| panic!("build.rs: reading {}: {e}", p.display()));
        let rel = self.rel(p);
        self.sources.insert(rel, *blake3::hash(&bytes).as_bytes());
        bytes
    }

    fn text(&mut self, files: &Files) -> String {
        let mut t = String::new();
        for f in files {
            let bytes = self.read(f);
            t.push_str(&scan::strip_comments(&String::from_utf8_lossy(&bytes)));
            t.push('\n');
        }
        t
    }

    /// The root crate's modules by label: `src/lib.rs`, `stages/mod.rs`, each child of
    /// `stages/` (`stages/nlpca.rs`, or `stages/report/` for a folder module) and each other
    /// module that `src/lib.rs` declares (`src/workflow.rs`, `src/pipeline/`).
    fn root_units(&mut self) -> BTreeMap<String, Unit> {
        let mut units = BTreeMap::new();
        for rel in ["src/lib.rs", "stages/mod.rs"] {
            let files = Files::from([self.root.join(rel)]);
            let text = self.text(&files);
            units.insert(
                rel.to_string(),
                Unit {
                    files,
                    text,
                    in_stages: false,
                },
            );
        }
        for (label, files) in modules_in(&self.root, "stages", &["mod.rs"]) {
            let text = self.text(&files);
            units.insert(
                label,
                Unit {
                    files,
                    text,
                    in_stages: true,
                },
            );
        }
        for (label, files) in modules_in(&self.root, "src", &["lib.rs", "main.rs"]) {
            units.entry(label).or_insert(Unit {
                files,
                text: String::new(),
                in_stages: false,
            });
        }
        units
    }

    /// The components of the stage declared in `own`.
    fn stage_components(
        &mut self,
        own: &str,
        units: &BTreeMap<String, Unit>,
        shared: &[PathBuf],
        crates: &BTreeMap<String, Crate>,
    ) -> Vec<(String, [u8; 32])> {
        let reached = self.reach(own, units, shared);
        let mut libs: BTreeSet<String> = BTreeSet::new();
        let mut out = Vec::new();
        for label in &reached {
            let text = self.unit_text(&units[label]);
            libs.extend(
                scan::crate_refs(&text)
                    .into_iter()
                    .filter(|l| crates.contains_key(l)),
            );
            let files = units[label].files.clone();
            out.push((
                label.clone(),
                self.component(label, |b| b.hash_with_includes(&files)),
            ));
        }
        let mut todo: Vec<String> = libs.iter().cloned().collect();
        while let Some(l) = todo.pop() {
            for d in &crates[&l].deps {
                if libs.insert(d.clone()) {
                    todo.push(d.clone());
                }
            }
        }
        for l in &libs {
            let c = &crates[l];
            let files = crate_files(c);
            out.push((
                c.name.clone(),
                self.component(&c.name, |b| b.hash_with_includes(&files)),
            ));
        }
        for name in ["Cargo.lock", "Cargo.toml", "rustc"] {
            out.push((
                name.to_string(),
                self.component(name, |b| b.toolchain(name)),
            ));
        }
        out
    }

    /// A component's hash, computed once.
    fn component(&mut self, name: &str, f: impl FnOnce(&mut Build) -> [u8; 32]) -> [u8; 32] {
        if let Some(h) = self.memo.get(name) {
            return *h;
        }
        let h = f(self);
        self.memo.insert(name.to_string(), h);
        h
    }

    fn unit_text(&mut self, u: &Unit) -> String {
        if u.text.is_empty() {
            self.text(&u.files)
        } else {
            u.text.clone()
        }
    }

    /// The labels of the root modules the stage in `own` runs, transitively.
    fn reach(
        &mut self,
        own: &str,
        units: &BTreeMap<String, Unit>,
        shared: &[PathBuf],
    ) -> BTreeSet<String> {
        let stage_children: BTreeSet<String> = units
            .iter()
            .filter(|(_, u)| u.in_stages)
            .map(|(l, _)| module_name(l))
            .collect();
        let src_modules: BTreeSet<String> = units
            .keys()
            .filter(|l| l.starts_with("src/") && *l != "src/lib.rs")
            .map(|l| module_name(l))
            .collect();
        let mut reached = BTreeSet::from([own.to_string()]);
        reached.extend(shared.iter().map(|p| self.rel(p)));
        let mut todo: Vec<String> = reached.iter().cloned().collect();
        while let Some(label) = todo.pop() {
            let u = &units[&label];
            let text = self.unit_text(u);
            let mut next: Vec<String> = Vec::new();
            // File by file: an import in one file of a folder module says nothing of another.
            let sibling_texts = match label.as_str() {
                "stages/mod.rs" => vec![scan::use_declarations(&text)],
                _ if u.in_stages => u
                    .files
                    .iter()
                    .map(|f| self.text(&Files::from([f.clone()])))
                    .collect(),
                _ => Vec::new(),
            };
            let siblings = sibling_texts
                .iter()
                .flat_map(|t| scan::sibling_refs(t, &stage_children));
            for s in siblings.collect::<BTreeSet<_>>() {
                next.extend(
                    units
                        .keys()
                        .filter(|l| units[*l].in_stages && module_name(l) == s)
                        .cloned(),
                );
            }
            for m in scan::crate_module_refs(&text, &src_modules) {
                next.extend(
                    units
                        .keys()
                        .filter(|l| l.starts_with("src/") && module_name(l) == m)
                        .cloned(),
                );
            }
            for n in next {
                if reached.insert(n.clone()) {
                    todo.push(n);
                }
            }
        }
        reached
    }

    /// The hash of `files` and of every file their sources name in `include_bytes!`,
    /// `include_str!` or `include!`.
    fn hash_with_includes(&mut self, files: &Files) -> [u8; 32] {
        let mut all = files.clone();
        for f in files
            .iter()
            .filter(|f| f.extension().is_some_and(|e| e == "rs"))
        {
            let text = self.text(&Files::from([f.clone()]));
            let dir = f.parent().expect("a file is in a folder");
            for inc in scan::include_paths(&text) {
                match dir.join(&inc).canonicalize() {
                    Ok(p) if p.starts_with(&self.root) => {
                        all.insert(p);
                    }
                    _ => println!(
                        "cargo:warning=build.rs: {} includes `{inc}`, which is not a file of this \
                         repository; the code fingerprint leaves it out",
                        f.display()
                    ),
                }
            }
        }
        self.hash_files(&all)
    }

    fn hash_files(&mut self, files: &Files) -> [u8; 32] {
        let mut h = blake3::Hasher::new();
        h.update(b"jawkit/code-component/1\0");
        for f in files {
            let rel = self.rel(f);
            let bytes = self.read(f);
            h.update(&(rel.len() as u64).to_le_bytes());
            h.update(rel.as_bytes());
            h.update(&(bytes.len() as u64).to_le_bytes());
            h.update(&bytes);
        }
        *h.finalize().as_bytes()
    }

    /// `Cargo.lock` (its external packages), `Cargo.toml` (the workspace manifest) or `rustc`
    /// (`rustc -vV` and the target triple).
    fn toolchain(&mut self, name: &str) -> [u8; 32] {
        match name {
            "Cargo.lock" => {
                let lock = self.read(&self.root.join("Cargo.lock"));
                let external = scan::external_lock_entries(&String::from_utf8_lossy(&lock));
                tagged(name, external.as_bytes())
            }
            "Cargo.toml" => tagged(name, &self.read(&self.root.join("Cargo.toml"))),
            _ => {
                let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
                let v = Command::new(&rustc)
                    .arg("-vV")
                    .output()
                    .unwrap_or_else(|e| panic!("build.rs: running `{rustc} -vV`: {e}"));
                let target = std::env::var("TARGET").expect("cargo sets it");
                let text = format!("{}target: {target}\n", String::from_utf8_lossy(&v.stdout));
                tagged(name, text.as_bytes())
            }
        }
    }

    fn rel(&self, p: &Path) -> String {
        let r = p.strip_prefix(&self.root).unwrap_or(p);
        r.components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect::<Vec<_>>()
            .join("/")
    }
}

fn tagged(tag: &str, bytes: &[u8]) -> [u8; 32] {
    let mut h = blake3::Hasher::new();
    h.update(b"jawkit/code-component/1\0");
    h.update(tag.as_bytes());
    h.update(&[0]);
    h.update(bytes);
    *h.finalize().as_bytes()
}

/// The module name of a unit label: `stages/nlpca.rs` → `nlpca`, `src/pipeline/` → `pipeline`.
fn module_name(label: &str) -> String {
    let last = label
        .trim_end_matches('/')
        .rsplit('/')
        .next()
        .unwrap_or(label);
    last.trim_end_matches(".rs").to_string()
}

/// The child modules of folder `dir` (relative to `root`), by label, with their files: `x.rs`
/// (plus `x/` if present) or `x/` (all `.rs` files below it). `skip` names files that are not
/// child modules (`mod.rs`, `lib.rs`). Folders with their own `Cargo.toml` are other crates.
fn modules_in(root: &Path, dir: &str, skip: &[&str]) -> BTreeMap<String, Files> {
    let mut out: BTreeMap<String, Files> = BTreeMap::new();
    let Ok(rd) = std::fs::read_dir(root.join(dir)) else {
        return out;
    };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| Some(e.ok()?.path())).collect();
    entries.sort();
    for p in entries {
        let name = p
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        if p.is_dir() && !p.join("Cargo.toml").exists() {
            let files = rs_files(&p, &[]);
            let key = if root.join(dir).join(format!("{name}.rs")).exists() {
                format!("{dir}/{name}.rs")
            } else {
                format!("{dir}/{name}/")
            };
            out.entry(key).or_default().extend(files);
        } else if name.ends_with(".rs") && !skip.contains(&name.as_str()) {
            out.entry(format!("{dir}/{name}")).or_default().insert(p);
        }
    }
    out
}

/// Every `.rs` file below `dir`, skipping sub-folders named in `skip_top` (at the top level
/// only), `target`, and folders that hold another crate's `Cargo.toml`.
fn rs_files(dir: &Path, skip_top: &[&str]) -> Files {
    let mut out = Files::new();
    let mut todo = vec![(dir.to_path_buf(), true)];
    while let Some((d, top)) = todo.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.filter_map(|e| e.ok()) {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                let skipped = (top && skip_top.contains(&name.as_str())) || name == "target";
                if !skipped && !p.join("Cargo.toml").exists() {
                    todo.push((p, false));
                }
            } else if name.ends_with(".rs") {
                out.insert(p);
            }
        }
    }
    out
}

/// A workspace crate's files: its manifest and its library's (and build script's) sources.
fn crate_files(c: &Crate) -> Files {
    let mut f = rs_files(&c.dir, &["tests", "benches", "examples"]);
    f.retain(|p| !c.other_targets.contains(p));
    f.insert(c.dir.join("Cargo.toml"));
    f
}

/// The generated Rust source: `STAGES`, stage name → [(component, BLAKE3 hash)], and
/// `SOURCES`, every file read → the BLAKE3 hash of its bytes.
fn render(
    table: &BTreeMap<String, Vec<(String, [u8; 32])>>,
    sources: &BTreeMap<String, [u8; 32]>,
) -> String {
    let mut s = String::from(
        "// Generated by build.rs: the code fingerprint of every stage.\n\
         /// A stage's code components (name, BLAKE3 hash).\n\
         pub type Components = &'static [(&'static str, [u8; 32])];\n\
         /// Stage name → its code components.\n\
         pub static STAGES: &[(&str, Components)] = &[\n",
    );
    for (stage, comps) in table {
        writeln!(s, "    ({stage:?}, &[").unwrap();
        for (c, h) in comps {
            writeln!(s, "        ({c:?}, {h:?}),").unwrap();
        }
        s.push_str("    ]),\n");
    }
    s.push_str("];\n");
    s.push_str(
        "/// Every file the fingerprint read (path relative to the workspace root) → BLAKE3 of its bytes.\n\
         pub static SOURCES: &[(&str, [u8; 32])] = &[\n",
    );
    for (path, h) in sources {
        writeln!(s, "    ({path:?}, {h:?}),").unwrap();
    }
    s.push_str("];\n");
    s
}
