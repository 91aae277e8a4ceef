//! The fast optimiser: Gauss–Newton on a smooth version of the paper's energy, as region-based
//! trackers do, in a region of interest around the projected model.
//!
//! Per camera and iteration the model is rasterised once (front-most triangle per pixel), and
//! two one-sided terms, the smooth counterparts of E_SP and E_BND, give residuals:
//!
//! - every mask pixel `p` that the model does not cover pulls the nearest covered pixel `q`
//!   (exact Euclidean feature transform of the silhouette) towards it: residual
//!   `|q − p| − ½` (the distance from `p` to the silhouette's edge) along `n = (q − p)/|q − p|`;
//! - every boundary-of-interest pixel `b` outside the mask is pulled towards the nearest mask
//!   pixel `m` (feature transform of the mask, once per frame), weighted λ.
//!
//! Over-coverage (model contour outside the mask) is penalised with a robust weight, and
//! only where nothing explains it:
//!
//! - **the other jaw** ([`OtherJaw`], at its latest pose in the frame, rendered with depth):
//!   model points behind it are hidden, so neither their over-coverage nor their boundary of
//!   interest counts (the lower incisal edges behind the upper incisors, overbite);
//! - **the lip** ([`crate::JawModel::lip_side`]): a model pixel outside the mask whose way
//!   out of the mask points to the lip's side (away from the other jaw, along the occlusal
//!   normal) may lie under the lip; only those on the occlusal side count. This is how the
//!   masks are made (a jaw's mask is where its teeth are the first surface seen, lips and
//!   cheeks come from beyond the teeth, the other jaw may be in front), and it removes the
//!   paper energy's bias on such masks: covering more of the mask is free there, so the model
//!   swells into the mask noise, and a boundary of interest under the lip drags it down.
//!
//! A third term draws a model that lies far from its mask (fast motion) in
//! ([`FastParams::attraction_weight`]), and an optional motion prior holds a jaw the masks do
//! not see ([`FastParams::prior_weight`]). Each residual's
//! Jacobian is analytic: the camera's projection Jacobian (distortion included) at the 3D
//! centre of the triangle seen at the pixel, times the rigid motion's. Residuals are weighted
//! `1/max(d, 1)` (iteratively reweighted least squares), so that the cost grows like the area
//! between the contours, as the paper's pixel counts do, and a far blob does not dominate.
//! The step is Levenberg-damped; the iteration stops when the step is below the thresholds,
//! and the pose of lowest smooth cost is kept.
//!
//! Where the first pass ends with the pose firmly fixed by the masks, a second pass
//! ([`Refine`]) starts from it without the boundary-of-interest term, with over-coverage on
//! the lip's side counted within a pixel of the mask and a flatter robust weight: terms that
//! hold a jaw the lips all but hide, but that bias it where its teeth show.

use anyhow::Result;
use glam::{DVec2, DVec3};
use jawkit_geometry::{Camera, Pose};
use jawkit_render::cpu::{Rect, mesh_spans_reversed, rasterise_ids};
use jawkit_render::{Mask, ProjectedMesh, project_mesh, project_mesh_with_depth};
use nalgebra::{Matrix6, Vector6};

use crate::edt::FeatureTransform;
use crate::energy::Evaluator;
use crate::euler::{perturb, perturb_rotvec};
use crate::paper::Outcome;
use crate::{JawModel, TrackCamera};

/// Settings of the fast optimiser.
#[derive(Clone, Debug, PartialEq)]
pub struct FastParams {
    /// At most this many Gauss–Newton steps.
    pub max_iterations: u32,
    /// Converged when the rotation step is below this (degrees) ...
    pub min_step_deg: f64,
    /// ... and the translation step below this (mm).
    pub min_step_mm: f64,
    /// A step is scaled down to at most this rotation (degrees) ...
    pub max_step_deg: f64,
    /// ... and this translation (mm).
    pub max_step_mm: f64,
    /// Margin around the projected model of the region of interest (px).
    pub roi_pad_px: u32,
    /// Margin around the mask of the region where the mask's feature transform is kept (px).
    pub mask_pad_px: u32,
    /// Levenberg damping, relative to the diagonal of the normal equations.
    pub damping: f64,
    /// Scale (px) of the robust weight of over-coverage near the mask boundary, from the
    /// first iteration to the last of the annealing (coarse to fine).
    pub robust_px: (f64, f64),
    /// Iterations over which the robust scale falls from `robust_px.0` to `robust_px.1`;
    /// after them the scale is fixed, the cost comparable from step to step, and the
    /// iteration stops as soon as a step does not lower it (the cheapest pose is kept) or the
    /// step is below the thresholds.
    pub anneal_iterations: u32,
    /// Weight of the over-coverage term relative to the under-coverage term (0: one-sided,
    /// as the paper's E_SP).
    pub over_coverage_weight: f64,
    /// Paper-energy evaluations of the final compass-search polish (0: none).
    pub polish_evaluations: u32,
    /// Initial polish steps: rotation (degrees) and translation (mm).
    pub polish_step: (f64, f64),
    /// Weight of the motion prior: the cost of moving the model 1 mm away from its start
    /// pose, in units of the data term's squared pixel residuals (0: none). It decides the pose
    /// where the masks do not (a jaw hidden by the lips); with a few hundred mask pixels the
    /// data term dominates.
    pub prior_weight: f64,
    /// Keep the start pose where the paper energy ends higher than it started (the smooth
    /// energy's optimum is trusted less than the paper's energy).
    pub paper_safeguard: bool,
    /// Weight of the attraction of uncovered mask pixels further than
    /// [`ATTRACT_MIN_PX`] from the silhouette (0: none): each pulls the nearest covered pixel's
    /// model point towards it, so that a model far from its mask (fast motion) is drawn in.
    pub attraction_weight: f64,
    /// Also start from the previous pose (not only from the constant-velocity prediction)
    /// and keep the lower paper energy: for jerky motion, where the prediction overshoots.
    pub also_from_previous: bool,
    /// Over-coverage on the lip's side within this distance (px) of the mask still counts
    /// (negative: none does). The lip explains a model that reaches far under it, but within
    /// the mask noise of the boundary the mask's edge is the teeth's own: without the band the
    /// one-sided term lets the model follow every outward excursion of the noise, a bias
    /// towards the lip.
    pub lip_band_px: f64,
    /// The boundary-of-interest term's weight, times the energy's λ (1: the paper's balance).
    pub boi_weight: f64,
    /// A second Gauss–Newton pass with other terms from the fit that the tracker keeps, after
    /// its lost check and restarts ([`refine`]; none: no second pass).
    pub refine: Option<Refine>,
}

/// The second pass ([`refine`]): the same Gauss–Newton iteration from the fit that the
/// tracker keeps, with the terms that are least biased where the masks fix the pose firmly,
/// run only there.
///
/// The boundary-of-interest term holds a jaw that the lips all but cover (tracking actor-a
/// without it loses the lower jaw), but where the teeth show it biases the fit: the roof of
/// the front teeth lies where the tongue, the lips and the other jaw hide it, and the term
/// drags it into the mask. Started at the true poses without the motion prior (actor-a, 833
/// frames, `relative_mm` median / p95 smoothed), the first pass ends 0.391 / 2.28 mm off, a
/// pass without the term, with the lip band and the flatter robust weight 0.326 / 1.03 mm.
/// The tracker runs it after the first pass, from that pass' fit (the chain of starts stays
/// the first pass', [`crate::Seed`]): on actor-a's 833 frames the tracked median falls from
/// 0.490 to 0.431 mm (12 iterations with annealing: 0.417, but twice the time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refine {
    /// [`FastParams::boi_weight`] of the second pass.
    pub boi_weight: f64,
    /// [`FastParams::lip_band_px`] of the second pass.
    pub lip_band_px: f64,
    /// [`FastParams::robust_px`] of the second pass.
    pub robust_px: (f64, f64),
    /// [`FastParams::anneal_iterations`] of the second pass.
    pub anneal_iterations: u32,
    /// [`FastParams::max_iterations`] of the second pass.
    pub max_iterations: u32,
    /// The second pass runs where the first pass' weakest curvature
    /// ([`weakest_curvature`]) is at least this: where the masks fix the pose. On actor-a
    /// it is 130–1,800 where the teeth show and under 10 where the lips leave a sliver.
    pub min_curvature: f64,
}

impl Default for Refine {
    fn default() -> Self {
        Refine {
            boi_weight: 0.0,
            lip_band_px: 1.0,
            robust_px: (3.0, 3.0),
            anneal_iterations: 1,
            max_iterations: 3,
            min_curvature: 50.0,
        }
    }
}

impl Refine {
    /// `p` with this pass' terms, and no further pass.
    fn params(&self, p: &FastParams) -> FastParams {
        FastParams {
            boi_weight: self.boi_weight,
            lip_band_px: self.lip_band_px,
            robust_px: self.robust_px,
            anneal_iterations: self.anneal_iterations,
            max_iterations: self.max_iterations,
            refine: None,
            ..p.clone()
        }
    }
}

impl Default for FastParams {
    fn default() -> Self {
        FastParams {
            max_iterations: 12,
            min_step_deg: 0.003,
            min_step_mm: 0.003,
            max_step_deg: 3.0,
            max_step_mm: 3.0,
            roi_pad_px: 4,
            mask_pad_px: 32,
            damping: 1e-3,
            robust_px: (4.0, 1.5),
            anneal_iterations: 3,
            over_coverage_weight: 1.0,
            polish_evaluations: 0,
            polish_step: (0.05, 0.05),
            prior_weight: 2.0,
            paper_safeguard: false,
            attraction_weight: 1.0,
            also_from_previous: false,
            lip_band_px: -1.0,
            boi_weight: 1.0,
            refine: Some(Refine::default()),
        }
    }
}

/// One camera's mask with what the fast optimiser derives from it once per frame.
#[derive(Clone)]
pub struct PreparedView<'a> {
    camera: &'a TrackCamera,
    mask: &'a Mask,
    /// The mask's bounding box (`None` for an empty mask).
    mask_box: Option<Rect>,
    /// The mask's signed distance around the mask.
    sdt: SignedDistance,
    /// The signed distance of the mask united with the occluder mask (the other jaw's teeth,
    /// which may hide this jaw's boundary of interest): where the boundary of interest may be.
    boi_sdt: SignedDistance,
    /// The other jaw's model rendered with depth (where given): model points behind it are
    /// hidden, so neither their over-coverage nor their boundary of interest counts.
    occluder_depth: Option<DepthBuffer>,
}

/// The other jaw at its current pose: an occluder of this jaw, by depth.
#[derive(Clone, Copy)]
pub struct OtherJaw<'a> {
    /// The other jaw's model.
    pub model: &'a JawModel,
    /// Its pose (`T_world_from_mesh`), e.g. its previous estimate in this frame.
    pub pose: Pose,
}

/// The views seen through `cameras` instead (matched by name; a view whose camera is not
/// among them keeps its own), e.g. the cameras at their exposures
/// ([`crate::exposed_cameras`]). What the views derive from the masks is kept, and so is the
/// other jaw's depth as the first cameras saw it, at the synchronised time: the other jaw's
/// own motion is not known here. For the lower jaw that is close (its occluder, the upper
/// teeth, barely moves within a frame); for the upper jaw the lower one, its occluder, is off
/// by its motion over the camera's offset.
pub fn exposed_views<'b>(
    views: Vec<PreparedView<'b>>,
    cameras: &'b [TrackCamera],
) -> Vec<PreparedView<'b>> {
    views
        .into_iter()
        .map(|v| PreparedView {
            camera: cameras
                .iter()
                .find(|c| c.name == v.camera.name)
                .unwrap_or(v.camera),
            ..v
        })
        .collect()
}

/// The camera depth of the front-most surface of a mesh per pixel of a region (infinite where
/// it covers nothing); a triangle's depth is its vertices' mean, as [`rasterise_ids`] takes.
///
/// [`rasterise_ids`]: jawkit_render::cpu::rasterise_ids
#[derive(Clone)]
pub struct DepthBuffer {
    rect: Rect,
    depth: Vec<f32>,
}

impl DepthBuffer {
    /// `mesh` at `pose` seen by `camera`, over `rect`.
    pub fn new(mesh: &jawkit_geometry::Mesh, pose: &Pose, camera: &Camera, rect: Rect) -> Self {
        let (pm, vdepth) = project_mesh_with_depth(mesh, pose, camera);
        let ids = rasterise_ids(&pm, &vdepth, rect);
        let w = rect.width() as usize;
        let mut depth = vec![f32::INFINITY; w * rect.height() as usize];
        for y in rect.y0..rect.y1 {
            for x in rect.x0..rect.x1 {
                if let Some(t) = ids.get(i64::from(x), i64::from(y)) {
                    let tri = pm.triangles[t as usize];
                    let z = tri.iter().map(|&v| vdepth[v as usize]).sum::<f32>() / 3.0;
                    depth[(y - rect.y0) as usize * w + (x - rect.x0) as usize] = z;
                }
            }
        }
        DepthBuffer { rect, depth }
    }

    /// The depth at the pixel nearest to image point `p` (infinite outside the region).
    pub fn at(&self, p: DVec2) -> f32 {
        let (x, y) = (p.x.round(), p.y.round());
        let r = &self.rect;
        if !(x >= f64::from(r.x0) && y >= f64::from(r.y0))
            || x >= f64::from(r.x1)
            || y >= f64::from(r.y1)
        {
            return f32::INFINITY;
        }
        let w = r.width() as usize;
        self.depth[(y as u32 - r.y0) as usize * w + (x as u32 - r.x0) as usize]
    }
}

/// The frame's views, prepared. `occluders[c]` (empty: none) is the mask of what may hide
/// this jaw in camera `c` (the other jaw's teeth), in the order of the evaluator's cameras.
/// `other` (if given) is the other jaw at its current pose: it hides this jaw by depth (see
/// [`PreparedView`]), and then `occluders` should be empty.
pub fn prepare<'a>(
    eval: &Evaluator<'a>,
    occluders: &[Option<&Mask>],
    other: Option<&OtherJaw<'_>>,
    p: &FastParams,
) -> Vec<PreparedView<'a>> {
    eval.views()
        .iter()
        .map(|&(camera, mask)| {
            let occluder = eval
                .camera_index(camera)
                .and_then(|c| occluders.get(c).copied().flatten())
                .filter(|o| (o.width, o.height) == (mask.width, mask.height));
            let mask_box = mask_bounds(mask);
            let region = mask_box
                .map(|b| pad(b, p.mask_pad_px, mask.width, mask.height))
                .unwrap_or(Rect {
                    x0: 0,
                    y0: 0,
                    x1: 0,
                    y1: 0,
                });
            let sdt = SignedDistance::new(mask, region);
            let boi_sdt = match occluder {
                Some(o) => SignedDistance::of(region, |x, y| {
                    let (x, y) = (i64::from(x), i64::from(y));
                    mask.get(x, y) || o.get(x, y)
                }),
                None => sdt.clone(),
            };
            // Only where the signed distances reach does hiding matter.
            let occluder_depth =
                other.map(|o| DepthBuffer::new(&o.model.mesh, &o.pose, &camera.camera, region));
            PreparedView {
                camera,
                mask,
                mask_box,
                sdt,
                boi_sdt,
                occluder_depth,
            }
        })
        .collect()
}

/// The signed distance of a mask's boundary at pixel centres (negative inside, the boundary
/// half way between an inside and an outside centre), bilinear in between.
#[derive(Clone)]
pub struct SignedDistance {
    rect: Rect,
    values: Vec<f32>,
}

impl SignedDistance {
    /// The signed distance over `rect` (exact Euclidean, through two feature transforms).
    pub fn new(mask: &Mask, rect: Rect) -> SignedDistance {
        SignedDistance::of(rect, |x, y| mask.get(i64::from(x), i64::from(y)))
    }

    /// The signed distance over `rect` of the pixels where `inside(x, y)` holds (image
    /// coordinates; only pixels of `rect` are asked), e.g. a union of two masks without
    /// building it over the whole image.
    pub fn of(rect: Rect, inside: impl Fn(u32, u32) -> bool) -> SignedDistance {
        let to_mask = FeatureTransform::new(rect, &inside);
        let to_rest = FeatureTransform::new(rect, |x, y| !inside(x, y));
        let far = (rect.width() + rect.height()) as f32;
        let dist = |s: Option<(u32, u32)>, x: u32, y: u32| match s {
            Some((sx, sy)) => {
                ((sx as f32 - x as f32).powi(2) + (sy as f32 - y as f32).powi(2)).sqrt() - 0.5
            }
            None => far,
        };
        let mut values = Vec::with_capacity(rect.width() as usize * rect.height() as usize);
        for y in rect.y0..rect.y1 {
            for x in rect.x0..rect.x1 {
                values.push(if inside(x, y) {
                    -dist(to_rest.nearest(x, y), x, y)
                } else {
                    dist(to_mask.nearest(x, y), x, y)
                });
            }
        }
        SignedDistance { rect, values }
    }

    /// The bilinear value and gradient at image point `p`; `None` outside the region.
    pub fn sample(&self, p: DVec2) -> Option<(f64, DVec2)> {
        let r = &self.rect;
        let (fx, fy) = (p.x - f64::from(r.x0), p.y - f64::from(r.y0));
        let (w, h) = (r.width() as usize, r.height() as usize);
        if !(fx >= 0.0 && fy >= 0.0) || fx + 1.0 >= w as f64 || fy + 1.0 >= h as f64 {
            return None;
        }
        let (x0, y0) = (fx as usize, fy as usize);
        let (ax, ay) = (fx - x0 as f64, fy - y0 as f64);
        let v = |x: usize, y: usize| f64::from(self.values[y * w + x]);
        let (v00, v10, v01, v11) = (v(x0, y0), v(x0 + 1, y0), v(x0, y0 + 1), v(x0 + 1, y0 + 1));
        let top = v00 + ax * (v10 - v00);
        let bottom = v01 + ax * (v11 - v01);
        let value = top + ay * (bottom - top);
        let gx = (1.0 - ay) * (v10 - v00) + ay * (v11 - v01);
        let gy = bottom - top;
        Some((value, DVec2::new(gx, gy)))
    }
}

/// Runs the fast optimiser from `start`; `views` from [`prepare`] on the same evaluator.
pub fn optimise(
    eval: &Evaluator<'_>,
    views: &[PreparedView<'_>],
    start: &Pose,
    p: &FastParams,
) -> Result<Outcome> {
    let (pose, iterations, curvature) = gauss_newton(eval, views, start, p);
    let mut pose = pose;
    let mut energy = eval.energy(&pose)?;
    // A safeguard: the smooth energy only stands in for the paper's; where the paper energy
    // ends higher than it started, the start is kept.
    if p.paper_safeguard {
        let at_start = eval.energy(start)?;
        if at_start.energy < energy.energy {
            (pose, energy) = (*start, at_start);
        }
    }
    if p.polish_evaluations > 0 {
        (pose, energy) = polish(eval, pose, energy, p)?;
    }
    Ok(Outcome {
        pose,
        energy,
        iterations,
        curvature: Some(curvature),
    })
}

/// The second pass ([`FastParams::refine`]) from a first pass' outcome `first`, where that
/// one's curvature reaches [`Refine::min_curvature`]; otherwise (or without a second pass)
/// `first` itself. Iterations add up; the curvature stays the first pass' (what the gate
/// read).
pub fn refine(
    eval: &Evaluator<'_>,
    views: &[PreparedView<'_>],
    first: Outcome,
    p: &FastParams,
) -> Result<Outcome> {
    let Some(r) = second_pass(&first, p) else {
        return Ok(first);
    };
    let (pose, more, _) = gauss_newton(eval, views, &first.pose, &r.params(p));
    Ok(Outcome {
        pose,
        energy: eval.energy(&pose)?,
        iterations: first.iterations + more,
        curvature: first.curvature,
    })
}

/// The second pass' settings where it runs from `first`: where `p` has one and the first
/// pass' curvature reaches its [`Refine::min_curvature`] (the masks fix the pose firmly).
pub fn second_pass(first: &Outcome, p: &FastParams) -> Option<Refine> {
    p.refine
        .filter(|r| first.curvature.is_some_and(|c| c >= r.min_curvature))
}

/// The Gauss–Newton iteration from `start`: while the robust scale anneals every step is
/// taken; then the cheapest pose is kept, and the iteration ends at the first step that does
/// not lower the cost, at a step below the thresholds, or after `max_iterations`. Returns the
/// pose, the iterations run and the masks' weakest curvature there ([`weakest_curvature`] of
/// the normal equations set up at the returned pose, or at the last pose where none was kept).
fn gauss_newton(
    eval: &Evaluator<'_>,
    views: &[PreparedView<'_>],
    start: &Pose,
    p: &FastParams,
) -> (Pose, u32, f64) {
    let deg = std::f64::consts::PI / 180.0;
    let radius = rms_radius(eval.jaw());
    let mut pose = *start;
    let mut best: Option<(f64, Pose, Matrix6<f64>)> = None;
    let mut data = Matrix6::zeros();
    let mut iterations = 0;
    while iterations < p.max_iterations {
        iterations += 1;
        let sigma = robust_scale(p, iterations);
        let normal = normal_at(eval, views, &pose, start, sigma, p, radius);
        data = normal.data;
        if iterations > p.anneal_iterations {
            if best.is_some_and(|(cost, _, _)| normal.cost >= cost) {
                break;
            }
            best = Some((normal.cost, pose, data));
        }
        let Some((omega, t)) = normal.solve(p.damping) else {
            break;
        };
        if omega.length() < p.min_step_deg * deg && t.length() < p.min_step_mm {
            break;
        }
        let scale = (p.max_step_deg * deg / omega.length())
            .min(p.max_step_mm / t.length())
            .min(1.0);
        let centre = pose.transform_point(eval.jaw().centroid);
        pose = perturb_rotvec(&pose, centre, omega * scale, t * scale);
    }
    let (pose, data) = best.map_or((pose, data), |(_, b, d)| (b, d));
    (pose, iterations, weakest_curvature(&data, radius))
}

/// The smallest eigenvalue of normal equations `h` in `(ω, t)` about the centroid, rescaled
/// to model motion: the rotation by `radius` (the model's RMS radius), so that a unit step in
/// any direction moves the vertices by about 1 mm RMS. It is the curvature of the data cost
/// (squared-pixel units) along the motion the masks constrain least, per mm² of that motion,
/// comparable with [`FastParams::prior_weight`] (the prior's curvature in the same units).
pub fn weakest_curvature(h: &Matrix6<f64>, radius: f64) -> f64 {
    let d = |i: usize| if i < 3 { 1.0 / radius } else { 1.0 };
    Matrix6::from_fn(|i, j| h[(i, j)] * d(i) * d(j))
        .symmetric_eigen()
        .eigenvalues
        .min()
}

/// The robust scale (px) of iteration `i` (from 1): `robust_px.0` falling linearly to
/// `robust_px.1` at iteration `anneal_iterations`, then fixed.
fn robust_scale(p: &FastParams, i: u32) -> f64 {
    let (from, to) = p.robust_px;
    if p.anneal_iterations <= 1 {
        return to;
    }
    let f = f64::from(i.min(p.anneal_iterations) - 1) / f64::from(p.anneal_iterations - 1);
    from + (to - from) * f
}

/// The normal equations of every view at `pose`, plus the motion prior towards `start`.
fn normal_at(
    eval: &Evaluator<'_>,
    views: &[PreparedView<'_>],
    pose: &Pose,
    start: &Pose,
    sigma: f64,
    p: &FastParams,
    radius: f64,
) -> Normal {
    let jaw = eval.jaw();
    let centre = pose.transform_point(jaw.centroid);
    let mut normal = Normal::default();
    let terms = Terms {
        roi_pad: p.roi_pad_px,
        sigma,
        over: p.over_coverage_weight,
        attract: p.attraction_weight,
        boi: eval.lambda() * p.boi_weight,
        lip_band: p.lip_band_px,
    };
    for v in views {
        accumulate_view(v, jaw, pose, centre, &terms, &mut normal);
    }
    normal.data = normal.h;
    if p.prior_weight > 0.0 {
        normal.add_prior(pose, start, jaw.centroid, p.prior_weight, radius);
    }
    normal
}

/// A compass search on the paper energy: each of the six parameters ±step, the step halved
/// when nothing improves, until the evaluation budget is spent.
fn polish(
    eval: &Evaluator<'_>,
    pose: Pose,
    energy: crate::Energy,
    p: &FastParams,
) -> Result<(Pose, crate::Energy)> {
    let centre = pose.transform_point(eval.jaw().centroid);
    let deg = std::f64::consts::PI / 180.0;
    let mut steps = [p.polish_step.0 * deg, p.polish_step.1];
    let mut best = (energy, [0.0; 6]);
    let mut spent = 0;
    while spent < p.polish_evaluations {
        let mut moved = false;
        for k in 0..12 {
            if spent >= p.polish_evaluations {
                break;
            }
            let mut x = best.1;
            x[k / 2] += if k % 2 == 0 { 1.0 } else { -1.0 } * steps[k / 6];
            let e = eval.energy(&perturb(&pose, centre, &x))?;
            spent += 1;
            if e.energy < best.0.energy {
                best = (e, x);
                moved = true;
            }
        }
        if !moved {
            steps = steps.map(|s| s * 0.5);
        }
    }
    Ok((perturb(&pose, centre, &best.1), best.0))
}

/// The Gauss–Newton normal equations in `(ω, t)` and the cost `Σ w r²`.
#[derive(Default)]
struct Normal {
    h: Matrix6<f64>,
    /// `h` before the motion prior: the masks' own constraint.
    data: Matrix6<f64>,
    g: Vector6<f64>,
    cost: f64,
    residuals: usize,
}

impl Normal {
    /// Adds the residual `r` along image direction `n` of world point `x` seen by `cam`.
    fn add(&mut self, cam: &Camera, x: DVec3, centre: DVec3, n: DVec2, r: f64, w: f64) {
        let Some((_, [du, dv])) = cam.project_with_jacobian(x) else {
            return;
        };
        let jn = du * n.x + dv * n.y;
        let rot = (x - centre).cross(jn);
        let row = Vector6::new(rot.x, rot.y, rot.z, jn.x, jn.y, jn.z);
        self.h += w * row * row.transpose();
        self.g += w * r * row;
        self.cost += w * r * r;
        self.residuals += 1;
    }

    /// Adds the motion prior `w (|Δt|² + r² |Δω|²)`: `Δt` the move of the model's centroid
    /// (mm) and `Δω` the rotation (rad) from `start` to `pose`, `r` the model's RMS radius.
    /// To first order a step `(ω, t)` about the centroid changes them by `(ω, t)`.
    fn add_prior(&mut self, pose: &Pose, start: &Pose, centroid: DVec3, w: f64, r: f64) {
        let dw = jawkit_geometry::se3::so3_log(pose.rotation * start.rotation.inverse());
        let dt = pose.transform_point(centroid) - start.transform_point(centroid);
        let wr = w * r * r;
        for i in 0..3 {
            self.h[(i, i)] += wr;
            self.h[(i + 3, i + 3)] += w;
            self.g[i] += wr * dw[i];
            self.g[i + 3] += w * dt[i];
        }
        self.cost += wr * dw.length_squared() + w * dt.length_squared();
        self.residuals += 1;
    }

    /// The damped Gauss–Newton step `(ω, t)`, or `None` without residuals.
    fn solve(&self, damping: f64) -> Option<(DVec3, DVec3)> {
        if self.residuals == 0 {
            return None;
        }
        let mut a = self.h;
        let trace = (0..6).map(|i| a[(i, i)]).sum::<f64>();
        for i in 0..6 {
            a[(i, i)] += damping * a[(i, i)] + 1e-9 * trace.max(1e-12);
        }
        let step = a.cholesky()?.solve(&(-self.g));
        Some((
            DVec3::new(step[0], step[1], step[2]),
            DVec3::new(step[3], step[4], step[5]),
        ))
    }
}

/// The residuals of one camera at `pose`, added to `normal`: the outer silhouette contour
/// where it lies inside the mask (E_SP's counterpart, pulled out to the mask's boundary) or
/// outside it unexplained (over-coverage), the boundary-of-interest triangles outside the mask
/// (E_BND's, pulled in), each by the mask's signed distance at its projection, and the
/// attraction of far uncovered mask pixels.
fn accumulate_view(
    v: &PreparedView<'_>,
    jaw: &JawModel,
    pose: &Pose,
    centre: DVec3,
    terms: &Terms,
    normal: &mut Normal,
) {
    let Terms {
        roi_pad,
        sigma,
        over,
        attract,
        boi,
        lip_band,
    } = *terms;
    let cam = &v.camera.camera;
    let pm = project_mesh(&jaw.mesh, pose, cam);
    let Some(roi) = region(&pm, v.mask_box, roi_pad, v.mask) else {
        return;
    };
    let cover = Coverage::new(&pm, roi);
    if attract > 0.0 {
        attract_uncovered(v, jaw, pose, centre, (&pm, &cover), attract, normal);
    }
    let px = |i: u32| {
        let [x, y] = pm.vertices[i as usize];
        DVec2::new(f64::from(x), f64::from(y))
    };
    let areas = jaw
        .mesh
        .triangles
        .iter()
        .map(|tri| {
            let [a, b, c] = tri.map(px);
            0.5 * (b - a).perp_dot(c - a)
        })
        .collect();
    let at = ViewAt {
        v,
        jaw,
        pose,
        centre,
        pm: &pm,
        areas,
        lip: jaw.lip_side.and_then(|l| {
            let l = pose.transform_vector(l);
            let (a, b) = (cam.project(centre)?, cam.project(centre + l)?);
            Some((b - a).normalize_or_zero())
        }),
        lip_band,
    };
    at.contour_terms(&|p| cover.covers(p), sigma, over, normal);
    if boi > 0.0 {
        at.boi_terms(boi, normal);
    }
}

/// The weights and scales of one iteration's residual terms.
#[derive(Clone, Copy)]
struct Terms {
    /// [`FastParams::roi_pad_px`].
    roi_pad: u32,
    /// The robust scale of over-coverage (px) at this iteration.
    sigma: f64,
    /// [`FastParams::over_coverage_weight`].
    over: f64,
    /// [`FastParams::attraction_weight`].
    attract: f64,
    /// The boundary-of-interest weight: λ × [`FastParams::boi_weight`].
    boi: f64,
    /// [`FastParams::lip_band_px`].
    lip_band: f64,
}

/// One camera's view of the jaw at the current pose: what the residual terms share.
struct ViewAt<'a, 'v> {
    v: &'a PreparedView<'v>,
    jaw: &'a JawModel,
    pose: &'a Pose,
    centre: DVec3,
    pm: &'a ProjectedMesh,
    /// Per mesh triangle, its signed image area (NaN if not projected).
    areas: Vec<f64>,
    /// The image direction of the lip side at the model's centre (unit; the direction varies
    /// little over the teeth).
    lip: Option<DVec2>,
    /// [`FastParams::lip_band_px`].
    lip_band: f64,
}

impl ViewAt<'_, '_> {
    fn px(&self, i: u32) -> DVec2 {
        let [x, y] = self.pm.vertices[i as usize];
        DVec2::new(f64::from(x), f64::from(y))
    }

    fn tri(&self, t: u32) -> [u32; 3] {
        self.jaw.mesh.triangles[t as usize]
    }

    /// The signed image area of mesh triangle `t` (NaN if not projected).
    fn area(&self, t: u32) -> f64 {
        self.areas[t as usize]
    }

    /// Whether a model pixel outside the mask whose distance grows along `grad` lies on the
    /// lip's side of the mask: then the lip explains it.
    fn lip_side(&self, grad: DVec2) -> bool {
        self.lip
            .is_some_and(|u| grad.normalize_or_zero().dot(u) > -LIP_COS)
    }

    /// Whether the model point `x` (world) seen at image point `q` lies behind the other jaw.
    fn hidden(&self, q: DVec2, x: DVec3) -> bool {
        let cam = &self.v.camera.camera;
        self.v.occluder_depth.as_ref().is_some_and(|d| {
            f64::from(d.at(q)) < cam.extrinsic.transform_point(x).z - OCCLUDER_MARGIN_MM
        })
    }

    /// The silhouette contour's samples: inside the mask always, outside (robustly, scale
    /// `sigma`, weight `over`) unless the other jaw or the lip explains it.
    fn contour_terms(
        &self,
        covered: &impl Fn(DVec2) -> bool,
        sigma: f64,
        over: f64,
        normal: &mut Normal,
    ) {
        let cam = &self.v.camera.camera;
        for e in &self.jaw.edges {
            let [t1, t2] = e.triangles;
            let (s1, s2) = (self.area(t1), self.area(t2));
            if !(s1.is_finite() && s2.is_finite()) || (t1 != t2 && (s1 > 0.0) == (s2 > 0.0)) {
                continue; // not a contour generator (or not projected)
            }
            let (a, b) = (self.px(e.vertices[0]), self.px(e.vertices[1]));
            let len = (b - a).length();
            if len < 1e-6 {
                continue;
            }
            let mid = (a + b) * 0.5;
            let third = self
                .tri(t1)
                .into_iter()
                .find(|&i| !e.vertices.contains(&i))
                .map(|i| self.px(i))
                .unwrap_or(mid);
            let mut n = (b - a).perp() / len;
            if n.dot(third - mid) > 0.0 {
                n = -n;
            }
            if covered(mid + n * 1.5) {
                continue; // an inner fold, hidden inside the silhouette
            }
            // Samples about a pixel apart along the edge, each standing for its length.
            let m3 = &self.jaw.mesh.positions;
            let (p0, p1) = (m3[e.vertices[0] as usize], m3[e.vertices[1] as usize]);
            let k = len.ceil().max(1.0);
            for i in 0..k as usize {
                let f = (i as f64 + 0.5) / k;
                let q = a + (b - a) * f;
                if covered(q + n * SILHOUETTE_OUT_PX) {
                    continue; // this part of the edge lies inside the silhouette
                }
                let Some((s, grad)) = self.v.sdt.sample(q) else {
                    continue;
                };
                let x = self.pose.transform_point(p0 + (p1 - p0) * f);
                if s > 0.0 && (self.hidden(q, x) || (self.lip_side(grad) && s > self.lip_band)) {
                    continue; // over-coverage behind the other jaw or the lip: explained
                }
                // Inside the mask: the mask extends beyond the model, always an error.
                // Outside: over-coverage, which occlusion explains when it is large; near the
                // mask's boundary it is a misalignment (Geman–McClure weight, scale `sigma`).
                let w = if s < 0.0 {
                    len / k / s.abs().max(0.5)
                } else {
                    let q = sigma * sigma + s * s;
                    over * len / k * sigma.powi(4) / (q * q) / s.max(0.5)
                };
                if w > 0.0 {
                    normal.add(cam, x, self.centre, grad, s, w);
                }
            }
        }
    }

    /// The boundary-of-interest samples outside the mask that nothing explains, weight λ.
    fn boi_terms(&self, lambda: f64, normal: &mut Normal) {
        let cam = &self.v.camera.camera;
        for (t, &boi) in self.jaw.mesh.boi.iter().enumerate() {
            let t = t as u32;
            if !boi {
                continue;
            }
            let area_px = self.area(t).abs();
            let k = (area_px / 2.0).sqrt().ceil().max(1.0) as usize;
            let [ia, ib, ic] = self.tri(t);
            let (a, b, c) = (self.px(ia), self.px(ib), self.px(ic));
            let m3 = &self.jaw.mesh.positions;
            let (pa, pb, pc) = (m3[ia as usize], m3[ib as usize], m3[ic as usize]);
            // The centroids of the k² sub-triangles of a k-fold subdivision, each area/k².
            for (u, w2) in subdivision_centroids(k) {
                let q = a + (b - a) * u + (c - a) * w2;
                let Some((s, grad)) = self.v.boi_sdt.sample(q) else {
                    continue;
                };
                let x = self
                    .pose
                    .transform_point(pa + (pb - pa) * u + (pc - pa) * w2);
                if s > 0.0 && !self.hidden(q, x) && !self.lip_side(grad) {
                    let w = lambda * area_px / (k * k) as f64 / s.max(0.5);
                    normal.add(cam, x, self.centre, grad, s, w);
                }
            }
        }
    }
}

/// A contour sample counts only where the pixel this far (px) outside it along the contour's
/// outward normal is uncovered: a scan's contour generators zig-zag in a band inside the
/// silhouette, and those inside it would pull the model outward (it would swell towards the
/// cameras). 0.5 px, the nearest pixel to the point just outside, is the least biased on clean
/// masks (`track_capture --clean true`).
const SILHOUETTE_OUT_PX: f64 = 0.5;

/// Uncovered mask pixels nearer than this (px) to the silhouette are left to the contour term.
pub const ATTRACT_MIN_PX: f64 = 1.5;

/// Adds, for every mask pixel `p` of the region that the model does not cover and that lies
/// at least [`ATTRACT_MIN_PX`] from it, the residual `|q − p| − ½` along `(q − p)/|q − p|`
/// of a model point seen at the nearest covered pixel `q` (the centre of a triangle that
/// covers it: a coarse term, which needs no depth order), weighted `w / |q − p|` so that the
/// cost grows like the uncovered area times its distance.
fn attract_uncovered(
    v: &PreparedView<'_>,
    jaw: &JawModel,
    pose: &Pose,
    centre: DVec3,
    (pm, cover): (&ProjectedMesh, &Coverage),
    w: f64,
    normal: &mut Normal,
) {
    let roi = cover.roi;
    let at = |x: u32, y: u32| cover.id(x, y);
    if !any_far_uncovered(v.mask, cover) {
        return; // the feature transform (a tenth of the tracker's time) would find nothing
    }
    let nearest = FeatureTransform::new(roi, |x, y| at(x, y).is_some());
    let cam = &v.camera.camera;
    for y in roi.y0..roi.y1 {
        for x in roi.x0..roi.x1 {
            if !v.mask.get(i64::from(x), i64::from(y)) || at(x, y).is_some() {
                continue;
            }
            let Some((qx, qy)) = nearest.nearest(x, y) else {
                return; // nothing covered in the region
            };
            let d = DVec2::new(f64::from(qx) - f64::from(x), f64::from(qy) - f64::from(y));
            let dist = d.length();
            let Some(t) = at(qx, qy).filter(|_| dist >= ATTRACT_MIN_PX) else {
                continue;
            };
            let tri = pm.triangles[t as usize];
            let m = tri.map(|i| jaw.mesh.positions[i as usize]);
            let point = pose.transform_point((m[0] + m[1] + m[2]) / 3.0);
            normal.add(cam, point, centre, d / dist, dist - 0.5, w / dist);
        }
    }
}

/// Whether some mask pixel of the region is uncovered and has no covered pixel among its 8
/// neighbours: only such a pixel lies [`ATTRACT_MIN_PX`] (more than √2) or further from the
/// silhouette.
fn any_far_uncovered(mask: &Mask, cover: &Coverage) -> bool {
    let roi = cover.roi;
    let covered = |x: i64, y: i64| x >= 0 && y >= 0 && cover.id(x as u32, y as u32).is_some();
    (roi.y0..roi.y1).any(|y| {
        (roi.x0..roi.x1).any(|x| {
            let (x, y) = (i64::from(x), i64::from(y));
            mask.get(x, y) && !(-1..=1).any(|dy| (-1..=1).any(|dx| covered(x + dx, y + dy)))
        })
    })
}

/// A model pixel outside the mask counts only where its way out of the mask points towards
/// the other jaw: the cosine between that way and the image of the lip side below `-LIP_COS`.
const LIP_COS: f64 = 0.3;

/// How far (mm) the other jaw's surface must lie in front of a model point to hide it.
const OCCLUDER_MARGIN_MM: f64 = 0.2;

/// The barycentric coordinates (along b − a, along c − a) of the centroids of the k² equal
/// sub-triangles of a triangle cut k times along each side.
fn subdivision_centroids(k: usize) -> impl Iterator<Item = (f64, f64)> {
    let kf = k as f64;
    (0..k).flat_map(move |i| {
        (0..k - i).flat_map(move |j| {
            let up = ((i as f64 + 1.0 / 3.0) / kf, (j as f64 + 1.0 / 3.0) / kf);
            let down = ((i as f64 + 2.0 / 3.0) / kf, (j as f64 + 2.0 / 3.0) / kf);
            std::iter::once(up).chain((i + j + 1 < k).then_some(down))
        })
    })
}

/// The model's coverage (union of its triangles) over a region: per pixel the last triangle
/// drawn there, or none.
struct Coverage {
    roi: Rect,
    ids: Vec<u32>,
}

impl Coverage {
    fn new(pm: &ProjectedMesh, roi: Rect) -> Coverage {
        let w = roi.width() as usize;
        let mut drawn = (
            vec![u32::MAX; w * roi.height() as usize],
            TakenBits::new(roi),
        );
        // From the last triangle back, each pixel keeping the first that reaches it: the same
        // ids as drawing in order, each triangle over the earlier ones, but a triangle whose
        // box is already taken has nothing to add (on actor-a about half of them).
        mesh_spans_reversed(
            pm,
            roi,
            &mut drawn,
            |(_, taken), b| taken.full(b),
            |(ids, taken), t, row, x0, x1| {
                let base = (row - roi.y0) as usize * w;
                let span = base + (x0 - roi.x0) as usize..=base + (x1 - roi.x0) as usize;
                for id in &mut ids[span] {
                    if *id == u32::MAX {
                        *id = t as u32;
                    }
                }
                taken.set(row, x0, x1);
            },
        );
        Coverage { roi, ids: drawn.0 }
    }

    /// The triangle (index into the projected mesh) drawn at pixel (x, y), if any.
    fn id(&self, x: u32, y: u32) -> Option<u32> {
        let r = &self.roi;
        if x < r.x0 || y < r.y0 || x >= r.x1 || y >= r.y1 {
            return None;
        }
        let id = self.ids[(y - r.y0) as usize * r.width() as usize + (x - r.x0) as usize];
        (id != u32::MAX).then_some(id)
    }

    /// Whether the pixel nearest to image point `p` is covered.
    fn covers(&self, p: DVec2) -> bool {
        let (x, y) = (p.x.round(), p.y.round());
        x >= 0.0 && y >= 0.0 && x < f64::from(u32::MAX) && self.id(x as u32, y as u32).is_some()
    }
}

/// One bit per pixel of a region, rows of 64-bit words: the pixels a union drawn so far has
/// taken, so that a triangle's box is tested a word at a time.
struct TakenBits {
    roi: Rect,
    words_per_row: usize,
    bits: Vec<u64>,
}

impl TakenBits {
    fn new(roi: Rect) -> TakenBits {
        let words_per_row = (roi.width() as usize).div_ceil(64);
        TakenBits {
            roi,
            words_per_row,
            bits: vec![0; words_per_row * roi.height() as usize],
        }
    }

    /// The words holding image columns `x0..=x1` of image row `y` (a range of `bits`), with
    /// the masks of the columns in the first and in the last of them.
    fn span(&self, y: u32, x0: u32, x1: u32) -> (std::ops::Range<usize>, u64, u64) {
        let base = (y - self.roi.y0) as usize * self.words_per_row;
        let (a, z) = ((x0 - self.roi.x0) as usize, (x1 - self.roi.x0) as usize);
        let first = u64::MAX << (a % 64);
        let last = u64::MAX >> (63 - z % 64);
        (base + a / 64..base + z / 64 + 1, first, last)
    }

    /// Takes image columns `x0..=x1` of image row `y`.
    fn set(&mut self, y: u32, x0: u32, x1: u32) {
        let (words, first, last) = self.span(y, x0, x1);
        let n = words.len();
        for (i, w) in self.bits[words].iter_mut().enumerate() {
            let from = if i == 0 { first } else { u64::MAX };
            *w |= from & if i + 1 == n { last } else { u64::MAX };
        }
    }

    /// Whether every pixel of `b` (within the region) is taken: per row, the words from the
    /// box's first column to its last, the first and last masked.
    fn full(&self, b: Rect) -> bool {
        (b.y0..b.y1).all(|y| {
            let (words, first, last) = self.span(y, b.x0, b.x1 - 1);
            match &self.bits[words] {
                [only] => only & first & last == first & last,
                [head, middle @ .., tail] => {
                    head & first == first
                        && tail & last == last
                        && middle.iter().all(|&w| w == u64::MAX)
                }
                [] => true,
            }
        })
    }
}

/// The region of interest: the projected model's bounding box and the mask's, padded, within
/// the image; `None` if empty.
fn region(pm: &ProjectedMesh, mask_box: Option<Rect>, pad_px: u32, mask: &Mask) -> Option<Rect> {
    let (mut x0, mut y0, mut x1, mut y1) = (
        f32::INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NEG_INFINITY,
    );
    for tri in &pm.triangles {
        for &i in tri {
            let [x, y] = pm.vertices[i as usize];
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
    }
    let (w, h) = (mask.width, mask.height);
    let clamp = |v: f32, hi: u32| v.clamp(0.0, hi as f32) as u32;
    let mut r = if x0 <= x1 {
        Rect {
            x0: clamp(x0.floor(), w),
            y0: clamp(y0.floor(), h),
            x1: clamp(x1.ceil() + 1.0, w),
            y1: clamp(y1.ceil() + 1.0, h),
        }
    } else {
        mask_box?
    };
    if let Some(b) = mask_box {
        r = Rect {
            x0: r.x0.min(b.x0),
            y0: r.y0.min(b.y0),
            x1: r.x1.max(b.x1),
            y1: r.y1.max(b.y1),
        };
    }
    let r = pad(r, pad_px, w, h);
    (!r.is_empty()).then_some(r)
}

/// The RMS distance (mm) of the model's vertices from its centroid.
fn rms_radius(jaw: &JawModel) -> f64 {
    let n = jaw.mesh.positions.len().max(1) as f64;
    let sum: f64 = jaw
        .mesh
        .positions
        .iter()
        .map(|p| (*p - jaw.centroid).length_squared())
        .sum();
    (sum / n).sqrt()
}

/// `r` grown by `pad` pixels on every side, within a `w × h` image.
fn pad(r: Rect, pad: u32, w: u32, h: u32) -> Rect {
    Rect {
        x0: r.x0.saturating_sub(pad),
        y0: r.y0.saturating_sub(pad),
        x1: (r.x1 + pad).min(w),
        y1: (r.y1 + pad).min(h),
    }
}

/// The bounding box of a mask's teeth pixels. Most rows hold none, so a row is first tested
/// 16 bytes at a time, and a row with teeth is searched only outside the columns found so far.
fn mask_bounds(mask: &Mask) -> Option<Rect> {
    let w = mask.width as usize;
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
    for (y, row) in mask.data.chunks_exact(w.max(1)).enumerate() {
        if !any_set(row) {
            continue;
        }
        let left = &row[..(x0 as usize).min(w)];
        if let Some(first) = left.iter().position(|&b| b != 0) {
            x0 = first as u32;
        }
        let from = (x1 as usize).min(w);
        if let Some(last) = row[from..].iter().rposition(|&b| b != 0) {
            x1 = (from + last) as u32 + 1;
        }
        (y0, y1) = (y0.min(y as u32), y as u32 + 1);
    }
    (x0 != u32::MAX).then_some(Rect { x0, y0, x1, y1 })
}

/// Whether any byte of `row` is non-zero, 16 bytes at a time (the bitwise or of a row
/// vectorises; a search for the first non-zero byte does not).
fn any_set(row: &[u8]) -> bool {
    let chunks = row.chunks_exact(16);
    let tail = chunks.remainder().iter().fold(0u8, |a, &b| a | b);
    let body = chunks.fold(0u128, |a, c| {
        a | u128::from_ne_bytes(c.try_into().expect("16 bytes"))
    });
    body != 0 || tail != 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use jawkit_render::cpu::mesh_spans;

    /// A coverage of `roi` from a predicate (triangle 0 where covered).
    fn coverage(roi: Rect, on: impl Fn(u32, u32) -> bool) -> Coverage {
        let ids = (roi.y0..roi.y1)
            .flat_map(|y| (roi.x0..roi.x1).map(move |x| (x, y)))
            .map(|(x, y)| if on(x, y) { 0 } else { u32::MAX })
            .collect();
        Coverage { roi, ids }
    }

    /// A tiny deterministic generator (no rand dependency).
    fn lcg(state: &mut u64) -> u32 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 33) as u32
    }

    #[test]
    fn mask_bounds_are_the_box_of_the_teeth_pixels() {
        let naive = |m: &Mask| {
            let on: Vec<(u32, u32)> = (0..m.height)
                .flat_map(|y| (0..m.width).map(move |x| (x, y)))
                .filter(|&(x, y)| m.get(i64::from(x), i64::from(y)))
                .collect();
            let x0 = on.iter().map(|p| p.0).min()?;
            let y0 = on.iter().map(|p| p.1).min()?;
            let x1 = on.iter().map(|p| p.0).max()? + 1;
            let y1 = on.iter().map(|p| p.1).max()? + 1;
            Some(Rect { x0, y0, x1, y1 })
        };
        let mut state = 3u64;
        // Widths around the 16-byte chunks, a few scattered pixels or none.
        for (w, h) in [(1, 1), (15, 4), (16, 3), (17, 5), (40, 9), (37, 1)] {
            for pixels in [0, 1, 2, 7] {
                let mut m = Mask {
                    width: w,
                    height: h,
                    data: vec![0; (w * h) as usize],
                };
                for _ in 0..pixels {
                    let i = lcg(&mut state) as usize % m.data.len();
                    m.data[i] = 255;
                }
                assert_eq!(mask_bounds(&m), naive(&m), "{w}x{h}, {pixels} pixels");
            }
        }
    }

    #[test]
    fn taken_bits_are_full_only_where_every_pixel_was_taken() {
        // A region straddling two words per row.
        let roi = Rect {
            x0: 10,
            y0: 5,
            x1: 110,
            y1: 8,
        };
        let mut bits = TakenBits::new(roi);
        bits.set(5, 60, 80);
        bits.set(6, 60, 80);
        let b = |x0, x1, y0, y1| Rect { x0, y0, x1, y1 };
        assert!(bits.full(b(60, 81, 5, 7)));
        assert!(bits.full(b(70, 75, 6, 7)));
        assert!(!bits.full(b(59, 81, 5, 7)), "column 59 is free");
        assert!(!bits.full(b(60, 82, 5, 7)), "column 81 is free");
        assert!(!bits.full(b(60, 81, 5, 8)), "row 7 is free");
        bits.set(7, 10, 109);
        assert!(bits.full(b(10, 110, 7, 8)));
        assert!(!bits.full(b(10, 110, 6, 8)));
    }

    #[test]
    fn coverage_keeps_the_last_triangle_drawn_at_each_pixel() {
        let mut state = 11u64;
        let mut unit = || f64::from(lcg(&mut state)) / f64::from(u32::MAX >> 1);
        let vertices: Vec<[f32; 2]> = (0..80)
            .map(|_| [(unit() * 90.0 - 5.0) as f32, (unit() * 40.0 - 3.0) as f32])
            .collect();
        let triangles: Vec<[u32; 3]> = (0..200)
            .map(|_| [0, 1, 2].map(|_| (unit() * 79.99) as u32))
            .collect();
        let n = triangles.len();
        let pm = ProjectedMesh {
            vertices,
            triangles,
            boi: vec![false; n],
        };
        let roi = Rect {
            x0: 3,
            y0: 2,
            x1: 81,
            y1: 33,
        };
        let w = roi.width() as usize;
        let mut forward = vec![u32::MAX; w * roi.height() as usize];
        mesh_spans(&pm, roi, |t, row, x0, x1| {
            let base = (row - roi.y0) as usize * w;
            forward[base + (x0 - roi.x0) as usize..=base + (x1 - roi.x0) as usize].fill(t as u32);
        });
        assert!(forward.iter().any(|&t| t != u32::MAX));
        assert_eq!(Coverage::new(&pm, roi).ids, forward);
    }

    #[test]
    fn the_weakest_curvature_scales_rotation_by_the_radius() {
        // Diagonal normal equations: rotation curvatures 800, 900, 1000 (px² per rad²),
        // translation 50, 60, 70 (px² per mm²). At a radius of 10 mm a rotation of 0.1 rad moves
        // the vertices by about 1 mm, so the rotations count 8, 9 and 10 per mm².
        let h = Matrix6::from_diagonal(&Vector6::new(800.0, 900.0, 1000.0, 50.0, 60.0, 70.0));
        assert!((weakest_curvature(&h, 10.0) - 8.0).abs() < 1e-9);
        assert!((weakest_curvature(&h, 1.0) - 50.0).abs() < 1e-9);
        // A motion the data does not see at all has no curvature.
        let mut flat = h;
        flat[(5, 5)] = 0.0;
        assert!(weakest_curvature(&flat, 10.0).abs() < 1e-9);
    }

    #[test]
    fn far_uncovered_pixels_are_those_the_feature_transform_finds_far() {
        let (w, h) = (24u32, 18u32);
        let roi = Rect {
            x0: 2,
            y0: 3,
            x1: 20,
            y1: 16,
        };
        let mut seed = 9u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as f64 / (1u64 << 31) as f64
        };
        let mut seen = [0; 2];
        for _ in 0..200 {
            // A covered disc and a mask disc, offset by up to 3 px: near and far misses.
            let (cx, cy, r) = (11.0 + next() * 2.0, 9.0 + next() * 2.0, 3.0 + next() * 2.0);
            let (mx, my) = (cx + (next() - 0.5) * 6.0, cy + (next() - 0.5) * 6.0);
            let disc = |x: u32, y: u32, ox: f64, oy: f64| {
                (f64::from(x) - ox).powi(2) + (f64::from(y) - oy).powi(2) <= r * r
            };
            let cover = coverage(roi, |x, y| disc(x, y, cx, cy));
            let data = (0..h)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .map(|(x, y)| u8::from(disc(x, y, mx, my)))
                .collect();
            let mask = Mask {
                width: w,
                height: h,
                data,
            };
            let ft = FeatureTransform::new(roi, |x, y| cover.id(x, y).is_some());
            let far = (roi.y0..roi.y1).any(|y| {
                (roi.x0..roi.x1).any(|x| {
                    mask.get(i64::from(x), i64::from(y))
                        && cover.id(x, y).is_none()
                        && ft.nearest(x, y).is_some_and(|(qx, qy)| {
                            let d =
                                (f64::from(qx) - f64::from(x)).hypot(f64::from(qy) - f64::from(y));
                            d >= ATTRACT_MIN_PX
                        })
                })
            });
            assert_eq!(any_far_uncovered(&mask, &cover), far);
            seen[usize::from(far)] += 1;
        }
        assert!(seen[0] > 10 && seen[1] > 10, "both cases: {seen:?}");
    }
}
