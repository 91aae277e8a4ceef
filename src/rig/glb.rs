//! A binary glTF 2.0 (GLB) of the animation: the skull (or upper teeth) fixed, the mandible
//! moving with the rig's poses.
//!
//! Written by hand with serde_json rather than with `gltf-json`: the asset is a dozen JSON
//! objects and one binary buffer, the typed builder would be longer than the JSON it builds,
//! and the GLB container (a 12-byte header and two padded chunks) is not in that crate anyway.
//! The Khronos validator checks the output in the tests (`scripts/test` installs it).
//!
//! Layout: node 0 `actor` turns the actor's frame (x left, −y forwards, z up, mm) into glTF's
//! (+Y up, +Z forwards, metres): a rotation of −90° about x and a scale of 0.001. Its children
//! are `skull` (static) and `mandible`, whose translation and rotation are the relative pose
//! T(d) of each frame (lower-teeth frame to upper-teeth frame), sampled LINEAR at the frame
//! times. Positions and normals are float32, indices uint32.

use anyhow::{Result, bail};
use glam::DVec3;
use jawkit_geometry::{Mesh, Pose};
use serde_json::{Value, json};

/// A binary buffer with the accessors that view it.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    /// Appends `bytes` as a buffer view (4-byte aligned) and returns its index.
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    /// A float accessor of `kind` (`SCALAR`, `VEC3`, `VEC4`) over `values` (`width` per
    /// element); `bounds` adds min and max (required for positions and sampler inputs).
    fn floats(
        &mut self,
        values: &[f32],
        width: usize,
        kind: &str,
        target: Option<u32>,
        bounds: bool,
    ) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, target);
        let mut a = json!({"bufferView": view, "componentType": 5126, "count": values.len() / width, "type": kind});
        if bounds {
            let col = |j: usize| values.iter().skip(j).step_by(width).copied();
            let min: Vec<f32> = (0..width)
                .map(|j| col(j).fold(f32::INFINITY, f32::min))
                .collect();
            let max: Vec<f32> = (0..width)
                .map(|j| col(j).fold(f32::NEG_INFINITY, f32::max))
                .collect();
            a["min"] = json!(min);
            a["max"] = json!(max);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// A triangle mesh's position, normal and index accessors as one glTF primitive.
    fn mesh(&mut self, m: &Mesh, material: usize) -> Value {
        let pos: Vec<f32> = m
            .positions
            .iter()
            .flat_map(|p| p.to_array().map(|v| v as f32))
            .collect();
        let nrm: Vec<f32> = m
            .vertex_normals()
            .iter()
            .flat_map(|n| {
                let n = n.as_vec3();
                let n = if n.length() > 1e-6 {
                    n.normalize()
                } else {
                    glam::Vec3::Z
                };
                n.to_array()
            })
            .collect();
        let p = self.floats(&pos, 3, "VEC3", Some(34962), true);
        let n = self.floats(&nrm, 3, "VEC3", Some(34962), false);
        let idx: Vec<u8> = m
            .triangles
            .iter()
            .flatten()
            .flat_map(|i| i.to_le_bytes())
            .collect();
        let view = self.view(&idx, Some(34963));
        self.accessors.push(json!({"bufferView": view, "componentType": 5125, "count": m.triangles.len() * 3, "type": "SCALAR"}));
        let i = self.accessors.len() - 1;
        json!({"primitives": [{"attributes": {"POSITION": p, "NORMAL": n}, "indices": i, "material": material}]})
    }
}

fn material(name: &str, rgb: [f32; 3]) -> Value {
    json!({"name": name, "pbrMetallicRoughness": {"baseColorFactor": [rgb[0], rgb[1], rgb[2], 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.7}})
}

fn trs(p: &Pose) -> (Vec<f32>, Vec<f32>) {
    let q = p.rotation.normalize();
    (
        p.translation.to_array().iter().map(|v| *v as f32).collect(),
        [q.x, q.y, q.z, q.w].iter().map(|v| *v as f32).collect(),
    )
}

/// Packs the JSON and the binary buffer into a GLB container.
fn container(mut doc: Value, mut bin: Vec<u8>) -> Vec<u8> {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    doc["buffers"] = json!([{"byteLength": bin.len()}]);
    let mut text = serde_json::to_vec(&doc).expect("JSON");
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// The GLB of `mandible` moving through `poses` at `times` (s), with `skull` fixed.
pub fn write(
    mandible: &Mesh,
    skull: Option<&Mesh>,
    times: &[f64],
    poses: &[Pose],
) -> Result<Vec<u8>> {
    if times.is_empty() || times.len() != poses.len() {
        bail!(
            "an animation needs one pose per frame time (got {} times, {} poses)",
            times.len(),
            poses.len()
        );
    }
    let mut b = Builder::default();
    let mut meshes = vec![b.mesh(mandible, 0)];
    let (t0, r0) = trs(&poses[0]);
    let mut nodes = vec![
        json!({"name": "actor", "rotation": [-std::f32::consts::FRAC_1_SQRT_2, 0.0, 0.0, std::f32::consts::FRAC_1_SQRT_2], "scale": [0.001, 0.001, 0.001], "children": [1]}),
        json!({"name": "mandible", "mesh": 0, "translation": t0, "rotation": r0}),
    ];
    if let Some(s) = skull {
        meshes.push(b.mesh(s, 1));
        nodes.push(json!({"name": "skull", "mesh": 1}));
        nodes[0]["children"] = json!([1, 2]);
    }
    let ts: Vec<f32> = times.iter().map(|t| (*t - times[0]) as f32).collect();
    let (tr, rot): (Vec<Vec<f32>>, Vec<Vec<f32>>) = poses.iter().map(trs).unzip();
    let input = b.floats(&ts, 1, "SCALAR", None, true);
    let out_t = b.floats(&tr.concat(), 3, "VEC3", None, false);
    let out_r = b.floats(&rot.concat(), 4, "VEC4", None, false);
    let doc = json!({
        "asset": {"version": "2.0", "generator": "jawkit rig animate"},
        "scene": 0,
        "scenes": [{"name": "jaw", "nodes": [0]}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [material("mandible", [0.93, 0.89, 0.80]), material("skull", [0.85, 0.83, 0.78])],
        "animations": [{
            "name": "rig",
            "samplers": [
                {"input": input, "output": out_t, "interpolation": "LINEAR"},
                {"input": input, "output": out_r, "interpolation": "LINEAR"}
            ],
            "channels": [
                {"sampler": 0, "target": {"node": 1, "path": "translation"}},
                {"sampler": 1, "target": {"node": 1, "path": "rotation"}}
            ]
        }],
        "accessors": b.accessors,
        "bufferViews": b.views,
    });
    Ok(container(doc, b.bin))
}

/// The JSON chunk and the binary chunk of a GLB, checking the container (magic, version,
/// lengths, chunk types and 4-byte padding).
pub fn read(glb: &[u8]) -> Result<(Value, Vec<u8>)> {
    let u32_at = |i: usize| -> Result<u32> {
        glb.get(i..i + 4)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
            .ok_or_else(|| anyhow::anyhow!("the GLB ends at byte {} inside a header", glb.len()))
    };
    if glb.get(0..4) != Some(b"glTF") || u32_at(4)? != 2 || u32_at(8)? as usize != glb.len() {
        bail!(
            "not a glTF 2.0 GLB of {} bytes (magic, version or length)",
            glb.len()
        );
    }
    let jlen = u32_at(12)? as usize;
    if &glb[16..20] != b"JSON" || !jlen.is_multiple_of(4) {
        bail!("the GLB's first chunk is not a padded JSON chunk");
    }
    let doc: Value = serde_json::from_slice(&glb[20..20 + jlen])?;
    let at = 20 + jlen;
    let blen = u32_at(at)? as usize;
    if glb.get(at + 4..at + 8) != Some(b"BIN\0")
        || !blen.is_multiple_of(4)
        || at + 8 + blen != glb.len()
    {
        bail!("the GLB's second chunk is not a padded BIN chunk ending the file");
    }
    Ok((doc, glb[at + 8..].to_vec()))
}

/// The actor's frame to glTF's (x, −y, z) → (X, Z, Y) without the scale: for tests and the
/// docs.
pub fn to_gltf_axes(p: DVec3) -> DVec3 {
    DVec3::new(p.x, p.z, -p.y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    fn tri() -> Mesh {
        Mesh {
            positions: vec![DVec3::ZERO, DVec3::X, DVec3::Y],
            triangles: vec![[0, 1, 2]],
            boi: vec![false],
        }
    }

    #[test]
    fn the_container_round_trips_and_the_samplers_hold_the_poses() {
        let poses = [
            Pose::IDENTITY,
            Pose::new(DQuat::from_rotation_x(0.3), DVec3::new(1.0, 2.0, 3.0)),
        ];
        let glb = write(&tri(), Some(&tri()), &[0.5, 1.0], &poses).unwrap();
        let (doc, bin) = read(&glb).unwrap();
        assert_eq!(
            doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize,
            bin.len()
        );
        assert_eq!(doc["nodes"][0]["children"], json!([1, 2]));
        let acc = &doc["accessors"];
        let input = &acc[doc["animations"][0]["samplers"][0]["input"]
            .as_u64()
            .unwrap() as usize];
        assert_eq!(input["max"], json!([0.5]));
        // The rotation output's second element is the pose's quaternion (x, y, z, w).
        let out = &acc[doc["animations"][0]["samplers"][1]["output"]
            .as_u64()
            .unwrap() as usize];
        let view = &doc["bufferViews"][out["bufferView"].as_u64().unwrap() as usize];
        let off = view["byteOffset"].as_u64().unwrap() as usize + 16;
        let f =
            |i: usize| f32::from_le_bytes(bin[off + 4 * i..off + 4 * i + 4].try_into().unwrap());
        let q = poses[1].rotation;
        assert!((f(0) - q.x as f32).abs() < 1e-7 && (f(3) - q.w as f32).abs() < 1e-7);
        // The root's rotation maps the actor's up (z) to glTF's up (Y) and forwards (−y) to +Z.
        let r = DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2);
        assert!((r * DVec3::Z - to_gltf_axes(DVec3::Z)).length() < 1e-12);
        assert!((r * DVec3::NEG_Y - DVec3::Z).length() < 1e-12);
        assert!(read(&glb[..glb.len() - 4]).is_err());
    }
}
