//! `rig export`: the rig as one JSON document that another tool can evaluate without jawkit.
//! The schema is `docs/rig-export.md` (`"schema": "jawkit-rig/2"`); a test re-evaluates a pose
//! from the JSON alone with an evaluator of its own.

use jawkit_learn::Nlpca;
use jawkit_model::rig::{Rig, Unit};
use jawkit_model::{Xi, bounds::Shape};
use serde_json::{Value, json};

use crate::model::{Decoder, RigModel};

/// The schema name and version of the document.
pub const SCHEMA: &str = "jawkit-rig/2";

/// The decoder half of a [d, h, k, h, d] network: the layers from the component layer on, as
/// row-major matrices, with the data mean and scale (`x = y / scale + mean`). A network trained
/// with an input map M has it folded into its output layer (`Nlpca::without_input_map`), so the
/// schema stays one scale per column.
fn net(n: &Nlpca) -> Value {
    let w = &n.without_input_map().to_params();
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
    let (lo, hi) = m.bounds.d1_range();
    let mut decoders = json!({
        "general": net(&m.eq5.general),
        "opening": net(&m.eq5.opening),
        "lateral": net(&m.eq5.lateral),
        "protrusive": net(&m.eq5.protrusive),
    });
    if m.decoder == Decoder::Refined {
        decoders["residual"] = net(&m.refined.residual);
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

#[cfg(test)]
mod tests {
    use super::*;
    use jawkit_learn::NlpcaConfig;

    /// The schema's decoder lines (`docs/rig-export.md`), evaluated from the JSON alone.
    fn evaluate(net: &Value, c: &[f64]) -> Vec<f64> {
        let num = |v: &Value| v.as_f64().expect("a number");
        let rows = |v: &Value| -> Vec<Vec<f64>> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|r| r.as_array().unwrap().iter().map(num).collect())
                .collect()
        };
        let vec = |v: &Value| -> Vec<f64> { v.as_array().unwrap().iter().map(num).collect() };
        let a: Vec<f64> = rows(&net["W1"])
            .iter()
            .zip(vec(&net["b1"]))
            .map(|(r, b)| (b + r.iter().zip(c).map(|(w, c)| w * c).sum::<f64>()).tanh())
            .collect();
        let (scale, mean) = (vec(&net["scale"]), vec(&net["mean"]));
        rows(&net["W2"])
            .iter()
            .zip(vec(&net["b2"]))
            .enumerate()
            .map(|(o, (r, b))| {
                (b + r.iter().zip(&a).map(|(w, a)| w * a).sum::<f64>()) / scale[o] + mean[o]
            })
            .collect()
    }

    /// A network trained with an input map is exported with the map folded in: the schema's
    /// three lines give its decoder's output, and the document has no field for the map.
    #[test]
    fn a_network_with_an_input_map_exports_its_decoder_exactly() {
        let data: Vec<Vec<f64>> = (0..60)
            .map(|i| {
                let t = i as f64 * 0.1 - 3.0;
                vec![
                    0.1 * t,
                    0.02 * t * t,
                    0.01 * t.sin(),
                    t,
                    0.5 * t * t,
                    0.2 * t,
                ]
            })
            .collect();
        let map: Vec<f64> = (0..36)
            .map(|i| match (i / 6).cmp(&(i % 6)) {
                std::cmp::Ordering::Equal => 1.0 + (i / 6) as f64,
                std::cmp::Ordering::Less => (i as f64 * 0.7).cos(),
                std::cmp::Ordering::Greater => 0.0,
            })
            .collect();
        let cfg = NlpcaConfig {
            iterations: 30,
            input_map: Some(map),
            ..NlpcaConfig::new(2)
        };
        let n = Nlpca::train(&data, &cfg).unwrap();
        assert!(n.input_map().is_some());
        let doc = net(&n);
        assert!(doc.get("input_map").is_none());
        for x in data.iter().step_by(7) {
            let c = n.encode(x).unwrap();
            let want = n.decode(&c).unwrap();
            for (a, b) in evaluate(&doc, &c).iter().zip(&want) {
                assert!((a - b).abs() < 1e-9 * (1.0 + b.abs()), "{a} vs {b}");
            }
        }
    }
}
