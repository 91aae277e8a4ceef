//! Small meshes written in every scanner format, for the capture crate's tests.
#![allow(dead_code)] // each test file uses its own subset

/// A tetrahedron with 10 mm edges along the axes, outward faces; the last face is the boi.
pub const TETRA: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [10.0, 0.0, 0.0],
    [0.0, 10.0, 0.0],
    [0.0, 0.0, 10.0],
];
pub const FACES: [[usize; 3]; 4] = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];

/// Binary STL bytes of facets (given by their corners), with `header` at the start.
pub fn binary_stl(header: &[u8], facets: &[[[f32; 3]; 3]]) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b[..header.len()].copy_from_slice(header);
    b.extend((facets.len() as u32).to_le_bytes());
    for f in facets {
        b.extend([0u8; 12]); // normal: ignored
        for v in f {
            for x in v {
                b.extend(x.to_le_bytes());
            }
        }
        b.extend([0u8; 2]);
    }
    b
}

/// ASCII STL text of facets.
pub fn ascii_stl(facets: &[[[f32; 3]; 3]]) -> String {
    let mut s = String::from("solid scan\n");
    for f in facets {
        s += "facet normal 0 0 0\nouter loop\n";
        for v in f {
            s += &format!("vertex {} {} {}\n", v[0], v[1], v[2]);
        }
        s += "endloop\nendfacet\n";
    }
    s + "endsolid scan\n"
}

/// The tetrahedron as STL facets.
pub fn tetra_facets() -> Vec<[[f32; 3]; 3]> {
    FACES.iter().map(|f| f.map(|i| TETRA[i])).collect()
}

/// An ASCII PLY of the tetrahedron with a `boi` vertex property (vertices 1, 2, 3 marked).
pub fn ascii_ply() -> String {
    let mut s = String::from(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar boi\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n",
    );
    for (i, v) in TETRA.iter().enumerate() {
        s += &format!("{} {} {} {}\n", v[0], v[1], v[2], (i > 0) as u8);
    }
    for f in FACES {
        s += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
    }
    s
}

/// A binary little-endian PLY of a unit-ish square (two triangles as one quad), 20 mm.
pub fn binary_ply_quad() -> Vec<u8> {
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n".to_vec();
    for v in [
        [0.0f64, 0.0, 0.0],
        [20.0, 0.0, 0.0],
        [20.0, 20.0, 0.0],
        [0.0, 20.0, 0.0],
    ] {
        for x in v {
            b.extend(x.to_le_bytes());
        }
    }
    b.push(4);
    for i in [0u32, 1, 2, 3] {
        b.extend(i.to_le_bytes());
    }
    b
}
