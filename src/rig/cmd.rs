//! The `jawkit rig` commands on a loaded rig: each returns its JSON answer (the text form is
//! derived from it), so the command line only parses arguments and prints.

use std::path::Path;

use anyhow::{Context, Result, bail};
use glam::DVec3;
use jawkit_geometry::{Pose, se3};
use serde_json::{Value, json};

use crate::animate::{self, Interpolation};
use crate::ik::{sample, solve_point};
use crate::model::RigModel;
use crate::project::project;
use crate::validate::validate;

/// `d`, or with `clamp` its projection onto the bounds; fails naming the value otherwise.
pub fn checked(m: &RigModel, d: [f64; 3], clamp: bool, what: &str) -> Result<[f64; 3]> {
    match m.check(d, what) {
        Ok(()) => Ok(d),
        Err(_) if clamp && d.iter().all(|v| v.is_finite()) => project(&m.region, d)
            .with_context(|| format!("{what}: the bounds are empty, so nothing can be clamped")),
        Err(e) => Err(e),
    }
}

/// The JSON of a relative pose: row-major 4×4, quaternion (w, x, y, z), translation, se(3).
pub fn pose_json(p: &Pose) -> Value {
    let m = p.to_mat4();
    let rows: Vec<[f64; 4]> = (0..4).map(|i| m.row(i).to_array()).collect();
    let q = p.rotation;
    json!({
        "matrix": rows,
        "quaternion": [q.w, q.x, q.y, q.z],
        "translation": p.translation.to_array(),
        "xi": se3::log(p),
    })
}

/// `rig pose`: T(d), with `clamp` moving an out-of-bounds d onto the bounds.
pub fn pose(m: &RigModel, d: [f64; 3], clamp: bool) -> Result<Value> {
    let used = checked(m, d, clamp, "--d")?;
    let mut v = pose_json(&m.pose(used));
    v["actor"] = json!(m.actor);
    v["model"] = json!(m.decoder.to_string());
    v["d"] = json!(used);
    v["requested_d"] = json!(d);
    v["clamped"] = json!(used != d);
    Ok(v)
}

/// The text form of [`pose`]'s answer.
pub fn pose_text(v: &Value) -> String {
    let f = |x: &Value| x.as_f64().unwrap_or(f64::NAN);
    let mut s = format!(
        "actor {}, {} rig, d = {}{}\nT (lower-teeth frame to upper-teeth frame, mm):\n",
        v["actor"].as_str().unwrap_or("?"),
        v["model"].as_str().unwrap_or("?"),
        v["d"],
        if v["clamped"] == json!(true) {
            format!(" (clamped from {})", v["requested_d"])
        } else {
            String::new()
        }
    );
    for row in v["matrix"].as_array().into_iter().flatten() {
        let r: Vec<String> = row
            .as_array()
            .into_iter()
            .flatten()
            .map(|x| format!("{:>12.6}", f(x)))
            .collect();
        s.push_str(&format!("  {}\n", r.join(" ")));
    }
    s.push_str(&format!(
        "quaternion (w, x, y, z): {}\ntranslation (mm): {}\n",
        v["quaternion"], v["translation"]
    ));
    s
}

/// Where the IK point comes from.
#[derive(Clone, Copy, Debug)]
pub enum Handle {
    /// A vertex id of the mandible mesh (`mandible.obj`, or `lower.obj` where there is none).
    Vertex(usize),
    /// A point in that mesh's frame (mm).
    Point(DVec3),
}

fn handle_point(m: &RigModel, h: Handle) -> Result<DVec3> {
    match h {
        Handle::Point(p) if p.is_finite() => Ok(p),
        Handle::Point(p) => bail!("--point {p}: not a finite point"),
        Handle::Vertex(i) => m.mandible.positions.get(i).copied().ok_or_else(|| {
            anyhow::anyhow!(
                "--vertex {i}: the mandible mesh has {} vertices (ids 0 .. {})",
                m.mandible.positions.len(),
                m.mandible.positions.len().saturating_sub(1)
            )
        }),
    }
}

fn solution_json(s: &crate::ik::Solution) -> Value {
    json!({
        "d": s.d,
        "residual_mm": s.residual_mm,
        "iterations": s.iterations,
        "evaluations": s.evaluations,
        "ms": s.seconds * 1e3,
    })
}

/// `rig ik` (Eq. 10): Gauss–Newton (the answer) and the paper's dense sampling, both from
/// `from` (default: the rest pose, d = (d1 of the most closed capture, 0, 0), on the bounds).
pub fn ik(m: &RigModel, h: Handle, target: DVec3, from: Option<[f64; 3]>) -> Result<Value> {
    let p = handle_point(m, h)?;
    if !target.is_finite() {
        bail!("--target {target}: not a finite point");
    }
    let start = match from {
        Some(d) => checked(m, d, true, "--from")?,
        None => [0.0, 0.0, 0.0],
    };
    let gn = solve_point(m, p, target, start);
    let sa = sample(m, &[p], &[target], start);
    let mut v = pose_json(&m.pose(gn.d));
    v["actor"] = json!(m.actor);
    v["model"] = json!(m.decoder.to_string());
    v["point"] = json!(p.to_array());
    v["target"] = json!(target.to_array());
    v["d"] = json!(gn.d);
    v["residual_mm"] = json!(gn.residual_mm);
    v["ms"] = json!(gn.seconds * 1e3);
    v["gauss_newton"] = solution_json(&gn);
    v["sampling"] = solution_json(&sa);
    Ok(v)
}

/// The text form of [`ik`]'s answer.
pub fn ik_text(v: &Value) -> String {
    let line = |name: &str, s: &Value| {
        format!(
            "{name:<14} d = {}, residual {:.4} mm, {:.3} ms ({} poses decoded)\n",
            s["d"],
            s["residual_mm"].as_f64().unwrap_or(f64::NAN),
            s["ms"].as_f64().unwrap_or(f64::NAN),
            s["evaluations"]
        )
    };
    format!(
        "{}{}",
        line("Gauss-Newton", &v["gauss_newton"]),
        line("dense sampling", &v["sampling"])
    )
}

/// `rig validate`: the verdict on every pose of a file (`crate::validate`).
pub fn validate_file(m: &RigModel, path: &Path, threshold_mm: f64) -> Result<Value> {
    if !(threshold_mm > 0.0 && threshold_mm.is_finite()) {
        bail!("--threshold {threshold_mm}: give a distance in mm greater than 0");
    }
    let file = crate::validate::read_file(path)?;
    let v = validate(m, &file.poses, threshold_mm);
    let accepted = v.iter().filter(|v| v.valid).count();
    let mut out = json!({
        "actor": m.actor,
        "model": m.decoder.to_string(),
        "threshold_mm": threshold_mm,
        "n": v.len(),
        "accepted": accepted,
        "poses": v,
    });
    if let Some(fitted) = &file.fitted {
        let is = |verdict: &crate::validate::Verdict| fitted.get(&verdict.frame) == Some(&true);
        out["fitted"] = tally(v.iter().filter(|x| is(x)));
        out["filled"] = tally(v.iter().filter(|x| !is(x)));
        for (p, x) in out["poses"].as_array_mut().into_iter().flatten().zip(&v) {
            p["fitted"] = json!(is(x));
        }
    }
    Ok(out)
}

/// `{"n", "accepted"}` of some verdicts.
fn tally<'a>(v: impl Iterator<Item = &'a crate::validate::Verdict>) -> Value {
    let (mut n, mut accepted) = (0, 0);
    for x in v {
        n += 1;
        accepted += usize::from(x.valid);
    }
    json!({"n": n, "accepted": accepted})
}

/// The text form of [`validate_file`]'s answer.
pub fn validate_text(v: &Value) -> String {
    let mut s = format!(
        "{} of {} poses valid (distance to the {} rig within its bounds ≤ {} mm)\n",
        v["accepted"],
        v["n"],
        v["model"].as_str().unwrap_or("?"),
        v["threshold_mm"]
    );
    if v.get("fitted").is_some() {
        s.push_str(&format!(
            "fitted to the masks (both jaws ok or reinitialised): {} of {} valid; filled between fitted frames (a jaw hidden, lost or skipped): {} of {}\n",
            v["fitted"]["accepted"], v["fitted"]["n"], v["filled"]["accepted"], v["filled"]["n"]
        ));
    }
    for p in v["poses"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|p| p["valid"] == json!(false))
    {
        s.push_str(&format!(
            "invalid: frame {} distance {:.3} mm{}{}\n",
            p["frame"],
            p["distance_mm"].as_f64().unwrap_or(f64::NAN),
            if p["in_bounds"] == json!(true) {
                ""
            } else {
                ", parameters outside the bounds"
            },
            if p["fitted"] == json!(false) {
                ", filled between fitted frames"
            } else {
                ""
            }
        ));
    }
    s
}

/// An animation: its frames (each on the bounds) and their poses.
pub struct Animation {
    /// The frames at the requested rate.
    pub frames: Vec<animate::Frame>,
    /// T(d) of each frame.
    pub poses: Vec<Pose>,
}

impl Animation {
    /// Frames whose interpolated d left the bounds and were moved onto them.
    pub fn moved(&self) -> usize {
        self.frames.iter().filter(|f| f.projected).count()
    }

    /// The animation as a file: `parquet` (per-frame poses, [`crate::frames_table`]) or `glb`
    /// (glTF 2.0 of `m`'s meshes); `what` names the output in the error.
    pub fn bytes(&self, m: &RigModel, ext: &str, what: &str) -> Result<Vec<u8>> {
        match ext.to_ascii_lowercase().as_str() {
            "parquet" => {
                jawkit_table::to_parquet_bytes(&crate::frames_table(&self.frames, &self.poses)?)
            }
            "glb" => {
                let times: Vec<f64> = self.frames.iter().map(|f| f.t).collect();
                crate::glb::write(&m.mandible, m.skull.as_ref(), &times, &self.poses)
            }
            _ => {
                bail!("{what}: the extension must be .parquet (per-frame poses) or .glb (glTF 2.0)")
            }
        }
    }
}

/// Keys (already parsed and ordered) checked against the bounds (moved onto them with `clamp`)
/// and interpolated at `fps`; `what` names where the keys came from.
pub fn animation(
    m: &RigModel,
    mut keys: Vec<animate::Key>,
    what: &str,
    fps: f64,
    how: Interpolation,
    clamp: bool,
) -> Result<Animation> {
    if !(fps > 0.0 && fps.is_finite()) {
        bail!("--fps {fps}: give frames per second greater than 0");
    }
    for (i, k) in keys.iter_mut().enumerate() {
        k.d = checked(
            m,
            k.d,
            clamp,
            &format!("{what}: key {} (t = {})", i + 1, k.t),
        )?;
    }
    let frames = animate::frames(m, &keys, fps, how);
    let poses = frames.iter().map(|f| m.pose(f.d)).collect();
    Ok(Animation { frames, poses })
}

/// `rig animate`: writes `.parquet` (per-frame poses) or `.glb` to `out`; returns a summary.
pub fn animate(
    m: &RigModel,
    keys: &Path,
    out: &Path,
    fps: f64,
    how: Interpolation,
    clamp: bool,
) -> Result<String> {
    let what = keys.display().to_string();
    let text = std::fs::read_to_string(keys).with_context(|| format!("reading {what}"))?;
    let ks = animate::parse_keys(&text, &what)?;
    let a = animation(m, ks, &what, fps, how, clamp)?;
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("");
    let bytes = a.bytes(m, ext, &format!("--out {}", out.display()))?;
    jawkit_table::write_atomic(out, &bytes)?;
    let frames = &a.frames;
    Ok(format!(
        "wrote {} frames ({:.3} s at {fps} fps) to {}{}",
        frames.len(),
        frames[frames.len() - 1].t - frames[0].t,
        out.display(),
        if a.moved() > 0 {
            format!(
                "; {} interpolated frames left the bounds and were moved onto them",
                a.moved()
            )
        } else {
            String::new()
        }
    ))
}

/// The rig's export document (`docs/rig-export.md`); the check pose is the median captured d
/// moved onto the bounds.
pub fn export_document(m: &RigModel) -> Value {
    let mut ds = m.captured.clone();
    ds.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let mid = ds.get(ds.len() / 2).copied().unwrap_or([0.0; 3]);
    let check = project(&m.region, mid).unwrap_or(mid);
    crate::export::document(m, check)
}

/// `rig export`: writes [`export_document`] to `out`.
pub fn export(m: &RigModel, out: &Path) -> Result<String> {
    let doc = export_document(m);
    jawkit_table::write_atomic(out, serde_json::to_string_pretty(&doc)?.as_bytes())?;
    Ok(format!(
        "wrote the {} rig of {} to {}",
        m.decoder,
        m.actor,
        out.display()
    ))
}
