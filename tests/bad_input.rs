//! Issue 12's bad inputs and faults, each through the real command line: what used to give a
//! silent wrong result is an error, and what gave a weak answer names the file, frame or key
//! and what to fix.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

#[path = "support/cli.rs"]
mod support;
use support::*;
#[path = "support/capture.rs"]
mod capture;
use capture::*;
#[path = "support/scans.rs"]
mod scans;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `jawkit run --workflow WF ARGS`.
fn run_wf(wf: &Path, args: &[&str]) -> Output {
    jawkit()
        .arg("run")
        .arg("--workflow")
        .arg(wf)
        .args(args)
        .output()
        .unwrap()
}

/// The capture's board as `--board` and `--square` take it.
fn board(cap: &Path) -> (String, String) {
    let y: serde_norway::Value =
        serde_norway::from_str(&std::fs::read_to_string(cap.join("capture.yaml")).unwrap())
            .unwrap();
    let ic = &y["board"]["inner_corners"];
    (
        format!("{}x{}", ic[0].as_u64().unwrap(), ic[1].as_u64().unwrap()),
        y["board"]["square"].as_f64().unwrap().to_string(),
    )
}

#[test]
fn a_truncated_video_jpeg_is_an_error_naming_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let cap = copy_fixture(dir.path());
    let frame = "video/cam1/000005.jpg";
    truncate(&cap.join(frame), 1.0 / 3.0);
    let (code, text) = check(&cap);
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains(&format!("error: {frame}: unreadable image")) && text.contains("truncated"),
        "{text}"
    );
    let wf = capture_workflow(dir.path(), "wf.yaml", "store", &cap);
    let o = run_wf(&wf, &["--until", "synchronisation", "--quiet"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("000005.jpg") && stderr(&o).contains("truncated"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_truncated_mask_or_jpeg_bytes_in_a_png_mask_fail_validation() {
    let dir = tempfile::tempdir().unwrap();
    let cap = copy_fixture(dir.path());
    let half = first_file(&cap, "masks/cam0/upper");
    truncate(&cap.join(&half), 0.5);
    let lossy = first_file(&cap, "masks/cam2/lower");
    let img = image::open(cap.join(&lossy)).unwrap();
    img.to_luma8()
        .save_with_format(cap.join(&lossy), image::ImageFormat::Jpeg)
        .unwrap();
    let (code, text) = check(&cap);
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains(&half) && text.contains("cannot be decoded"),
        "{text}"
    );
    assert!(
        text.contains(&lossy) && text.contains("Jpeg data, not PNG"),
        "{text}"
    );
}

/// Waits until `dir` holds at least `n` files (up to two minutes).
fn wait_for_files(dir: &Path, n: usize) {
    let t0 = Instant::now();
    while std::fs::read_dir(dir).map_or(0, |d| d.count()) < n {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "{} never filled",
            dir.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn simulate_cmd(out: &Path) -> Command {
    let mut c = jawkit();
    c.args([
        "simulate", "--preset", "tiny", "--frames", "20", "--quiet", "--out",
    ])
    .arg(out)
    .stderr(Stdio::piped());
    c
}

#[test]
fn a_simulate_killed_late_leaves_no_folder_that_validates() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut child = simulate_cmd(&out).spawn().unwrap();
    let partial = dir.path().join(format!(".out.partial-{}", child.id()));
    wait_for_files(&partial.join("video/cam0"), 10);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!out.exists(), "a killed simulate left {}", out.display());
    assert_eq!(check(&out).0, 1);
    // The next run cleans up the dead run's partial folder and writes a complete one.
    let o = simulate_cmd(&out).output().unwrap();
    ok(&o);
    assert!(!partial.exists(), "{} was left behind", partial.display());
    let (code, text) = check(&out);
    assert!(code == 0 || code == 3, "{text}");
}

#[test]
fn two_simulates_into_one_out_keep_both_results() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let a = simulate_cmd(&out).spawn().unwrap();
    let b = simulate_cmd(&out).spawn().unwrap();
    let outs = [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()];
    let failed: Vec<&Output> = outs.iter().filter(|o| !o.status.success()).collect();
    assert_eq!(failed.len(), 1, "exactly one of two runs can own --out");
    let err = stderr(failed[0]);
    assert!(
        err.contains("was written by another run while this one worked"),
        "{err}"
    );
    let kept = err
        .split("complete capture is kept in ")
        .nth(1)
        .and_then(|r| r.split(" (").next())
        .unwrap_or_else(|| panic!("no kept folder named in {err}"));
    for folder in [out.as_path(), Path::new(kept)] {
        let (code, text) = check(folder);
        assert!(code == 0 || code == 3, "{}: {text}", folder.display());
    }
}

#[test]
fn json_outputs_write_through_links_and_fifos_and_calibrate_takes_a_folder() {
    let dir = tempfile::tempdir().unwrap();
    let cap = fixture();
    let (b, square) = board(cap);
    let calibrate = |json: &Path| {
        jawkit()
            .args(["calibrate", "--board", &b, "--square", &square])
            .arg(cap.join("calibration/cam0"))
            .arg("--json")
            .arg(json)
            .output()
            .unwrap()
    };
    let link = dir.path().join("link.json");
    std::os::unix::fs::symlink("real.json", &link).unwrap();
    let o = calibrate(&link);
    ok(&o);
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    let real: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("real.json")).unwrap()).unwrap();
    assert!(
        real["fx"].as_f64().unwrap() > 0.0 && real["views_used"].as_u64().unwrap() >= 3,
        "{real}"
    );
    let fifo = dir.path().join("fifo");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(&fifo).unwrap())
    };
    ok(&calibrate(&fifo));
    let through: serde_json::Value = serde_json::from_slice(&reader.join().unwrap()).unwrap();
    assert_eq!(through["fx"], real["fx"]);
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    // --summary-json through a link too.
    let wf = dir.path().join("wf.yaml");
    std::fs::write(
        &wf,
        format!("actors:\n  c: {{capture: {}}}\n", cap.display()),
    )
    .unwrap();
    let summary = dir.path().join("summary-link.json");
    std::os::unix::fs::symlink("summary-real.json", &summary).unwrap();
    let o = run_wf(
        &wf,
        &[
            "--until",
            "capture",
            "--quiet",
            "--summary-json",
            summary.to_str().unwrap(),
        ],
    );
    ok(&o);
    assert!(
        std::fs::symlink_metadata(&summary)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(
        std::fs::read_to_string(dir.path().join("summary-real.json"))
            .unwrap()
            .contains("\"runs\"")
    );
}

#[test]
fn calibrate_refuses_bad_squares_empty_folders_and_degenerate_view_sets() {
    let dir = tempfile::tempdir().unwrap();
    let cap = fixture();
    let (b, square) = board(cap);
    let shot = cap.join(first_file(cap, "calibration/cam0"));
    for bad in ["0", "nan", "-1"] {
        let o = jawkit()
            .args(["calibrate", "--board", &b, "--square", bad])
            .arg(&shot)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "--square {bad}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!(
                "--square {}: give the side of one board square",
                bad.parse::<f64>().unwrap()
            )),
            "{}",
            stderr(&o)
        );
    }
    let o = jawkit()
        .args(["calibrate", "--board", &b, "--square", &square])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("is a folder with no .png or .jpg images"),
        "{}",
        stderr(&o)
    );
    // One view three times: an excellent RMS from a board in one orientation.
    let o = jawkit()
        .args(["calibrate", "--board", &b, "--square", &square])
        .args([&shot, &shot, &shot])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("only 1 orientation(s)") || err.contains("tilt the board differently"),
        "{err}"
    );
    assert!(err.contains("shoot") || err.contains("tilt"), "{err}");
}

/// A pose-only workflow in `dir` with `n` se(3) rows and `mesh` as the mesh text.
fn pose_only(dir: &Path, n: usize, mesh: &str) -> PathBuf {
    let rows: String = (0..n).map(|i| format!("0.0{i} 0 0 0 -{i}.5 0\n")).collect();
    std::fs::write(dir.join("JawPose.txt"), rows).unwrap();
    std::fs::write(dir.join("jaw.obj"), mesh).unwrap();
    let wf = dir.join("workflow.yaml");
    std::fs::write(
        &wf,
        "actors:\n  p:\n    poses: JawPose.txt\n    mesh: jaw.obj\n",
    )
    .unwrap();
    wf
}

#[test]
fn import_says_how_many_poses_it_needs_and_refuses_an_empty_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let jaw = jawkit_actor::assets::ARTISYNTH_JAW_OBJ;
    for n in [1, 3] {
        let o = run_wf(
            &pose_only(dir.path(), n, jaw),
            &["--until", "import", "--quiet"],
        );
        assert_eq!(o.status.code(), Some(1));
        let want = format!("{n} pose(s), but the model needs at least 20");
        assert!(
            stderr(&o).contains(&want) && stderr(&o).contains("JawPose.txt"),
            "{}",
            stderr(&o)
        );
    }
    let o = run_wf(
        &pose_only(dir.path(), 30, ""),
        &["--until", "import", "--quiet"],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("jaw.obj: no vertices"),
        "{}",
        stderr(&o)
    );
    ok(&run_wf(
        &pose_only(dir.path(), 30, jaw),
        &["--until", "import", "--quiet"],
    ));
}

#[test]
fn workflow_defects_are_usage_errors_that_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let wf = dir.path().join("workflow.yaml");
    let status = |text: Option<&str>, extra: &[&str]| {
        if let Some(t) = text {
            std::fs::write(&wf, t).unwrap();
        }
        let o = jawkit()
            .args(["status", "--workflow"])
            .arg(&wf)
            .args(extra)
            .output()
            .unwrap();
        (o.status.code(), stderr(&o))
    };
    let good = "actors:\n  a: {simulate: {preset: tiny}}\n";
    for (text, extra, want) in [
        (
            Some(good),
            vec!["--set", "params.bounds.alpha"],
            "expected KEY=VALUE",
        ),
        (
            Some("actor:\n  a: {simulate: {preset: tiny}}\n"),
            vec![],
            "unknown field `actor`",
        ),
        (
            Some(""),
            vec![],
            "is empty: a workflow needs at least `actors:`",
        ),
        (
            Some(
                "actors:\n  a: {simulate: {preset: tiny}}\nactors:\n  b: {simulate: {preset: tiny}}\n",
            ),
            vec![],
            "duplicate entry with key \"actors\"",
        ),
        (
            Some("actors:\n  a: {simulate: {preset: tiny, frames: 8, frames: 9}}\n"),
            vec![],
            "duplicate entry with key \"frames\"",
        ),
    ] {
        let (code, err) = status(text, &extra);
        assert_eq!(code, Some(2), "{want}: {err}");
        assert!(
            err.contains(want) && err.contains("workflow.yaml"),
            "{want}: {err}"
        );
    }
    std::fs::remove_file(&wf).unwrap();
    let (code, err) = status(None, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("reading the workflow file") && err.contains("workflow.yaml"),
        "{err}"
    );
}

#[test]
fn a_store_that_is_a_file_and_a_dangling_frame_link_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let cap = copy_fixture(dir.path());
    std::fs::write(dir.path().join("storefile"), b"").unwrap();
    let wf = capture_workflow(dir.path(), "wf.yaml", "storefile", &cap);
    let o = run_wf(&wf, &["--until", "capture", "--quiet"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("storefile is a file, not a folder"),
        "{}",
        stderr(&o)
    );
    let link = cap.join("video/cam0/000999.jpg");
    std::os::unix::fs::symlink("/nonexistent/000999.jpg", &link).unwrap();
    let (code, text) = check(&cap);
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains("video/cam0/000999.jpg: a symbolic link to /nonexistent/000999.jpg"),
        "{text}"
    );
    let wf = capture_workflow(dir.path(), "wf2.yaml", "store", &cap);
    let o = run_wf(&wf, &["--until", "capture", "--quiet"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("000999.jpg is a symbolic link to /nonexistent/000999.jpg"),
        "{}",
        stderr(&o)
    );
}

/// The latest run record of a node in a store (`latest/<node>.json` names its key).
fn latest(store: &Path, node: &str) -> serde_json::Value {
    let key = std::fs::read_to_string(
        store
            .join("latest")
            .join(format!("{}.json", node.replace('/', "__"))),
    )
    .unwrap();
    let rec = std::fs::read(store.join("runs").join(format!("{}.json", key.trim()))).unwrap();
    serde_json::from_slice(&rec).unwrap()
}

#[test]
fn a_stored_folder_damaged_with_its_size_and_time_kept_is_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    let wf = dir.path().join("workflow.yaml");
    std::fs::write(
        &wf,
        "poses: truth\nactors:\n  tiny:\n    simulate: {preset: tiny, frames: 8, seed: 3}\n",
    )
    .unwrap();
    ok(&run_wf(&wf, &["--until", "capture", "--quiet"]));
    // A cached rerun verifies the folder, which fills the store's stat cache: from then on
    // a file whose size, modification time and inode are unchanged would not be re-hashed.
    ok(&run_wf(&wf, &["--until", "capture", "--quiet"]));
    let store = dir.path().join(".jawkit/store");
    let folder = latest(&store, "tiny/simulate")["outputs"]["folder"]["hash"]
        .as_str()
        .unwrap()
        .to_string();
    let frame = store
        .join("trees")
        .join(&folder)
        .join("video/cam0/000003.jpg");
    let before = std::fs::read(&frame).unwrap();
    let mtime = std::fs::metadata(&frame).unwrap().modified().unwrap();
    let mut damaged = before.clone();
    let mid = damaged.len() / 2;
    damaged[mid] ^= 0x55;
    std::fs::write(&frame, &damaged).unwrap();
    std::fs::File::options()
        .write(true)
        .open(&frame)
        .unwrap()
        .set_modified(mtime)
        .unwrap();
    let (o, s) = run_summary(&wf, &["--until", "capture"], "damaged");
    ok(&o);
    assert!(
        stderr(&o).contains("no longer matches its hash"),
        "{}",
        stderr(&o)
    );
    assert_eq!(stage(&s, "simulate")["status"], "ran", "{s}");
    assert_eq!(
        std::fs::read(&frame).unwrap(),
        before,
        "the folder was rebuilt"
    );
}

#[test]
fn a_pose_only_actor_takes_its_mesh_as_stl_or_ply_and_refuses_one_in_metres() {
    let dir = tempfile::tempdir().unwrap();
    let jaw = jawkit_geometry::Mesh::parse_obj(jawkit_actor::assets::ARTISYNTH_JAW_OBJ).unwrap();
    let wf = pose_only(dir.path(), 30, jawkit_actor::assets::ARTISYNTH_JAW_OBJ);
    let text = std::fs::read_to_string(&wf).unwrap();
    let imported = |file: &str, bytes: &[u8]| {
        std::fs::write(dir.path().join(file), bytes).unwrap();
        std::fs::write(&wf, text.replace("jaw.obj", file)).unwrap();
        run_wf(&wf, &["--until", "import", "--quiet"])
    };
    for (file, bytes) in [
        ("jaw.stl", scans::stl(&jaw)),
        ("jaw.ply", scans::ply_binary(&jaw)),
    ] {
        ok(&imported(file, &bytes));
        let (p, _) = show_table(&wf, &["import", "--output", "meshes", "--rows", "1"]);
        let t = jawkit_table::read_parquet(&p).unwrap();
        let m = jawkit_tables::meshes::read(&t, jawkit_tables::meshes::METRIC).unwrap();
        assert_eq!(m.triangles.len(), jaw.triangles.len(), "{file}");
        if file.ends_with(".ply") {
            assert_eq!(
                m.positions, jaw.positions,
                "PLY keeps the ids and the coordinates"
            );
        } else {
            assert!(
                m.positions.len() <= jaw.positions.len(),
                "welding never adds vertices"
            );
        }
    }
    let o = imported("jaw_m.stl", &scans::stl(&jaw.scaled(0.001)));
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("jaw_m.stl") && err.contains("in metres"),
        "{err}"
    );
}
