//! The viewer's routes, as a function of the request (method, path, body) so that they are
//! tested without a socket.
//!
//! | route | answer |
//! |---|---|
//! | `GET /`, `GET /<asset>` | the page and its scripts ([`super::assets`]) |
//! | `GET /api/rig` | the export document (`docs/rig-export.md`) plus `viewer`: `{skull, mandible_vertices, skull_vertices}` |
//! | `GET /api/mesh/mandible`, `GET /api/mesh/skull` | a mesh as [`mesh_bytes`] |
//! | `POST /api/ik` | `{point, target, from}` → `{d, residual_mm, ms, iterations, evaluations}` (Eq. 10) |
//! | `POST /api/animate.json` | `{keys: [{t, d}], fps, smooth}` → `{frames: [{t, d}], moved}` |
//! | `POST /api/animate.glb`, `.parquet` | the same keys → the file `rig animate` writes |
//!
//! A bad request gets status 400 and `{"error": ...}` naming the field or key at fault. The
//! GET answers (the page, the rig, the meshes) carry an entity tag of their bytes and are
//! revalidated at each use ([`revalidate`]: 304 when unchanged), so a reload transfers nothing;
//! the POST answers are not stored.

use anyhow::{Context, Result, bail};
use glam::DVec3;
use jawkit_geometry::Mesh;
use serde::Deserialize;
use serde_json::{Value, json};

use crate::animate::{Interpolation, Key, check_keys};
use crate::cmd::{animation, checked};
use crate::ik::solve_point;
use crate::model::RigModel;

/// One answer.
#[derive(Debug)]
pub struct Reply {
    /// HTTP status.
    pub status: u16,
    /// Its `Content-Type`.
    pub content_type: &'static str,
    /// The body.
    pub body: Vec<u8>,
    /// A download's file name (`Content-Disposition: attachment`).
    pub filename: Option<String>,
    /// The entity tag of an answer that is the same at every request to this server (the page,
    /// its scripts, the rig, the meshes): the browser keeps it and revalidates it ([`revalidate`]).
    /// `None`: not to be stored (`Cache-Control: no-store`).
    pub etag: Option<String>,
}

impl Reply {
    /// A 200 with `body` of `content_type`.
    pub fn ok(content_type: &'static str, body: Vec<u8>) -> Reply {
        Reply {
            status: 200,
            content_type,
            body,
            filename: None,
            etag: None,
        }
    }

    /// A 200 that the browser may keep: its entity tag is the first 128 bits of the body's
    /// BLAKE3 hash, so it changes exactly when the body does (another model, another build).
    pub fn cached(content_type: &'static str, body: Vec<u8>) -> Reply {
        let etag = format!("\"{}\"", &jawkit_engine::Hash::of_bytes(&body).hex()[..32]);
        Reply {
            etag: Some(etag),
            ..Reply::ok(content_type, body)
        }
    }

    /// A JSON 200.
    pub fn json(v: &Value) -> Reply {
        Reply::ok("application/json", v.to_string().into_bytes())
    }

    /// An error with `{"error": message}`.
    pub fn error(status: u16, message: &str) -> Reply {
        Reply {
            status,
            ..Reply::json(&json!({ "error": message }))
        }
    }
}

/// What the server holds: the rig, and the answers that never change, made once.
pub struct Viewer {
    /// The rig.
    pub model: RigModel,
    rig: Vec<u8>,
    mandible: Vec<u8>,
    skull: Option<Vec<u8>>,
}

impl Viewer {
    /// The viewer of `model`.
    pub fn new(model: RigModel) -> Viewer {
        let mut doc = crate::cmd::export_document(&model);
        doc["viewer"] = json!({
            "skull": model.skull.is_some(),
            "mandible_vertices": model.mandible.positions.len(),
            "skull_vertices": model.skull.as_ref().map(|s| s.positions.len()),
        });
        Viewer {
            rig: doc.to_string().into_bytes(),
            mandible: mesh_bytes(&model.mandible),
            skull: model.skull.as_ref().map(mesh_bytes),
            model,
        }
    }
}

/// A mesh for the page: little-endian u32 vertex count n, u32 triangle count m, then 3n f32
/// positions (x, y, z; mm, the mesh's own frame) and 3m u32 vertex ids.
pub fn mesh_bytes(m: &Mesh) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + 12 * (m.positions.len() + m.triangles.len()));
    out.extend_from_slice(&(m.positions.len() as u32).to_le_bytes());
    out.extend_from_slice(&(m.triangles.len() as u32).to_le_bytes());
    for p in &m.positions {
        for v in p.to_array() {
            out.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    for t in &m.triangles {
        for i in t {
            out.extend_from_slice(&i.to_le_bytes());
        }
    }
    out
}

/// Whether a `Host` header value (lower case) names this server: `127.0.0.1:PORT` or
/// `localhost:PORT`.
pub fn host_allowed(host: &str, port: u16) -> bool {
    host == format!("127.0.0.1:{port}") || host == format!("localhost:{port}")
}

/// The answer to `method path` with `body`.
pub fn handle(v: &Viewer, method: &str, path: &str, body: &[u8]) -> Reply {
    match (method, path) {
        ("GET", "/api/rig") => Reply::cached("application/json", v.rig.clone()),
        ("GET", "/api/mesh/mandible") => {
            Reply::cached("application/octet-stream", v.mandible.clone())
        }
        ("GET", "/api/mesh/skull") => match &v.skull {
            Some(b) => Reply::cached("application/octet-stream", b.clone()),
            None => Reply::error(404, "this actor has no skull or upper-teeth mesh"),
        },
        ("POST", "/api/ik") => answer(ik(&v.model, body)),
        ("POST", p) if p.starts_with("/api/animate.") => {
            animate(&v.model, &p["/api/animate.".len()..], body)
        }
        ("GET", p) => match super::assets::get(p) {
            Some((kind, bytes)) => Reply::cached(kind, bytes.to_vec()),
            None => Reply::error(404, &format!("GET {p}: no such page or file")),
        },
        _ => Reply::error(405, &format!("{method} {path}: not a route of this viewer")),
    }
}

/// `r`, or a 304 with no body when the request's `If-None-Match` (a list of entity tags, or
/// `*`) names `r`'s entity tag: the browser's stored copy is still this answer (RFC 9110 §13.1.2,
/// the weak comparison, as for GET).
pub fn revalidate(r: Reply, if_none_match: Option<&str>) -> Reply {
    let (Some(etag), Some(list)) = (&r.etag, if_none_match) else {
        return r;
    };
    let tag = etag.trim_start_matches("W/");
    let hit = list
        .split(',')
        .map(str::trim)
        .any(|t| t == "*" || t.trim_start_matches("W/") == tag);
    if r.status != 200 || !hit {
        return r;
    }
    Reply {
        status: 304,
        body: Vec::new(),
        ..r
    }
}

/// A JSON answer, or its error as a 400.
fn answer(r: Result<Value>) -> Reply {
    match r {
        Ok(v) => Reply::json(&v),
        Err(e) => Reply::error(400, &format!("{e:#}")),
    }
}

/// `POST /api/ik`'s body.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IkRequest {
    /// The picked point, mandible frame (mm).
    point: [f64; 3],
    /// Where it is dragged to, upper-teeth frame (mm).
    target: [f64; 3],
    /// The current pose.
    from: [f64; 3],
}

/// Eq. 10 for the dragged point, from the current pose ([`solve_point`]).
fn ik(m: &RigModel, body: &[u8]) -> Result<Value> {
    let rq: IkRequest = serde_json::from_slice(body).context(
        "POST /api/ik: expected {\"point\": [x, y, z], \"target\": [x, y, z], \"from\": [d1, d2, d3]}",
    )?;
    let (p, q) = (DVec3::from_array(rq.point), DVec3::from_array(rq.target));
    if !p.is_finite() || !q.is_finite() {
        bail!("POST /api/ik: point {p} or target {q} is not finite");
    }
    let from = checked(m, rq.from, true, "POST /api/ik: from")?;
    let s = solve_point(m, p, q, from);
    Ok(json!({
        "d": s.d,
        "residual_mm": s.residual_mm,
        "ms": s.seconds * 1e3,
        "iterations": s.iterations,
        "evaluations": s.evaluations,
    }))
}

/// `POST /api/animate.*`'s body.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AnimateRequest {
    keys: Vec<Key>,
    #[serde(default = "default_fps")]
    fps: f64,
    #[serde(default)]
    smooth: bool,
}

fn default_fps() -> f64 {
    30.0
}

/// The page's keys: parsed, checked as KEYS.yaml is, and moved onto the bounds.
fn animate_request(m: &RigModel, body: &[u8]) -> Result<crate::cmd::Animation> {
    let what = "the page's keys";
    let rq: AnimateRequest = serde_json::from_slice(body).context(
        "POST /api/animate: expected {\"keys\": [{\"t\": 0.0, \"d\": [d1, d2, d3]}, ...], \"fps\": 30, \"smooth\": false}",
    )?;
    check_keys(&rq.keys, what)?;
    let how = if rq.smooth {
        Interpolation::Smooth
    } else {
        Interpolation::Linear
    };
    animation(m, rq.keys, what, rq.fps, how, true)
}

/// The animation of the posted keys as JSON frames or as a `.glb` / `.parquet` download.
fn animate(m: &RigModel, ext: &str, body: &[u8]) -> Reply {
    let a = match animate_request(m, body) {
        Ok(a) => a,
        Err(e) => return Reply::error(400, &format!("{e:#}")),
    };
    if ext == "json" {
        let frames: Vec<Value> = a
            .frames
            .iter()
            .map(|f| json!({"t": f.t, "d": f.d}))
            .collect();
        return Reply::json(&json!({"frames": frames, "moved": a.moved()}));
    }
    match a.bytes(m, ext, &format!("POST /api/animate.{ext}")) {
        Ok(bytes) => Reply {
            filename: Some(format!("{}-animation.{ext}", m.actor)),
            ..Reply::ok(
                if ext == "glb" {
                    "model/gltf-binary"
                } else {
                    "application/vnd.apache.parquet"
                },
                bytes,
            )
        },
        Err(e) => Reply::error(400, &format!("{e:#}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil;

    fn viewer() -> Viewer {
        Viewer::new(testutil::model())
    }

    fn json_of(r: &Reply) -> Value {
        serde_json::from_slice(&r.body).unwrap()
    }

    #[test]
    fn the_rig_document_and_meshes_are_served() {
        let v = viewer();
        let r = handle(&v, "GET", "/api/rig", b"");
        assert_eq!((r.status, r.content_type), (200, "application/json"));
        let doc = json_of(&r);
        assert_eq!(doc["schema"], crate::export::SCHEMA);
        assert_eq!(doc["viewer"]["skull"], false);
        let m = handle(&v, "GET", "/api/mesh/mandible", b"").body;
        let n = v.model.mandible.positions.len();
        let t = v.model.mandible.triangles.len();
        assert_eq!(m.len(), 8 + 12 * n + 12 * t);
        assert_eq!(u32::from_le_bytes(m[0..4].try_into().unwrap()) as usize, n);
        let x = f32::from_le_bytes(m[8..12].try_into().unwrap());
        assert_eq!(x, v.model.mandible.positions[0].x as f32);
        assert_eq!(handle(&v, "GET", "/api/mesh/skull", b"").status, 404);
        assert_eq!(handle(&v, "GET", "/nothing", b"").status, 404);
        assert_eq!(handle(&v, "DELETE", "/api/rig", b"").status, 405);
    }

    #[test]
    fn ik_moves_the_point_to_a_reachable_target() {
        let v = viewer();
        let m = &v.model;
        let p = m.mandible.positions[3];
        let goal = crate::project::project(&m.region, m.captured[100]).unwrap();
        let q = m.pose(goal).transform_point(p);
        let body = json!({"point": p.to_array(), "target": q.to_array(), "from": [0.0, 0.0, 0.0]});
        let r = handle(&v, "POST", "/api/ik", body.to_string().as_bytes());
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        let a = json_of(&r);
        let d: [f64; 3] = serde_json::from_value(a["d"].clone()).unwrap();
        assert!(m.bounds.contains(d));
        let reached = (m.pose(d).transform_point(p) - q).length();
        assert!(reached < 1e-3, "{reached}");
        assert!((a["residual_mm"].as_f64().unwrap() - reached).abs() < 1e-9);
        let bad = handle(
            &v,
            "POST",
            "/api/ik",
            br#"{"point": [0, 0], "target": [0, 0, 0], "from": [0, 0, 0]}"#,
        );
        assert_eq!(bad.status, 400);
        assert!(
            json_of(&bad)["error"]
                .as_str()
                .unwrap()
                .contains("POST /api/ik: expected")
        );
    }

    #[test]
    fn keys_become_frames_and_files_and_bad_keys_are_named() {
        let v = viewer();
        let m = &v.model;
        let (a, b) = (
            crate::project::project(&m.region, m.captured[10]).unwrap(),
            crate::project::project(&m.region, m.captured[150]).unwrap(),
        );
        let body = json!({"keys": [{"t": 0.0, "d": a}, {"t": 1.0, "d": b}], "fps": 10}).to_string();
        let r = json_of(&handle(&v, "POST", "/api/animate.json", body.as_bytes()));
        let frames = r["frames"].as_array().unwrap();
        assert_eq!(frames.len(), 11);
        // serde_json reads a float to within an ulp.
        let first: [f64; 3] = serde_json::from_value(frames[0]["d"].clone()).unwrap();
        assert!(
            (0..3).all(|j| (first[j] - a[j]).abs() < 1e-12),
            "{first:?} vs {a:?}"
        );
        let glb = handle(&v, "POST", "/api/animate.glb", body.as_bytes());
        assert_eq!(glb.filename.as_deref(), Some("test-animation.glb"));
        let (doc, _) = crate::glb::read(&glb.body).unwrap();
        assert_eq!(doc["nodes"][1]["name"], "mandible");
        let pq = handle(&v, "POST", "/api/animate.parquet", body.as_bytes());
        assert_eq!(&pq.body[0..4], b"PAR1");
        assert_eq!(
            handle(&v, "POST", "/api/animate.obj", body.as_bytes()).status,
            400
        );
        let dup = json!({"keys": [{"t": 1.0, "d": a}, {"t": 1.0, "d": b}]}).to_string();
        let e = handle(&v, "POST", "/api/animate.json", dup.as_bytes());
        assert_eq!(e.status, 400);
        let msg = json_of(&e)["error"].as_str().unwrap().to_string();
        assert!(
            msg.contains("the page's keys: key 2 has the same time t = 1 as key 1"),
            "{msg}"
        );
    }

    #[test]
    fn what_never_changes_is_revalidated_and_the_rest_not_stored() {
        let v = viewer();
        let mesh = handle(&v, "GET", "/api/mesh/mandible", b"");
        let tag = mesh.etag.clone().unwrap();
        assert_eq!(tag.len(), 34);
        assert!(tag.starts_with('"') && tag.ends_with('"'));
        // The same answer has the same tag; another answer another.
        assert_eq!(
            handle(&v, "GET", "/api/mesh/mandible", b"").etag,
            Some(tag.clone())
        );
        let rig = handle(&v, "GET", "/api/rig", b"").etag.unwrap();
        assert_ne!(rig, tag);
        for p in ["/", "/viewer.js", "/three/three.core.min.js"] {
            assert!(handle(&v, "GET", p, b"").etag.is_some(), "{p}");
        }
        let hit = revalidate(mesh, Some(&format!("\"x\", W/{tag}")));
        assert_eq!((hit.status, hit.body.len()), (304, 0));
        let again = |h: Option<&str>| revalidate(handle(&v, "GET", "/api/mesh/mandible", b""), h);
        assert_eq!(again(Some("*")).status, 304);
        let miss = again(Some("\"0123\""));
        assert_eq!(
            (miss.status, miss.body.len()),
            (
                200,
                8 + 12 * v.model.mandible.positions.len() + 12 * v.model.mandible.triangles.len()
            )
        );
        assert_eq!(again(None).status, 200);
        // Answers computed from the request are never stored, and an error is not revalidated.
        let body =
            json!({"point": [0.0, 0.0, 0.0], "target": [0.0, 0.0, 0.0], "from": [0.0, 0.0, 0.0]});
        assert!(
            handle(&v, "POST", "/api/ik", body.to_string().as_bytes())
                .etag
                .is_none()
        );
        let missing = handle(&v, "GET", "/api/mesh/skull", b"");
        assert_eq!(revalidate(missing, Some("*")).status, 404);
    }

    #[test]
    fn only_this_hosts_names_are_allowed() {
        assert!(host_allowed("127.0.0.1:8765", 8765));
        assert!(host_allowed("localhost:8765", 8765));
        assert!(!host_allowed("127.0.0.1:8766", 8765));
        assert!(!host_allowed("evil.example:8765", 8765));
    }
}
