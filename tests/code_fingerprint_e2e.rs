//! The key covers the code, end to end (issue 9, part 1): in a copy of the repository, a comment
//! is added to `src/learn` and one to `src/sim`, the copy is built, and a small workflow that
//! the unchanged build (this one) ran is run again with the changed build.
//!
//! - `simulate` reruns, saying `code changed: jawkit-sim`; it writes the same folder, so
//!   `capture` and everything after it that does not run jawkit-sim stay cached (early cutoff).
//! - Every stage whose code includes jawkit-learn (`nlpca`, and through jawkit-model `relative`,
//!   `log`, `pca`, `reduction`, …) reruns, `status` and `explain` saying `code changed:
//!   jawkit-learn`; `capture`, `calibration` and `synchronisation` stay cached.
//! - A comment changes no bytes: every artefact of the second run is the first run's.
//!
//! Cost: the copy builds into a target folder of its own (cargo holds this build's lock while the
//! tests run), seeded with this build's dependency artefacts. The seed spares only part of the
//! dependencies: a package whose sources read `env!("OUT_DIR")` (serde, libc, num-traits, …)
//! records that absolute path, which differs in another target folder, so it and everything
//! above it compile again. A cold run therefore costs about a cold build of `jawkit` (measured:
//! 80 packages, 22 min under a load of 11 on 2 cores). Both folders persist under
//! `<target>/code-fingerprint-e2e/`, and the copy is refreshed file by file with the comments
//! already in, so a later run recompiles only what changed in the repository since.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const LEARN_FILE: &str = "src/learn/lib.rs";
const SIM_FILE: &str = "src/sim/lib.rs";
const COMMENT: &str = "\n// Added by tests/code_fingerprint_e2e.rs: a comment changes no bytes.\n";

/// The target folder this test binary was built in (`<target>/release/deps/<test>`).
fn this_target() -> PathBuf {
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_jawkit"));
    bin.parent()
        .and_then(Path::parent)
        .expect("<target>/release/jawkit")
        .to_path_buf()
}

/// The files git would build from: tracked ones that exist, and untracked ones not ignored.
fn repo_files(repo: &Path) -> BTreeSet<PathBuf> {
    let out = Command::new("git")
        .args([
            "ls-files",
            "-z",
            "--cached",
            "--others",
            "--exclude-standard",
        ])
        .current_dir(repo)
        .output()
        .expect("this test copies the repository with `git ls-files`: is git installed?");
    assert!(
        out.status.success(),
        "git ls-files: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
        .split(|&b| b == 0)
        .filter(|p| !p.is_empty())
        .map(|p| PathBuf::from(String::from_utf8_lossy(p).into_owned()))
        .filter(|p| repo.join(p).is_file())
        .collect()
}

/// Makes `dst` hold exactly `files` of `src`, with `COMMENT` appended to the files in `edited`,
/// rewriting only files whose bytes differ (so that files unchanged since the last run keep
/// their modification times, and cargo its build of them).
fn sync_copy(src: &Path, dst: &Path, files: &BTreeSet<PathBuf>, edited: &[&str]) {
    for f in files {
        let mut bytes = std::fs::read(src.join(f)).unwrap();
        if edited.iter().any(|e| Path::new(e) == f) {
            bytes.extend_from_slice(COMMENT.as_bytes());
        }
        let to = dst.join(f);
        if std::fs::read(&to).ok().as_deref() != Some(&bytes[..]) {
            std::fs::create_dir_all(to.parent().unwrap()).unwrap();
            std::fs::write(&to, &bytes).unwrap();
        }
    }
    let mut todo = vec![dst.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else if !files.contains(p.strip_prefix(dst).unwrap()) {
                std::fs::remove_file(&p).unwrap();
            }
        }
    }
}

/// Checks that the copy holds the sources this build was made from: every file build.rs read
/// for this build's code fingerprint has the same bytes in the copy, except the two edited
/// ones. A source edited after this build was compiled (while the test suite runs, say) would
/// otherwise show up as a code change the comments did not make: in session 5, an edit to
/// `src/track/init.rs` 28 s before the copy was taken made the report's reasons name
/// `jawkit-track`.
fn assert_copy_is_this_build(repo: &Path) {
    let stale: Vec<&str> = jawkit::fingerprint::sources()
        .filter(|(p, _)| ![LEARN_FILE, SIM_FILE].contains(p))
        .filter(|(p, h)| {
            std::fs::read(repo.join(p))
                .map(|b| jawkit_engine::Hash::of_bytes(&b))
                .ok()
                != Some(*h)
        })
        .map(|(p, _)| p)
        .collect();
    assert!(
        stale.is_empty(),
        "the working tree is not what this build was made from: {stale:?} changed since; \
         rebuild (`cargo test --release --test code_fingerprint_e2e`) without editing meanwhile"
    );
}

/// Copies this build's artefacts of non-workspace packages into `to`, once each: the
/// `.fingerprint/` and `build/` entries not named `jawkit…`, and the libraries (`lib*`) and
/// dependency files (`*.d`) of `deps/` (not the test executables). Those are what the copy can
/// reuse, since a registry package's artefacts do not depend on where the workspace is.
fn seed_target(from: &Path, to: &Path) -> usize {
    let mut copied = 0;
    for sub in ["deps", "build", ".fingerprint"] {
        let (src, dst) = (from.join("release").join(sub), to.join("release").join(sub));
        std::fs::create_dir_all(&dst).unwrap();
        for e in std::fs::read_dir(&src).unwrap() {
            let e = e.unwrap();
            let name = e.file_name().to_string_lossy().into_owned();
            let workspace = name.starts_with("jawkit") || name.starts_with("libjawkit");
            let artefact = sub != "deps" || name.starts_with("lib") || name.ends_with(".d");
            if !workspace && artefact && !dst.join(&name).exists() {
                copy_tree(&e.path(), &dst.join(&name));
                copied += 1;
            }
        }
    }
    copied
}

fn copy_tree(from: &Path, to: &Path) {
    if from.is_dir() {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            copy_tree(&e.path(), &to.join(e.file_name()));
        }
    } else {
        std::fs::copy(from, to).unwrap();
    }
}

fn jawkit(bin: &Path, args: &[&str], wf: &Path) -> String {
    let out = Command::new(bin)
        .args(args)
        .arg("--workflow")
        .arg(wf)
        .env_remove("RUST_LOG")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{} {args:?} failed:\n{}",
        bin.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Stage → "ran"/"cached" of one `jawkit run`.
fn run(bin: &Path, wf: &Path, extra: &[&str]) -> BTreeMap<String, String> {
    let summary = wf.with_file_name("summary.json");
    let mut args = vec![
        "run",
        "--quiet",
        "--summary-json",
        summary.to_str().unwrap(),
    ];
    args.extend(extra);
    jawkit(bin, &args, wf);
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    s["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["stage"].as_str().unwrap().into(),
                r["status"].as_str().unwrap().into(),
            )
        })
        .collect()
}

/// Stage → its reasons (empty when up to date), from `jawkit status --json`.
fn status(bin: &Path, wf: &Path) -> BTreeMap<String, Vec<String>> {
    let v: serde_json::Value =
        serde_json::from_str(&jawkit(bin, &["status", "--json"], wf)).unwrap();
    v.as_array()
        .expect("status --json is a list of nodes")
        .iter()
        .map(|n| {
            let reasons = n["state"]["reasons"]
                .as_array()
                .cloned()
                .unwrap_or_default();
            let reasons = reasons
                .iter()
                .map(|r| r.as_str().unwrap().to_string())
                .collect();
            (n["stage"].as_str().unwrap().to_string(), reasons)
        })
        .collect()
}

/// Node → its latest outputs, from the store's records.
fn artefacts(store: &Path) -> BTreeMap<String, serde_json::Value> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(store.join("latest")).unwrap() {
        let key = std::fs::read_to_string(e.unwrap().path()).unwrap();
        let rec = store.join("runs").join(format!("{}.json", key.trim()));
        let rec: serde_json::Value = serde_json::from_slice(&std::fs::read(rec).unwrap()).unwrap();
        out.insert(
            rec["node"].as_str().unwrap().to_string(),
            rec["outputs"].clone(),
        );
    }
    out
}

/// Builds the copy's `jawkit` into `target`; returns the binary.
fn build_copy(repo: &Path, target: &Path) -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let t0 = Instant::now();
    let out = Command::new(&cargo)
        .args(["build", "--release", "--offline", "--bin", "jawkit"])
        .env("CARGO_TARGET_DIR", target)
        .current_dir(repo)
        .output()
        .unwrap_or_else(|e| panic!("running {cargo}: {e}"));
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "building the copy failed:\n{log}");
    let compiled: Vec<&str> = log
        .lines()
        .filter(|l| l.trim_start().starts_with("Compiling"))
        .collect();
    eprintln!(
        "copy built in {:.0} s; {} packages compiled:\n{}",
        t0.elapsed().as_secs_f64(),
        compiled.len(),
        compiled.join("\n")
    );
    target.join("release").join("jawkit")
}

/// The stages whose fingerprint in this build includes `component`.
fn stages_with(component: &str) -> BTreeSet<String> {
    jawkit::fingerprint::table()
        .filter(|(_, comps)| comps.iter().any(|(c, _)| *c == component))
        .map(|(s, _)| s.to_string())
        .collect()
}

#[test]
fn a_library_change_reruns_the_stages_that_run_it_and_names_it() {
    let t0 = Instant::now();
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let work = this_target().join("code-fingerprint-e2e");
    let (repo, target) = (work.join("repo"), work.join("target"));
    std::fs::create_dir_all(&repo).unwrap();
    let files = repo_files(here);
    for f in [LEARN_FILE, SIM_FILE] {
        assert!(
            files.contains(Path::new(f)),
            "{f} is gone: point the test at another file"
        );
    }
    // The copy holds the comments from the start: the unchanged build is this one.
    sync_copy(here, &repo, &files, &[LEARN_FILE, SIM_FILE]);
    assert_copy_is_this_build(&repo);
    let seeded = seed_target(&this_target(), &target);
    eprintln!(
        "copy refreshed, {seeded} dependency artefacts seeded, in {:.1} s",
        t0.elapsed().as_secs_f64()
    );

    // The unchanged build (this one: its sources are the copy's) runs the workflow.
    let dir = tempfile::tempdir().unwrap();
    let wf = dir.path().join("workflow.yaml");
    std::fs::write(
        &wf,
        "poses: truth\nactors:\n  tiny:\n    simulate: {preset: tiny, frames: 40, seed: 3}\n\
         params:\n  nlpca: {iterations: 100, seeds: [1, 2], nu_candidates: [0.001, 0.0001]}\n\
         \x20 reduction: {part_iterations: 100, refine_iterations: 100}\n\
         \x20 evaluation: {synthesis_poses: 60}\n",
    )
    .unwrap();
    let old = PathBuf::from(env!("CARGO_BIN_EXE_jawkit"));
    let first = run(&old, &wf, &[]);
    assert!(first.values().all(|s| s == "ran"), "{first:?}");
    let before = artefacts(&dir.path().join(".jawkit/store"));

    let new = build_copy(&repo, &target);
    let t_checks = Instant::now();

    let st = status(&new, &wf);
    assert_eq!(st["simulate"], ["code changed: jawkit-sim"], "{st:?}");
    let ran = run(&new, &wf, &["--until", "simulate"]);
    assert_eq!(ran["simulate"], "ran");

    // simulate wrote the same folder: what does not run jawkit-sim is up to date, and what
    // runs jawkit-learn is stale for that reason alone.
    let st = status(&new, &wf);
    let learn = stages_with("jawkit-learn");
    let sim = stages_with("jawkit-sim");
    assert!(
        learn.contains("nlpca") && !learn.contains("capture"),
        "{learn:?}"
    );
    assert_eq!(
        sim,
        BTreeSet::from(["simulate".to_string()]),
        "only simulate runs jawkit-sim"
    );
    assert_eq!(st["nlpca"][0], "code changed: jawkit-learn", "{st:?}");
    for (stage, reasons) in &st {
        // Besides its own code, a stage may wait on a stale one before it (status cannot see
        // through a stage that has not rerun yet).
        let (own, waits) = reasons.split_at(learn.contains(stage) as usize);
        if learn.contains(stage) {
            assert_eq!(own, ["code changed: jawkit-learn"], "{stage}: {st:?}");
        }
        let waits = waits.iter().all(|r| r.starts_with("it reads from"));
        assert!(waits, "{stage}: {reasons:?}");
    }
    let explain = jawkit(&new, &["explain", "nlpca", "--actor", "tiny"], &wf);
    assert!(
        explain.contains("  - code changed: jawkit-learn"),
        "{explain}"
    );

    let second = run(&new, &wf, &[]);
    for (stage, s) in &second {
        let expect = if learn.contains(stage) {
            "ran"
        } else {
            "cached"
        };
        assert_eq!(s, expect, "{stage}: {second:?}");
    }
    for s in ["simulate", "capture", "calibration", "synchronisation"] {
        assert_eq!(second[s], "cached", "{s}");
    }
    assert_eq!(
        artefacts(&dir.path().join(".jawkit/store")),
        before,
        "a comment changes no bytes"
    );
    eprintln!(
        "checks with the changed build took {:.1} s; the whole test {:.0} s",
        t_checks.elapsed().as_secs_f64(),
        t0.elapsed().as_secs_f64()
    );
}
