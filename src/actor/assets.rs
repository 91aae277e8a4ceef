//! The meshes the presets need, embedded in the binary so that jawkit runs from anywhere
//! (a user's clone has no `../shared`). See `assets/*/README.md` for sources and licences.

use std::sync::OnceLock;

use anyhow::Result;
use jawkit_geometry::Mesh;

/// ArtiSynth dynjaw `jaw.obj`: the mandible with its teeth (CT frame, mm).
pub const ARTISYNTH_JAW_OBJ: &str = include_str!("../../assets/artisynth-dynjaw/jaw.obj");
/// ArtiSynth dynjaw `maxilla.obj`: the maxilla with its teeth (CT frame, mm).
pub const ARTISYNTH_MAXILLA_OBJ: &str = include_str!("../../assets/artisynth-dynjaw/maxilla.obj");
/// SJTU upper crowns of patient 0, decimated (own frame, mm).
pub const SJTU_UPPER_OBJ: &str = include_str!("../../assets/sjtu-teeth/upper-0.obj");
/// SJTU lower crowns of patient 0, decimated (own frame, mm).
pub const SJTU_LOWER_OBJ: &str = include_str!("../../assets/sjtu-teeth/lower-0.obj");
/// ArtiSynth Models licence text (must accompany redistributions).
pub const ARTISYNTH_LICENSE: &str = include_str!("../../assets/artisynth-dynjaw/LICENSE");
/// SJTU teeth licence text (MIT).
pub const SJTU_LICENSE: &str = include_str!("../../assets/sjtu-teeth/LICENSE");

fn parsed(
    cell: &'static OnceLock<std::result::Result<Mesh, String>>,
    text: &str,
    name: &str,
) -> Result<&'static Mesh> {
    cell.get_or_init(|| Mesh::parse_obj(text).map_err(|e| format!("embedded asset {name}: {e}")))
        .as_ref()
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The parsed `jaw.obj` (parsed once per process).
pub fn jaw() -> Result<&'static Mesh> {
    static CELL: OnceLock<std::result::Result<Mesh, String>> = OnceLock::new();
    parsed(&CELL, ARTISYNTH_JAW_OBJ, "artisynth-dynjaw/jaw.obj")
}

/// The parsed `maxilla.obj`.
pub fn maxilla() -> Result<&'static Mesh> {
    static CELL: OnceLock<std::result::Result<Mesh, String>> = OnceLock::new();
    parsed(&CELL, ARTISYNTH_MAXILLA_OBJ, "artisynth-dynjaw/maxilla.obj")
}

/// The parsed SJTU upper crowns.
pub fn sjtu_upper() -> Result<&'static Mesh> {
    static CELL: OnceLock<std::result::Result<Mesh, String>> = OnceLock::new();
    parsed(&CELL, SJTU_UPPER_OBJ, "sjtu-teeth/upper-0.obj")
}

/// The parsed SJTU lower crowns.
pub fn sjtu_lower() -> Result<&'static Mesh> {
    static CELL: OnceLock<std::result::Result<Mesh, String>> = OnceLock::new();
    parsed(&CELL, SJTU_LOWER_OBJ, "sjtu-teeth/lower-0.obj")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_meshes_parse_with_expected_sizes() {
        assert_eq!(jaw().unwrap().positions.len(), 6775);
        assert_eq!(maxilla().unwrap().positions.len(), 10155);
        assert_eq!(sjtu_upper().unwrap().positions.len(), 7842);
        assert_eq!(sjtu_lower().unwrap().positions.len(), 7006);
        for m in [
            jaw().unwrap(),
            maxilla().unwrap(),
            sjtu_upper().unwrap(),
            sjtu_lower().unwrap(),
        ] {
            m.validate().unwrap();
        }
        assert!(ARTISYNTH_LICENSE.contains("ArtiSynth"));
        assert!(SJTU_LICENSE.contains("MIT License"));
    }
}
