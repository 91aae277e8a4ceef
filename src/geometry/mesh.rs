//! Triangle meshes as jawkit uses them: positions in file order, triangles, and a flag per
//! triangle for the boundary of interest (the `g boi` faces of the capture format).
//!
//! # Why our own OBJ parser
//!
//! The capture format identifies a vertex by the 0-based position of its `v` line in the file,
//! and tracking, landmarks and the error metric all refer to vertices by that id. The `tobj`
//! crate cannot keep those ids: it re-indexes positions per object/group in order of first use
//! (through a per-model index map, even with `single_index: false`), drops vertices no face
//! uses, and stores `f32` unless its `use_f64` feature is on. So a mesh loaded through `tobj`
//! would silently renumber vertices and lose precision. The subset of OBJ we need (`v`, `f`
//! with polygon faces and `v/vt/vn` syntax, negative indices, `g`/`o` groups) is small, so this
//! module parses it directly, and keeps every `v` line, used or not, in file order.

use std::fmt::Write as _;

use glam::{DMat3, DVec3};
use thiserror::Error;

use crate::pose::Pose;

/// A triangle mesh. Vertex ids are the 0-based order of the `v` lines of the OBJ it came from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions (mm).
    pub positions: Vec<DVec3>,
    /// Triangles as indices into `positions`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle: does it belong to the boundary of interest (`g boi` / `o boi`)?
    pub boi: Vec<bool>,
}

/// Why an OBJ could not be read.
#[derive(Debug, Error)]
pub enum MeshError {
    /// A line of the file is malformed.
    #[error("{file}:{line}: {message}")]
    Parse {
        /// The path as given, or `<text>` for [`Mesh::parse_obj`].
        file: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong and what was expected.
        message: String,
    },
}

impl Mesh {
    /// Parses OBJ text.
    ///
    /// - `v x y z [...]`: a vertex; its id is the count of `v` lines before it. Extra values
    ///   (a `w` or vertex colours) are ignored.
    /// - `f a b c [d ...]`: a face; each corner may be `i`, `i/t`, `i//n` or `i/t/n`, 1-based or
    ///   negative (relative to the last `v` so far). Polygons are fan-triangulated
    ///   `(a, b, c), (a, c, d), ...`.
    /// - `g names...` / `o names...`: starts a group; its faces are boundary-of-interest faces
    ///   exactly when one of the names is `boi`.
    /// - Comments (`#`) and every other statement (`vt`, `vn`, `s`, `usemtl`, `mtllib`, `l`, ...)
    ///   are ignored.
    pub fn parse_obj(text: &str) -> Result<Mesh, MeshError> {
        parse_obj_named(text, "<text>")
    }

    /// Parses OBJ text read from `file`, which errors name (`file:line: message`). Reading the
    /// file is the caller's job (`jawkit_capture::read_obj`): this crate reads no files.
    pub fn parse_obj_named(text: &str, file: &str) -> Result<Mesh, MeshError> {
        parse_obj_named(text, file)
    }

    /// Writes OBJ text: all `v` lines in order (shortest representation that reads back to the
    /// same `f64`), then `g teeth` and the ordinary faces, then `g boi` and the boi faces (each
    /// group only if it has faces). Faces keep their relative order within each group, so a
    /// mesh whose boi triangles come last reads back identical.
    pub fn to_obj_string(&self) -> String {
        let mut out = String::with_capacity(self.positions.len() * 60 + self.triangles.len() * 24);
        out.push_str("# written by jawkit-geometry\n");
        for p in &self.positions {
            let _ = writeln!(out, "v {:?} {:?} {:?}", p.x, p.y, p.z);
        }
        for (name, want_boi) in [("teeth", false), ("boi", true)] {
            let mut header = false;
            for (i, t) in self.triangles.iter().enumerate() {
                if self.is_boi(i) != want_boi {
                    continue;
                }
                if !header {
                    let _ = writeln!(out, "g {name}");
                    header = true;
                }
                let _ = writeln!(out, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
            }
        }
        out
    }

    /// Whether triangle `i` is a boundary-of-interest face (false where `boi` is shorter).
    pub fn is_boi(&self, i: usize) -> bool {
        self.boi.get(i).copied().unwrap_or(false)
    }

    /// The mesh with every vertex moved by `pose`.
    pub fn transformed(&self, pose: &Pose) -> Mesh {
        let r = pose.rotation_matrix();
        let t = pose.translation;
        Mesh {
            positions: self.positions.iter().map(|&p| r * p + t).collect(),
            triangles: self.triangles.clone(),
            boi: self.boi.clone(),
        }
    }

    /// The mesh with every position multiplied by `s` (about the origin).
    pub fn scaled(&self, s: f64) -> Mesh {
        Mesh {
            positions: self.positions.iter().map(|&p| p * s).collect(),
            triangles: self.triangles.clone(),
            boi: self.boi.clone(),
        }
    }

    /// Axis-aligned bounds `(min, max)` of all positions; `(+inf, -inf)` for an empty mesh.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        self.positions.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        )
    }

    /// The three corners of triangle `i`.
    pub fn triangle_positions(&self, i: usize) -> [DVec3; 3] {
        let t = self.triangles[i];
        [
            self.positions[t[0] as usize],
            self.positions[t[1] as usize],
            self.positions[t[2] as usize],
        ]
    }

    /// Unit normal of triangle `i` (right-hand rule over its corner order); zero when the
    /// triangle is degenerate.
    pub fn face_normal(&self, i: usize) -> DVec3 {
        let [a, b, c] = self.triangle_positions(i);
        (b - a).cross(c - a).normalize_or_zero()
    }

    /// Area of triangle `i`.
    pub fn face_area(&self, i: usize) -> f64 {
        let [a, b, c] = self.triangle_positions(i);
        0.5 * (b - a).cross(c - a).length()
    }

    /// Unit vertex normals: the area-weighted mean of the normals of the triangles around each
    /// vertex; zero for a vertex no triangle uses.
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        let mut n = vec![DVec3::ZERO; self.positions.len()];
        for t in &self.triangles {
            let [a, b, c] = [t[0] as usize, t[1] as usize, t[2] as usize];
            // The cross product has length twice the area: area weighting for free.
            let f = (self.positions[b] - self.positions[a])
                .cross(self.positions[c] - self.positions[a]);
            n[a] += f;
            n[b] += f;
            n[c] += f;
        }
        n.into_iter().map(DVec3::normalize_or_zero).collect()
    }

    /// The mesh of the triangles with `keep_triangle[i] == true`, with only the vertices they
    /// use, kept in their original order. Also returns, for each new vertex, its old index.
    ///
    /// # Panics
    /// If `keep_triangle` does not have one entry per triangle.
    pub fn submesh(&self, keep_triangle: &[bool]) -> (Mesh, Vec<u32>) {
        assert_eq!(
            keep_triangle.len(),
            self.triangles.len(),
            "submesh: keep_triangle has {} entries but the mesh has {} triangles",
            keep_triangle.len(),
            self.triangles.len()
        );
        let mut used = vec![false; self.positions.len()];
        for (t, _) in self
            .triangles
            .iter()
            .zip(keep_triangle)
            .filter(|(_, k)| **k)
        {
            for &v in t {
                used[v as usize] = true;
            }
        }
        let mut new_index = vec![u32::MAX; self.positions.len()];
        let mut old_index = Vec::new();
        let mut positions = Vec::new();
        for (i, _) in used.iter().enumerate().filter(|(_, u)| **u) {
            new_index[i] = old_index.len() as u32;
            old_index.push(i as u32);
            positions.push(self.positions[i]);
        }
        let mut triangles = Vec::new();
        let mut boi = Vec::new();
        for (i, t) in self.triangles.iter().enumerate() {
            if keep_triangle[i] {
                triangles.push(t.map(|v| new_index[v as usize]));
                boi.push(self.is_boi(i));
            }
        }
        (
            Mesh {
                positions,
                triangles,
                boi,
            },
            old_index,
        )
    }

    /// The mesh of the boundary-of-interest triangles only (see [`Mesh::submesh`]).
    pub fn boi_submesh(&self) -> (Mesh, Vec<u32>) {
        let keep: Vec<bool> = (0..self.triangles.len()).map(|i| self.is_boi(i)).collect();
        self.submesh(&keep)
    }

    /// Checks that every triangle index is in range and `boi` has one flag per triangle.
    pub fn validate(&self) -> Result<(), String> {
        if self.boi.len() != self.triangles.len() {
            return Err(format!(
                "boi has {} flags for {} triangles",
                self.boi.len(),
                self.triangles.len()
            ));
        }
        let n = self.positions.len();
        for (i, t) in self.triangles.iter().enumerate() {
            if t.iter().any(|&v| v as usize >= n) {
                return Err(format!("triangle {i} {t:?} refers past the {n} vertices"));
            }
        }
        Ok(())
    }
}

fn parse_error(file: &str, line: usize, message: String) -> MeshError {
    MeshError::Parse {
        file: file.to_string(),
        line,
        message,
    }
}

fn parse_obj_named(text: &str, file: &str) -> Result<Mesh, MeshError> {
    let mut mesh = Mesh::default();
    let mut in_boi = false;
    // Positive indices may in principle point forward; check them once all `v` lines are read.
    let mut max_index: Option<(u32, usize)> = None;
    let mut corners: Vec<u32> = Vec::with_capacity(8);
    for (line_no, raw) in text.lines().enumerate() {
        let line_no = line_no + 1;
        let line = raw.split('#').next().unwrap_or("");
        let mut tokens = line.split_ascii_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            "v" => {
                let mut xyz = [0.0; 3];
                for (k, slot) in xyz.iter_mut().enumerate() {
                    let tok = tokens.next().ok_or_else(|| {
                        parse_error(
                            file,
                            line_no,
                            format!("vertex line has {k} coordinates, expected x y z"),
                        )
                    })?;
                    let x: f64 = tok.parse().map_err(|_| {
                        parse_error(
                            file,
                            line_no,
                            format!("vertex coordinate {tok:?} is not a number"),
                        )
                    })?;
                    if !x.is_finite() {
                        return Err(parse_error(
                            file,
                            line_no,
                            format!("vertex coordinate {tok:?} is not finite"),
                        ));
                    }
                    *slot = x;
                }
                mesh.positions.push(DVec3::from_array(xyz));
            }
            "f" => {
                corners.clear();
                let n_so_far = mesh.positions.len() as i64;
                for tok in tokens {
                    let idx_str = tok.split('/').next().unwrap_or("");
                    let idx: i64 = idx_str.parse().map_err(|_| {
                        parse_error(
                            file,
                            line_no,
                            format!("face corner {tok:?} does not start with a vertex index"),
                        )
                    })?;
                    let zero_based = if idx > 0 {
                        idx - 1
                    } else if idx < 0 {
                        n_so_far + idx
                    } else {
                        return Err(parse_error(
                            file,
                            line_no,
                            "face index 0 (OBJ indices start at 1)".into(),
                        ));
                    };
                    if zero_based < 0 || zero_based > u32::MAX as i64 {
                        return Err(parse_error(
                            file,
                            line_no,
                            format!(
                                "face index {idx} is out of range ({n_so_far} vertices so far)"
                            ),
                        ));
                    }
                    let v = zero_based as u32;
                    if max_index.is_none_or(|(m, _)| v > m) {
                        max_index = Some((v, line_no));
                    }
                    corners.push(v);
                }
                if corners.len() < 3 {
                    return Err(parse_error(
                        file,
                        line_no,
                        format!("face has {} corners, needs at least 3", corners.len()),
                    ));
                }
                for k in 1..corners.len() - 1 {
                    mesh.triangles
                        .push([corners[0], corners[k], corners[k + 1]]);
                    mesh.boi.push(in_boi);
                }
            }
            "g" | "o" => {
                in_boi = tokens.any(|name| name == "boi");
            }
            _ => {}
        }
    }
    if let Some((m, line)) = max_index
        && m as usize >= mesh.positions.len()
    {
        return Err(parse_error(
            file,
            line,
            format!(
                "face refers to vertex {} but the file has only {} vertices",
                m + 1,
                mesh.positions.len()
            ),
        ));
    }
    Ok(mesh)
}

/// The paper's error metric between two poses of one rigid mesh: the largest distance that any
/// vertex has between its placement by `a` and by `b` (mm).
///
/// Since both are rigid, `|a(p) − b(p)| = |p − a⁻¹b(p)| = |(R − I) p + t|` with `(R, t) = a⁻¹b`,
/// so the loop is one 3x3 matrix-vector product per vertex and no square root until the end.
pub fn max_vertex_distance(mesh: &Mesh, a: &Pose, b: &Pose) -> f64 {
    max_point_distance(&mesh.positions, a, b)
}

/// [`max_vertex_distance`] on a plain point list.
pub fn max_point_distance(points: &[DVec3], a: &Pose, b: &Pose) -> f64 {
    let d = a.inverse().compose(b);
    let m = d.rotation_matrix() - DMat3::IDENTITY;
    let t = d.translation;
    // Four independent running maxima break the dependency chain of one `max` per vertex.
    let mut best = [0.0f64; 4];
    let mut chunks = points.chunks_exact(4);
    for c in &mut chunks {
        for k in 0..4 {
            let d = (m * c[k] + t).length_squared();
            if d > best[k] {
                best[k] = d;
            }
        }
    }
    for &p in chunks.remainder() {
        let d = (m * p + t).length_squared();
        if d > best[0] {
            best[0] = d;
        }
    }
    best[0].max(best[1]).max(best[2].max(best[3])).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    const CRANIUM: &str = include_str!("testdata/artisynth-dynjaw/cranium.obj");

    fn tetra() -> Mesh {
        Mesh {
            positions: vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
                DVec3::new(0.0, 0.0, 1.0),
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
            boi: vec![false, false, true, true],
        }
    }

    #[test]
    fn parses_groups_polygons_and_slashes() {
        let text = "# test\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 5 5 5\nvt 0 0\nvn 0 0 1\n\
                    o teeth\nf 1/1/1 2/1/1 3/1/1 4/1/1\ng boi\nf 1//1 3//1 5//1\nf -5 -4 -1\n\
                    g other\nf 2/1 3/1 5/1\n";
        let m = Mesh::parse_obj(text).unwrap();
        assert_eq!(m.positions.len(), 5);
        assert_eq!(
            m.triangles,
            vec![[0, 1, 2], [0, 2, 3], [0, 2, 4], [0, 1, 4], [1, 2, 4]]
        );
        assert_eq!(m.boi, vec![false, false, true, true, false]);
        m.validate().unwrap();
    }

    #[test]
    fn keeps_unused_vertices_and_file_order() {
        // Vertex 1 is used by no face; ids still follow the v lines.
        let m = Mesh::parse_obj("v 9 9 9\nv 1 2 3\nv 0 0 1\nv 0 1 0\nf 4 1 3\n").unwrap();
        assert_eq!(m.positions[1], DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(m.triangles, vec![[3, 0, 2]]);
    }

    #[test]
    fn errors_name_the_line() {
        let cases = [
            ("v 0 0 0\nv 1 x 0\n", 2, "not a number"),
            ("v 0 0\n", 1, "expected x y z"),
            ("v 0 0 0\nv 1 0 0\nf 1 2\n", 3, "at least 3"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", 4, "index 0"),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 7\n",
                5,
                "only 3 vertices",
            ),
            ("v 0 0 0\nf -1 -2 -3\n", 2, "out of range"),
            ("v 0 nan 0\n", 1, "not finite"),
        ];
        for (text, line, what) in cases {
            match Mesh::parse_obj(text) {
                Err(MeshError::Parse {
                    file,
                    line: l,
                    message,
                }) => {
                    assert_eq!(file, "<text>");
                    assert_eq!(l, line, "{text:?}: {message}");
                    assert!(message.contains(what), "{text:?}: {message}");
                }
                other => panic!("{text:?}: expected a parse error, got {other:?}"),
            }
        }
    }

    #[test]
    fn parse_errors_name_the_file_and_line() {
        let err = Mesh::parse_obj_named("v 0 0 0\nf 1 1\n", "bad.obj")
            .unwrap_err()
            .to_string();
        assert!(err.contains("bad.obj:2:"), "{err}");
    }

    #[test]
    fn obj_round_trip_is_exact() {
        let mut m = tetra();
        m.positions[1] = DVec3::new(0.1 + 0.2, -1e-300, 12345.678901234567);
        m.positions[2] = DVec3::new(std::f64::consts::PI, 1.0 / 3.0, -0.0);
        let text = m.to_obj_string();
        assert!(
            text.contains("g teeth\nf 1 3 2\nf 1 2 4\ng boi\nf 1 4 3\nf 2 3 4\n"),
            "{text}"
        );
        let back = Mesh::parse_obj(&text).unwrap();
        assert_eq!(back, m);
        for (a, b) in back.positions.iter().zip(&m.positions) {
            assert_eq!(
                a.to_array().map(f64::to_bits),
                b.to_array().map(f64::to_bits)
            );
        }
    }

    #[test]
    fn real_cranium_quads() {
        let m = Mesh::parse_obj(CRANIUM).unwrap();
        assert_eq!(m.positions.len(), 538);
        assert_eq!(m.triangles.len(), 999);
        assert!(m.boi.iter().all(|b| !b));
        m.validate().unwrap();
        let first_v = CRANIUM.lines().find(|l| l.starts_with("v ")).unwrap();
        let xyz: Vec<f64> = first_v
            .split_whitespace()
            .skip(1)
            .map(|x| x.parse().unwrap())
            .collect();
        assert_eq!(m.positions[0].to_array().to_vec(), xyz);
        let first_f = CRANIUM.lines().find(|l| l.starts_with("f ")).unwrap();
        let ids: Vec<u32> = first_f
            .split_whitespace()
            .skip(1)
            .map(|x| x.parse::<u32>().unwrap() - 1)
            .collect();
        assert_eq!(m.triangles[0].to_vec(), ids);
        let (lo, hi) = m.bounds();
        assert!(lo.cmplt(hi).all());
        assert_eq!(Mesh::parse_obj(&m.to_obj_string()).unwrap(), m);
    }

    #[test]
    fn normals_and_bounds() {
        let m = tetra();
        assert_eq!(m.face_normal(0), DVec3::new(0.0, 0.0, -1.0));
        assert_eq!(m.face_normal(1), DVec3::new(0.0, -1.0, 0.0));
        let n3 = m.face_normal(3);
        assert!((n3 - DVec3::ONE / 3f64.sqrt()).length() < 1e-15);
        assert!((m.face_area(3) - 3f64.sqrt() / 2.0).abs() < 1e-15);
        let vn = m.vertex_normals();
        // The corner at the origin sees three unit right triangles: normal (-1,-1,-1)/√3.
        assert!((vn[0] + DVec3::ONE / 3f64.sqrt()).length() < 1e-15);
        // Every vertex normal points away from the centroid of this convex solid.
        let c = m.positions.iter().sum::<DVec3>() / 4.0;
        for (p, n) in m.positions.iter().zip(&vn) {
            assert!((*p - c).dot(*n) > 0.0);
            assert!((n.length() - 1.0).abs() < 1e-15);
        }
        assert_eq!(m.bounds(), (DVec3::ZERO, DVec3::ONE));
        let s = m.scaled(2.5);
        assert_eq!(s.bounds(), (DVec3::ZERO, DVec3::splat(2.5)));
    }

    #[test]
    fn submesh_keeps_order_and_maps_back() {
        let m = tetra();
        let (sub, old) = m.submesh(&[false, true, false, true]);
        assert_eq!(old, vec![0, 1, 2, 3]);
        let (sub2, old2) = m.submesh(&[true, false, false, false]);
        assert_eq!(old2, vec![0, 1, 2]);
        assert_eq!(sub2.triangles, vec![[0, 2, 1]]);
        assert_eq!(sub.boi, vec![false, true]);
        let (boi, old3) = m.boi_submesh();
        assert_eq!(old3, vec![0, 1, 2, 3]);
        assert_eq!(boi.triangles.len(), 2);
        // Mapping back gives the original triangles.
        let (s, o) = m.submesh(&[false, false, true, false]);
        assert_eq!(o, vec![0, 2, 3]);
        assert_eq!(s.triangles[0].map(|v| o[v as usize]), m.triangles[2]);
        for (i, &oi) in o.iter().enumerate() {
            assert_eq!(s.positions[i], m.positions[oi as usize]);
        }
    }

    #[test]
    fn transformed_and_max_vertex_distance() {
        let m = Mesh::parse_obj(CRANIUM).unwrap();
        let a = Pose::new(
            DQuat::from_euler(glam::EulerRot::XYZ, 0.1, -0.3, 0.2),
            DVec3::new(1.0, 2.0, -3.0),
        );
        let b = Pose::new(
            DQuat::from_euler(glam::EulerRot::XYZ, 0.12, -0.25, 0.18),
            DVec3::new(1.5, 2.0, -2.0),
        );
        let ma = m.transformed(&a);
        let mb = m.transformed(&b);
        let brute = ma
            .positions
            .iter()
            .zip(&mb.positions)
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f64::max);
        let fast = max_vertex_distance(&m, &a, &b);
        assert!((brute - fast).abs() < 1e-12 * brute, "{brute} vs {fast}");
        assert!(fast > 1.0);
        assert!(max_vertex_distance(&m, &a, &a) < 1e-12);
        // A pure translation moves every vertex by its length.
        let c = Pose::new(a.rotation, a.translation + DVec3::new(0.0, 3.0, 4.0));
        assert!((max_vertex_distance(&m, &a, &c) - 5.0).abs() < 1e-12);
        assert!((max_vertex_distance(&m, &b, &a) - fast).abs() < 1e-12);
    }
}
