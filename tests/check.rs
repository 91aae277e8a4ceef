//! `jawkit check CAPTURE_DIR` and the capture's warnings through the command line; scanner
//! meshes (STL and PLY) through the pipeline as far as synchronisation.

use std::path::Path;

#[path = "support/cli.rs"]
mod support;
use support::*;
#[path = "support/capture.rs"]
mod capture;
use capture::*;

#[test]
fn check_lists_every_defect_at_once_and_exits_3_for_warnings_and_1_for_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cap = copy_fixture(dir.path());
    let (code, text) = check(&cap);
    assert!(code == 0 || code == 3, "{text}");
    assert!(text.contains("valid capture: frames per camera"), "{text}");
    let mask = first_file(&cap, "masks/cam1/lower");
    std::fs::remove_file(cap.join(&mask)).unwrap();
    let (code, text) = check(&cap);
    assert_eq!(code, 3, "{text}");
    assert!(
        text.contains("warning: masks/cam1/lower:") && text.contains("have no mask"),
        "{text}"
    );
    std::fs::remove_file(cap.join("init.yaml")).unwrap();
    truncate(&cap.join(first_file(&cap, "video/cam0")), 0.5);
    let (code, text) = check(&cap);
    assert_eq!(code, 1, "{text}");
    for want in [
        "error: init.yaml: missing",
        "error: video/cam0/000000",
        "warning: masks/cam1/lower:",
    ] {
        assert!(text.contains(want), "no `{want}` in\n{text}");
    }
    assert!(text.contains("not usable: 2 error(s)"), "{text}");
}

#[test]
fn capture_warnings_are_printed_with_quiet_and_again_when_cached() {
    let dir = tempfile::tempdir().unwrap();
    let cap = copy_fixture(dir.path());
    std::fs::remove_file(cap.join(first_file(&cap, "masks/cam0/upper"))).unwrap();
    let wf = capture_workflow(dir.path(), "wf.yaml", "store", &cap);
    for (tag, status) in [("first", "ran"), ("again", "cached")] {
        let (o, s) = run_summary(&wf, &["--until", "capture", "--quiet"], tag);
        ok(&o);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("warning: cap/capture: masks/cam0/upper:") && err.contains("have no mask"),
            "{tag}: {err}"
        );
        let c = stage(&s, "capture");
        assert_eq!(c["status"], status, "{s}");
        let warnings = c["warnings"]
            .as_array()
            .unwrap_or_else(|| panic!("{tag}: {c}"));
        assert!(
            warnings
                .iter()
                .any(|w| w.as_str().unwrap().starts_with("masks/cam0/upper:")),
            "{c}"
        );
    }
}

/// Binary STL bytes of a mesh's triangles.
fn stl(mesh: &jawkit_geometry::Mesh) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend((mesh.triangles.len() as u32).to_le_bytes());
    for i in 0..mesh.triangles.len() {
        b.extend([0u8; 12]);
        for p in mesh.triangle_positions(i) {
            for x in p.to_array() {
                b.extend((x as f32).to_le_bytes());
            }
        }
        b.extend([0u8; 2]);
    }
    b
}

/// ASCII PLY text of a mesh with a `boi` vertex property: the corners of its boi triangles.
fn ply(mesh: &jawkit_geometry::Mesh) -> String {
    let mut boi = vec![0u8; mesh.positions.len()];
    for (i, t) in mesh.triangles.iter().enumerate() {
        if mesh.is_boi(i) {
            t.iter().for_each(|&v| boi[v as usize] = 1);
        }
    }
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment from jawkit's tests\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty uchar boi\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    for (p, b) in mesh.positions.iter().zip(&boi) {
        s += &format!("{:?} {:?} {:?} {b}\n", p.x, p.y, p.z);
    }
    for t in &mesh.triangles {
        s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    s
}

/// Rewrites `meshes/upper.obj` as a binary STL with a `.boi.txt` side file of welded ids, and
/// `meshes/lower.obj` as an ASCII PLY with a `boi` vertex property; returns the OBJ meshes.
fn convert_meshes(cap: &Path) -> (jawkit_geometry::Mesh, jawkit_geometry::Mesh) {
    let read = |n: &str| jawkit_capture::read_obj(&cap.join(format!("meshes/{n}.obj"))).unwrap();
    let (upper, lower) = (read("upper"), read("lower"));
    std::fs::write(cap.join("meshes/upper.stl"), stl(&upper)).unwrap();
    let corners: Vec<glam::DVec3> = (0..upper.triangles.len())
        .flat_map(|i| upper.triangle_positions(i).map(|p| p.as_vec3().as_dvec3()))
        .collect();
    let (_, ids) = jawkit_capture::mesh_formats::weld(
        &corners,
        jawkit_capture::mesh_formats::WELD_TOLERANCE_MM,
    );
    let boi: Vec<String> = (0..upper.triangles.len())
        .filter(|&i| upper.is_boi(i))
        .flat_map(|i| ids[3 * i..3 * i + 3].iter().map(|v| v.to_string()))
        .collect();
    std::fs::write(cap.join("meshes/upper.boi.txt"), boi.join("\n")).unwrap();
    // init.yaml clicks OBJ ids; the STL's ids are the welded ones.
    let welded: std::collections::BTreeMap<u32, u32> = upper
        .triangles
        .iter()
        .flatten()
        .copied()
        .zip(ids.iter().copied())
        .collect();
    let mut init: jawkit_capture::InitYaml =
        jawkit_capture::read_yaml(&cap.join("init.yaml")).unwrap();
    for c in &mut init.upper {
        c.vertex = welded[&c.vertex];
    }
    std::fs::write(
        cap.join("init.yaml"),
        jawkit_capture::to_yaml(&init).unwrap(),
    )
    .unwrap();
    std::fs::write(cap.join("meshes/lower.ply"), ply(&lower)).unwrap();
    std::fs::remove_file(cap.join("meshes/upper.obj")).unwrap();
    std::fs::remove_file(cap.join("meshes/lower.obj")).unwrap();
    (upper, lower)
}

#[test]
fn stl_and_ply_meshes_run_through_synchronisation() {
    let dir = tempfile::tempdir().unwrap();
    let cap = copy_fixture(dir.path());
    let (upper, lower) = convert_meshes(&cap);
    let (code, text) = check(&cap);
    assert!(code == 0 || code == 3, "{text}");
    let c = jawkit_capture::Capture::open(&cap).unwrap();
    let (u, l) = (
        c.load_mesh(jawkit_capture::Jaw::Upper).unwrap(),
        c.load_mesh(jawkit_capture::Jaw::Lower).unwrap(),
    );
    assert_eq!(u.triangles.len(), upper.triangles.len());
    assert!(
        u.positions.len() <= upper.positions.len(),
        "welding never adds vertices"
    );
    let boi = |m: &jawkit_geometry::Mesh| m.boi.iter().filter(|&&b| b).count();
    assert!(
        boi(&u) >= boi(&upper) && boi(&upper) > 0,
        "{} of {}",
        boi(&u),
        boi(&upper)
    );
    assert_eq!(
        l.positions, lower.positions,
        "PLY vertex ids are the file's order"
    );
    assert!(boi(&l) >= boi(&lower));
    let wf = capture_workflow(dir.path(), "wf.yaml", "store", &cap);
    let (o, s) = run_summary(&wf, &["--until", "synchronisation", "--quiet"], "meshes");
    ok(&o);
    for st in ["capture", "synchronisation"] {
        assert_eq!(stage(&s, st)["status"], "ran", "{s}");
    }
    // A scan exported in metres is refused, saying so.
    let metres = upper.scaled(0.001);
    std::fs::write(cap.join("meshes/upper.stl"), stl(&metres)).unwrap();
    std::fs::remove_file(cap.join("meshes/upper.boi.txt")).unwrap();
    let (code, text) = check(&cap);
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains("error: meshes/upper.stl:") && text.contains("in metres"),
        "{text}"
    );
}
