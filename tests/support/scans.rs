//! Scanner meshes for the command-line tests: a capture's OBJ scans rewritten as a binary STL
//! (with a side file of boundary-of-interest ids and init.yaml's clicks moved to the welded
//! ids) and a PLY with a `boi` vertex property, as a user's intraoral scanner would give them.
#![allow(dead_code)] // each test file uses its own subset

use std::path::Path;

/// How [`convert_meshes`] writes the PLY.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ply {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    Binary,
}

/// The corners of a mesh's boundary-of-interest triangles, 1 per vertex, else 0.
fn boi_vertices(mesh: &jawkit_geometry::Mesh) -> Vec<u8> {
    let mut boi = vec![0u8; mesh.positions.len()];
    for (i, t) in mesh.triangles.iter().enumerate() {
        if mesh.is_boi(i) {
            t.iter().for_each(|&v| boi[v as usize] = 1);
        }
    }
    boi
}

/// Binary little-endian PLY bytes of a mesh (double coordinates, a `uchar boi` vertex
/// property, `uchar int` face lists).
pub fn ply_binary(mesh: &jawkit_geometry::Mesh) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty uchar boi\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    )
    .into_bytes();
    for (p, flag) in mesh.positions.iter().zip(boi_vertices(mesh)) {
        for x in p.to_array() {
            b.extend(x.to_le_bytes());
        }
        b.push(flag);
    }
    for t in &mesh.triangles {
        b.push(3);
        for v in t {
            b.extend((*v as i32).to_le_bytes());
        }
    }
    b
}

/// Binary STL bytes of a mesh's triangles.
pub fn stl(mesh: &jawkit_geometry::Mesh) -> Vec<u8> {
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
pub fn ply(mesh: &jawkit_geometry::Mesh) -> String {
    let boi = boi_vertices(mesh);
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
/// `meshes/lower.obj` as a PLY (ASCII or binary) with a `boi` vertex property; returns the OBJ
/// meshes.
pub fn convert_meshes(cap: &Path, form: Ply) -> (jawkit_geometry::Mesh, jawkit_geometry::Mesh) {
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
    let lower_ply = match form {
        Ply::Ascii => ply(&lower).into_bytes(),
        Ply::Binary => ply_binary(&lower),
    };
    std::fs::write(cap.join("meshes/lower.ply"), lower_ply).unwrap();
    std::fs::remove_file(cap.join("meshes/upper.obj")).unwrap();
    std::fs::remove_file(cap.join("meshes/lower.obj")).unwrap();
    (upper, lower)
}

/// Gives `meshes/upper.obj` and `meshes/lower.obj` the boundary of interest the converted scans
/// of [`convert_meshes`] have: a side file of the corners of their `g boi` triangles, so that
/// every triangle whose three corners are marked joins it (a boundary given by vertices, as
/// an STL's side file or a PLY property gives it, holds those triangles too).
pub fn boi_by_vertices(cap: &Path) {
    for name in ["upper", "lower"] {
        let obj = cap.join(format!("meshes/{name}.obj"));
        let mesh = jawkit_capture::read_obj(&obj).unwrap();
        let ids: Vec<String> = boi_vertices(&mesh)
            .iter()
            .enumerate()
            .filter(|(_, b)| **b == 1)
            .map(|(i, _)| i.to_string())
            .collect();
        std::fs::write(cap.join(format!("meshes/{name}.boi.txt")), ids.join("\n")).unwrap();
    }
}
