//! Truth wherever it exists (issue 10): a `capture:` actor whose folder has `truth/` (as
//! `jawkit simulate --out DIR` writes) is measured against it exactly as the `simulate:` actor
//! that made the same folder, and `poses: truth` works for it; a capture without truth is
//! refused with the missing file named, and a broken truth file is named by the validation.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Output;

#[path = "support/cli.rs"]
mod support;
use support::*;

/// `jawkit run --workflow WF --quiet EXTRA`.
fn run(wf: &Path, extra: &[&str]) -> Output {
    jawkit()
        .args(["run", "--quiet", "--workflow"])
        .arg(wf)
        .args(extra)
        .output()
        .unwrap()
}

/// Every node's latest outputs in the store: (node, output) → content hash. The node is the
/// name of its `latest/` file (two nodes of one key share a run record, which names the node
/// that ran it).
fn outputs(store: &Path) -> BTreeMap<(String, String), String> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(store.join("latest")).unwrap() {
        let e = e.unwrap();
        let key = std::fs::read_to_string(e.path()).unwrap();
        let rec: serde_json::Value = serde_json::from_slice(
            &std::fs::read(store.join("runs").join(format!("{}.json", key.trim()))).unwrap(),
        )
        .unwrap();
        let file = e.file_name().into_string().unwrap();
        let node = file.trim_end_matches(".json").replace("__", "/");
        for (name, a) in rec["outputs"].as_object().unwrap() {
            out.insert(
                (node.clone(), name.clone()),
                a["hash"].as_str().unwrap().to_string(),
            );
        }
    }
    out
}

/// Rows of an actor's stored table, through `jawkit show STAGE --output NAME`.
fn rows(wf: &Path, actor: &str, stage: &str, output: &str) -> usize {
    let args = [stage, "--output", output, "--rows", "0", "--actor", actor];
    show_table(wf, &args).1
}

/// Small model settings, so that the whole pipeline runs in seconds: short trainings for a test
/// of plumbing, and α widened as in `tests/tracking.rs`: the rig of 20
/// frames trained 150 iterations spreads its parameters too thinly for actor-a's α = 0.23 (the
/// bounds stage then refuses it, naming the α it needs; with the moments input map, the
/// smallest circumradius was 0.25).
const FAST_MODEL: &str = "params:\n  nlpca: {iterations: 150, seeds: [1, 2], nu_candidates: [0.001]}\n\
     \x20 reduction: {part_iterations: 150, refine_iterations: 150}\n\
     \x20 bounds: {alpha: 10.0}\n\
     \x20 evaluation: {synthesis_poses: 60}\n";

#[test]
fn a_capture_with_truth_is_measured_like_the_simulated_actor_and_takes_poses_truth() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    simulate_tiny(
        &cap,
        &[
            "--frames",
            "20",
            "--seed",
            "3",
            "--size",
            "640x360",
            "--subframe",
        ],
    );
    let wf = dir.path().join("workflow.yaml");
    std::fs::write(
        &wf,
        format!(
            "poses: truth\nstore: store\nactors:\n  sim:\n    simulate: {{preset: tiny, frames: 20, seed: 3}}\n  cap:\n    capture: {}\n{FAST_MODEL}",
            cap.display()
        ),
    )
    .unwrap();
    let o = run(&wf, &[]);
    ok(&o);
    let out = outputs(&dir.path().join("store"));
    let of = |actor: &str, stage: &str, name: &str| {
        out.get(&(format!("{actor}/{stage}"), name.to_string()))
            .unwrap_or_else(|| panic!("no {actor}/{stage} {name} in {out:?}"))
            .clone()
    };
    // The truth, its measurements, the true poses and the model built on them: the same
    // bytes for the capture as for the simulated actor.
    for (stage, name) in [
        ("capture", "truth"),
        ("capture", "truth_poses"),
        ("calibration", "vs_truth"),
        ("synchronisation", "vs_truth"),
        ("relative", "relative"),
        ("nlpca", "models"),
        ("evaluation", "errors"),
        ("evaluation", "metrics"),
    ] {
        assert_eq!(
            of("cap", stage, name),
            of("sim", stage, name),
            "{stage}.{name}"
        );
    }
    for (stage, name) in [
        ("calibration", "vs_truth"),
        ("synchronisation", "vs_truth"),
        ("capture", "truth_poses"),
    ] {
        assert!(rows(&wf, "cap", stage, name) > 0, "{stage}.{name} is empty");
    }
    // The report of the capture says how it fares against the truth.
    let summary: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("reports/cap/summary.json")).unwrap(),
    )
    .unwrap();
    assert!(
        summary["truth"]["final_vs_truth_mm"].is_object(),
        "no truth section in {summary}"
    );
}

#[test]
fn poses_truth_without_truth_names_the_missing_file_and_bad_truth_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    simulate_tiny(&cap, &["--frames", "4", "--seed", "3"]);
    std::fs::remove_dir_all(cap.join("truth")).unwrap();
    let wf = capture_workflow(dir.path(), "wf.yaml", "store", &cap);
    let text = std::fs::read_to_string(&wf).unwrap();
    std::fs::write(&wf, text.replace("poses: tracking", "poses: truth")).unwrap();
    let o = run(&wf, &["--until", "capture"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    let missing = cap.join("truth").join("poses.parquet");
    assert!(
        err.contains(&missing.display().to_string()) && err.contains("poses: tracking"),
        "{err}"
    );

    // A truth/ folder without one of its files: the validation names it.
    let cap2 = dir.path().join("cap2");
    simulate_tiny(&cap2, &["--frames", "4", "--seed", "3"]);
    std::fs::remove_file(cap2.join("truth/sync.yaml")).unwrap();
    let wf2 = capture_workflow(dir.path(), "wf2.yaml", "store", &cap2);
    let o = run(&wf2, &["--until", "calibration"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("truth/sync.yaml"), "{err}");
}
