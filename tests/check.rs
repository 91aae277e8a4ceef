//! `jawkit check CAPTURE_DIR` and the capture's warnings through the command line; scanner
//! meshes (STL and PLY) through the pipeline as far as synchronisation.

#[path = "support/cli.rs"]
mod support;
use support::*;
#[path = "support/capture.rs"]
mod capture;
use capture::*;
#[path = "support/scans.rs"]
mod scans;
use scans::*;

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

#[test]
fn stl_and_ply_meshes_run_through_synchronisation() {
    let dir = tempfile::tempdir().unwrap();
    let cap = copy_fixture(dir.path());
    let (upper, lower) = convert_meshes(&cap, Ply::Ascii);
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
