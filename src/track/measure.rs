//! Tracking measured against true poses: the numbers of `jawkit bench tracking`, of the
//! `track_capture` example and of the tracking report.
//!
//! - [`relative_error_mm`]: the relative pose error, the largest distance of a mandible vertex
//!   between the true and the tracked T_upper⁻¹ T_lower (the paper's metric, on the jaw model);
//! - [`rotation_error_deg`] and [`translation_error_mm`]: one jaw's world pose error;
//! - [`floor_frame`]: the area error at the true poses (what a perfect tracker would report)
//!   and whether the frame is occluded: lips or tongue hide more than
//!   1 − [`OCCLUDED_VISIBLE_FRACTION`] of a jaw's clean silhouette (the pixels where it is the
//!   front-most of the two jaws at the true poses, so that the other jaw's overlap does not
//!   count as occlusion);
//! - [`gap_floor`]: the truth with every frame the tracker could not see (a jaw hidden or
//!   without masks) filled from the true poses around it by the tracker's own rule: the error
//!   that a tracker perfect on every visible frame would still make in the gaps;
//! - [`quantile`], [`mean`] and [`Spread`]: the summaries, over the finite values only.

use anyhow::Result;
use jawkit_geometry::{Mesh, Pose, max_vertex_distance};
use jawkit_render::cpu::Rect;
use jawkit_render::{Mask, ProjectedMesh, project_mesh_with_depth};

use crate::{JawModel, TrackCamera, Tracker};

/// A frame is occluded when, at the true poses, less than this fraction of a jaw's clean
/// silhouette pixels (all cameras together) is mask. The upper lip always covers some of the
/// upper teeth, so the fraction is well below 1 on every frame: on actor-a's 833 frames at
/// 1280×720 the upper jaw shows 0.3–0.8 of its clean silhouette and the lower 0.5–0.8 in
/// ordinary frames, and under 0.25 in the lip and tongue episodes (upper 302 frames, lower 123).
pub const OCCLUDED_VISIBLE_FRACTION: f64 = 0.25;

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

/// The true poses (`[upper, lower]` per consecutive frame) with each jaw's frames where
/// `seen[k][j]` is false filled from the true poses of the seen frames around them by `rule`
/// ([`crate::gaps::fill_pair`], as the smoothing fills the tracked poses, through the bite
/// where the tracked frames' `mask_px` say the lips are closed).
/// [`relative_error_mm`] of the result against the truth is the gap floor: no tracker that
/// fills the gaps so does better there.
pub fn gap_floor(
    truth: &[[Pose; 2]],
    seen: &[[bool; 2]],
    mask_px: &[[Option<u64>; 2]],
    jaws: [&JawModel; 2],
    rule: &crate::gaps::GapRule,
) -> Vec<[Pose; 2]> {
    let mut out = truth.to_vec();
    // The true poses' velocities are exact: every seen frame is steady.
    crate::gaps::fill_pair(
        &mut out,
        seen,
        seen,
        mask_px,
        [jaws[0].centroid, jaws[1].centroid],
        rule,
    );
    out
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
    /// Per jaw, the fraction of its clean silhouette that is mask (NaN without a silhouette).
    pub visible_fraction: [f64; 2],
    /// Whether a jaw's visible fraction is below [`OCCLUDED_VISIBLE_FRACTION`].
    pub occluded: bool,
}

/// The area error at the true poses and the occlusion of one frame; `masks[jaw]` in the
/// tracker's camera order (`None`: no mask), every camera at the synchronised time
/// ([`floor_frame_exposed`] with the tracker's cameras for both jaws).
pub fn floor_frame(
    tracker: &Tracker,
    jaws: [&JawModel; 2],
    masks: [&[Option<&Mask>]; 2],
    truth: [Pose; 2],
) -> Result<FloorFrame> {
    let cams: Vec<[TrackCamera; 2]> = tracker
        .cameras
        .iter()
        .map(|c| [c.clone(), c.clone()])
        .collect();
    floor_frame_exposed(tracker, jaws, masks, truth, &cams)
}

/// [`floor_frame`] with `cameras[c][jaw]` camera c as it sees that jaw (e.g. at its
/// exposure, [`exposed_at_truth`]). The energy counts with the tracker's rasteriser, the
/// clean silhouettes with the CPU rasteriser.
pub fn floor_frame_exposed(
    tracker: &Tracker,
    jaws: [&JawModel; 2],
    masks: [&[Option<&Mask>]; 2],
    truth: [Pose; 2],
    cameras: &[[TrackCamera; 2]],
) -> Result<FloorFrame> {
    let mut out = FloorFrame {
        area_error_pct: [f64::NAN; 2],
        visible_fraction: [f64::NAN; 2],
        occluded: false,
    };
    let clean = clean_silhouettes(jaws, masks, truth, cameras);
    for j in 0..2 {
        let (mut uncovered, mut mask_px) = (0, 0);
        for (c, cams) in cameras.iter().enumerate() {
            let Some(m) = masks[j].get(c).copied().flatten() else {
                continue;
            };
            let e = tracker
                .evaluator_with(jaws[j], std::slice::from_ref(&cams[j]), &[Some(m)])?
                .energy(&truth[j])?;
            (uncovered, mask_px) = (uncovered + e.uncovered, mask_px + e.mask);
        }
        if mask_px > 0 {
            out.area_error_pct[j] = 100.0 * uncovered as f64 / mask_px as f64;
        }
        if clean[j].silhouette > 0 {
            let f = clean[j].visible as f64 / clean[j].silhouette as f64;
            out.visible_fraction[j] = f;
            out.occluded |= f < OCCLUDED_VISIBLE_FRACTION;
        }
    }
    Ok(out)
}

/// Per camera, the camera as it sees each jaw (`[upper, lower]`) at its exposure
/// ([`TrackCamera::exposure_offset`], [`crate::exposed_cameras`]), the jaws moving as their
/// true poses do around the frame: from `at` towards `after` for a camera exposed later than
/// the synchronised time, from `before` towards `at` for one exposed earlier, as the
/// simulator interpolates them. Without that neighbour the camera is left at the
/// synchronised time.
pub fn exposed_at_truth(
    cameras: &[TrackCamera],
    before: Option<[Pose; 2]>,
    at: [Pose; 2],
    after: Option<[Pose; 2]>,
) -> Vec<[TrackCamera; 2]> {
    cameras
        .iter()
        .map(|c| {
            [0, 1].map(|j| {
                let motion = if c.exposure_offset > 0.0 {
                    after.map(|a| a[j].compose(&at[j].inverse()))
                } else {
                    before.map(|b| at[j].compose(&b[j].inverse()))
                };
                motion.map_or_else(|| c.clone(), |m| c.exposed(&m))
            })
        })
        .collect()
}

/// [`exposed_at_truth`] at frame k of the true poses `truth` (per jaw, one per frame), with
/// the frames around it where the sequence has them.
pub fn exposed_at_truth_frame(
    cameras: &[TrackCamera],
    truth: [&[Pose]; 2],
    k: usize,
) -> Vec<[TrackCamera; 2]> {
    let pair = |k: usize| Some([*truth[0].get(k)?, *truth[1].get(k)?]);
    let at = [truth[0][k], truth[1][k]];
    exposed_at_truth(cameras, k.checked_sub(1).and_then(pair), at, pair(k + 1))
}

/// One jaw's clean silhouette over the cameras that have its mask: its pixels, and those of
/// them that are mask.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Clean {
    silhouette: u64,
    visible: u64,
}

/// Per jaw, the pixels where it is the front-most of the two jaws at `truth` (by depth) in
/// each camera that has its mask (`cameras[c][jaw]` as camera c sees that jaw), and how many
/// of them are mask.
fn clean_silhouettes(
    jaws: [&JawModel; 2],
    masks: [&[Option<&Mask>]; 2],
    truth: [Pose; 2],
    cameras: &[[TrackCamera; 2]],
) -> [Clean; 2] {
    let mut out = [Clean::default(); 2];
    for (c, cams) in cameras.iter().enumerate() {
        let mask = |j: usize| masks[j].get(c).copied().flatten();
        if mask(0).is_none() && mask(1).is_none() {
            continue;
        }
        let (both, split) = both_projected(jaws, truth, [&cams[0].camera, &cams[1].camera]);
        let (w, h) = (cams[0].camera.width, cams[0].camera.height);
        let ids = jawkit_render::cpu::rasterise_ids(&both.0, &both.1, Rect::full(w, h));
        for (i, &t) in ids.ids.iter().enumerate() {
            if t == jawkit_render::cpu::IdBuffer::NONE {
                continue;
            }
            let j = usize::from(t >= split);
            if let Some(m) = mask(j) {
                out[j].silhouette += 1;
                out[j].visible += u64::from(m.data.get(i).is_some_and(|&b| b != 0));
            }
        }
    }
    out
}

/// Both jaws projected into one mesh with vertex depths (each through its own view of the
/// camera, `cameras[jaw]`), and the first triangle index of the lower jaw.
fn both_projected(
    jaws: [&JawModel; 2],
    poses: [Pose; 2],
    cameras: [&jawkit_geometry::Camera; 2],
) -> ((ProjectedMesh, Vec<f32>), u32) {
    let (mut pm, mut depth) = project_mesh_with_depth(&jaws[0].mesh, &poses[0], cameras[0]);
    let split = pm.triangles.len() as u32;
    let (lower, lower_depth) = project_mesh_with_depth(&jaws[1].mesh, &poses[1], cameras[1]);
    let base = pm.vertices.len() as u32;
    pm.vertices.extend(lower.vertices);
    pm.triangles
        .extend(lower.triangles.iter().map(|t| t.map(|i| i + base)));
    pm.boi.extend(lower.boi);
    depth.extend(lower_depth);
    ((pm, depth), split)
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

    #[test]
    fn the_gap_floor_is_the_truth_where_seen_and_the_fill_where_not() {
        let mesh = Mesh {
            positions: vec![DVec3::new(10.0, 0.0, 0.0), DVec3::new(0.0, 5.0, 0.0)],
            ..Mesh::default()
        };
        let jaw = JawModel::new("lower", mesh);
        // the lower jaw opens and closes again while hidden (frames 2..=6): a fill from the
        // ends cannot know, so the floor there is the opening; the upper jaw is always seen
        let opening = |k: usize| (k as f64 * std::f64::consts::PI / 8.0).sin() * 0.2;
        let truth: Vec<[Pose; 2]> = (0..9)
            .map(|k| {
                let l = Pose::new(DQuat::from_rotation_x(opening(k)), DVec3::ZERO);
                [Pose::IDENTITY, l]
            })
            .collect();
        let seen: Vec<[bool; 2]> = (0..9).map(|k| [true, !(2..=6).contains(&k)]).collect();
        let rule = crate::gaps::GapRule {
            lower: crate::gaps::Gap::Linear,
            ..Default::default()
        };
        let filled = gap_floor(&truth, &seen, &[], [&jaw, &jaw], &rule);
        for k in 0..9 {
            assert_eq!(filled[k][0], truth[k][0]);
            let e = relative_error_mm(&jaw.mesh, truth[k], filled[k]);
            if seen[k][1] {
                assert_eq!(e, 0.0, "frame {k}");
            } else {
                assert!(e > 0.1, "frame {k}: {e}");
            }
        }
    }
}
