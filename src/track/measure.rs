//! Tracking measured against true poses: the numbers of `jawkit bench tracking`, of the
//! `track_capture` example and of the tracking report.
//!
//! - [`relative_error_mm`]: the relative pose error, the largest distance of a mandible vertex
//!   between the true and the tracked T_upper⁻¹ T_lower (the paper's metric, on the jaw model);
//! - [`rotation_error_deg`] and [`translation_error_mm`]: one jaw's world pose error;
//! - [`floor_frame`]: the area error at the true poses (what a perfect tracker would report)
//!   and whether the frame is occluded: lips or tongue hide more than
//!   1 − [`OCCLUDED_VISIBLE_FRACTION`] of a jaw's projected model;
//! - [`quantile`], [`mean`] and [`Spread`]: the summaries, over the finite values only.

use anyhow::Result;
use jawkit_geometry::{Mesh, Pose, max_vertex_distance};
use jawkit_render::{CpuRasteriser, Mask, Rasteriser, View, project_mesh};

use crate::{JawModel, Tracker};

/// A frame is occluded when, at the true pose, less than this fraction of a jaw's projected
/// model pixels (all cameras together) is mask.
pub const OCCLUDED_VISIBLE_FRACTION: f64 = 0.8;

/// The `q`-quantile (0..=1) of the finite values, the nearest rank (`round((n−1)·q)` of the
/// sorted values); NaN when none is finite.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize]
}

/// The mean of the finite values; NaN when none is finite.
pub fn mean(v: &[f64]) -> f64 {
    let s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.iter().sum::<f64>() / s.len() as f64
}

/// Median and 95th percentile of a set of errors ([`quantile`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    /// The median.
    pub median: f64,
    /// The 95th percentile.
    pub p95: f64,
}

impl Spread {
    /// The median and p95 of the finite values (NaN for none).
    pub fn of(v: &[f64]) -> Spread {
        Spread {
            median: quantile(v, 0.5),
            p95: quantile(v, 0.95),
        }
    }
}

/// The relative pose error (mm): the largest distance of a `mandible` vertex between
/// T_upper⁻¹ T_lower of the true poses and of the tracked ones (`[upper, lower]` each).
pub fn relative_error_mm(mandible: &Mesh, truth: [Pose; 2], got: [Pose; 2]) -> f64 {
    let t = truth[0].inverse().compose(&truth[1]);
    let g = got[0].inverse().compose(&got[1]);
    max_vertex_distance(mandible, &t, &g)
}

/// The angle (degrees) of the rotation between a true and a tracked pose.
pub fn rotation_error_deg(truth: &Pose, got: &Pose) -> f64 {
    let d = truth.inverse().compose(got);
    (2.0 * d.rotation.w.abs().min(1.0).acos()).to_degrees()
}

/// The distance (mm) between a true and a tracked pose's translations.
pub fn translation_error_mm(truth: &Pose, got: &Pose) -> f64 {
    (truth.translation - got.translation).length()
}

/// One frame at its true poses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorFrame {
    /// Per jaw (upper, lower), the area error (%) at the true pose; NaN where no camera has a
    /// mask.
    pub area_error_pct: [f64; 2],
    /// Whether a jaw's model is hidden in more than 1 − [`OCCLUDED_VISIBLE_FRACTION`] of its
    /// projected pixels.
    pub occluded: bool,
}

/// The area error at the true poses and the occlusion of one frame; `masks[jaw]` in the
/// tracker's camera order (`None`: no mask). The energy counts with the tracker's
/// rasteriser, the projected model with the CPU rasteriser.
pub fn floor_frame(
    tracker: &Tracker,
    jaws: [&JawModel; 2],
    masks: [&[Option<&Mask>]; 2],
    truth: [Pose; 2],
) -> Result<FloorFrame> {
    let mut out = FloorFrame {
        area_error_pct: [f64::NAN; 2],
        occluded: false,
    };
    for j in 0..2 {
        let eval = tracker.evaluator(jaws[j], masks[j])?;
        if eval.views().is_empty() {
            continue;
        }
        let e = eval.energy(&truth[j])?;
        out.area_error_pct[j] = e.area_error_pct();
        let covered = covered_pixels(tracker, jaws[j], masks[j], &truth[j])?;
        out.occluded |=
            ((e.mask - e.uncovered) as f64) < OCCLUDED_VISIBLE_FRACTION * covered as f64;
    }
    Ok(out)
}

/// The pixels the model covers at `pose`, over the cameras that have a mask.
fn covered_pixels(
    tracker: &Tracker,
    jaw: &JawModel,
    masks: &[Option<&Mask>],
    pose: &Pose,
) -> Result<u64> {
    let counter = CpuRasteriser::new();
    let mut total = 0;
    for (cam, mask) in tracker.cameras.iter().zip(masks) {
        let Some(mask) = mask else { continue };
        let pm = project_mesh(&jaw.mesh, pose, &cam.camera);
        total += counter.count(&[View { mesh: &pm, mask }])?[0].covered;
    }
    Ok(total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, DVec3};

    #[test]
    fn quantiles_take_the_nearest_rank_of_the_finite_values() {
        let v = [5.0, f64::NAN, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert_eq!(quantile(&v, 0.95), 5.0);
        assert!(quantile(&[f64::NAN], 0.5).is_nan());
        assert_eq!(mean(&v), 3.0);
        assert!(mean(&[]).is_nan());
        let s = Spread::of(&(1..=100).map(f64::from).collect::<Vec<_>>());
        assert_eq!((s.median, s.p95), (51.0, 95.0));
    }

    #[test]
    fn pose_errors_are_the_angle_and_the_distance() {
        let a = Pose::new(DQuat::from_rotation_x(0.1), DVec3::new(1.0, 2.0, 3.0));
        let b = Pose::new(
            DQuat::from_rotation_x(0.1) * DQuat::from_rotation_y(0.02),
            DVec3::new(1.0, 2.0, 3.5),
        );
        assert!((rotation_error_deg(&a, &b) - 0.02f64.to_degrees()).abs() < 1e-9);
        assert!((translation_error_mm(&a, &b) - 0.5).abs() < 1e-12);
        assert_eq!(rotation_error_deg(&a, &a), 0.0);
    }

    #[test]
    fn the_relative_error_ignores_a_motion_of_both_jaws_together() {
        let mesh = Mesh {
            positions: vec![DVec3::new(10.0, 0.0, 0.0), DVec3::new(0.0, 5.0, 0.0)],
            ..Mesh::default()
        };
        let upper = Pose::new(DQuat::from_rotation_z(0.3), DVec3::new(1.0, 0.0, 0.0));
        let lower = Pose::new(DQuat::from_rotation_z(0.2), DVec3::new(0.0, 1.0, 0.0));
        let head = Pose::new(DQuat::from_rotation_y(0.7), DVec3::new(4.0, -2.0, 9.0));
        let moved = [head.compose(&upper), head.compose(&lower)];
        assert!(relative_error_mm(&mesh, [upper, lower], moved) < 1e-9);
        // The lower jaw 0.5 mm off along x: every vertex 0.5 mm off.
        let off = Pose::new(
            lower.rotation,
            lower.translation + DVec3::new(0.5, 0.0, 0.0),
        );
        let e = relative_error_mm(&mesh, [upper, lower], [upper, off]);
        assert!((e - 0.5).abs() < 1e-9, "{e}");
    }
}
