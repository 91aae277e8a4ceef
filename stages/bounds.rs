//! `bounds`: alpha-shape bounds of (d1, d2) and (d1, d3) (paper §3.2.2, Fig. 7).
//!
//! Reads: `params`. Writes: `bounds`, the boundary polygons (shape `d1d2` or `d1d3`, loop,
//! vertex order, x = d1, y = d2 or d3; outer loops counter-clockwise, holes clockwise), with α in
//! the metadata, so later stages rebuild exactly the same shapes from `params` and α
//! ([`shapes`]). Work: `jawkit_model::bounds` on `jawkit_learn::AlphaShape` (spade's Delaunay).

use anyhow::Result;
use anyhow::anyhow;
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, ParamSpec, Stage, StageSpec};
use jawkit_model::Bounds as AlphaBounds;
use jawkit_model::bounds::Shape;
use jawkit_table::{Batch, TableBuilder};

/// The stage.
pub struct Bounds;

/// The alpha shapes of a bounds table, rebuilt from the captured parameters and its α.
pub(crate) fn shapes(bounds: &Batch, params: &[[f64; 3]]) -> Result<AlphaBounds> {
    let alpha: f64 = jawkit_table::meta(bounds, "alpha")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| anyhow!("the bounds table has no `alpha` metadata"))?;
    AlphaBounds::new(params, alpha)
}

static SPEC: StageSpec = StageSpec {
    name: "bounds",
    version: 3,
    doc: "alpha-shape bounds of (d1, d2) and (d1, d3)",
    inputs: &[InputSpec {
        name: "params",
        doc: "(d1, d2, d3) per pose",
        optional: false,
    }],
    params: &[ParamSpec {
        name: "alpha",
        default: "0.23",
        doc: "alpha radius with each axis divided by its captured span; a Delaunay triangle is kept when its circumradius is at most alpha (the paper's 0.12 on its d1 span of about 0.52)",
    }],
    outputs: &[OutputSpec {
        name: "bounds",
        kind: OutputKind::Table,
        doc: "shape, loop, vertex, x, y of the boundary loops",
    }],
};

impl Stage for Bounds {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let (_, d) = super::reduction::read_params(&cx.read_table("params")?)?;
        let alpha: f64 = cx.param("alpha")?;
        let b = AlphaBounds::new(&d, alpha)?;
        let (mut shape, mut lp, mut vx, mut xs, mut ys) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (name, s) in [("d1d2", Shape::Lateral), ("d1d3", Shape::Protrusive)] {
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
        let (lo, hi) = b.d1_range();
        cx.note(&format!(
            "d1 range {lo:.3} .. {hi:.3}, areas {:.4} and {:.4}",
            b.area(Shape::Lateral),
            b.area(Shape::Protrusive)
        ));
        let t = TableBuilder::new()
            .str("shape", &shape)
            .i64("loop", lp)
            .i64("vertex", vx)
            .f64("x", xs)
            .f64("y", ys)
            .meta("alpha", &alpha.to_string())
            .build()?;
        cx.write_table("bounds", &t)
    }
}
