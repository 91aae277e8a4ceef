//! `mesh_formats`: small meshes written here in every format (STL binary and ASCII, PLY
//! binary and ASCII), welding, the boundary of interest, units and quality.

use std::path::{Path, PathBuf};

use glam::DVec3;
use jawkit_capture::mesh_formats::*;
use jawkit_geometry::Mesh;

#[path = "support/meshes.rs"]
mod meshes;
use meshes::*;

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn binary_and_ascii_stl_weld_to_one_tetrahedron_with_ids_in_first_appearance_order() {
    let dir = tempfile::tempdir().unwrap();
    let facets = tetra_facets();
    let bin = read_mesh(&write(dir.path(), "b.stl", &binary_stl(b"scan", &facets))).unwrap();
    let asc = read_mesh(&write(dir.path(), "a.stl", ascii_stl(&facets).as_bytes())).unwrap();
    assert_eq!(bin, asc);
    assert_eq!(bin.positions.len(), 4, "12 corners weld into 4 vertices");
    // First appearance: facet 0 is (0, 2, 1), so the ids are 0→0, 2→1, 1→2, then 3.
    let want = [TETRA[0], TETRA[2], TETRA[1], TETRA[3]];
    for (p, w) in bin.positions.iter().zip(want) {
        assert_eq!(p.to_array(), w.map(|x| x as f64));
    }
    assert_eq!(bin.triangles[0], [0, 1, 2]);
    assert_eq!(
        quality_note(&bin),
        None,
        "welded, the tetrahedron is watertight"
    );
}

#[test]
fn a_binary_stl_whose_header_starts_with_solid_is_still_binary() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "s.stl",
        &binary_stl(b"solid exported", &tetra_facets()),
    );
    assert_eq!(read_mesh(&p).unwrap().triangles.len(), 4);
}

#[test]
fn welding_joins_corners_within_the_tolerance_only() {
    let a = DVec3::new(50.0, 20.0, 10.0);
    let near = a + DVec3::new(0.5 * WELD_TOLERANCE_MM, 0.0, 0.0);
    let far = a + DVec3::new(0.0, 2.0 * WELD_TOLERANCE_MM, 0.0);
    let (pos, ids) = weld(&[a, near, far, a], WELD_TOLERANCE_MM);
    assert_eq!(ids, vec![0, 0, 1, 0]);
    assert_eq!(pos, vec![a, far]);
}

#[test]
fn a_truncated_stl_fails_naming_the_file_and_facet() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = binary_stl(b"scan", &tetra_facets());
    let p = write(dir.path(), "cut.stl", &bytes[..bytes.len() - 30]);
    let e = format!("{:#}", read_mesh(&p).unwrap_err());
    assert!(e.contains("cut.stl") && e.contains("facet 3"), "{e}");
}

#[test]
fn ascii_ply_reads_positions_faces_and_the_boi_vertex_property() {
    let dir = tempfile::tempdir().unwrap();
    let m = read_mesh(&write(dir.path(), "t.ply", ascii_ply().as_bytes())).unwrap();
    assert_eq!(m.positions.len(), 4);
    assert_eq!(m.positions[3].to_array(), [0.0, 0.0, 10.0]);
    assert_eq!(m.triangles, FACES.map(|f| f.map(|i| i as u32)).to_vec());
    // Only face (1, 2, 3) has all corners marked.
    assert_eq!(m.boi, vec![false, false, false, true]);
}

#[test]
fn binary_ply_polygons_are_fan_triangulated() {
    let dir = tempfile::tempdir().unwrap();
    let m = read_mesh(&write(dir.path(), "q.ply", &binary_ply_quad())).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.positions[2].to_array(), [20.0, 20.0, 0.0]);
    let w = quality_note(&m).expect("an open square is not watertight");
    assert!(w.contains("not watertight (4 of 5 edges"), "{w}");
}

#[test]
fn a_truncated_ply_fails_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = binary_ply_quad();
    let p = write(dir.path(), "cut.ply", &bytes[..bytes.len() - 6]);
    let e = format!("{:#}", read_mesh(&p).unwrap_err());
    assert!(e.contains("cut.ply") && e.contains("PLY"), "{e}");
}

#[test]
fn a_side_file_marks_the_boundary_of_interest_of_any_format() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "upper.stl", &binary_stl(b"", &tetra_facets()));
    assert_eq!(boi_side_file(&p), dir.path().join("upper.boi.txt"));
    // Welded ids 0, 1, 2 are the corners of facet 0.
    write(
        dir.path(),
        "upper.boi.txt",
        b"# front teeth roof\n0, 1\n2\n",
    );
    assert_eq!(read_mesh(&p).unwrap().boi, vec![true, false, false, false]);
    write(dir.path(), "upper.boi.txt", b"0 1\n2 9\n");
    let e = format!("{:#}", read_mesh(&p).unwrap_err());
    assert!(
        e.contains("upper.boi.txt:2: vertex id 9 is out of range"),
        "{e}"
    );
    write(dir.path(), "upper.boi.txt", b"x\n");
    let e = format!("{:#}", read_mesh(&p).unwrap_err());
    assert!(e.contains("upper.boi.txt:1: `x` is not a vertex id"), "{e}");
}

#[test]
fn scans_in_metres_or_micrometres_are_refused_saying_so() {
    let dir = tempfile::tempdir().unwrap();
    let mm = read_mesh(&write(
        dir.path(),
        "t.stl",
        &binary_stl(b"", &tetra_facets()),
    ))
    .unwrap();
    assert_eq!(check_units(&mm), Ok(()));
    let e = check_units(&mm.scaled(0.001)).unwrap_err();
    assert!(e.contains("metres") && e.contains("units: mm"), "{e}");
    let e = check_units(&mm.scaled(1000.0)).unwrap_err();
    assert!(e.contains("micrometres") && e.contains("units: mm"), "{e}");
}

#[test]
fn degenerate_triangles_are_counted() {
    let m = Mesh {
        positions: vec![DVec3::ZERO, DVec3::X * 10.0, DVec3::X * 20.0],
        triangles: vec![[0, 1, 2], [0, 0, 1]],
        boi: vec![false; 2],
    };
    let w = quality_note(&m).unwrap();
    assert!(w.contains("2 of 2 triangles are degenerate"), "{w}");
}
