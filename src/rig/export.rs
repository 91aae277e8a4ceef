//! `rig export`: the rig as one JSON document that another tool can evaluate without jawkit.
//! The schema is `docs/rig-export.md` (`"schema": "jawkit-rig/1"`); a test re-evaluates a pose
//! from the JSON alone with an evaluator of its own.

use jawkit_learn::NlpcaWeights;
use jawkit_model::rig::{Rig, Unit};
use jawkit_model::{Xi, bounds::Shape};
use serde_json::{Value, json};

use crate::model::{Decoder, RigModel};

/// The schema name and version of the document.
pub const SCHEMA: &str = "jawkit-rig/1";

/// The decoder half of a [d, h, k, h, d] network: the layers from the component layer on, as
/// row-major matrices, with the data mean and scale (`x = y / scale + mean`).
fn net(w: &NlpcaWeights) -> Value {
    let (d, h, k) = (w.layer_sizes[0], w.layer_sizes[1], w.layer_sizes[2]);
    let enc = h * d + h + k * h + k;
    let rows = |m: &[f64], r: usize, c: usize| -> Vec<Vec<f64>> {
        (0..r).map(|i| m[i * c..(i + 1) * c].to_vec()).collect()
    };
    let (w3, rest) = w.weights[enc..].split_at(h * k);
    let (b3, rest) = rest.split_at(h);
    let (w4, b4) = rest.split_at(d * h);
    json!({
        "inputs": k,
        "hidden": h,
        "outputs": d,
        "W1": rows(w3, h, k),
        "b1": b3,
        "W2": rows(w4, d, h),
        "b2": b4,
        "mean": w.mean,
        "scale": w.scale,
    })
}

fn unit(u: &Unit) -> Value {
    json!({"code_offset": u.offset, "gain": u.gain})
}

fn loops(m: &RigModel, s: Shape) -> Value {
    json!(m.bounds.boundary(s))
}

fn rest(r: &Rig) -> Xi {
    r.offset()
}

/// The export document of `m` (schema: `docs/rig-export.md`), with a check pose at `check`.
pub fn document(m: &RigModel, check: [f64; 3]) -> Value {
    let p = m.eq5.to_params();
    let (lo, hi) = m.bounds.d1_range();
    let mut decoders = json!({
        "general": net(&p.general),
        "lateral": net(&p.lateral),
        "protrusive": net(&p.protrusive),
    });
    if m.decoder == Decoder::Refined {
        decoders["residual"] = net(&m.refined.to_params().residual);
    }
    json!({
        "schema": SCHEMA,
        "actor": m.actor,
        "model": m.decoder.to_string(),
        "units": {"rotation": "rad", "translation": "mm", "pose": "T maps lower-teeth (mandible) coordinates to upper-teeth (skull) coordinates"},
        "parameters": [
            {"name": "d1", "meaning": "opening, a fraction of the captured range (0 closed, 1 widest)", "unit": unit(&m.eq5.units[0])},
            {"name": "d2", "meaning": "mm of incisal travel towards the actor's left", "unit": unit(&m.eq5.units[1])},
            {"name": "d3", "meaning": "mm of incisal travel forwards", "unit": unit(&m.eq5.units[2])},
        ],
        "decoders": decoders,
        "rest_xi": rest(&m.eq5),
        "bounds": {
            "alpha": m.alpha,
            "d1_range": [lo, hi],
            "d1d2": loops(m, Shape::Lateral),
            "d1d3": loops(m, Shape::Protrusive),
        },
        "incisal_point": m.incisal.to_array(),
        "check": {"d": check, "xi": m.xi(check)},
    })
}
