//! `jawkit rig` end to end (issue 11) on a pose-only actor made of the synthetic actor-a's true
//! relative poses (240 frames of its motion script) and its mandible: `jawkit run` builds the
//! rig once for all tests, then each command is checked against the stages' own tables, the
//! truth, an independent evaluator of the exported JSON, and the Khronos glTF validator.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

use glam::{DMat4, DQuat, DVec3};
use jawkit_geometry::{Mesh, Pose, max_point_distance};
use jawkit_table::{col_f64, col_i64, col_str};

#[path = "support/cli.rs"]
mod support;
use support::*;

const FRAMES: usize = 240;

struct Fixture {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    wf: PathBuf,
    poses: Vec<Pose>,
    mandible: Mesh,
    condyles: [DVec3; 2],
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().to_path_buf();
        let (truth, wf) = pose_only_actor(&p, FRAMES, "1, 2");
        let poses = truth.relative_poses();
        let obj = truth.mandible.to_obj_string();
        let o = jawkit()
            .args(["run", "--quiet", "--workflow"])
            .arg(&wf)
            .output()
            .unwrap();
        ok(&o);
        let l = truth.landmarks;
        Fixture {
            _dir: dir,
            dir: p,
            wf,
            poses,
            mandible: Mesh::parse_obj(&obj).unwrap(),
            condyles: [l.condyle_left, l.condyle_right],
        }
    })
}

/// `jawkit rig CMD --workflow WF ARGS`.
fn rig(cmd: &str, args: &[&str]) -> Output {
    jawkit()
        .args(["rig", cmd, "--workflow"])
        .arg(&fixture().wf)
        .args(args)
        .output()
        .unwrap()
}

fn json(o: &Output) -> serde_json::Value {
    ok(o);
    serde_json::from_slice(&o.stdout).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn arg(v: [f64; 3]) -> String {
    format!("{:?},{:?},{:?}", v[0], v[1], v[2])
}

/// The table a stage wrote (the path `jawkit show` prints).
fn stage_table(stage: &str, output: &str) -> jawkit_table::Batch {
    let args = [stage, "--rows", "0", "--output", output];
    jawkit_table::read_parquet(&show_table(&fixture().wf, &args).0).unwrap()
}

fn pose_of(v: &serde_json::Value) -> Pose {
    let q: Vec<f64> = serde_json::from_value(v["quaternion"].clone()).unwrap();
    let t: [f64; 3] = serde_json::from_value(v["translation"].clone()).unwrap();
    Pose::new(
        DQuat::from_xyzw(q[1], q[2], q[3], q[0]),
        DVec3::from_array(t),
    )
}

fn params() -> (Vec<i64>, Vec<[f64; 3]>) {
    let t = stage_table("reduction", "params");
    let (a, b, c) = (
        col_f64(&t, "d1").unwrap(),
        col_f64(&t, "d2").unwrap(),
        col_f64(&t, "d3").unwrap(),
    );
    (
        col_i64(&t, "frame").unwrap(),
        (0..a.len()).map(|i| [a[i], b[i], c[i]]).collect(),
    )
}

#[test]
fn pose_agrees_with_the_evaluation_reconstructions() {
    let f = fixture();
    let (frames, d) = params();
    let errors = stage_table("evaluation", "errors");
    let (model, frame, err) = (
        col_str(&errors, "model").unwrap(),
        col_i64(&errors, "frame").unwrap(),
        col_f64(&errors, "error_mm").unwrap(),
    );
    let mut compared = 0;
    for i in (0..frames.len()).step_by(frames.len() / 6) {
        for (decoder, name) in [("eq5", "final"), ("refined", "refined")] {
            let v = json(&rig(
                "pose",
                &["--d", &arg(d[i]), "--model", decoder, "--clamp", "--json"],
            ));
            if v["clamped"] == serde_json::json!(true) {
                continue; // a captured d on the alpha shape's edge
            }
            let want = (0..model.len())
                .find(|&r| model[r] == name && frame[r] == frames[i])
                .map(|r| err[r])
                .unwrap();
            let got = max_point_distance(
                &f.mandible.positions,
                &f.poses[frames[i] as usize],
                &pose_of(&v),
            );
            assert!(
                (got - want).abs() < 1e-9,
                "frame {}: {name} {got} vs the evaluation's {want}",
                frames[i]
            );
            // The 4×4 is the quaternion and translation.
            let m: Vec<[f64; 4]> = serde_json::from_value(v["matrix"].clone()).unwrap();
            let back = DMat4::from_cols_array_2d(&[m[0], m[1], m[2], m[3]]).transpose();
            assert!(back.abs_diff_eq(pose_of(&v).to_mat4(), 1e-12));
            compared += 1;
        }
    }
    assert!(
        compared >= 10,
        "only {compared} captured d were inside the bounds"
    );
}

#[test]
fn ik_reaches_targets_from_captured_poses_within_bounds() {
    let f = fixture();
    let n = f.mandible.positions.len();
    for (k, frame) in [30usize, 90, 150, 210].into_iter().enumerate() {
        let id = (k * 997) % n;
        let p = f.mandible.positions[id];
        let target = f.poses[frame].transform_point(p);
        let v = json(&rig(
            "ik",
            &[
                "--vertex",
                &id.to_string(),
                "--target",
                &arg(target.to_array()),
                "--json",
            ],
        ));
        let r = v["residual_mm"].as_f64().unwrap();
        assert!(r <= 0.5, "frame {frame} vertex {id}: residual {r} mm");
        // The residual is the distance of the answer's point to the target, and d is valid.
        let reached = pose_of(&v).transform_point(p);
        assert!(((reached - target).length() - r).abs() < 1e-9);
        let d: [f64; 3] = serde_json::from_value(v["d"].clone()).unwrap();
        ok(&rig("pose", &["--d", &arg(d)]));
        assert!(v["sampling"]["residual_mm"].as_f64().unwrap().is_finite());
    }
    // A point instead of a vertex, starting from a given pose.
    let p = f.mandible.positions[0];
    let target = f.poses[120].transform_point(p);
    let (_, d) = params();
    let v = json(&rig(
        "ik",
        &[
            "--point",
            &arg(p.to_array()),
            "--target",
            &arg(target.to_array()),
            "--from",
            &arg(d[118]),
            "--json",
        ],
    ));
    assert!(v["residual_mm"].as_f64().unwrap() <= 0.5, "{v}");
}

fn validate(poses: &[Pose], name: &str) -> (usize, usize) {
    let path = fixture().dir.join(name);
    write_relative(&path, poses);
    let v = json(&rig("validate", &[path.to_str().unwrap(), "--json"]));
    let n = v["n"].as_u64().unwrap() as usize;
    assert_eq!(n, poses.len());
    assert_eq!(v["poses"].as_array().unwrap().len(), n);
    (v["accepted"].as_u64().unwrap() as usize, n)
}

#[test]
fn validate_accepts_captured_poses_and_rejects_anatomically_wrong_ones() {
    let f = fixture();
    let (acc, n) = validate(&f.poses, "captured.parquet");
    assert!(
        acc as f64 >= 0.99 * n as f64,
        "accepted {acc} of {n} captured poses"
    );
    let (_, d) = params();
    let open: Vec<Pose> = (0..f.poses.len())
        .filter(|&i| d[i][0] >= 0.9)
        .map(|i| f.poses[i])
        .collect();
    assert!(open.len() >= 5, "{} poses at full opening", open.len());
    let shift: Vec<Pose> = open
        .iter()
        .flat_map(|p| [-3.0, 3.0].map(|s| Pose::new(p.rotation, p.translation + DVec3::X * s)))
        .collect();
    let (acc, n) = validate(&shift, "shifted.parquet");
    assert!(
        n - acc >= (0.95 * n as f64).ceil() as usize,
        "rejected {} of {n} shifted poses",
        n - acc
    );
    let roll: Vec<Pose> = f
        .poses
        .iter()
        .step_by(2)
        .flat_map(|p| {
            [-5f64, 5.0].map(|deg| {
                let mid = p.transform_point(0.5 * (f.condyles[0] + f.condyles[1]));
                let r = DQuat::from_rotation_y(deg.to_radians());
                Pose::new(r * p.rotation, mid + r * (p.translation - mid))
            })
        })
        .collect();
    let (acc, n) = validate(&roll, "rolled.parquet");
    assert!(
        n - acc >= (0.95 * n as f64).ceil() as usize,
        "rejected {} of {n} rolled poses",
        n - acc
    );
}

/// Every 20th captured pose as tracking writes it: upper and lower world poses under one head
/// pose, with a `flag` column where `flags` is given (`flags(frame, jaw)`); frame `rolled`'s
/// lower jaw turned 5° about the condyles' front-to-back axis (anatomically wrong).
/// A jaw-frame's tracking flag by frame and jaw.
type Flags<'a> = &'a dyn Fn(i64, &str) -> &'static str;

fn world_table(flags: Option<Flags<'_>>, rolled: i64) -> PathBuf {
    let f = fixture();
    let head = Pose::new(DQuat::from_rotation_z(0.4), DVec3::new(10.0, -20.0, 300.0));
    let (mut fr, mut jaw, mut q, mut t) = (vec![], vec![], vec![], vec![]);
    for (i, p) in f.poses.iter().enumerate().step_by(20) {
        let mut p = *p;
        if i as i64 == rolled {
            let mid = p.transform_point(0.5 * (f.condyles[0] + f.condyles[1]));
            let r = DQuat::from_rotation_y(5f64.to_radians());
            p = Pose::new(r * p.rotation, mid + r * (p.translation - mid));
        }
        for (name, w) in [("upper", head), ("lower", head * p)] {
            fr.push(i as i64);
            jaw.push(name);
            q.push(w.rotation);
            t.push(w.translation);
        }
    }
    let c = |g: &dyn Fn(usize) -> f64| (0..fr.len()).map(g).collect::<Vec<f64>>();
    let mut table = jawkit_table::TableBuilder::new()
        .i64("frame", fr.clone())
        .str("jaw", &jaw)
        .f64("qw", c(&|i| q[i].w))
        .f64("qx", c(&|i| q[i].x))
        .f64("qy", c(&|i| q[i].y))
        .f64("qz", c(&|i| q[i].z))
        .f64("tx", c(&|i| t[i].x))
        .f64("ty", c(&|i| t[i].y))
        .f64("tz", c(&|i| t[i].z));
    let name = match flags {
        Some(g) => {
            let flag: Vec<&str> = fr.iter().zip(&jaw).map(|(k, j)| g(*k, j)).collect();
            table = table.str("flag", &flag);
            "world-flags.parquet"
        }
        None => "world.parquet",
    };
    let path = f.dir.join(name);
    jawkit_table::write_parquet(&path, &table.build().unwrap()).unwrap();
    path
}

#[test]
fn validate_reads_upper_and_lower_pairs_as_tracking_writes_them() {
    let f = fixture();
    let path = world_table(None, -1);
    let v = json(&rig("validate", &[path.to_str().unwrap(), "--json"]));
    let n = f.poses.len().div_ceil(20);
    assert_eq!(v["n"].as_u64().unwrap() as usize, n);
    assert!(
        v.get("fitted").is_none(),
        "no flags, no tally: {}",
        v["fitted"]
    );
    let rel: Vec<Pose> = f.poses.iter().step_by(20).copied().collect();
    let (acc, _) = validate(&rel, "pairs-as-relative.parquet");
    assert_eq!(v["accepted"].as_u64().unwrap() as usize, acc);
}

#[test]
fn validate_tells_fitted_poses_from_filled_ones_by_the_tracking_flags() {
    // Frames 40 and 100: the lower jaw hidden (filled by the tracker); frame 200: the upper
    // lost; every other jaw-frame fitted. Frame 100 is turned out of the rig's reach.
    let flags = |k: i64, j: &str| match (k, j) {
        (40 | 100, "lower") => "hidden",
        (200, "upper") => "lost",
        (60, _) => "reinitialised",
        _ => "ok",
    };
    let path = world_table(Some(&flags), 100);
    let v = json(&rig("validate", &[path.to_str().unwrap(), "--json"]));
    let n = v["n"].as_u64().unwrap();
    assert_eq!(v["filled"]["n"], 3, "{v}");
    assert_eq!(v["fitted"]["n"].as_u64().unwrap() + 3, n);
    let accepted =
        v["fitted"]["accepted"].as_u64().unwrap() + v["filled"]["accepted"].as_u64().unwrap();
    assert_eq!(accepted, v["accepted"].as_u64().unwrap());
    for p in v["poses"].as_array().unwrap() {
        let frame = p["frame"].as_i64().unwrap();
        assert_eq!(
            p["fitted"],
            serde_json::json!(![40, 100, 200].contains(&frame)),
            "{p}"
        );
        if frame == 100 {
            assert_eq!(p["valid"], serde_json::json!(false), "the rolled pose: {p}");
        }
    }
    let text = rig("validate", &[path.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&text.stdout);
    assert!(
        out.contains("filled between fitted frames (a jaw hidden, lost or skipped)"),
        "{out}"
    );
    let line = out
        .lines()
        .find(|l| l.starts_with("invalid: frame 100 "))
        .unwrap();
    assert!(line.ends_with(", filled between fitted frames"), "{line}");
}

/// A valid d near `want` (through `rig pose --clamp`).
fn valid_d(want: [f64; 3]) -> [f64; 3] {
    let v = json(&rig("pose", &["--d", &arg(want), "--clamp", "--json"]));
    serde_json::from_value(v["d"].clone()).unwrap()
}

fn keys_file(name: &str, keys: &[(f64, [f64; 3])]) -> PathBuf {
    let mut s = String::from("keys:\n");
    for (t, d) in keys {
        s.push_str(&format!(
            "  - {{t: {t:?}, d: [{:?}, {:?}, {:?}]}}\n",
            d[0], d[1], d[2]
        ));
    }
    let p = fixture().dir.join(name);
    std::fs::write(&p, s).unwrap();
    p
}

#[test]
fn animate_writes_per_frame_poses_that_interpolate_the_keys() {
    let f = fixture();
    let (a, b) = (valid_d([0.2, 0.0, 0.0]), valid_d([0.6, 0.0, 0.0]));
    let keys = keys_file("keys.yaml", &[(0.0, a), (1.0, b)]);
    let out = f.dir.join("anim.parquet");
    ok(&rig(
        "animate",
        &[
            keys.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--fps",
            "10",
        ],
    ));
    let t = jawkit_table::read_parquet(&out).unwrap();
    assert_eq!(t.num_rows(), 11);
    let ts = col_f64(&t, "t").unwrap();
    let d1 = col_f64(&t, "d1").unwrap();
    assert!((ts[5] - 0.5).abs() < 1e-12);
    assert!(
        (d1[5] - 0.5 * (a[0] + b[0])).abs() < 1e-12,
        "linear in d: {}",
        d1[5]
    );
    assert_eq!((d1[0], d1[10]), (a[0], b[0]));
    // The poses are the rig's at each frame's d, and `rig validate` reads the file.
    let d = [
        d1[5],
        col_f64(&t, "d2").unwrap()[5],
        col_f64(&t, "d3").unwrap()[5],
    ];
    let v = json(&rig("pose", &["--d", &arg(d), "--json"]));
    let q = [col_f64(&t, "qw").unwrap()[5], col_f64(&t, "qx").unwrap()[5]];
    let want: Vec<f64> = serde_json::from_value(v["quaternion"].clone()).unwrap();
    assert!((q[0] - want[0]).abs() < 1e-12 && (q[1] - want[1]).abs() < 1e-12);
    let v = json(&rig("validate", &[out.to_str().unwrap(), "--json"]));
    assert_eq!(v["n"], 11);
    // Smooth: the same ends, a different middle (ease in and out), still within the bounds.
    let out2 = f.dir.join("smooth.parquet");
    ok(&rig(
        "animate",
        &[
            keys.to_str().unwrap(),
            "--out",
            out2.to_str().unwrap(),
            "--fps",
            "10",
            "--smooth",
        ],
    ));
    let s = col_f64(&jawkit_table::read_parquet(&out2).unwrap(), "d1").unwrap();
    assert_eq!((s[0], s[10]), (d1[0], d1[10]));
    assert!((s[2] - d1[2]).abs() > 1e-6);
}

fn validator() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/gltf");
    assert!(
        root.join("node_modules/gltf-validator").is_dir(),
        "the Khronos glTF validator is not installed: run scripts/test, which runs `npm ci --prefix tests/gltf`"
    );
    root.join("validate.js")
}

#[test]
fn animate_writes_a_glb_that_the_khronos_validator_accepts() {
    let f = fixture();
    let keys = keys_file(
        "glb.yaml",
        &[
            (0.0, valid_d([0.1, 0.0, 0.0])),
            (0.5, valid_d([0.8, 0.0, 0.0])),
            (1.0, valid_d([0.3, 2.0, 0.0])),
        ],
    );
    let out = f.dir.join("anim.glb");
    ok(&rig(
        "animate",
        &[
            keys.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--fps",
            "24",
        ],
    ));
    let bytes = std::fs::read(&out).unwrap();
    let (doc, bin) = jawkit_rig::glb::read(&bytes).unwrap();
    // The mandible's mesh is whole, and its animation has one key per frame (25).
    let acc = &doc["accessors"];
    let prim = &doc["meshes"][0]["primitives"][0];
    let pos = &acc[prim["attributes"]["POSITION"].as_u64().unwrap() as usize];
    assert_eq!(
        pos["count"].as_u64().unwrap() as usize,
        f.mandible.positions.len()
    );
    assert_eq!(
        acc[prim["indices"].as_u64().unwrap() as usize]["count"]
            .as_u64()
            .unwrap() as usize,
        3 * f.mandible.triangles.len()
    );
    let sampler = &doc["animations"][0]["samplers"][1];
    assert_eq!(
        acc[sampler["input"].as_u64().unwrap() as usize]["count"],
        25
    );
    assert_eq!(
        acc[sampler["input"].as_u64().unwrap() as usize]["max"][0],
        1.0
    );
    assert_eq!(doc["nodes"][1]["name"], "mandible");
    assert_eq!(
        doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize,
        bin.len()
    );
    let o = std::process::Command::new("node")
        .arg(validator())
        .arg(&out)
        .output()
        .expect("node (Debian: nodejs)");
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
    assert!(
        o.status.success(),
        "the glTF validator: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        stderr(&o)
    );
    assert_eq!(report["issues"]["numErrors"], 0, "{report}");
    assert_eq!(report["info"]["animationCount"], 1, "{report}");
}

/// An evaluator of the exported rig written from docs/rig-export.md alone.
fn evaluate(doc: &serde_json::Value, d: [f64; 3]) -> Pose {
    let net = |name: &str, c: &[f64]| -> [f64; 6] {
        let n = &doc["decoders"][name];
        let w1: Vec<Vec<f64>> = serde_json::from_value(n["W1"].clone()).unwrap();
        let b1: Vec<f64> = serde_json::from_value(n["b1"].clone()).unwrap();
        let w2: Vec<Vec<f64>> = serde_json::from_value(n["W2"].clone()).unwrap();
        let b2: Vec<f64> = serde_json::from_value(n["b2"].clone()).unwrap();
        let mean: Vec<f64> = serde_json::from_value(n["mean"].clone()).unwrap();
        let scale: Vec<f64> = serde_json::from_value(n["scale"].clone()).unwrap();
        let a: Vec<f64> = (0..b1.len())
            .map(|i| (b1[i] + (0..c.len()).map(|j| w1[i][j] * c[j]).sum::<f64>()).tanh())
            .collect();
        std::array::from_fn(|o| {
            (b2[o] + (0..a.len()).map(|i| w2[o][i] * a[i]).sum::<f64>()) / scale[o] + mean[o]
        })
    };
    let c: Vec<f64> = (0..3)
        .map(|j| {
            let u = &doc["parameters"][j]["unit"];
            d[j] / u["gain"].as_f64().unwrap() + u["code_offset"].as_f64().unwrap()
        })
        .collect();
    let (p1, p2, p3, o) = (
        net("opening", &[c[0]]),
        net("lateral", &[c[1]]),
        net("protrusive", &[c[2]]),
        net("general", &[0.0; 5]),
    );
    let mut xi: [f64; 6] = std::array::from_fn(|i| p1[i] + p2[i] + p3[i] - 2.0 * o[i]);
    if doc["model"] == "refined" {
        let r = net("residual", &d);
        xi = std::array::from_fn(|i| xi[i] + r[i]);
    }
    // Rodrigues and V from the closed forms (no small angles here: the jaw always turns).
    let w = DVec3::new(xi[0], xi[1], xi[2]);
    let th = w.length();
    let k = glam::DMat3::from_cols(
        DVec3::new(0.0, w.z, -w.y),
        DVec3::new(-w.z, 0.0, w.x),
        DVec3::new(w.y, -w.x, 0.0),
    );
    let (a, b, cc) = (
        th.sin() / th,
        (1.0 - th.cos()) / (th * th),
        (th - th.sin()) / (th * th * th),
    );
    let r = glam::DMat3::IDENTITY + k * a + k * k * b;
    let v = glam::DMat3::IDENTITY + k * b + k * k * cc;
    Pose::from_rotation_matrix(r, v * DVec3::new(xi[3], xi[4], xi[5]))
}

#[test]
fn export_evaluates_without_jawkit_and_matches_rig_pose() {
    let f = fixture();
    let (_, d) = params();
    for model in ["refined", "eq5"] {
        let out = f.dir.join(format!("{model}.json"));
        ok(&rig(
            "export",
            &["--model", model, "--out", out.to_str().unwrap()],
        ));
        let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
        assert_eq!(doc["schema"], "jawkit-rig/2");
        for want in [
            serde_json::from_value(doc["check"]["d"].clone()).unwrap(),
            d[40],
            d[170],
        ] {
            let dd = valid_d(want);
            let v = json(&rig("pose", &["--d", &arg(dd), "--model", model, "--json"]));
            let (a, b) = (evaluate(&doc, dd).to_mat4(), pose_of(&v).to_mat4());
            assert!(a.abs_diff_eq(b, 1e-9), "{model} at {dd:?}:\n{a}\n{b}");
        }
    }
}

fn fails_with(o: &Output, needle: &str) {
    assert!(!o.status.success(), "expected a failure naming `{needle}`");
    assert!(
        stderr(o).contains(needle),
        "`{needle}` not in: {}",
        stderr(o)
    );
}

#[test]
fn bad_input_is_named() {
    let f = fixture();
    fails_with(
        &rig("pose", &["--d", "0.5,40,0"]),
        "d = (0.5, 40, 0) is outside the bounds",
    );
    fails_with(
        &rig("pose", &["--d", "3,0,0"]),
        "d1 = 3 is outside the bounds",
    );
    let n = f.mandible.positions.len();
    fails_with(
        &rig("ik", &["--vertex", &n.to_string(), "--target", "0,0,0"]),
        &format!("--vertex {n}: the mandible mesh has {n} vertices"),
    );
    let unsorted = keys_file(
        "unsorted.yaml",
        &[
            (0.0, [0.2, 0.0, 0.0]),
            (1.0, [0.3, 0.0, 0.0]),
            (0.5, [0.2, 0.0, 0.0]),
        ],
    );
    let out = f.dir.join("bad.parquet");
    fails_with(
        &rig(
            "animate",
            &[unsorted.to_str().unwrap(), "--out", out.to_str().unwrap()],
        ),
        "key 3 (t = 0.5) comes before key 2 (t = 1)",
    );
    let dup = keys_file(
        "dup.yaml",
        &[(0.0, [0.2, 0.0, 0.0]), (0.0, [0.3, 0.0, 0.0])],
    );
    fails_with(
        &rig(
            "animate",
            &[dup.to_str().unwrap(), "--out", out.to_str().unwrap()],
        ),
        "key 2 has the same time t = 0 as key 1",
    );
    let outside = keys_file(
        "outside.yaml",
        &[(0.0, [0.2, 0.0, 0.0]), (1.0, [0.3, 50.0, 0.0])],
    );
    fails_with(
        &rig(
            "animate",
            &[outside.to_str().unwrap(), "--out", out.to_str().unwrap()],
        ),
        "key 2 (t = 1): d = (0.3, 50, 0) is outside the bounds",
    );
    // A poses file without `tz`, and one with NaN in row 3.
    let good = jawkit_tables::relative::write(&[(0, f.poses[0]), (1, f.poses[1]), (2, f.poses[2])])
        .unwrap();
    let cols: Vec<String> = ["frame", "qw", "qx", "qy", "qz", "tx", "ty"]
        .map(String::from)
        .to_vec();
    let missing = good
        .project(
            &cols
                .iter()
                .map(|c| good.schema().index_of(c).unwrap())
                .collect::<Vec<_>>(),
        )
        .unwrap();
    let p = f.dir.join("missing.parquet");
    jawkit_table::write_parquet(&p, &missing).unwrap();
    fails_with(&rig("validate", &[p.to_str().unwrap()]), "no column `tz`");
    let mut poses = vec![(0, f.poses[0]), (1, f.poses[1]), (2, f.poses[2])];
    poses[2].1.translation.x = f64::NAN;
    let p = f.dir.join("nan.parquet");
    jawkit_table::write_parquet(&p, &jawkit_tables::relative::write(&poses).unwrap()).unwrap();
    fails_with(
        &rig("validate", &[p.to_str().unwrap()]),
        "row 3 (frame 2): tx = NaN is not a finite number",
    );
}

#[test]
fn a_missing_or_stale_model_names_the_command_that_builds_it() {
    let f = fixture();
    // Another store: nothing built yet.
    let wf = f.dir.join("fresh.yaml");
    let text = std::fs::read_to_string(&f.wf).unwrap();
    std::fs::write(&wf, format!("store: fresh-store\n{text}")).unwrap();
    let o = jawkit()
        .args(["rig", "pose", "--d", "0.5,0,0", "--workflow"])
        .arg(&wf)
        .output()
        .unwrap();
    fails_with(&o, "has never run");
    fails_with(
        &o,
        &format!(
            "jawkit run --workflow {} --actor a --until bounds",
            wf.display()
        ),
    );
    // The built store with a changed α: `bounds` is stale.
    let o = rig(
        "pose",
        &["--d", "0.5,0,0", "--set", "params.bounds.alpha=0.31"],
    );
    fails_with(&o, "the rig is stale: `a/bounds` would rerun");
    fails_with(
        &o,
        "--set params.bounds.alpha=0.31 --actor a --until bounds",
    );
}
