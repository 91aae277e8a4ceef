//! What the command-line tests share: the binary, the success check, a simulated capture
//! folder and a workflow that points at it.
#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `jawkit` binary of this build, without the caller's logging settings.
pub fn jawkit() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_jawkit"));
    c.env_remove("RUST_LOG");
    c
}

/// Fails with jawkit's stderr unless it succeeded.
pub fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "jawkit failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `jawkit show tracking --frame K [--actor A] --out OUT --workflow WF`, which must succeed.
pub fn show_tracking(wf: &Path, frame: &str, actor: Option<&str>, out: &Path) -> Output {
    let mut c = jawkit();
    c.args(["show", "tracking", "--frame", frame]);
    if let Some(a) = actor {
        c.args(["--actor", a]);
    }
    let o = c
        .arg("--out")
        .arg(out)
        .arg("--workflow")
        .arg(wf)
        .output()
        .unwrap();
    ok(&o);
    o
}

/// `jawkit simulate --preset tiny --quiet ARGS --out OUT`, which must succeed.
pub fn simulate_tiny(out: &Path, args: &[&str]) {
    let o = jawkit()
        .args(["simulate", "--preset", "tiny", "--quiet"])
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    ok(&o);
}

/// Writes `dir/NAME`: a `poses: tracking` workflow with its own store and one `capture:`
/// actor `cap` reading the folder `cap`.
pub fn capture_workflow(dir: &Path, name: &str, store: &str, cap: &Path) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!(
            "poses: tracking\nstore: {store}\nactors:\n  cap:\n    capture: {}\n",
            cap.display()
        ),
    )
    .unwrap();
    p
}

/// Writes relative poses (frames 0, 1, ...) as a `relative` table.
pub fn write_relative(path: &Path, poses: &[jawkit_geometry::Pose]) {
    let rows: Vec<(i64, jawkit_geometry::Pose)> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| (i as i64, *p))
        .collect();
    let t = jawkit_tables::relative::write(&rows).unwrap();
    jawkit_table::write_parquet(path, &t).unwrap();
}

/// A pose-only actor `a` made of the synthetic actor-a's true relative poses (`frames` of its
/// motion script) and its mandible, in `dir` (`poses.parquet`, `mandible.obj`,
/// `workflow.yaml` with the NLPCA `seeds`): returns the truth and the workflow's path. The
/// rig tests build its model with `jawkit run`.
pub fn pose_only_actor(
    dir: &Path,
    frames: usize,
    seeds: &str,
) -> (jawkit_actor::ActorTruth, PathBuf) {
    let truth =
        jawkit_actor::generate(&jawkit_actor::preset("actor-a").unwrap(), frames, 1).unwrap();
    write_relative(&dir.join("poses.parquet"), &truth.relative_poses());
    std::fs::write(dir.join("mandible.obj"), truth.mandible.to_obj_string()).unwrap();
    let wf = dir.join("workflow.yaml");
    std::fs::write(
        &wf,
        format!(
            "actors:\n  a:\n    poses: poses.parquet\n    mesh: mandible.obj\n\
             params:\n  nlpca: {{seeds: [{seeds}], nu_candidates: [0.001]}}\n\
             \x20 evaluation: {{synthesis_poses: 50}}\n"
        ),
    )
    .unwrap();
    (truth, wf)
}

/// `jawkit run --workflow WF --summary-json summary-TAG.json EXTRA`: the output and the
/// summary (null where none was written).
pub fn run_summary(wf: &Path, extra: &[&str], tag: &str) -> (Output, serde_json::Value) {
    let summary = wf.with_file_name(format!("summary-{tag}.json"));
    let _ = std::fs::remove_file(&summary);
    let out = jawkit()
        .arg("run")
        .arg("--workflow")
        .arg(wf)
        .arg("--summary-json")
        .arg(&summary)
        .args(extra)
        .output()
        .unwrap();
    let json = std::fs::read(&summary)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default();
    (out, json)
}

/// The summary entry of a stage.
pub fn stage<'a>(summary: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    summary["runs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["stage"] == name)
        .unwrap_or_else(|| panic!("no `{name}` in {summary}"))
}

/// `jawkit show ARGS --workflow WF`'s first line, `PATH (N rows)`, split into the table's file
/// and its row count.
pub fn show_table(wf: &Path, args: &[&str]) -> (PathBuf, usize) {
    let o = jawkit()
        .arg("show")
        .args(args)
        .arg("--workflow")
        .arg(wf)
        .output()
        .unwrap();
    ok(&o);
    let text = String::from_utf8(o.stdout).unwrap();
    let first = text.lines().next().unwrap();
    let (path, n) = first.rsplit_once(" (").unwrap();
    (
        PathBuf::from(path),
        n.trim_end_matches(" rows)").parse().unwrap(),
    )
}

/// The stored `tracking.poses` table's file.
pub fn poses_file(wf: &Path) -> PathBuf {
    show_table(wf, &["tracking", "--output", "poses", "--rows", "1"]).0
}

/// How many items the latest `tracking` run has (`tracking.frames`: one row per item, a frame
/// of the forward chain or of the backward repair).
pub fn tracking_items(wf: &Path) -> u64 {
    show_table(wf, &["tracking", "--output", "frames", "--rows", "1"]).1 as u64
}

/// The rows of a stored `tracking.poses` table.
pub fn read_poses(p: &Path) -> Vec<jawkit_tables::tracking::PoseRow> {
    jawkit_tables::tracking::read(&jawkit_table::read_parquet(p).unwrap()).unwrap()
}

/// The bits of a row's numbers, so that NaN compares equal to itself.
pub fn bits(r: &jawkit_tables::tracking::PoseRow) -> Vec<u64> {
    let p = &r.pose;
    [
        p.rotation.w,
        p.rotation.x,
        p.rotation.y,
        p.rotation.z,
        p.translation.x,
        p.translation.y,
        p.translation.z,
        r.energy,
        r.area_error_pct,
    ]
    .iter()
    .map(|v| v.to_bits())
    .collect()
}

/// Erases the first `n` teeth pixels of a grey mask PNG.
pub fn erase_pixels(p: &Path, n: usize) {
    let mut img = image::open(p).unwrap().into_luma8();
    let mut left = n;
    for px in img.pixels_mut() {
        if left > 0 && px.0[0] != 0 {
            px.0[0] = 0;
            left -= 1;
        }
    }
    assert_eq!(left, 0, "{} has fewer than {n} teeth pixels", p.display());
    img.save(p).unwrap();
}

/// The sorted mask files of one camera and jaw of a capture folder.
pub fn mask_files(cap: &Path, camera: &str, jaw: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(cap.join("masks").join(camera).join(jaw))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
}

/// The tracking stage's note in a run's output.
pub fn tracking_note(o: &std::process::Output) -> String {
    let stderr = String::from_utf8_lossy(&o.stderr);
    stderr
        .lines()
        .find(|l| l.contains("backward repair:"))
        .unwrap_or_else(|| panic!("no tracking note in the output:\n{stderr}"))
        .to_string()
}

/// The frames the note says were re-tracked: by the forward chain, and by the backward repair
/// (`...; backward repair: K jaw-frames kept, re-tracked frames A-B; re-tracked: frames C-D`).
pub fn retracked_frames(note: &str) -> (Vec<i64>, Vec<i64>) {
    let (head, forward) = note.rsplit_once("; re-tracked: ").unwrap();
    let backward = head.rsplit_once("re-tracked ").unwrap().1;
    let list = |t: &str| t.strip_prefix("frames ").map(frames_of).unwrap_or_default();
    (list(forward), list(backward))
}

/// The frames of compact ranges `3-5, 9` (the note's list).
pub fn frames_of(text: &str) -> Vec<i64> {
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        let (a, b): (i64, i64) = (a.trim().parse().unwrap(), b.trim().parse().unwrap());
        out.extend(a..=b);
    }
    out
}
