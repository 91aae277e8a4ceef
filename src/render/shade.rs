//! Shaded pictures of meshes for the reports: an orthographic view, a z-buffer per mesh and
//! Lambert shading, several meshes in their own colours, each opaque or translucent, with an
//! optional outline. The triangles are filled by the coverage rule of [`cpu::triangle_spans`],
//! so a picture's silhouette is the one the tracker counts.
//!
//! Compositing: every layer keeps its own front-most surface per pixel (its z-buffer); a pixel's
//! colour blends the layers' surfaces from the back to the front, each with its alpha, over the
//! background; outlines (the layer's covered pixels with an uncovered 4-neighbour) are drawn
//! last, over everything, so a mesh hidden behind another still shows where it is.
//!
//! ```
//! use jawkit_geometry::{Mesh, Pose};
//! use jawkit_render::shade::{Framing, Layer, OrthoView, render};
//! let tri = Mesh::parse_obj("v 0 0 0\nv 10 0 0\nv 0 0 10\nf 1 2 3\n").unwrap();
//! let view = OrthoView::FRONT;
//! let layers = [Layer::opaque(&tri, Pose::IDENTITY, [200, 0, 0])];
//! let framing = Framing::fit(&view, &layers, 64, 64, 4);
//! let img = render(&view, &framing, &layers, [255, 255, 255]);
//! assert!(img.rgb.chunks(3).any(|p| p[0] > 0 && p[1] == 0));
//! ```

use glam::{DVec2, DVec3};
use jawkit_geometry::{Mesh, Pose};

use crate::cpu::{Rect, triangle_spans};

/// An orthographic view: the world directions drawn to the right and up on the picture; the
/// viewer looks along `−right × up`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrthoView {
    /// World direction drawn towards the right of the picture (unit).
    pub right: DVec3,
    /// World direction drawn towards the top of the picture (unit, orthogonal to `right`).
    pub up: DVec3,
}

impl OrthoView {
    /// From the actor's left (+x): anterior (−y) on the left, up (+z) on top.
    pub const SIDE: OrthoView = OrthoView {
        right: DVec3::Y,
        up: DVec3::Z,
    };
    /// From the front (−y): the actor's left (+x) on the right of the picture, up on top.
    pub const FRONT: OrthoView = OrthoView {
        right: DVec3::X,
        up: DVec3::Z,
    };

    /// The direction towards the viewer.
    pub fn toward(&self) -> DVec3 {
        self.right.cross(self.up)
    }

    /// (right, up, toward-viewer) coordinates of a world point.
    pub fn coords(&self, p: DVec3) -> DVec3 {
        DVec3::new(p.dot(self.right), p.dot(self.up), p.dot(self.toward()))
    }

    /// The light: from the viewer's side, above and to the left.
    pub fn light(&self) -> DVec3 {
        (self.toward() + 0.6 * self.up - 0.4 * self.right).normalize()
    }
}

/// One mesh to draw: where it is, its colour, alpha and outline.
#[derive(Clone, Copy, Debug)]
pub struct Layer<'a> {
    /// The mesh.
    pub mesh: &'a Mesh,
    /// `T_world_from_mesh`.
    pub pose: Pose,
    /// Base colour (lit fully).
    pub color: [u8; 3],
    /// Opacity in `[0, 1]`.
    pub alpha: f32,
    /// Outline colour, if outlined.
    pub outline: Option<[u8; 3]>,
}

impl<'a> Layer<'a> {
    /// An opaque layer without outline.
    pub fn opaque(mesh: &'a Mesh, pose: Pose, color: [u8; 3]) -> Layer<'a> {
        Layer {
            mesh,
            pose,
            color,
            alpha: 1.0,
            outline: None,
        }
    }
}

/// Where the view's plane lies on the picture: the view coordinates of the centre of pixel
/// (0, 0) and the millimetres per pixel (the same on both axes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Framing {
    /// Picture width (px).
    pub width: u32,
    /// Picture height (px).
    pub height: u32,
    /// (right, up) view coordinates at the centre of the picture.
    pub centre: DVec2,
    /// Millimetres per pixel.
    pub mm_per_px: f64,
}

impl Framing {
    /// A picture of `width × height` px showing `mm` millimetres across, centred on `centre`.
    pub fn around(centre: DVec2, mm: f64, width: u32, height: u32) -> Framing {
        Framing {
            width,
            height,
            centre,
            mm_per_px: mm.max(1e-9) / f64::from(width.max(1)),
        }
    }

    /// The framing that shows every vertex of `layers` with `margin` px to spare.
    pub fn fit(
        view: &OrthoView,
        layers: &[Layer<'_>],
        width: u32,
        height: u32,
        margin: u32,
    ) -> Framing {
        let (lo, hi) = view_bounds(view, layers);
        Framing::fit_box(lo, hi, width, height, margin)
    }

    /// The framing that shows the view-plane box `[lo, hi]` with `margin` px to spare.
    pub fn fit_box(lo: DVec2, hi: DVec2, width: u32, height: u32, margin: u32) -> Framing {
        let inner = |n: u32| f64::from(n.saturating_sub(2 * margin).max(1));
        let span = (hi - lo).max(DVec2::splat(1e-9));
        let s = (span.x / inner(width)).max(span.y / inner(height));
        Framing {
            width,
            height,
            centre: 0.5 * (lo + hi),
            mm_per_px: s,
        }
    }

    /// The pixel (x right, y down, pixel centres at integers) of view coordinates (right, up).
    pub fn pixel_of(&self, v: DVec2) -> DVec2 {
        let c = DVec2::new(f64::from(self.width) - 1.0, f64::from(self.height) - 1.0) * 0.5;
        let d = (v - self.centre) / self.mm_per_px;
        DVec2::new(c.x + d.x, c.y - d.y)
    }

    /// The pixel of a world point seen in `view`.
    pub fn pixel(&self, view: &OrthoView, p: DVec3) -> DVec2 {
        let c = view.coords(p);
        self.pixel_of(DVec2::new(c.x, c.y))
    }
}

/// The (right, up) bounding box of every vertex of `layers` in `view`.
pub fn view_bounds(view: &OrthoView, layers: &[Layer<'_>]) -> (DVec2, DVec2) {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for l in layers {
        for p in &l.mesh.positions {
            let c = view.coords(l.pose.transform_point(*p));
            lo = lo.min(DVec2::new(c.x, c.y));
            hi = hi.max(DVec2::new(c.x, c.y));
        }
    }
    if !lo.x.is_finite() {
        return (DVec2::ZERO, DVec2::ONE);
    }
    (lo, hi)
}

/// An RGB picture, row-major, 3 bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

impl Image {
    /// A picture filled with one colour.
    pub fn filled(width: u32, height: u32, color: [u8; 3]) -> Image {
        Image {
            width,
            height,
            rgb: color.repeat(width as usize * height as usize),
        }
    }

    /// The colour of pixel (x, y).
    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Sets pixel (x, y); pixels outside are ignored.
    pub fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x < 0 || y < 0 || x >= i64::from(self.width) || y >= i64::from(self.height) {
            return;
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        self.rgb[i..i + 3].copy_from_slice(&c);
    }

    /// Blends `c` over pixel `i` (a pixel index) with opacity `a`.
    pub fn blend(&mut self, i: usize, c: [f32; 3], a: f32) {
        for (k, ck) in c.iter().enumerate() {
            let old = f32::from(self.rgb[3 * i + k]);
            self.rgb[3 * i + k] = (old * (1.0 - a) + ck * a).round().clamp(0.0, 255.0) as u8;
        }
    }
}

/// Lambert shading with an ambient floor, two-sided (scans are not consistently wound):
/// `0.3 + 0.7·|n·l|` for unit normal `n` and light `l`.
pub fn lambert(normal: DVec3, light: DVec3) -> f32 {
    let n = normal.normalize_or_zero();
    (0.3 + 0.7 * n.dot(light).abs()) as f32
}

/// One layer's front-most surface per pixel: depth (towards the viewer; larger is nearer,
/// −∞ where uncovered) and shade.
struct Surface {
    depth: Vec<f32>,
    shade: Vec<f32>,
}

impl Surface {
    fn covered(&self, i: usize) -> bool {
        self.depth[i] > f32::NEG_INFINITY
    }
}

/// Rasterises one layer into its z-buffer.
fn surface(view: &OrthoView, framing: &Framing, layer: &Layer<'_>) -> Surface {
    let (w, h) = (framing.width as usize, framing.height as usize);
    let mut s = Surface {
        depth: vec![f32::NEG_INFINITY; w * h],
        shade: vec![0.0; w * h],
    };
    let world: Vec<DVec3> = layer
        .mesh
        .positions
        .iter()
        .map(|p| layer.pose.transform_point(*p))
        .collect();
    let px: Vec<DVec3> = world
        .iter()
        .map(|p| {
            let q = framing.pixel(view, *p);
            DVec3::new(q.x, q.y, view.coords(*p).z)
        })
        .collect();
    let light = view.light();
    let rect = Rect::full(framing.width, framing.height);
    for tri in &layer.mesh.triangles {
        let [a, b, c] = tri.map(|i| px[i as usize]);
        let Some(plane) = DepthPlane::new(a, b, c) else {
            continue;
        };
        let [wa, wb, wc] = tri.map(|i| world[i as usize]);
        let shade = lambert((wb - wa).cross(wc - wa), light);
        let v = [a, b, c].map(|p| [p.x as f32, p.y as f32]);
        triangle_spans(v, rect, |row, x0, x1| {
            for x in x0..=x1 {
                let i = row as usize * w + x as usize;
                let d = plane.at(f64::from(x), f64::from(row)) as f32;
                if d > s.depth[i] {
                    s.depth[i] = d;
                    s.shade[i] = shade;
                }
            }
        });
    }
    s
}

/// A triangle's depth as a linear function of the pixel: `d = a·x + b·y + c`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthPlane {
    a: f64,
    b: f64,
    c: f64,
}

impl DepthPlane {
    /// The plane through three (x, y, depth) points; `None` for a triangle of no area.
    pub fn new(p: DVec3, q: DVec3, r: DVec3) -> Option<DepthPlane> {
        let (u, v) = (q - p, r - p);
        let det = u.x * v.y - u.y * v.x;
        if det.abs() < 1e-12 {
            return None;
        }
        let a = (u.z * v.y - v.z * u.y) / det;
        let b = (v.z * u.x - u.z * v.x) / det;
        Some(DepthPlane {
            a,
            b,
            c: p.z - a * p.x - b * p.y,
        })
    }

    /// The depth at pixel (x, y).
    pub fn at(&self, x: f64, y: f64) -> f64 {
        self.a * x + self.b * y + self.c
    }
}

/// Renders `layers` seen in `view` through `framing` over `background`.
pub fn render(
    view: &OrthoView,
    framing: &Framing,
    layers: &[Layer<'_>],
    background: [u8; 3],
) -> Image {
    let surfaces: Vec<Surface> = layers.iter().map(|l| surface(view, framing, l)).collect();
    let mut img = Image::filled(framing.width, framing.height, background);
    let mut order: Vec<usize> = Vec::with_capacity(layers.len());
    for i in 0..img.width as usize * img.height as usize {
        order.clear();
        order.extend((0..layers.len()).filter(|&l| surfaces[l].covered(i)));
        order.sort_by(|&p, &q| {
            surfaces[p].depth[i]
                .total_cmp(&surfaces[q].depth[i])
                .then(p.cmp(&q))
        });
        for &l in &order {
            let c = layers[l].color.map(|v| f32::from(v) * surfaces[l].shade[i]);
            img.blend(i, c, layers[l].alpha.clamp(0.0, 1.0));
        }
    }
    for (l, s) in layers.iter().zip(&surfaces) {
        if let Some(c) = l.outline {
            draw_outline(&mut img, &s.depth, c);
        }
    }
    img
}

/// Whether pixel (x, y) of a `w × h` coverage is covered with an uncovered (or outside)
/// 4-neighbour.
pub fn is_edge(covered: impl Fn(usize) -> bool, w: usize, h: usize, x: usize, y: usize) -> bool {
    let i = y * w + x;
    covered(i)
        && (x == 0
            || y == 0
            || x + 1 == w
            || y + 1 == h
            || !covered(i - 1)
            || !covered(i + 1)
            || !covered(i - w)
            || !covered(i + w))
}

fn draw_outline(img: &mut Image, depth: &[f32], c: [u8; 3]) {
    let (w, h) = (img.width as usize, img.height as usize);
    for y in 0..h {
        for x in 0..w {
            if is_edge(|i| depth[i] > f32::NEG_INFINITY, w, h, x, y) {
                img.set(x as i64, y as i64, c);
            }
        }
    }
}

#[cfg(test)]
#[path = "shade_tests.rs"]
mod tests;
