//! The engine's promises, checked through the real command line on a small synthetic actor:
//! reruns are cached, a killed run resumes, concurrent runs are safe, artefacts are
//! byte-identical across stores, damage is detected, and errors name what to fix.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

#[path = "support/cli.rs"]
mod support;
use support::*;

/// A workflow for the `tiny` preset in a fresh folder.
fn workflow(dir: &Path, frames: usize, until_extra: &str) -> PathBuf {
    let p = dir.join("workflow.yaml");
    std::fs::write(
        &p,
        format!(
            "poses: truth\nactors:\n  tiny:\n    simulate: {{preset: tiny, frames: {frames}, seed: 3}}\n{until_extra}"
        ),
    )
    .unwrap();
    p
}

/// [`run_summary`] with a summary file of its own per call.
fn run(wf: &Path, extra: &[&str]) -> (Output, serde_json::Value) {
    run_summary(wf, extra, &rand_suffix())
}

fn rand_suffix() -> String {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static N: AtomicUsize = AtomicUsize::new(0);
    format!(
        "{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    )
}

fn statuses(summary: &serde_json::Value) -> BTreeMap<String, String> {
    summary["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["stage"].as_str().unwrap().to_string(),
                r["status"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// Every node's latest output hashes, from the store's records.
fn artefacts(store: &Path) -> BTreeMap<String, serde_json::Value> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(store.join("latest")).unwrap() {
        let key = std::fs::read_to_string(e.unwrap().path()).unwrap();
        let rec: serde_json::Value = serde_json::from_slice(
            &std::fs::read(store.join("runs").join(format!("{}.json", key.trim()))).unwrap(),
        )
        .unwrap();
        out.insert(
            rec["node"].as_str().unwrap().to_string(),
            rec["outputs"].clone(),
        );
    }
    out
}

#[test]
fn second_run_is_all_cached_and_fast() {
    let dir = tempfile::tempdir().unwrap();
    let wf = workflow(dir.path(), 24, "");
    let t0 = Instant::now();
    let (o, s1) = run(&wf, &["--until", "capture"]);
    ok(&o);
    let first = t0.elapsed();
    assert!(statuses(&s1).values().all(|s| s == "ran"), "{s1}");
    let t0 = Instant::now();
    let (o, s2) = run(&wf, &["--until", "capture"]);
    ok(&o);
    let second = t0.elapsed();
    assert!(statuses(&s2).values().all(|s| s == "cached"), "{s2}");
    // Not a timing test: a sanity bound far above the real figure (README has the numbers).
    assert!(second < first, "second run {second:?} vs first {first:?}");
}

#[test]
fn killed_run_resumes_without_redoing_finished_items() {
    let dir = tempfile::tempdir().unwrap();
    let wf = workflow(dir.path(), 160, "");
    let store = dir.path().join(".jawkit/store");
    let mut child = jawkit()
        .args(["run", "--quiet", "--until", "simulate", "--workflow"])
        .arg(&wf)
        .spawn()
        .unwrap();
    // Wait until some items are recorded, then kill the process mid-stage.
    let deadline = Instant::now() + Duration::from_secs(120);
    let count_items = || -> usize {
        std::fs::read_dir(store.join("items"))
            .map(|d| {
                d.flatten()
                    .map(|s| {
                        // A kill during a write leaves its temporary `.name.tmp-…` file: that
                        // item was not recorded.
                        std::fs::read_dir(s.path())
                            .map(|x| {
                                x.flatten()
                                    .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
                                    .count()
                            })
                            .unwrap_or(0)
                    })
                    .sum()
            })
            .unwrap_or(0)
    };
    while count_items() < 10 {
        assert!(Instant::now() < deadline, "no items recorded in time");
        if child.try_wait().unwrap().is_some() {
            panic!("the run finished before it could be killed; make the test actor bigger");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = count_items();
    let (o, s) = run(&wf, &["--until", "simulate"]);
    ok(&o);
    let sim = &s["runs"].as_array().unwrap()[0];
    assert_eq!(sim["stage"], "simulate");
    let cached = sim["items_cached"].as_u64().unwrap() as usize;
    let ran = sim["items_ran"].as_u64().unwrap() as usize;
    // Every item recorded before the kill is reused; only the rest is computed.
    assert!(
        cached >= before,
        "cached {cached}, but {before} items were recorded before the kill"
    );
    assert!(
        ran > 0,
        "the killed run had already finished every item ({cached}); make the test actor bigger"
    );
    // The resumed folder is the same as one made in one go.
    let dir2 = tempfile::tempdir().unwrap();
    let wf2 = workflow(dir2.path(), 160, "");
    let (o, _) = run(&wf2, &["--until", "simulate", "--quiet"]);
    ok(&o);
    assert_eq!(
        artefacts(&store)["tiny/simulate"],
        artefacts(&dir2.path().join(".jawkit/store"))["tiny/simulate"]
    );
}

#[test]
fn concurrent_runs_share_the_store_safely() {
    let dir = tempfile::tempdir().unwrap();
    let wf = workflow(dir.path(), 24, "");
    let spawn = |name: &str| {
        jawkit()
            .args(["run", "--until", "capture", "--workflow"])
            .arg(&wf)
            .arg("--summary-json")
            .arg(dir.path().join(name))
            .output()
    };
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(|| spawn("a.json").unwrap());
        std::thread::sleep(Duration::from_millis(50));
        let b = s.spawn(|| spawn("b.json").unwrap());
        (a.join().unwrap(), b.join().unwrap())
    });
    ok(&a);
    ok(&b);
    let read = |n: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.path().join(n)).unwrap()).unwrap()
    };
    let (sa, sb) = (statuses(&read("a.json")), statuses(&read("b.json")));
    // One did the work; the other waited for the lock and then found it all cached.
    let all = |m: &BTreeMap<String, String>, v: &str| m.values().all(|s| s == v);
    assert!(
        (all(&sa, "ran") && all(&sb, "cached")) || (all(&sb, "ran") && all(&sa, "cached")),
        "{sa:?} {sb:?}"
    );
    let waited =
        String::from_utf8_lossy(&a.stderr).to_string() + &String::from_utf8_lossy(&b.stderr);
    assert!(waited.contains("another jawkit process"), "{waited}");
}

#[test]
fn two_stores_give_byte_identical_artefacts_and_damage_is_recomputed() {
    let d1 = tempfile::tempdir().unwrap();
    let d2 = tempfile::tempdir().unwrap();
    for d in [&d1, &d2] {
        let (o, _) = run(
            &workflow(d.path(), 24, ""),
            &["--until", "capture", "--quiet"],
        );
        ok(&o);
    }
    let (s1, s2) = (
        d1.path().join(".jawkit/store"),
        d2.path().join(".jawkit/store"),
    );
    let a1 = artefacts(&s1);
    assert_eq!(a1, artefacts(&s2));
    // Damage one table of the capture stage: the next run notices, recomputes it, and the
    // stages after it stay cached because the recomputed bytes are the same (early cutoff).
    let h = a1["tiny/capture"]["meta"]["hash"]
        .as_str()
        .unwrap()
        .to_string();
    let p = s1
        .join("objects")
        .join(&h[..2])
        .join(format!("{h}.parquet"));
    std::fs::write(&p, b"not parquet").unwrap();
    let (o, s) = run(&d1.path().join("workflow.yaml"), &["--until", "capture"]);
    ok(&o);
    assert_eq!(statuses(&s)["capture"], "ran");
    assert_eq!(statuses(&s)["simulate"], "cached");
    assert!(String::from_utf8_lossy(&o.stderr).contains("no longer matches its hash"));
    assert_eq!(artefacts(&s1), a1);
}

#[test]
fn bad_input_and_usage_errors_name_what_to_fix() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    std::fs::create_dir_all(cap.join("video")).unwrap();
    let wf = dir.path().join("workflow.yaml");
    std::fs::write(
        &wf,
        format!("actors:\n  someone: {{capture: {}}}\n", cap.display()),
    )
    .unwrap();
    let (o, _) = run(&wf, &["--until", "capture"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("capture.yaml"), "{err}");

    let o = jawkit()
        .args(["run", "--actor", "nobody", "--workflow"])
        .arg(&wf)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nobody"));

    std::fs::write(
        &wf,
        "actors:\n  a: {simulate: {preset: tiny}}\nparams:\n  bounds: {alhpa: 0.2}\n",
    )
    .unwrap();
    let o = jawkit()
        .args(["status", "--workflow"])
        .arg(&wf)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    assert!(out.contains("params.bounds.alhpa"), "{out}");
    assert_eq!(o.status.code(), Some(2), "{out}");
}

/// A wrong type or an out-of-range parameter is refused when the workflow is loaded, before
/// any stage runs, with the key and the range named, as a usage error (exit code 2).
#[test]
fn out_of_range_parameters_are_refused_at_load() {
    let dir = tempfile::tempdir().unwrap();
    let wf = workflow(dir.path(), 8, "");
    for (set, want) in [
        (
            "params.nlpca.iterations=0",
            "params.nlpca.iterations = 0 is out of range: expected ≥ 1",
        ),
        (
            "params.synchronisation.gamma=0",
            "params.synchronisation.gamma = 0 is out of range: expected > 0",
        ),
        (
            "params.bounds.alpha=wide",
            "params.bounds.alpha = \"wide\": invalid type",
        ),
        ("params.nlpca.optimiser=adam", "expected `lbfgs` or `cg`"),
        (
            "actors.tiny.simulate.preset=nobody",
            "params.simulate.preset = \"nobody\"",
        ),
    ] {
        let o = jawkit()
            .args(["run", "--quiet", "--workflow"])
            .arg(&wf)
            .args(["--set", set])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(want), "{set}: {err}");
        assert!(
            !dir.path().join(".jawkit").exists(),
            "{set}: the store was opened"
        );
    }
}

/// The calibration stage writes `cameras.yaml` in the layout of a ready-made calibration; a
/// capture that brings that file instead of checkerboard views gets the same cameras, and a
/// broken one is refused with the file named.
#[test]
fn a_written_cameras_yaml_is_a_valid_ready_made_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    simulate_tiny(&cap, &["--frames", "8", "--seed", "5"]);
    let write_wf = |name: &str, store: &str| capture_workflow(dir.path(), name, store, &cap);
    let show = |wf: &Path, output: &str| {
        let o = jawkit()
            .args(["show", "calibration", "--output", output, "--rows", "10"])
            .arg("--workflow")
            .arg(wf)
            .output()
            .unwrap();
        ok(&o);
        String::from_utf8(o.stdout).unwrap()
    };
    let wf1 = write_wf("one.yaml", "s1");
    let (o, _) = run(&wf1, &["--until", "calibration"]);
    ok(&o);
    let folder = show(&wf1, "cameras_yaml");
    let yaml = std::fs::read_to_string(Path::new(folder.trim()).join("cameras.yaml")).unwrap();
    assert!(yaml.contains("RMS") && yaml.contains("cam0:"), "{yaml}");
    let first = show(&wf1, "cameras");

    // Replace the views by the written file.
    for e in std::fs::read_dir(cap.join("calibration")).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            std::fs::remove_dir_all(&p).unwrap();
        }
    }
    std::fs::write(cap.join("calibration/cameras.yaml"), &yaml).unwrap();
    let wf2 = write_wf("two.yaml", "s2");
    let (o, _) = run(&wf2, &["--until", "calibration"]);
    ok(&o);
    let second = show(&wf2, "cameras");
    // Same intrinsics and extrinsics (the table's first line names the file; compare columns
    // up to the RMS, which a ready-made file does not have).
    let cols = |t: &str| -> Vec<String> {
        t.lines()
            .skip(1)
            .map(|l| l.split('\t').take(24).collect::<Vec<_>>().join("\t"))
            .collect()
    };
    assert_eq!(cols(&first), cols(&second));

    // A broken rotation is refused, naming the file and what to fix.
    let bad = yaml.replacen("- - 1.0", "- - 2.0", 1);
    assert_ne!(bad, yaml);
    std::fs::write(cap.join("calibration/cameras.yaml"), &bad).unwrap();
    let wf3 = write_wf("three.yaml", "s3");
    let (o, _) = run(&wf3, &["--until", "calibration"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("cameras.yaml") && err.contains("not a rotation"),
        "{err}"
    );
}
