//! `bounds`: alpha-shape bounds of (d1, d2) and (d1, d3) (paper §3.2.2, Fig. 7).
//!
//! Reads: `params`. Writes: `bounds`, the boundary polygons (shape `d1d2` or `d1d3`, loop,
//! vertex order, x = d1, y = d2 or d3; outer loops counter-clockwise, holes clockwise), with α in
//! the metadata, so later stages rebuild exactly the same shapes from `params` and α
//! ([`shapes`]). Work: `jawkit_model::bounds` on `jawkit_learn::AlphaShape` (spade's Delaunay).

use anyhow::Result;
use jawkit_engine::{
    Context, Field, InputSpec, OutputKind, OutputSpec, ParamSet, Params, Range, Stage, StageSpec,
};
use jawkit_model::Bounds as AlphaBounds;
use jawkit_model::bounds::Shape;
use serde::{Deserialize, Serialize};

/// The stage.
pub struct BoundsStage;

/// The parameters of `bounds`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoundsParams {
    /// alpha radius with each axis divided by its captured span; a Delaunay triangle is kept when its circumradius is at most alpha (the paper's 0.12 on its d1 span of about 0.52)
    pub alpha: f64,
}

impl Default for BoundsParams {
    fn default() -> Self {
        BoundsParams { alpha: 0.23 }
    }
}

impl ParamSet for BoundsParams {
    fn fields() -> Vec<Field> {
        vec![Field::new(
            "alpha",
            Range::positive(),
            "alpha radius with each axis divided by its captured span; a Delaunay triangle is kept when its circumradius is at most alpha (the paper's 0.12 on its d1 span of about 0.52)",
        )]
    }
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
    params: Params::of::<BoundsParams>(),
    outputs: &[OutputSpec {
        name: "bounds",
        kind: OutputKind::Table,
        doc: "shape, loop, vertex, x, y of the boundary loops",
    }],
};

impl Stage for BoundsStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let d = jawkit_tables::rig::read_params(&cx.read_table("params")?)?.d;
        let alpha = cx.params::<BoundsParams>()?.alpha;
        let b = AlphaBounds::new(&d, alpha)?;
        let (lo, hi) = b.d1_range();
        cx.note(&format!(
            "d1 range {lo:.3} .. {hi:.3}, areas {:.4} and {:.4}",
            b.area(Shape::Lateral),
            b.area(Shape::Protrusive)
        ));
        let t = jawkit_tables::bounds::write(&b, alpha)?;
        cx.write_table("bounds", &t)
    }
}
