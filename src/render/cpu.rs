//! The CPU rasteriser: exact integer edge functions on 1/256 px fixed-point vertices, one row
//! span per triangle and row, and the counts taken against the mask over the touched region
//! in the same call.
//!
//! Why by hand: the counts must follow the coverage rule of the crate (top-left rule, 8
//! sub-pixel bits) exactly, so that the CPU and GPU backends agree pixel for pixel; general
//! purpose 2D rasterisers (anti-aliased, or with their own fill rules) do not promise that, and
//! the tracker needs nothing but spans of pixel centres.
//!
//! Per triangle: orient it, then for each pixel row of its bounding box each edge's inequality
//! `E(i) ≥ bias` is solved for the column `i` in closed form (an exact integer division), so the
//! cost is a few operations per row plus the span fill, whatever the triangle's shape.

use std::cell::RefCell;

use anyhow::{Result, bail};
use rayon::prelude::*;

use crate::{Counts, ProjectedMesh, Rasteriser, View};

/// Sub-pixel bits of the vertex snapping (1/256 px).
pub const SUBPIXEL_BITS: u32 = 8;
const ONE: i64 = 1 << SUBPIXEL_BITS;
/// Vertices further than this from the origin (px) make their triangle be skipped, so that the
/// edge functions (products of two fixed-point differences) cannot overflow `i64`.
pub const MAX_COORD_PX: f32 = (1 << 21) as f32;
/// Below this many triangles in all, views are counted on the calling thread.
const PARALLEL_MIN_TRIANGLES: usize = 4000;

/// The CPU backend of [`Rasteriser`]; views are counted in parallel (rayon) when there are
/// several and enough triangles for it to pay.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuRasteriser {
    /// Count views one after the other on the calling thread (for timings on one core).
    pub single_threaded: bool,
}

impl CpuRasteriser {
    /// A rasteriser that uses rayon across views where it pays.
    pub fn new() -> Self {
        Self::default()
    }
}

impl Rasteriser for CpuRasteriser {
    fn name(&self) -> String {
        "cpu".to_string()
    }

    fn count(&self, views: &[View<'_>]) -> Result<Vec<Counts>> {
        let triangles: usize = views.iter().map(|v| v.mesh.triangles.len()).sum();
        if self.single_threaded || views.len() < 2 || triangles < PARALLEL_MIN_TRIANGLES {
            views.iter().map(count_view).collect()
        } else {
            views.par_iter().map(count_view).collect()
        }
    }
}

/// A pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

impl Rect {
    /// The whole `width × height` buffer.
    pub fn full(width: u32, height: u32) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// Width in pixels (0 if empty).
    pub fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    /// Height in pixels (0 if empty).
    pub fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    /// Whether it holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.width() == 0 || self.height() == 0
    }
}

/// Snaps a pixel coordinate to 1/256 px; `None` if not finite or beyond [`MAX_COORD_PX`].
fn snap(v: [f32; 2]) -> Option<[i64; 2]> {
    let ok = |c: f32| c.is_finite() && c.abs() <= MAX_COORD_PX;
    if !ok(v[0]) || !ok(v[1]) {
        return None;
    }
    let s = ONE as f32;
    Some([round_half_away(v[0] * s), round_half_away(v[1] * s)])
}

/// `x.round() as i64` for finite `x` of magnitude below 2⁶², without the `roundf` library
/// call that `f32::round` compiles to on the baseline x86-64 target (it took a tenth of the
/// tracker's time): the cast truncates, and `x − trunc(x)` is exact in f32.
fn round_half_away(x: f32) -> i64 {
    let t = x as i64;
    let frac = x - t as f32;
    if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    }
}

/// One edge `a → b` of an oriented triangle, solved per row for the columns it admits.
#[derive(Clone, Copy)]
struct Edge {
    dx: i64,
    dy: i64,
    ay: i64,
    ax: i64,
    /// 0 for a top or left edge (centres on it count), 1 otherwise.
    bias: i64,
}

impl Edge {
    fn new(a: [i64; 2], b: [i64; 2]) -> Edge {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        // E(p) = dx (py − ay) − dy (px − ax) grows towards the interior, along (−dy, dx).
        // Left edge: interior towards +x (dy < 0); top edge: horizontal, interior below (dx > 0).
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        Edge {
            dx,
            dy,
            ay: a[1],
            ax: a[0],
            bias: if top_left { 0 } else { 1 },
        }
    }

    /// Narrows the column range `[lo, hi]` to the centres of row `j` on the inside of the edge.
    fn clip(&self, j: i64, lo: &mut i64, hi: &mut i64) {
        // E(i) = c − ONE·dy·i with c = dx (py − ay) + dy ax; inside when E(i) ≥ bias.
        let c = self.dx * (j * ONE - self.ay) + self.dy * self.ax;
        let k = ONE * self.dy;
        if k == 0 {
            if c < self.bias {
                *hi = *lo - 1;
            }
        } else if k < 0 {
            // i ≥ (bias − c) / (−k), rounded up.
            *lo = (*lo).max(ceil_div(self.bias - c, -k));
        } else {
            // i ≤ (c − bias) / k, rounded down.
            *hi = (*hi).min((c - self.bias).div_euclid(k));
        }
    }
}

fn ceil_div(a: i64, b: i64) -> i64 {
    -((-a).div_euclid(b))
}

/// Calls `span(row, x_first, x_last)` (inclusive, within `rect`) for every row of pixel centres
/// that the triangle covers by the coverage rule. Degenerate triangles and triangles with a
/// vertex that does not snap cover nothing.
pub fn triangle_spans(v: [[f32; 2]; 3], rect: Rect, span: impl FnMut(u32, u32, u32)) {
    if let (Some(a), Some(b), Some(c)) = (snap(v[0]), snap(v[1]), snap(v[2])) {
        snapped_spans([a, b, c], rect, span);
    }
}

/// Calls `span(t, row, x_first, x_last)` for every triangle `t` of `mesh` (in order) and row
/// it covers within `rect`, as [`triangle_spans`] does, snapping each vertex once rather than
/// once per triangle that uses it.
pub fn mesh_spans(mesh: &ProjectedMesh, rect: Rect, mut span: impl FnMut(usize, u32, u32, u32)) {
    for (t, v) in snapped_triangles(mesh) {
        snapped_spans(v, rect, |row, x0, x1| span(t, row, x0, x1));
    }
}

/// Each triangle of `mesh` whose vertices all snap (in order, with its index), its vertices
/// snapped once for every triangle that uses them.
fn snapped_triangles(
    mesh: &ProjectedMesh,
) -> impl DoubleEndedIterator<Item = (usize, [[i64; 2]; 3])> + '_ {
    let snapped: Vec<Option<[i64; 2]>> = mesh.vertices.iter().map(|&v| snap(v)).collect();
    mesh.triangles
        .iter()
        .enumerate()
        .filter_map(move |(t, tri)| {
            let [a, b, c] = tri.map(|i| snapped[i as usize]);
            Some((t, [a?, b?, c?]))
        })
}

/// [`mesh_spans`] in reverse triangle order over a drawing `state`, skipping every triangle for which `done` says
/// that its bounding box of pixel centres (within `rect`) needs nothing more: a union drawn
/// from the last triangle back, where each pixel keeps the first triangle that reaches it,
/// can skip a triangle whose box is already full (it is the same union, each pixel with the
/// highest triangle index covering it, as [`mesh_spans`] in order with each triangle drawn
/// over the earlier ones).
pub fn mesh_spans_reversed<S>(
    mesh: &ProjectedMesh,
    rect: Rect,
    state: &mut S,
    mut done: impl FnMut(&S, Rect) -> bool,
    mut span: impl FnMut(&mut S, usize, u32, u32, u32),
) {
    for (t, v) in snapped_triangles(mesh).rev() {
        if let Some(bx) = centre_box(v, rect)
            && !done(state, bx)
        {
            boxed_spans(v, bx, |row, x0, x1| span(state, t, row, x0, x1));
        }
    }
}

/// The first pixel index at or after the fixed-point coordinate `v` (⌈v / ONE⌉).
fn first_centre(v: i64) -> i64 {
    -((-v) >> SUBPIXEL_BITS)
}

/// The last pixel index at or before the fixed-point coordinate `v` (⌊v / ONE⌋).
fn last_centre(v: i64) -> i64 {
    v >> SUBPIXEL_BITS
}

/// [`triangle_spans`] of a triangle already snapped to fixed point. The bounding box of pixel
/// centres is tested first: most triangles of a scan are smaller than a pixel, and most of
/// those hold no centre.
fn snapped_spans(v: [[i64; 2]; 3], rect: Rect, span: impl FnMut(u32, u32, u32)) {
    if let Some(b) = centre_box(v, rect) {
        boxed_spans(v, b, span);
    }
}

/// The pixel centres of a snapped triangle's bounding box within `rect` (`None` if none).
fn centre_box(v: [[i64; 2]; 3], rect: Rect) -> Option<Rect> {
    let [a, b, c] = v;
    let ymin = first_centre(a[1].min(b[1]).min(c[1])).max(i64::from(rect.y0));
    let ymax = last_centre(a[1].max(b[1]).max(c[1])).min(i64::from(rect.y1) - 1);
    let xmin = first_centre(a[0].min(b[0]).min(c[0])).max(i64::from(rect.x0));
    let xmax = last_centre(a[0].max(b[0]).max(c[0])).min(i64::from(rect.x1) - 1);
    (xmin <= xmax && ymin <= ymax).then(|| Rect {
        x0: xmin as u32,
        y0: ymin as u32,
        x1: xmax as u32 + 1,
        y1: ymax as u32 + 1,
    })
}

/// [`snapped_spans`] within the triangle's [`centre_box`] `bx`.
fn boxed_spans(v: [[i64; 2]; 3], bx: Rect, mut span: impl FnMut(u32, u32, u32)) {
    let [a, mut b, mut c] = v;
    let (xmin, xmax) = (i64::from(bx.x0), i64::from(bx.x1) - 1);
    let (ymin, ymax) = (i64::from(bx.y0), i64::from(bx.y1) - 1);
    let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if area == 0 {
        return;
    }
    if area < 0 {
        std::mem::swap(&mut b, &mut c);
    }
    let edges = [Edge::new(a, b), Edge::new(b, c), Edge::new(c, a)];
    // Narrow boxes (most triangles of a scan are a pixel or two across): testing the few
    // centres of a row directly is cheaper than the three divisions of solving for the span.
    let narrow = xmax - xmin < SCAN_MAX_WIDTH;
    for j in ymin..=ymax {
        let (mut lo, mut hi) = (xmin, xmax);
        if narrow {
            scan_row(&edges, j, &mut lo, &mut hi);
        } else {
            for e in &edges {
                e.clip(j, &mut lo, &mut hi);
            }
        }
        if lo <= hi {
            span(j as u32, lo as u32, hi as u32);
        }
    }
}

/// Bounding boxes narrower than this many columns are scanned centre by centre.
const SCAN_MAX_WIDTH: i64 = 6;

/// Narrows `[lo, hi]` to the centres of row `j` inside all three edges by testing each centre
/// (the inside of a triangle is convex, so those centres are contiguous). Each edge function
/// is stepped along the row, and a centre is inside when no edge's value is negative (the
/// sign bit of their bitwise or).
fn scan_row(edges: &[Edge; 3], j: i64, lo: &mut i64, hi: &mut i64) {
    let mut value = edges.map(|e| e.dx * (j * ONE - e.ay) - e.dy * (*lo * ONE - e.ax) - e.bias);
    let step = edges.map(|e| -e.dy * ONE);
    let mut first = None;
    let mut last = *lo - 1;
    for i in *lo..=*hi {
        if (value[0] | value[1] | value[2]) >= 0 {
            first.get_or_insert(i);
            last = i;
        } else if first.is_some() {
            break;
        }
        for (v, s) in value.iter_mut().zip(step) {
            *v += s;
        }
    }
    match first {
        Some(f) => (*lo, *hi) = (f, last),
        None => *hi = *lo - 1,
    }
}

/// The vertices of triangle `t` of a projected mesh.
pub fn triangle_vertices(mesh: &ProjectedMesh, t: usize) -> [[f32; 2]; 3] {
    let [i, j, k] = mesh.triangles[t];
    [
        mesh.vertices[i as usize],
        mesh.vertices[j as usize],
        mesh.vertices[k as usize],
    ]
}

/// Checks that a mesh and a mask fit together: mask size, vertex indices, one boi flag per
/// triangle.
pub fn check_view(view: &View<'_>) -> Result<()> {
    let (mesh, mask) = (view.mesh, view.mask);
    let want = mask.width as usize * mask.height as usize;
    if mask.data.len() != want {
        bail!(
            "mask of {}x{} px has {} bytes, not {want}",
            mask.width,
            mask.height,
            mask.data.len()
        );
    }
    if mesh.boi.len() != mesh.triangles.len() {
        bail!(
            "projected mesh has {} triangles but {} boi flags",
            mesh.triangles.len(),
            mesh.boi.len()
        );
    }
    let n = mesh.vertices.len() as u32;
    if let Some((t, tri)) = mesh
        .triangles
        .iter()
        .enumerate()
        .find(|(_, tri)| tri.iter().any(|&v| v >= n))
    {
        bail!("triangle {t} {tri:?} refers to a vertex beyond the {n} vertices");
    }
    Ok(())
}

thread_local! {
    /// Per-thread coverage flags (bit 0 model, bit 1 boi), all zero between calls.
    static FLAGS: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
}

/// Counts one view by the coverage rule: rasterises the flags of every triangle, then compares
/// them with the mask over the touched rows and clears them again.
pub fn count_view(view: &View<'_>) -> Result<Counts> {
    check_view(view)?;
    let (mesh, mask) = (view.mesh, view.mask);
    let (w, h) = (mask.width, mask.height);
    let rect = Rect::full(w, h);
    FLAGS.with(|cell| {
        let mut flags = cell.borrow_mut();
        if flags.len() < mask.data.len() {
            flags.resize(mask.data.len(), 0);
        }
        let (mut rmin, mut rmax, mut cmin, mut cmax) = (u32::MAX, 0u32, u32::MAX, 0u32);
        mesh_spans(mesh, rect, |t, row, x0, x1| {
            let bits = if mesh.boi[t] { 3u8 } else { 1u8 };
            let base = row as usize * w as usize;
            flags[base + x0 as usize..=base + x1 as usize]
                .iter_mut()
                .for_each(|f| *f |= bits);
            (rmin, rmax, cmin, cmax) = (rmin.min(row), rmax.max(row), cmin.min(x0), cmax.max(x1));
        });
        let mut counts = Counts {
            mask: mask.count(),
            uncovered: 0,
            boi_outside: 0,
            covered: 0,
        };
        let mut mask_covered = 0u64;
        if rmin <= rmax {
            for row in rmin..=rmax {
                let base = row as usize * w as usize;
                let range = base + cmin as usize..=base + cmax as usize;
                let (c, mc, bo) = count_row(&mut flags[range.clone()], &mask.data[range]);
                counts.covered += c;
                mask_covered += mc;
                counts.boi_outside += bo;
            }
        }
        counts.uncovered = counts.mask - mask_covered;
        Ok(counts)
    })
}

/// Counts one row of flags against the mask and clears the flags: (covered, covered mask
/// pixels, boi pixels outside the mask).
fn count_row(flags: &mut [u8], mask: &[u8]) -> (u64, u64, u64) {
    let (mut c, mut mc, mut bo) = (0u32, 0u32, 0u32);
    for (f, &m) in flags.iter_mut().zip(mask) {
        let cov = u32::from(*f & 1);
        let boi = u32::from(*f >> 1);
        let inside = u32::from(m != 0);
        c += cov;
        mc += cov & inside;
        bo += boi & (inside ^ 1);
        *f = 0;
    }
    (u64::from(c), u64::from(mc), u64::from(bo))
}

/// For each pixel of a region, the front-most triangle covering it (by the coverage rule),
/// front-most by the mean depth of its vertices: a per-triangle painter's order, which is
/// exact for the non-intersecting triangles of a scan up to ties within one triangle's depth.
#[derive(Clone, Debug, PartialEq)]
pub struct IdBuffer {
    /// The region of the image this buffer holds.
    pub rect: Rect,
    /// `rect.width() * rect.height()` triangle indices, row-major; [`IdBuffer::NONE`] where
    /// nothing covers the pixel.
    pub ids: Vec<u32>,
}

impl IdBuffer {
    /// The id of an uncovered pixel.
    pub const NONE: u32 = u32::MAX;

    /// The triangle at image pixel (x, y), if any (`None` also outside the region).
    pub fn get(&self, x: i64, y: i64) -> Option<u32> {
        let r = &self.rect;
        if x < i64::from(r.x0)
            || y < i64::from(r.y0)
            || x >= i64::from(r.x1)
            || y >= i64::from(r.y1)
        {
            return None;
        }
        let i =
            (y - i64::from(r.y0)) as usize * r.width() as usize + (x - i64::from(r.x0)) as usize;
        let id = self.ids[i];
        (id != Self::NONE).then_some(id)
    }
}

/// Rasterises the front-most triangle ids of `mesh` within `rect`; `vertex_depth` is each
/// vertex's camera depth (as from [`crate::project_mesh_with_depth`]).
pub fn rasterise_ids(mesh: &ProjectedMesh, vertex_depth: &[f32], rect: Rect) -> IdBuffer {
    let (w, h) = (rect.width() as usize, rect.height() as usize);
    let mut ids = vec![IdBuffer::NONE; w * h];
    let mut depth = vec![f32::INFINITY; w * h];
    let depths: Vec<f32> = mesh
        .triangles
        .iter()
        .map(|tri| tri.iter().map(|&v| vertex_depth[v as usize]).sum::<f32>())
        .collect();
    mesh_spans(mesh, rect, |t, row, x0, x1| {
        let z = depths[t];
        let base = (row - rect.y0) as usize * w;
        let range = base + (x0 - rect.x0) as usize..=base + (x1 - rect.x0) as usize;
        for (id, d) in ids[range.clone()].iter_mut().zip(&mut depth[range]) {
            if z < *d {
                *d = z;
                *id = t as u32;
            }
        }
    });
    IdBuffer { rect, ids }
}

#[cfg(test)]
#[path = "cpu_tests.rs"]
mod tests;
