//! Reading mesh files. `jawkit-geometry` parses OBJ text but reads no files; this is where a
//! capture's meshes come off the disk, with errors that name the file.

use std::path::Path;

use anyhow::{Context, Result};
use jawkit_geometry::Mesh;

/// Reads and parses an OBJ file; errors name the file (and the line, for a parse error).
pub fn read_obj(path: &Path) -> Result<Mesh> {
    let file = path.display().to_string();
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read mesh file {file}"))?;
    Ok(Mesh::parse_obj_named(&text, &file)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.obj");
        std::fs::write(&path, "v 0 0 0\nf 1 1\n").unwrap();
        let err = format!("{:#}", read_obj(&path).unwrap_err());
        assert!(err.contains("bad.obj:2:"), "{err}");
        let err = format!(
            "{:#}",
            read_obj(&dir.path().join("missing.obj")).unwrap_err()
        );
        assert!(err.contains("missing.obj"), "{err}");
    }

    #[test]
    fn a_written_mesh_reads_back() {
        let m = Mesh::parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\ng boi\nf 1 2 3\n").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.obj");
        std::fs::write(&path, m.to_obj_string()).unwrap();
        assert_eq!(read_obj(&path).unwrap(), m);
    }
}
