//! Serde helpers for glam types (the workspace builds glam without its `serde` feature).

use glam::DVec3;
use serde::Serializer;

/// Serialises a `DVec3` as `[x, y, z]`.
pub fn vec3<S: Serializer>(v: &DVec3, s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq([v.x, v.y, v.z])
}
