//! `meshes` (written by `capture` and `import`): name and OBJ bytes of each mesh. The row
//! named [`METRIC`] is the mesh of the error metric: a capture writes its `mandible.obj` there,
//! or its `lower.obj` where it has none (`crate::MeshFiles::metric`); a pose-only
//! actor's mesh file is that row.

use anyhow::{Result, anyhow};
use jawkit_geometry::Mesh;
use jawkit_table::{Batch, TableBuilder, col_binary, col_str};

/// The name of the error metric's mesh.
pub const METRIC: &str = "mandible";

/// Writes the table: (name, OBJ bytes) per mesh, in the given order.
pub fn write<B: AsRef<[u8]>>(names: &[&str], objs: &[B]) -> Result<Batch> {
    TableBuilder::new()
        .str("name", names)
        .binary("obj", objs)
        .build()
}

/// Reads the mesh of that name (`upper`, `lower`, [`METRIC`], `skull`); the error lists the
/// names the table has.
pub fn read(t: &Batch, name: &str) -> Result<Mesh> {
    let names = col_str(t, "name")?;
    let objs = col_binary(t, "obj")?;
    let i = names.iter().position(|n| n == name).ok_or_else(|| {
        anyhow!(
            "the meshes table has no `{name}` mesh (it has: {})",
            names.join(", ")
        )
    })?;
    let text = String::from_utf8(objs[i].clone())
        .map_err(|_| anyhow!("mesh `{name}` is not UTF-8 OBJ text"))?;
    Mesh::parse_obj_named(&text, &format!("meshes/{name}.obj"))
        .map_err(|e| anyhow!("mesh `{name}`: {e}"))
}

/// Reads the mesh of the error metric (the row named [`METRIC`]).
pub fn read_metric(t: &Batch) -> Result<Mesh> {
    let names = col_str(t, "name")?;
    let objs = col_binary(t, "obj")?;
    let i = names.iter().position(|n| n == METRIC).ok_or_else(|| {
        anyhow!(
            "the meshes table has no `{METRIC}` mesh (it has: {})",
            names.join(", ")
        )
    })?;
    let text = String::from_utf8(objs[i].clone())
        .map_err(|_| anyhow!("mesh `{}` is not UTF-8 OBJ text", names[i]))?;
    Mesh::parse_obj(&text).map_err(|e| anyhow!("mesh `{}`: {e}", names[i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TRI: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

    #[test]
    fn reads_the_metric_mesh_by_name() {
        let t = write(
            &["upper", METRIC],
            &[b"v 9 9 9\n".as_slice(), TRI.as_bytes()],
        )
        .unwrap();
        assert_eq!(read_metric(&t).unwrap().positions.len(), 3);
        assert_eq!(read(&t, METRIC).unwrap().positions.len(), 3);
        let e = read(&t, "lower").unwrap_err().to_string();
        assert!(
            e.contains("no `lower` mesh (it has: upper, mandible)"),
            "{e}"
        );
        let e = read_metric(&write(&["upper"], &[TRI.as_bytes()]).unwrap()).unwrap_err();
        assert!(
            e.to_string().contains("no `mandible` mesh (it has: upper)"),
            "{e}"
        );
    }
}
