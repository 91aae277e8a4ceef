//! Scanner meshes: `meshes/<name>.obj`, `.stl` (binary or ASCII) or `.ply` (binary or ASCII),
//! read into one [`Mesh`] with stable vertex ids, a boundary of interest, and the checks of
//! the capture format (units; watertightness and degenerate faces, which are noted).
//!
//! - **OBJ**: jawkit-geometry's parser (vertex id = position of the `v` line, `g boi` faces).
//! - **STL** (crate `stl_io`): a triangle soup with no shared vertices. Corners are welded by
//!   position: a corner within [`WELD_TOLERANCE_MM`] (Euclidean) of an earlier welded vertex
//!   becomes that vertex, and a new vertex takes the next id, so vertex ids are the welded
//!   vertices in order of first appearance (facets in file order, corners in facet order) and
//!   the same file always gives the same ids.
//! - **PLY** (crate `ply-rs-bw`): vertex id = position in the `vertex` element; faces from the
//!   `face` element's `vertex_indices` (or `vertex_index`) list, polygons fan-triangulated.
//!   A vertex property `boi` (any scalar type, non-zero = boundary of interest) marks the
//!   boundary of interest.
//!
//! For every format, a side file `meshes/<name>.boi.txt` can list boundary-of-interest vertex
//! ids (whitespace- or comma-separated, `#` starts a comment). A triangle belongs to the
//! boundary of interest when all three of its corners do (by side file or PLY property), or
//! when it follows an OBJ `g boi` line.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use glam::DVec3;
use jawkit_geometry::Mesh;

/// Mesh file extensions the capture format accepts, in order of preference.
pub const MESH_EXTS: &[&str] = &["obj", "stl", "ply"];

/// Corners of STL facets closer than this (mm, Euclidean) are welded into one vertex. A tenth
/// of a micrometre: far below a scanner's resolution (10-20 µm), above the `f32` rounding of
/// coordinates up to a metre (60 nm), so copies of one corner always weld and distinct
/// scanned points never do.
pub const WELD_TOLERANCE_MM: f64 = 1e-4;

/// A scan whose largest bounding-box side is below this (mm) is taken to be in metres.
pub const MIN_EXTENT_MM: f64 = 1.0;

/// A scan whose largest bounding-box side is above this (mm, 2 m) is taken to be in
/// micrometres: no head is that large.
pub const MAX_EXTENT_MM: f64 = 2000.0;

/// The side file of boundary-of-interest vertex ids of a mesh file (`upper.stl` →
/// `upper.boi.txt`).
pub fn boi_side_file(mesh: &Path) -> PathBuf {
    let stem = mesh.file_stem().unwrap_or_default().to_string_lossy();
    mesh.with_file_name(format!("{stem}.boi.txt"))
}

/// Reads a mesh file by its extension (`.obj`, `.stl`, `.ply`), with its side file of
/// boundary-of-interest vertex ids where there is one. Errors name the file.
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    let (mut mesh, vertex_boi) = read_mesh_file(path)?;
    let side = boi_side_file(path);
    let mut marked = vertex_boi.unwrap_or_default();
    if side.is_file() {
        marked.extend(read_boi_ids(&side, mesh.positions.len())?);
    }
    mark_boi(&mut mesh, &marked);
    Ok(mesh)
}

/// Reads the mesh file alone by its extension (no side file): the mesh (an OBJ's `g boi`
/// faces flagged) and the vertices a PLY `boi` property marks, if it has one.
fn read_mesh_file(path: &Path) -> Result<(Mesh, Option<BTreeSet<u32>>)> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    Ok(match ext.as_str() {
        "obj" => (crate::obj::read_obj(path)?, None),
        "stl" => (read_stl(path)?, None),
        "ply" => read_ply(path)?,
        _ => bail!(
            "{}: unknown mesh format: give .obj, .stl or .ply",
            path.display()
        ),
    })
}

/// A mesh file of any format as OBJ text with its vertex ids, for a use that needs only the
/// vertices and triangles (e.g. the error metric's mesh of a pose-only actor): no side file
/// is read, and a PLY `boi` property is dropped. An OBJ is returned as it is.
pub fn geometry_obj_bytes(path: &Path) -> Result<Vec<u8>> {
    let is_obj = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    if is_obj {
        return std::fs::read(path)
            .with_context(|| format!("cannot read mesh file {}", path.display()));
    }
    Ok(read_mesh_file(path)?.0.to_obj_string().into_bytes())
}

/// The mesh as OBJ bytes, the form the pipeline's `meshes` table keeps: an OBJ without a side
/// file as it is (so its bytes and hash stay the user's), any other mesh read and written by
/// [`Mesh::to_obj_string`], which keeps the vertex ids and writes the boundary of interest as
/// `g boi`.
pub fn obj_bytes(path: &Path) -> Result<Vec<u8>> {
    let is_obj = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    if is_obj && !boi_side_file(path).is_file() {
        return std::fs::read(path)
            .with_context(|| format!("cannot read mesh file {}", path.display()));
    }
    Ok(read_mesh(path)?.to_obj_string().into_bytes())
}

/// Flags every triangle all of whose corners are in `marked` as boundary of interest.
fn mark_boi(mesh: &mut Mesh, marked: &BTreeSet<u32>) {
    if marked.is_empty() {
        return;
    }
    for (t, b) in mesh.triangles.iter().zip(mesh.boi.iter_mut()) {
        *b |= t.iter().all(|v| marked.contains(v));
    }
}

/// Parses a side file of vertex ids; errors name the file and line.
pub fn read_boi_ids(path: &Path, vertices: usize) -> Result<BTreeSet<u32>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_boi_ids(&text, vertices).map_err(|e| anyhow!("{}:{e}", path.display()))
}

/// Parses vertex ids (whitespace or commas between them, `#` comments); the error starts
/// with the 1-based line number.
pub fn parse_boi_ids(text: &str, vertices: usize) -> Result<BTreeSet<u32>, String> {
    let mut ids = BTreeSet::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("");
        for tok in line.split([' ', '\t', ',']).filter(|t| !t.is_empty()) {
            let id: u32 = tok.parse().map_err(|_| {
                format!("{}: `{tok}` is not a vertex id (a 0-based integer)", i + 1)
            })?;
            if id as usize >= vertices {
                return Err(format!(
                    "{}: vertex id {id} is out of range: the mesh has {vertices} vertices (ids 0..{})",
                    i + 1,
                    vertices.saturating_sub(1)
                ));
            }
            ids.insert(id);
        }
    }
    Ok(ids)
}

/// Reads a binary or ASCII STL and welds its corners (see the module docs).
pub fn read_stl(path: &Path) -> Result<Mesh> {
    let file = path.display().to_string();
    let mut bytes = std::fs::read(path).with_context(|| format!("cannot read mesh file {file}"))?;
    if is_binary_stl_layout(&bytes) {
        // Some exporters start a binary file's free-form header with `solid`, which stl_io's
        // probe takes for ASCII; the header carries no data, so blank it.
        bytes[..5].copy_from_slice(b"     ");
    }
    let mut cursor = std::io::Cursor::new(bytes);
    let reader = stl_io::create_stl_reader(&mut cursor)
        .with_context(|| format!("{file}: not a readable STL (binary or ASCII)"))?;
    let mut corners = Vec::new();
    for (i, t) in reader.enumerate() {
        let t = t.with_context(|| format!("{file}: facet {i} cannot be read (truncated file?)"))?;
        for v in t.vertices {
            let p = DVec3::new(v.0[0] as f64, v.0[1] as f64, v.0[2] as f64);
            if !p.is_finite() {
                bail!("{file}: facet {i} has a non-finite coordinate");
            }
            corners.push(p);
        }
    }
    let (positions, index) = weld(&corners, WELD_TOLERANCE_MM);
    let triangles: Vec<[u32; 3]> = index.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    Ok(Mesh {
        boi: vec![false; triangles.len()],
        positions,
        triangles,
    })
}

/// Whether the bytes have exactly the size a binary STL's facet count says (84 + 50 per
/// facet), which an ASCII STL practically never has.
fn is_binary_stl_layout(bytes: &[u8]) -> bool {
    bytes.len() >= 84 && {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        bytes.len() as u64 == 84 + 50 * n
    }
}

/// Welds points closer than `tol` (Euclidean): returns the welded positions, in order of first
/// appearance, and each input point's welded id. A point joins the lowest-id welded vertex
/// within `tol`; the welded vertex keeps its first point's position.
pub fn weld(points: &[DVec3], tol: f64) -> (Vec<DVec3>, Vec<u32>) {
    let cell = |p: DVec3| (p / tol).floor().as_i64vec3();
    let mut grid: HashMap<glam::I64Vec3, Vec<u32>> = HashMap::new();
    let mut positions: Vec<DVec3> = Vec::new();
    let mut index = Vec::with_capacity(points.len());
    for &p in points {
        let c = cell(p);
        let mut found: Option<u32> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let near = grid.get(&(c + glam::I64Vec3::new(dx, dy, dz)));
                    for &id in near.into_iter().flatten() {
                        if positions[id as usize].distance(p) <= tol && found.is_none_or(|f| id < f)
                        {
                            found = Some(id);
                        }
                    }
                }
            }
        }
        let id = found.unwrap_or_else(|| {
            positions.push(p);
            let id = positions.len() as u32 - 1;
            grid.entry(c).or_default().push(id);
            id
        });
        index.push(id);
    }
    (positions, index)
}

/// Reads a binary or ASCII PLY; also returns the vertices its `boi` property marks, if it
/// has one.
pub fn read_ply(path: &Path) -> Result<(Mesh, Option<BTreeSet<u32>>)> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::DefaultElement;
    let file = path.display().to_string();
    let f = std::fs::File::open(path).with_context(|| format!("cannot read mesh file {file}"))?;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut std::io::BufReader::new(f))
        .map_err(|e| anyhow!("{file}: not a readable PLY: {e} (truncated or malformed file?)"))?;
    let empty = Vec::new();
    let vertices = ply.payload.get("vertex").unwrap_or(&empty);
    let faces = ply.payload.get("face").unwrap_or(&empty);
    let mut mesh = Mesh::default();
    let mut marked = BTreeSet::new();
    let mut has_boi = false;
    for (i, v) in vertices.iter().enumerate() {
        let coord = |k: &str| -> Result<f64> {
            let x = v.get(k).and_then(scalar).ok_or_else(|| {
                anyhow!("{file}: vertex {i} has no numeric `{k}` property (give x, y, z)")
            })?;
            if !x.is_finite() {
                bail!("{file}: vertex {i} has a non-finite `{k}`");
            }
            Ok(x)
        };
        mesh.positions
            .push(DVec3::new(coord("x")?, coord("y")?, coord("z")?));
        if let Some(b) = v.get("boi").and_then(scalar) {
            has_boi = true;
            if b != 0.0 {
                marked.insert(i as u32);
            }
        }
    }
    for (i, face) in faces.iter().enumerate() {
        let corners = face_corners(face)
            .ok_or_else(|| anyhow!("{file}: face {i} has no `vertex_indices` list"))?;
        add_polygon(&mut mesh, &corners).map_err(|e| anyhow!("{file}: face {i}: {e}"))?;
    }
    Ok((mesh, has_boi.then_some(marked)))
}

/// A scalar PLY property as `f64` (`None` for lists).
fn scalar(p: &ply_rs_bw::ply::Property) -> Option<f64> {
    use ply_rs_bw::ply::Property as P;
    Some(match *p {
        P::Char(x) => x as f64,
        P::UChar(x) => x as f64,
        P::Short(x) => x as f64,
        P::UShort(x) => x as f64,
        P::Int(x) => x as f64,
        P::UInt(x) => x as f64,
        P::Float(x) => x as f64,
        P::Double(x) => x,
        _ => return None,
    })
}

/// The corner list of a PLY face (`vertex_indices`, or `vertex_index` as some writers name it).
fn face_corners(face: &ply_rs_bw::ply::DefaultElement) -> Option<Vec<i64>> {
    use ply_rs_bw::ply::Property as P;
    let list = face
        .get("vertex_indices")
        .or_else(|| face.get("vertex_index"))?;
    Some(match list {
        P::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
        _ => return None,
    })
}

/// Fan-triangulates one polygon of 0-based corner ids into `mesh` (not boundary of interest).
fn add_polygon(mesh: &mut Mesh, corners: &[i64]) -> Result<(), String> {
    let n = mesh.positions.len() as i64;
    if corners.len() < 3 {
        return Err(format!(
            "{} corners, a face needs at least 3",
            corners.len()
        ));
    }
    if let Some(bad) = corners.iter().find(|&&c| c < 0 || c >= n) {
        return Err(format!("vertex index {bad} is out of range ({n} vertices)"));
    }
    for k in 1..corners.len() - 1 {
        mesh.triangles
            .push([corners[0], corners[k], corners[k + 1]].map(|c| c as u32));
        mesh.boi.push(false);
    }
    Ok(())
}

/// Checks the scan is in millimetres, from its bounding box; the error says which unit it
/// looks like and how to fix it.
pub fn check_units(mesh: &Mesh) -> Result<(), String> {
    let (lo, hi) = mesh.bounds();
    let size = hi - lo;
    let extent = size.max_element();
    let bbox = format!("{:.4} x {:.4} x {:.4}", size.x, size.y, size.z);
    if extent < MIN_EXTENT_MM {
        return Err(format!(
            "the bounding box is {bbox}, under {MIN_EXTENT_MM} on every side: the scan looks like it is in metres, but capture.yaml says `units: mm`; export it in millimetres (scale by 1000)"
        ));
    }
    if extent > MAX_EXTENT_MM {
        return Err(format!(
            "the bounding box is {bbox}, over {MAX_EXTENT_MM} on a side: the scan looks like it is in micrometres, but capture.yaml says `units: mm`; export it in millimetres (scale by 0.001)"
        ));
    }
    Ok(())
}

/// Facts about a mesh's surface that change no result, for a note: open edges (not watertight:
/// an edge not shared by exactly two triangles, as a scan's rim at the gum line) and
/// degenerate triangles (a repeated corner or zero area). The silhouettes are the union of
/// the projected triangles, so an open surface gives the silhouette of the closed one unless
/// a camera looks through a hole, and a degenerate triangle covers no pixel. `None` for a
/// clean mesh; else one sentence.
pub fn quality_note(mesh: &Mesh) -> Option<String> {
    let degenerate = (0..mesh.triangles.len())
        .filter(|&i| {
            let t = mesh.triangles[i];
            t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || mesh.face_area(i) <= 1e-12
        })
        .count();
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if a != b {
                *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
    }
    let open = edges.values().filter(|&&n| n != 2).count();
    if degenerate == 0 && open == 0 {
        return None;
    }
    let mut parts = Vec::new();
    if open > 0 {
        parts.push(format!(
            "not watertight ({open} of {} edges are not shared by exactly two triangles: a scan's rim at the gum line, or holes); the silhouettes need only the triangles, so this changes no fit unless a camera looks through a hole",
            edges.len()
        ));
    }
    if degenerate > 0 {
        parts.push(format!(
            "{degenerate} of {} triangles are degenerate (a repeated corner or zero area); they cover no pixel",
            mesh.triangles.len()
        ));
    }
    Some(parts.join("; "))
}
