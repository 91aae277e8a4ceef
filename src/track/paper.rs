//! The paper's optimiser (§4), faithfully: the energy's gradient by finite differences, a
//! golden-section line search along it, rotation with translation fixed and then translation
//! with rotation fixed, repeated until neither improves; then dense sampling of a small
//! neighbourhood (every combination of −s, 0, +s on the six parameters, 3⁶ − 1 poses) to step
//! out of poor local minima. The parameters are the paper's Euler angles and translation
//! ([`crate::euler`]), taken about the start pose.

use std::cell::RefCell;

use anyhow::Result;
use jawkit_geometry::Pose;

use crate::energy::{Energy, Evaluator};
use crate::euler::perturb;
use crate::golden::golden_section;

/// Step sizes of the paper optimiser (angles in degrees, translations in mm).
#[derive(Clone, Debug, PartialEq)]
pub struct PaperParams {
    /// Central-difference step of the angles.
    pub fd_rot_deg: f64,
    /// Central-difference step of the translation.
    pub fd_trans_mm: f64,
    /// Length of the line-search bracket along the rotation gradient.
    pub bracket_rot_deg: f64,
    /// Length of the line-search bracket along the translation gradient.
    pub bracket_trans_mm: f64,
    /// Golden-section tolerance, rotation.
    pub tol_rot_deg: f64,
    /// Golden-section tolerance, translation.
    pub tol_trans_mm: f64,
    /// At most this many rotation-then-translation rounds.
    pub max_rounds: u32,
    /// Dense sampling step of the angles.
    pub dense_rot_deg: f64,
    /// Dense sampling step of the translation.
    pub dense_trans_mm: f64,
    /// At most this many dense-sampling passes (a pass that moves is followed by another).
    pub dense_passes: u32,
}

impl Default for PaperParams {
    fn default() -> Self {
        PaperParams {
            fd_rot_deg: 0.1,
            fd_trans_mm: 0.1,
            bracket_rot_deg: 1.5,
            bracket_trans_mm: 1.5,
            tol_rot_deg: 0.01,
            tol_trans_mm: 0.01,
            max_rounds: 12,
            dense_rot_deg: 0.05,
            dense_trans_mm: 0.05,
            dense_passes: 2,
        }
    }
}

/// Where an optimiser ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// The pose found.
    pub pose: Pose,
    /// Its paper energy.
    pub energy: Energy,
    /// Outer iterations (paper: alternation rounds; fast: Gauss–Newton steps).
    pub iterations: u32,
    /// Fast mode: the masks' weakest curvature at the pose ([`crate::fast::weakest_curvature`]);
    /// the paper's optimiser computes none.
    pub curvature: Option<f64>,
}

/// The energy as a function of the six parameters, remembering the first error (the line
/// search cannot return one) and the best point seen.
struct Objective<'e, 'a> {
    eval: &'e Evaluator<'a>,
    start: Pose,
    centre: glam::DVec3,
    error: RefCell<Option<anyhow::Error>>,
}

impl Objective<'_, '_> {
    fn at(&self, x: &[f64; 6]) -> f64 {
        match self.eval.energy(&perturb(&self.start, self.centre, x)) {
            Ok(e) => e.energy,
            Err(err) => {
                self.error.borrow_mut().get_or_insert(err);
                f64::INFINITY
            }
        }
    }
}

/// Runs the paper optimiser from `start`.
pub fn optimise(eval: &Evaluator<'_>, start: &Pose, p: &PaperParams) -> Result<Outcome> {
    let obj = Objective {
        eval,
        start: *start,
        centre: start.transform_point(eval.jaw().centroid),
        error: RefCell::new(None),
    };
    let deg = std::f64::consts::PI / 180.0;
    let blocks = [
        (
            0usize,
            p.fd_rot_deg * deg,
            p.bracket_rot_deg * deg,
            p.tol_rot_deg * deg,
        ),
        (3usize, p.fd_trans_mm, p.bracket_trans_mm, p.tol_trans_mm),
    ];
    let mut x = [0.0; 6];
    let mut value = obj.at(&x);
    let mut rounds = 0;
    while rounds < p.max_rounds {
        rounds += 1;
        let mut improved = false;
        for &(first, h, bracket, tol) in &blocks {
            improved |= descend_block(&obj, &mut x, &mut value, first, h, bracket, tol);
        }
        if let Some(err) = obj.error.borrow_mut().take() {
            return Err(err);
        }
        if !improved {
            break;
        }
    }
    let steps = [
        p.dense_rot_deg * deg,
        p.dense_rot_deg * deg,
        p.dense_rot_deg * deg,
    ]
    .into_iter()
    .chain([p.dense_trans_mm; 3])
    .collect::<Vec<_>>();
    for _ in 0..p.dense_passes {
        if !dense_sample(&obj, &mut x, &mut value, &steps) {
            break;
        }
    }
    if let Some(err) = obj.error.borrow_mut().take() {
        return Err(err);
    }
    let pose = perturb(start, obj.centre, &x);
    Ok(Outcome {
        pose,
        energy: eval.energy(&pose)?,
        iterations: rounds,
        curvature: None,
    })
}

/// One gradient step on parameters `first..first + 3`: central differences with step `h`, a
/// golden-section search over `[0, bracket]` along the descent direction. Returns whether it
/// lowered the energy.
fn descend_block(
    obj: &Objective<'_, '_>,
    x: &mut [f64; 6],
    value: &mut f64,
    first: usize,
    h: f64,
    bracket: f64,
    tol: f64,
) -> bool {
    let mut g = [0.0; 3];
    for (k, gk) in g.iter_mut().enumerate() {
        let (mut plus, mut minus) = (*x, *x);
        plus[first + k] += h;
        minus[first + k] -= h;
        *gk = (obj.at(&plus) - obj.at(&minus)) / (2.0 * h);
    }
    let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm == 0.0 || !norm.is_finite() {
        return false;
    }
    let along = |s: f64| {
        let mut y = *x;
        for k in 0..3 {
            y[first + k] -= s * g[k] / norm;
        }
        y
    };
    let best = golden_section(|s| obj.at(&along(s)), 0.0, bracket, tol);
    if best.value < *value {
        *x = along(best.x);
        *value = best.value;
        true
    } else {
        false
    }
}

/// Evaluates every pose of the 3⁶ grid `x + {−1, 0, 1}·steps` and moves to the best. Returns
/// whether it moved.
fn dense_sample(obj: &Objective<'_, '_>, x: &mut [f64; 6], value: &mut f64, steps: &[f64]) -> bool {
    let mut best = (*value, *x);
    for code in 0..729usize {
        if code == 364 {
            continue; // (0, 0, 0, 0, 0, 0): the centre itself.
        }
        let mut y = *x;
        let mut c = code;
        for (k, yk) in y.iter_mut().enumerate() {
            *yk += ((c % 3) as f64 - 1.0) * steps[k];
            c /= 3;
        }
        let v = obj.at(&y);
        if v < best.0 {
            best = (v, y);
        }
    }
    let moved = best.0 < *value;
    (*value, *x) = best;
    moved
}
