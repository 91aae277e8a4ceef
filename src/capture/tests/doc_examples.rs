//! The capture format page's own examples are valid: a folder is built from every YAML example
//! of `docs/capture-format.md` (each marked by a `# file: PATH` first line), completed with
//! meshes, images and poses of the documented layout, and the validator must accept it.
//! Editing an example into something the validator refuses fails this test, and so does a
//! validator that stops accepting what the page says.

use std::fs;
use std::path::Path;

use glam::{DQuat, DVec3};
use image::{GrayImage, Luma};
use jawkit_capture::*;
use jawkit_geometry::Pose;

const DOC: &str = include_str!("../../../docs/capture-format.md");

/// `(path, text)` of every fenced YAML (or `text`, for the side files) example that starts
/// with `# file: PATH`.
fn examples(doc: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = doc;
    let open = |r: &str| {
        [r.find("```yaml\n"), r.find("```text\n")]
            .into_iter()
            .flatten()
            .min()
    };
    while let Some(start) = open(rest) {
        let body = &rest[start + 8..];
        let end = body.find("```").expect("an unclosed ```yaml block");
        let text = &body[..end];
        if let Some(path) = text.lines().next().and_then(|l| l.strip_prefix("# file: ")) {
            out.push((path.trim().to_string(), text.to_string()));
        }
        rest = &body[end + 3..];
    }
    out
}

fn write(path: &Path, bytes: &[u8]) {
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    fs::write(path, bytes).unwrap();
}

/// A 10 × 10 vertex torus (ids 0..100); the triangles of its first ring are the boundary of
/// interest.
fn grid_obj() -> String {
    // A 10 x 10 torus (R 20 mm, r 6 mm): 100 vertices, watertight, so it gives no warning.
    let mut s = String::new();
    for j in 0..10 {
        for i in 0..10 {
            let (u, v) = (
                i as f64 * 0.2 * std::f64::consts::PI,
                j as f64 * 0.2 * std::f64::consts::PI,
            );
            let ring = 20.0 + 6.0 * v.cos();
            s += &format!(
                "v {} {} {}\n",
                ring * u.cos(),
                ring * u.sin(),
                6.0 * v.sin()
            );
        }
    }
    let id = |i: u32, j: u32| (j % 10) * 10 + (i % 10) + 1;
    let quad = |i: u32, j: u32| {
        let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
        format!("f {a} {b} {c}\nf {a} {c} {d}\n")
    };
    s += "g teeth\n";
    for j in 1..10 {
        for i in 0..10 {
            s += &quad(i, j);
        }
    }
    s += "g boi\n";
    for i in 0..10 {
        s += &quad(i, 0);
    }
    s
}

fn png(path: &Path, w: u32, h: u32, value: u8) {
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    GrayImage::from_pixel(w, h, Luma([value]))
        .save(path)
        .unwrap();
}

/// Writes the parts the page gives no example of: meshes, images, masks, truth poses.
fn complete(root: &Path, meta: &CaptureYaml, frames: u32) {
    for m in ["upper", "lower", "mandible"] {
        write(&root.join(format!("meshes/{m}.obj")), grid_obj().as_bytes());
    }
    let [w, h] = meta.image_size;
    for cam in &meta.cameras {
        for f in 0..frames {
            png(&root.join(format!("video/{cam}/{f:06}.png")), w, h, 90);
            for jaw in ["upper", "lower"] {
                png(&root.join(format!("masks/{cam}/{jaw}/{f:06}.png")), w, h, 0);
            }
        }
    }
    let pose = |k: i64| Pose::new(DQuat::from_rotation_x(0.01 * k as f64), DVec3::ZERO);
    let rows: Vec<PoseRow> = (0..3)
        .flat_map(|k| {
            Jaw::BOTH.map(|jaw| PoseRow {
                frame: k,
                jaw,
                pose: pose(k),
            })
        })
        .collect();
    write(
        &root.join("truth/poses.parquet"),
        &poses_to_parquet_bytes(&rows).unwrap(),
    );
}

#[test]
fn the_page_has_an_example_of_every_yaml_file() {
    let paths: Vec<String> = examples(DOC).into_iter().map(|(p, _)| p).collect();
    for want in [
        "capture.yaml",
        "init.yaml",
        "truth/cameras.yaml",
        "truth/sync.yaml",
        "truth/landmarks.yaml",
        "truth/generator.yaml",
    ] {
        assert!(
            paths.iter().any(|p| p == want),
            "no example of {want}: {paths:?}"
        );
    }
}

#[test]
fn doc_examples_validate() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    for (path, text) in examples(DOC) {
        write(&root.join(&path), text.as_bytes());
    }
    // The page gives one camera layout for both files.
    let cameras = fs::read(root.join("truth/cameras.yaml")).unwrap();
    write(&root.join("calibration/cameras.yaml"), &cameras);
    let meta: CaptureYaml = read_yaml(&root.join("capture.yaml")).unwrap();
    complete(root, &meta, 5);
    match validate(root) {
        Ok(report) => assert!(report.warnings.is_empty(), "{:?}", report.warnings),
        Err(e) => panic!("the page's examples are refused:\n{e}"),
    }
}

#[test]
fn a_world_camera_that_is_not_the_identity_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    for (path, text) in examples(DOC) {
        let text = if path == "truth/cameras.yaml" {
            text.replacen("t: [0, 0, 0]", "t: [1, 0, 0]", 1)
        } else {
            text
        };
        write(&root.join(&path), text.as_bytes());
    }
    let meta: CaptureYaml = read_yaml(&root.join("capture.yaml")).unwrap();
    complete(root, &meta, 5);
    let err = validate(root).expect_err("cam0 off the world frame must be refused");
    let text = err.to_string();
    assert!(
        text.contains("truth/cameras.yaml") && text.contains("defines the world frame"),
        "{text}"
    );
}
