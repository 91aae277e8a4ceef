//! Per-pixel ray casting of one camera view: masks of both arches and a shaded video frame.
//!
//! Work is confined to a region of interest: the conservative pixel box of every surface that
//! can show teeth, tongue or the mouth opening (box corners projected with this crate's own
//! camera model, plus a margin). Inside it every pixel centre gets a ray; pixels whose label
//! differs from a 4-neighbour's are re-sampled (adaptive supersampling: 3×3 next to teeth, 2×2
//! elsewhere), which sets both the anti-aliased colour and the mask coverage (teeth where most
//! samples are teeth).
//! Outside it only smooth skin and background remain, so the video is shaded on a 4-pixel grid
//! and interpolated bilinearly.

use crate::bvh::Aabb;
use crate::cameras::SimCamera;
use crate::scene::{Hit, Label, Occluders, Placement, Scene};
use glam::DVec3;
use jawkit_geometry::Pose;

/// Light sources and how much of the exposure they were on.
#[derive(Clone, Debug)]
pub struct Lights {
    /// Positions of the diffuse lamps (world, mm).
    pub positions: Vec<DVec3>,
    /// Fraction of the exposure with the lamps on (1 = lit, 0 = the flash's dark phase).
    pub level: f64,
    /// Exposure gain of this camera.
    pub gain: f64,
}

/// One rendered view.
#[derive(Clone, Debug, Default)]
pub struct View {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGB per pixel, row-major (empty when no video was asked for).
    pub rgb: Vec<[f32; 3]>,
    /// Upper teeth mask, row-major.
    pub upper: Vec<bool>,
    /// Lower teeth mask, row-major.
    pub lower: Vec<bool>,
    /// Region of interest `(x0, y0, x1, y1)` (exclusive ends) that was ray cast per pixel.
    pub roi: (u32, u32, u32, u32),
    /// Number of rays cast (for measurements).
    pub rays: usize,
}

/// Samples per axis on pixels at a teeth edge (3×3: the mask takes the majority of 9).
const SUB: usize = 3;

/// Conservative pixel region that can contain teeth, tongue or the mouth opening.
pub fn region_of_interest(
    scene: &Scene,
    cam: &SimCamera,
    place: &Placement,
) -> (u32, u32, u32, u32) {
    let (ub, lb) = scene.teeth_bounds();
    let (uo, lo) = scene.tissue.opening_bounds(&place.tissue);
    let boxes: [(Aabb, &Pose); 4] = [
        (ub, &place.upper),
        (uo, &place.upper),
        (lb, &place.lower),
        (lo, &place.lower),
    ];
    let (mut x0, mut y0, mut x1, mut y1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    let (w, h) = (cam.camera.width as f64, cam.camera.height as f64);
    for (b, pose) in boxes {
        // Pad the box: projected corners bound a pinhole image of the box; the padding and the
        // pixel margin below absorb the (mild) curvature that lens distortion adds.
        let pad = DVec3::splat(2.0);
        let padded = Aabb {
            min: b.min - pad,
            max: b.max + pad,
        };
        for c in padded.corners() {
            match cam.pixel_of(pose.transform_point(c)) {
                Some(p) if p.is_finite() => {
                    x0 = x0.min(p.x);
                    y0 = y0.min(p.y);
                    x1 = x1.max(p.x);
                    y1 = y1.max(p.y);
                }
                _ => return (0, 0, cam.camera.width, cam.camera.height),
            }
        }
    }
    let m = 4.0 + 0.01 * w;
    let clamp = |v: f64, hi: f64| v.clamp(0.0, hi) as u32;
    (
        clamp((x0 - m).floor(), w),
        clamp((y0 - m).floor(), h),
        clamp((x1 + m).ceil() + 1.0, w),
        clamp((y1 + m).ceil() + 1.0, h),
    )
}

fn albedo(label: Label) -> DVec3 {
    match label {
        Label::Upper | Label::Lower => DVec3::new(0.86, 0.82, 0.72),
        Label::Lip => DVec3::new(0.62, 0.27, 0.28),
        Label::Skin => DVec3::new(0.80, 0.58, 0.47),
        Label::Cavity => DVec3::new(0.30, 0.07, 0.07),
        Label::Tongue => DVec3::new(0.76, 0.36, 0.40),
        Label::Background => DVec3::new(0.32, 0.34, 0.37),
    }
}

/// Linear RGB radiance of a hit seen along `d` from `o`.
pub fn shade(hit: &Hit, o: DVec3, d: DVec3, lights: &Lights) -> DVec3 {
    let a = albedo(hit.label);
    if hit.label == Label::Background || !hit.t.is_finite() {
        let lit = a * (0.8 + 0.2 * (-d.y).clamp(-1.0, 1.0));
        return lights.gain * (lights.level * lit + (1.0 - lights.level) * 0.03 * lit);
    }
    let p = o + hit.t * d;
    let n = hit.normal;
    let mut diffuse = 0.12;
    let mut spec = 0.0;
    for &lp in &lights.positions {
        let l = (lp - p).normalize();
        diffuse += 0.42 * n.dot(l).max(0.0);
        if matches!(
            hit.label,
            Label::Upper | Label::Lower | Label::Tongue | Label::Lip
        ) {
            let hv = (l - d).normalize();
            let k = if hit.label == Label::Tongue || hit.label == Label::Lip {
                0.08
            } else {
                0.22
            };
            spec += k * n.dot(hv).max(0.0).powi(30);
        }
    }
    let interior = (-hit.depth / 38.0).exp().clamp(0.15, 1.0);
    let lit = (a * diffuse + DVec3::splat(spec)) * interior;
    lights.gain * (lights.level * lit + (1.0 - lights.level) * 0.03 * lit)
}

/// Renders one view. `video` asks for the shaded image; masks are always made.
pub fn render_view(
    scene: &Scene,
    cam: &SimCamera,
    place: &Placement,
    lights: &Lights,
    video: bool,
    occ: Occluders,
) -> View {
    let (w, h) = (cam.camera.width as usize, cam.camera.height as usize);
    let roi = region_of_interest(scene, cam, place);
    let mut view = View {
        width: cam.camera.width,
        height: cam.camera.height,
        roi,
        ..Default::default()
    };
    view.upper = vec![false; w * h];
    view.lower = vec![false; w * h];
    let sampler = Sampler {
        scene,
        cam,
        place,
        inv: (place.upper.inverse(), place.lower.inverse()),
        lights,
        video,
        occ,
    };
    if video {
        view.rgb = vec![[0.0; 3]; w * h];
        view.rays += shade_outside(&sampler, &mut view);
    }
    view.rays += render_region(&sampler, &mut view);
    view
}

/// Casts the rays of one view: label and (for video) colour of the first surface.
struct Sampler<'a> {
    scene: &'a Scene,
    cam: &'a SimCamera,
    place: &'a Placement,
    /// T_upper_from_world and T_lower_from_world.
    inv: (Pose, Pose),
    lights: &'a Lights,
    video: bool,
    occ: Occluders,
}

impl Sampler<'_> {
    /// Label and colour (zero without video) through the pixel position `(px, py)`.
    #[inline]
    fn sample(&self, px: f64, py: f64) -> (Label, DVec3) {
        let (o, d) = self.cam.pixel_ray(px, py);
        let hit = self.scene.trace(self.place, &self.inv, o, d, self.occ);
        let c = if self.video {
            shade(&hit, o, d, self.lights)
        } else {
            DVec3::ZERO
        };
        (hit.label, c)
    }
}

/// Shades the video outside the region of interest: a coarse grid (nodes at multiples of 4
/// px plus the last pixel) interpolated bilinearly, except in cells that a silhouette (face
/// outline) crosses, whose pixels are shaded themselves. Returns the rays cast.
fn shade_outside(sampler: &Sampler, view: &mut View) -> usize {
    const STEP: usize = 4;
    let (w, h) = (view.width as usize, view.height as usize);
    let (x0, y0, x1, y1) = (
        view.roi.0 as usize,
        view.roi.1 as usize,
        view.roi.2 as usize,
        view.roi.3 as usize,
    );
    let mut rays = 0;
    let gx: Vec<usize> = (0..w).step_by(STEP).chain(std::iter::once(w - 1)).collect();
    let gy: Vec<usize> = (0..h).step_by(STEP).chain(std::iter::once(h - 1)).collect();
    let mut grid = vec![DVec3::ZERO; gx.len() * gy.len()];
    let mut grid_label = vec![Label::Background; gx.len() * gy.len()];
    for (j, &py) in gy.iter().enumerate() {
        for (i, &px) in gx.iter().enumerate() {
            let (l, c) = sampler.sample(px as f64, py as f64);
            grid[j * gx.len() + i] = c;
            grid_label[j * gx.len() + i] = l;
            rays += 1;
        }
    }
    for y in 0..h {
        let j = (y / STEP).min(gy.len() - 2);
        let fy = (y - gy[j]) as f64 / (gy[j + 1] - gy[j]).max(1) as f64;
        for x in 0..w {
            if (x0..x1).contains(&x) && (y0..y1).contains(&y) {
                continue;
            }
            let i = (x / STEP).min(gx.len() - 2);
            let gl = |ii: usize, jj: usize| grid_label[jj * gx.len() + ii];
            let l = gl(i, j);
            if gl(i + 1, j) != l || gl(i, j + 1) != l || gl(i + 1, j + 1) != l {
                // A silhouette (face outline) crosses this cell: shade the pixel itself.
                let c = sampler.sample(x as f64, y as f64).1;
                rays += 1;
                view.rgb[y * w + x] = [c.x as f32, c.y as f32, c.z as f32];
                continue;
            }
            let fx = (x - gx[i]) as f64 / (gx[i + 1] - gx[i]).max(1) as f64;
            let g = |ii: usize, jj: usize| grid[jj * gx.len() + ii];
            let c = (g(i, j) * (1.0 - fx) + g(i + 1, j) * fx) * (1.0 - fy)
                + (g(i, j + 1) * (1.0 - fx) + g(i + 1, j + 1) * fx) * fy;
            view.rgb[y * w + x] = [c.x as f32, c.y as f32, c.z as f32];
        }
    }
    rays
}

/// Ray casts every pixel of the region of interest, then supersamples the pixels whose label
/// differs from a 4-neighbour's ([`SUB`]×[`SUB`] next to teeth, 2×2 elsewhere in the video):
/// masks and (for video) colours. Returns the rays cast.
fn render_region(sampler: &Sampler, view: &mut View) -> usize {
    let (x0, y0, x1, y1) = (
        view.roi.0 as usize,
        view.roi.1 as usize,
        view.roi.2 as usize,
        view.roi.3 as usize,
    );
    if x1 <= x0 || y1 <= y0 {
        return 0;
    }
    let video = sampler.video;
    let w = view.width as usize;
    let rw = x1 - x0;
    let rh = y1 - y0;
    let mut labels = vec![Label::Background; rw * rh];
    let mut colours = vec![DVec3::ZERO; if video { rw * rh } else { 0 }];
    for y in 0..rh {
        for x in 0..rw {
            let (l, c) = sampler.sample((x0 + x) as f64, (y0 + y) as f64);
            labels[y * rw + x] = l;
            if video {
                colours[y * rw + x] = c;
            }
        }
    }
    let mut rays = rw * rh;
    for y in 0..rh {
        for x in 0..rw {
            let l = labels[y * rw + x];
            let edge = (x > 0 && labels[y * rw + x - 1] != l)
                || (x + 1 < rw && labels[y * rw + x + 1] != l)
                || (y > 0 && labels[(y - 1) * rw + x] != l)
                || (y + 1 < rh && labels[(y + 1) * rw + x] != l);
            let idx = (y0 + y) * w + x0 + x;
            if !edge {
                view.upper[idx] = l == Label::Upper;
                view.lower[idx] = l == Label::Lower;
                if video {
                    let c = colours[y * rw + x];
                    view.rgb[idx] = [c.x as f32, c.y as f32, c.z as f32];
                }
                continue;
            }
            // Edges that touch teeth decide mask pixels: 3×3 samples. Other edges (lip,
            // skin, tongue) only need anti-aliasing in the video: 2×2, or none for masks.
            let teeth = |l: Label| matches!(l, Label::Upper | Label::Lower);
            let near_teeth = teeth(l)
                || (x > 0 && teeth(labels[y * rw + x - 1]))
                || (x + 1 < rw && teeth(labels[y * rw + x + 1]))
                || (y > 0 && teeth(labels[(y - 1) * rw + x]))
                || (y + 1 < rh && teeth(labels[(y + 1) * rw + x]));
            let sub = if near_teeth {
                SUB
            } else if video {
                2
            } else {
                view.upper[idx] = false;
                view.lower[idx] = false;
                continue;
            };
            rays += supersample(sampler, view, idx, ((x0 + x) as f64, (y0 + y) as f64), sub);
        }
    }
    rays
}

/// Sets pixel `idx` at `(px, py)` from `sub`×`sub` samples: teeth in the masks where more
/// than half the samples are, the mean colour in the video. Returns the rays cast.
fn supersample(
    sampler: &Sampler,
    view: &mut View,
    idx: usize,
    (px, py): (f64, f64),
    sub: usize,
) -> usize {
    let (mut nu, mut nl, mut acc) = (0, 0, DVec3::ZERO);
    for sy in 0..sub {
        for sx in 0..sub {
            let qx = px + (sx as f64 + 0.5) / sub as f64 - 0.5;
            let qy = py + (sy as f64 + 0.5) / sub as f64 - 0.5;
            let (sl, c) = sampler.sample(qx, qy);
            nu += (sl == Label::Upper) as usize;
            nl += (sl == Label::Lower) as usize;
            acc += c;
        }
    }
    view.upper[idx] = 2 * nu > sub * sub;
    view.lower[idx] = 2 * nl > sub * sub;
    if sampler.video {
        let c = acc / (sub * sub) as f64;
        view.rgb[idx] = [c.x as f32, c.y as f32, c.z as f32];
    }
    sub * sub
}
