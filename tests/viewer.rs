//! `jawkit rig serve` in a real browser (issue 11): Debian's headless Chromium driven by
//! Playwright (`tests/viewer/drive.js`, pinned in `tests/viewer/package-lock.json`; both
//! installed by `scripts/test`). One browser session, shared by the tests below, moves the
//! sliders, drags the mandible, stores and plays keyframes, downloads the files and takes a
//! screenshot; each test checks one of these against jawkit itself.
//!
//! The rig is a pose-only actor (120 frames of actor-a's motion, one NLPCA seed) so that the
//! store builds in seconds; `--nocapture` prints the page's timings.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;

use glam::{DMat4, DVec3};
use jawkit_table::{col_f64, col_i64};
use serde_json::Value;

#[path = "support/cli.rs"]
mod support;
use support::*;

const FRAMES: usize = 120;

struct Session {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    wf: PathBuf,
    /// drive.js's answer.
    page: Value,
}

fn driver() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/viewer");
    assert!(
        root.join("node_modules/playwright-core").is_dir(),
        "Playwright is not installed: run scripts/test, which runs `npm ci --prefix tests/viewer`"
    );
    assert!(
        Path::new("/usr/bin/chromium").exists(),
        "/usr/bin/chromium is missing: install Debian's chromium (`apt-get install chromium`; scripts/test does)"
    );
    root.join("drive.js")
}

/// Starts `jawkit rig serve --port 0` and returns it with the address it printed first.
fn serve(wf: &Path) -> (std::process::Child, String) {
    let mut child = jawkit()
        .args(["rig", "serve", "--actor", "a", "--port", "0", "--workflow"])
        .arg(wf)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line.trim().to_string();
    assert!(
        url.starts_with("http://127.0.0.1:") && url.ends_with('/'),
        "the first line is not the address: `{url}`"
    );
    (child, url)
}

fn session() -> &'static Session {
    static S: OnceLock<Session> = OnceLock::new();
    S.get_or_init(|| {
        let drive = driver();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().to_path_buf();
        let (_, wf) = pose_only_actor(&p, FRAMES, "1");
        ok(&jawkit()
            .args(["run", "--quiet", "--workflow"])
            .arg(&wf)
            .output()
            .unwrap());
        let (mut server, url) = serve(&wf);
        let o = Command::new("node")
            .arg(&drive)
            .arg(&url)
            .arg(&p)
            .output()
            .expect("node (Debian: nodejs)");
        let _ = server.kill();
        let _ = server.wait();
        assert!(
            o.status.success(),
            "drive.js failed:\n{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let page: Value = serde_json::from_slice(&o.stdout).unwrap();
        Session {
            _dir: dir,
            dir: p,
            wf,
            page,
        }
    })
}

fn rig(cmd: &str, args: &[&str]) -> Output {
    jawkit()
        .args(["rig", cmd, "--workflow"])
        .arg(&session().wf)
        .args(args)
        .output()
        .unwrap()
}

fn arg(v: [f64; 3]) -> String {
    format!("{:?},{:?},{:?}", v[0], v[1], v[2])
}

fn vec3(v: &Value) -> [f64; 3] {
    serde_json::from_value(v.clone()).unwrap()
}

fn mat(v: &Value) -> DMat4 {
    let m: [[f64; 4]; 4] = serde_json::from_value(v.clone()).unwrap();
    DMat4::from_cols_array_2d(&m).transpose()
}

/// `jawkit rig pose --d D --json`'s matrix (fails on a d outside the bounds).
fn pose(d: [f64; 3]) -> DMat4 {
    let o = rig("pose", &["--d", &arg(d), "--json"]);
    ok(&o);
    mat(&serde_json::from_slice::<Value>(&o.stdout).unwrap()["matrix"])
}

/// `d` moved onto the bounds by `jawkit rig pose --clamp` (itself where it is within them).
fn clamped(d: [f64; 3]) -> [f64; 3] {
    let o = rig("pose", &["--d", &arg(d), "--clamp", "--json"]);
    ok(&o);
    vec3(&serde_json::from_slice::<Value>(&o.stdout).unwrap()["d"])
}

fn in_bounds(d: [f64; 3]) -> bool {
    rig("pose", &["--d", &arg(d)]).status.success()
}

#[test]
fn a_slider_move_sets_the_mandible_to_rig_pose() {
    let poses = session().page["poses"].as_array().unwrap();
    assert_eq!(poses.len(), 3);
    for p in poses {
        let d = vec3(&p["d"]);
        let (shown, want) = (mat(&p["matrix"]), pose(d));
        assert!(
            shown.abs_diff_eq(want, 1e-6),
            "at d = {d:?} the page shows\n{shown}\nand `rig pose` says\n{want}"
        );
        assert_eq!(p["valid"], "valid", "{p}");
    }
    // Three different poses: the sliders really moved the mandible.
    let t: Vec<DVec3> = poses
        .iter()
        .map(|p| mat(&p["matrix"]).w_axis.truncate())
        .collect();
    assert!(
        (t[0] - t[1]).length() > 0.5 && (t[1] - t[2]).length() > 0.5,
        "{t:?}"
    );
}

#[test]
fn the_lateral_and_protrusive_ranges_follow_the_opening() {
    let poses = session().page["poses"].as_array().unwrap();
    let mut widths = Vec::new();
    for p in poses {
        let d = vec3(&p["d"]);
        for (j, key) in [(1, "d2_range"), (2, "d3_range")] {
            let [lo, hi]: [f64; 2] = serde_json::from_value(p[key].clone()).unwrap();
            let w = hi - lo;
            widths.push(w);
            // Just inside the slider's ends is valid, just outside is not (jawkit's own check).
            for (v, inside) in [
                (lo + 0.01 * w, true),
                (hi - 0.01 * w, true),
                (lo - 0.02 * w, false),
                (hi + 0.02 * w, false),
            ] {
                let mut q = d;
                q[j] = v;
                assert_eq!(
                    in_bounds(q),
                    inside,
                    "d{} = {v} at d1 = {}: {p}",
                    j + 1,
                    d[0]
                );
            }
        }
    }
    // The ranges change with d1.
    assert!((widths[0] - widths[4]).abs() > 1e-3, "{widths:?}");
}

#[test]
fn dragging_the_mandible_moves_the_picked_point_towards_the_target() {
    let drag = &session().page["drag"];
    let (p, q) = (
        DVec3::from_array(vec3(&drag["point"])),
        DVec3::from_array(vec3(&drag["target"])),
    );
    let (from, d) = (vec3(&drag["from"]), vec3(&drag["d"]));
    let before = (pose(from).transform_point3(p) - q).length();
    let after = (pose(d).transform_point3(p) - q).length();
    assert!(before > 1.0, "the drag moved the target only {before} mm");
    assert!(
        after < 0.5 * before,
        "IK left the point {after} mm from the target (from {before})"
    );
    let reported = drag["residualMm"].as_f64().unwrap();
    assert!((after - reported).abs() < 1e-6, "{after} vs {reported}");
    assert!(in_bounds(d), "{d:?}");
    let ik = drag["ik"].as_array().unwrap();
    assert!(!ik.is_empty());
    eprintln!(
        "drag IK: {} requests, {before:.2} mm -> {after:.3} mm; round trip {}, solve {} ms (median, max)",
        ik.len(),
        median_max(ik, "roundTripMs"),
        median_max(ik, "solveMs")
    );
}

#[test]
fn keyframes_play_and_download_as_glb_and_parquet() {
    let s = session();
    let k = &s.page["keyframes"];
    let keys = k["keys"].as_array().unwrap();
    assert_eq!(keys.len(), 2);
    let played = &k["played"];
    assert_eq!(played["frames"], 31, "{played}");
    assert!(played["shown"].as_u64().unwrap() >= 2, "{played}");
    playback_shows_the_pose_due(played, keys);
    let glb = std::fs::read(k["files"]["glb"].as_str().unwrap()).unwrap();
    let (doc, _) = jawkit_rig::glb::read(&glb).unwrap();
    assert_eq!(doc["nodes"][1]["name"], "mandible");
    assert_eq!(doc["animations"].as_array().unwrap().len(), 1);
    let path = k["files"]["parquet"].as_str().unwrap();
    assert!(path.ends_with("a-animation.parquet"), "{path}");
    let t = jawkit_table::read_parquet(Path::new(path)).unwrap();
    assert_eq!(col_i64(&t, "frame").unwrap().len(), 31);
    // The first and last frames are the keys, and their poses are `rig pose`'s.
    let col = |c: &str| col_f64(&t, c).unwrap();
    for (row, key) in [(0, &keys[0]), (30, &keys[1])] {
        let d = vec3(&key["d"]);
        let got = [col("d1")[row], col("d2")[row], col("d3")[row]];
        assert!(
            (0..3).all(|j| (got[j] - d[j]).abs() < 1e-12),
            "{got:?} vs {d:?}"
        );
        let want = pose(d).w_axis.truncate();
        let tr = DVec3::new(col("tx")[row], col("ty")[row], col("tz")[row]);
        assert!((tr - want).length() < 1e-9);
    }
    // The page's only word is where the path between the keys left the bounds (see
    // `playback_shows_the_pose_due`); anything else is an error it reported.
    let status = s.page["status"].as_str().unwrap();
    assert!(
        status.is_empty() || status.ends_with("frames were moved onto the bounds"),
        "the page reported: {status}"
    );
}

/// Playback is time-based (drive.js keeps the page busy three times for 150 ms while it plays):
/// every drawn frame shows the pose due at its own time ([`due`], to 1e-9), frames were dropped,
/// and the second of animation took a second, not longer.
fn playback_shows_the_pose_due(played: &Value, keys: &[Value]) {
    let (k0, k1) = (
        DVec3::from(vec3(&keys[0]["d"])),
        DVec3::from(vec3(&keys[1]["d"])),
    );
    let (t0, t1) = (
        keys[0]["t"].as_f64().unwrap(),
        keys[1]["t"].as_f64().unwrap(),
    );
    let samples = played["samples"].as_array().unwrap();
    let fps = (played["frames"].as_f64().unwrap() - 1.0) / (t1 - t0);
    let mut prev: Option<(f64, u64)> = None;
    let mut longest_gap: f64 = 0.0;
    for s in samples {
        let t = s["t"].as_f64().unwrap();
        let got = DVec3::from(vec3(&s["d"]));
        let want = due(t, (t0, k0), (t1, k1), fps);
        assert!(
            (got - want).abs().max_element() < 1e-9,
            "at t = {t}: {got:?} vs {want:?}"
        );
        if let Some((pt, _)) = prev {
            assert!(t >= pt, "time went back: {pt} then {t}");
            longest_gap = longest_gap.max(t - pt);
        }
        prev = Some((t, s["frame"].as_u64().unwrap()));
    }
    let last = samples.last().unwrap()["t"].as_f64().unwrap();
    assert_eq!(last, t1, "the last frame shown is the last key's");
    assert!(
        longest_gap > 0.1,
        "no frame was dropped (longest gap {longest_gap} s)"
    );
    let seconds = played["seconds"].as_f64().unwrap();
    assert!(
        (t1 - t0..t1 - t0 + 0.5).contains(&seconds),
        "the animation of {} s played in {seconds} s",
        t1 - t0
    );
    eprintln!(
        "playback: {} drawn frames for 31 animation frames, longest gap {:.0} ms, {seconds:.2} s",
        samples.len(),
        1000.0 * longest_gap
    );
}

/// The d the page is to show at time `t` of a linear animation from key `(t0, k0)` to
/// `(t1, k1)` at `fps`: between the animation frames around `t` (at `t0 + i / fps`, each the
/// keys' interpolation moved onto the bounds, as `rig animate` makes them), linearly, then
/// moved onto the bounds (`rig pose --clamp`). Within the bounds that is the keys'
/// interpolation at `t` itself. Where the path leaves them it is not `--clamp` of that
/// interpolation: the blend of two boundary points lies off a curved boundary. Session 7's test
/// expected the latter and saw the page off by up to 2e-3 in d3; the page also recorded the
/// blend before moving it onto the bounds. It now records what it shows.
fn due(t: f64, (t0, k0): (f64, DVec3), (t1, k1): (f64, DVec3), fps: f64) -> DVec3 {
    let on_bounds = |d: DVec3| DVec3::from(clamped(d.to_array()));
    let frame = |i: f64| {
        let ti = t0 + i / fps;
        on_bounds(k0 + (ti - t0) / (t1 - t0) * (k1 - k0))
    };
    let last = ((t1 - t0) * fps + 1e-9).floor();
    let i = ((t - t0) * fps).floor().clamp(0.0, last);
    if i >= last {
        return frame(last);
    }
    let w = (t - (t0 + i / fps)) * fps;
    let (a, b) = (frame(i), frame(i + 1.0));
    // `--clamp` keeps a d within the bounds as it is.
    on_bounds(a + w * (b - a))
}

#[test]
fn the_screenshot_shows_the_jaw() {
    let s = session();
    let png = PathBuf::from(s.page["screenshot"].as_str().unwrap());
    assert!(png.starts_with(&s.dir));
    let img = image::open(&png).unwrap().into_rgb8();
    assert_eq!((img.width(), img.height()), (1000, 640));
    // The 3D view (left of the 300 px panel): pixels far from the background colour are the jaw.
    let bg: [i32; 3] = [0xdf, 0xe4, 0xea];
    let (mut jaw, mut all) = (0usize, 0usize);
    for (x, _, p) in img.enumerate_pixels() {
        if x < 700 {
            all += 1;
            let diff: i32 = (0..3).map(|i| (p.0[i] as i32 - bg[i]).abs()).sum();
            jaw += usize::from(diff > 40);
        }
    }
    let share = jaw as f64 / all as f64;
    assert!(
        share > 0.02 && share < 0.9,
        "{:.1} % of the view is not background",
        100.0 * share
    );
}

fn median_max(v: &[Value], key: &str) -> String {
    let mut x: Vec<f64> = v.iter().filter_map(|s| s[key].as_f64()).collect();
    x.sort_by(f64::total_cmp);
    format!("{:.2}, {:.2}", x[x.len() / 2], x[x.len() - 1])
}

/// A software renderer draws Lambert shading (the physically based shader made actor-a's first
/// frame 0.13 s slower there), a GPU the physically based one; the skull-less actor's page asks
/// for no skull.
#[test]
fn software_rendering_gets_lambert_shading() {
    let load = &session().page["load"];
    let want = if load["software"].as_bool().unwrap() {
        "MeshLambertMaterial"
    } else {
        "MeshStandardMaterial"
    };
    assert_eq!(load["material"], want, "{}", load["webgl"]);
    let res = load["resources"].as_array().unwrap();
    assert!(
        res.iter().any(|r| r["path"] == "/api/mesh/mandible"),
        "{res:?}"
    );
    assert!(
        res.iter().all(|r| r["path"] != "/api/mesh/skull"),
        "{res:?}"
    );
}

#[test]
fn the_page_loads_fast_and_a_slider_step_shows_in_the_next_frame() {
    let page = &session().page;
    let load = page["load"]["loadMs"].as_f64().unwrap();
    let steps = page["slider"].as_array().unwrap();
    assert_eq!(steps.len(), 30, "{steps:?}");
    let frames: Vec<u64> = steps
        .iter()
        .map(|s| s["frames"].as_u64().unwrap())
        .collect();
    eprintln!(
        "viewer: WebGL {}; page load to first frame {load:.0} ms (DOM {:.0} ms); slider step to the frame that shows it {} ms (median, max), in frame {:?} after the input; load {}",
        page["load"]["webgl"],
        page["load"]["domContentLoadedMs"]
            .as_f64()
            .unwrap_or(f64::NAN),
        median_max(steps, "ms"),
        frames.iter().max(),
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    let marks = &page["load"]["marks"];
    let phases = [
        "scripts",
        "scene",
        "rig",
        "meshes",
        "submitted",
        "firstFrame",
    ];
    let at: Vec<f64> = phases.iter().map(|k| marks[k].as_f64().unwrap()).collect();
    eprintln!(
        "viewer: load phases (ms from navigation): {}",
        phases
            .iter()
            .zip(&at)
            .map(|(k, t)| format!("{k} {t:.0}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    assert!(at.windows(2).all(|w| w[0] <= w[1]), "{marks}");
    assert_eq!(at[5], load);
    // Sanity bounds only (the machine may be loaded): the README has the measured numbers.
    assert!(load < 10_000.0, "the page took {load} ms to show the jaw");
    let mut sorted = frames.clone();
    sorted.sort();
    assert!(
        sorted[sorted.len() / 2] <= 2,
        "slider steps shown after {frames:?} frames"
    );
    assert!(
        page["errors"].as_array().unwrap().is_empty(),
        "{}",
        page["errors"]
    );
}
