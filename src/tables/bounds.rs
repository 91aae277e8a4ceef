//! `bounds` (written by `bounds`): shape (`d1d2`, `d1d3`), loop, vertex, x, y of the alpha
//! shapes' boundary loops; the alpha radius as metadata.

use std::collections::BTreeMap;

use anyhow::{Result, anyhow};
use jawkit_model::Bounds;
use jawkit_model::bounds::Shape;
use jawkit_table::{Batch, TableBuilder, col_f64, col_i64, col_str};

/// The shape names, in table order.
pub const SHAPES: [(&str, Shape); 2] = [("d1d2", Shape::Lateral), ("d1d3", Shape::Protrusive)];

/// Writes the boundary loops of both shapes.
pub fn write(b: &Bounds, alpha: f64) -> Result<Batch> {
    let (mut shape, mut lp, mut vx, mut xs, mut ys) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (name, s) in SHAPES {
        for (li, l) in b.boundary(s).iter().enumerate() {
            for (vi, p) in l.iter().enumerate() {
                shape.push(name);
                lp.push(li as i64);
                vx.push(vi as i64);
                xs.push(p[0]);
                ys.push(p[1]);
            }
        }
    }
    TableBuilder::new()
        .str("shape", &shape)
        .i64("loop", lp)
        .i64("vertex", vx)
        .f64("x", xs)
        .f64("y", ys)
        .meta("alpha", &alpha.to_string())
        .build()
}

/// What the bounds table holds.
#[derive(Clone, Debug, PartialEq)]
pub struct BoundsTable {
    /// The alpha radius.
    pub alpha: f64,
    /// Per shape name, the boundary loops in loop order (points (x, y)).
    pub loops: BTreeMap<String, Vec<Vec<(f64, f64)>>>,
}

/// Reads the table.
pub fn read(t: &Batch) -> Result<BoundsTable> {
    let alpha: f64 = jawkit_table::meta(t, "alpha")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| anyhow!("the bounds table has no `alpha` metadata"))?;
    let shape = col_str(t, "shape")?;
    let lp = col_i64(t, "loop")?;
    let (x, y) = (col_f64(t, "x")?, col_f64(t, "y")?);
    let mut by: BTreeMap<String, BTreeMap<i64, Vec<(f64, f64)>>> = BTreeMap::new();
    for i in 0..shape.len() {
        by.entry(shape[i].clone())
            .or_default()
            .entry(lp[i])
            .or_default()
            .push((x[i], y[i]));
    }
    Ok(BoundsTable {
        alpha,
        loops: by
            .into_iter()
            .map(|(s, l)| (s, l.into_values().collect()))
            .collect(),
    })
}

impl BoundsTable {
    /// The alpha shapes again, from the rig parameters they were made of.
    pub fn shapes(&self, params: &[[f64; 3]]) -> Result<Bounds> {
        Bounds::new(params, self.alpha)
    }
}
