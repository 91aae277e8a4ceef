//! The model stages end to end on a pose-only actor (issue 4): a text file of se(3) vectors and
//! the ArtiSynth mandible, through `jawkit run`. Checks the report's summary keys, that changing
//! α reruns only `bounds`, `evaluation` and `report` (and `compare`), and that a bad pose line
//! is named. Small settings keep it fast in the dev profile.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;

use glam::{DQuat, DVec3};
use jawkit_geometry::{Pose, se3};

#[path = "support/cli.rs"]
mod support;
use support::*;

/// A jaw that hinges about the intercondylar axis while the condyles slide down a curved path,
/// with a lateral swing whose range shrinks as the mouth opens, and a protrusion.
fn poses(n: usize) -> Vec<[f64; 6]> {
    let centre = DVec3::new(0.0, 10.0, 20.0);
    (0..n)
        .map(|i| {
            let s = i as f64;
            let a = 0.5 - 0.5 * (s * 0.05).cos();
            let b = (s * 0.137).sin() * (1.0 - 0.6 * a);
            let c = (s * 0.071).sin() * 0.5 * (1.0 - 0.5 * a);
            let r = DQuat::from_rotation_z(0.09 * b) * DQuat::from_rotation_x(0.55 * a);
            let slide = DVec3::new(1.2 * b, -9.0 * a - 5.0 * c, -5.0 * a * a - 1.5 * c);
            se3::log(&Pose::new(r, centre + slide - r * centre))
        })
        .collect()
}

fn setup(dir: &Path, pose_text: &str) -> PathBuf {
    std::fs::write(dir.join("JawPose.txt"), pose_text).unwrap();
    std::fs::write(dir.join("jaw.obj"), jawkit_actor::assets::ARTISYNTH_JAW_OBJ).unwrap();
    let wf = dir.join("workflow.yaml");
    std::fs::write(
        &wf,
        "actors:\n  released:\n    poses: JawPose.txt\n    mesh: jaw.obj\n\
         params:\n  nlpca: {iterations: 150, seeds: [1, 2], nu_candidates: [0.001, 0.0001]}\n\
         \x20 reduction: {part_iterations: 150, refine_iterations: 150}\n\
         \x20 evaluation: {synthesis_poses: 60}\n",
    )
    .unwrap();
    wf
}

fn run(wf: &Path, extra: &[&str]) -> (Output, BTreeMap<String, String>) {
    let summary = wf.with_file_name("run.json");
    let out = jawkit()
        .arg("run")
        .arg("--workflow")
        .arg(wf)
        .arg("--summary-json")
        .arg(&summary)
        .arg("--quiet")
        .args(extra)
        .output()
        .unwrap();
    let json: serde_json::Value = std::fs::read(&summary)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default();
    let st = json["runs"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|r| {
                    (
                        r["stage"].as_str().unwrap().to_string(),
                        r["status"].as_str().unwrap().to_string(),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    (out, st)
}

#[test]
fn pose_only_actor_runs_reports_and_reruns_only_downstream() {
    let dir = tempfile::tempdir().unwrap();
    let text: String = poses(160)
        .iter()
        .map(|x| {
            x.iter()
                .map(|v| format!("{v:.9}"))
                .collect::<Vec<_>>()
                .join(" ")
                + "\n"
        })
        .collect();
    let wf = setup(dir.path(), &text);
    let (o, st) = run(&wf, &[]);
    assert!(
        o.status.success(),
        "jawkit failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(st.values().all(|s| s == "ran"), "{st:?}");
    let rep = dir.path().join("reports");
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(rep.join("released/summary.json")).unwrap()).unwrap();
    assert_eq!(s["pca"]["singular_values"].as_array().unwrap().len(), 6);
    for fam in ["pca", "nlpca"] {
        for k in 1..=6 {
            let m = &s["reconstruction_mm"][fam][k.to_string()];
            assert!(
                m["mean"].as_f64().unwrap() <= m["max"].as_f64().unwrap(),
                "{fam} {k}: {m}"
            );
        }
    }
    for key in ["final", "refined"] {
        assert!(s["reconstruction_mm"][key]["mean"].as_f64().unwrap() > 0.0);
    }
    for key in ["with_bounds", "without_bounds"] {
        assert!(
            s["synthesis"][key]["max"].as_f64().unwrap()
                >= s["synthesis"][key]["mean"].as_f64().unwrap()
        );
    }
    assert_eq!(s["seeds"].as_array().unwrap().len(), 2);
    // PCA with all six components is exact.
    assert!(s["reconstruction_mm"]["pca"]["6"]["max"].as_f64().unwrap() < 1e-6);
    for f in [
        "index.html",
        "fig5.png",
        "fig5.svg",
        "fig5a.png",
        "fig5b.png",
        "fig6a.png",
        "fig6b.png",
        "fig6a_paths.svg",
        "fig7a.svg",
        "fig12a.png",
        "fig12d.png",
        "fig13.svg",
        "singular_values.png",
    ] {
        assert!(rep.join("released").join(f).is_file(), "missing {f}");
    }
    assert!(rep.join("index.html").is_file());

    let (o, st) = run(&wf, &["--set", "params.bounds.alpha=0.3"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (stage, want) in [
        ("import", "cached"),
        ("log", "cached"),
        ("pca", "cached"),
        ("nlpca", "cached"),
        ("reduction", "cached"),
        ("bounds", "ran"),
        ("evaluation", "ran"),
        ("report", "ran"),
    ] {
        assert_eq!(
            st.get(stage).map(String::as_str),
            Some(want),
            "{stage}: {st:?}"
        );
    }
}

#[test]
fn bad_pose_line_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let wf = setup(dir.path(), "0 0 0 0 0 0\n0.1 0.2 0.3 1 2\n");
    let (o, _) = run(&wf, &[]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("line 2") && e.contains("5 columns"), "{e}");
}
