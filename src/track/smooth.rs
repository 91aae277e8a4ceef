//! A fixed-window smoother over one jaw's tracked poses: local polynomial regression in time
//! (Savitzky–Golay on irregular samples) of the model centroid's position and of the rotation,
//! linearised at each frame (rotation vectors `log(R_i R_k⁻¹)`).
//!
//! The masks' segmentation noise is independent from frame to frame while the jaw moves
//! smoothly at the frame rate, so averaging a frame's pose with its neighbours' removes much
//! of the noise that each frame's fit keeps; a local polynomial of degree 2 follows constant
//! accelerations exactly, so the smoothing biases only the jerk.
//!
//! The smoothed pose of frame k is a function of the raw poses of the tracked frames
//! `k − half_window ..= k + half_window` alone: re-tracking frame m changes the smoothed poses
//! of frames `m − half_window ..= m + half_window` and no others. Frames that are not tracked
//! ([`Flag::is_tracked`]) neither take part nor change.

use glam::{DQuat, DVec3};
use jawkit_geometry::Pose;
use jawkit_geometry::se3::{so3_exp, so3_log};
use nalgebra::{DMatrix, DVector};

use crate::JawModel;
use crate::tracker::{Flag, JawFrame};

/// Settings of the smoother.
#[derive(Clone, Debug, PartialEq)]
pub struct SmoothParams {
    /// Frames on each side of the smoothed one (0: no smoothing).
    pub half_window: usize,
    /// Degree of the local polynomial (0: moving average, 1: linear, 2: quadratic).
    pub degree: usize,
}

impl Default for SmoothParams {
    fn default() -> Self {
        SmoothParams {
            half_window: 4,
            degree: 2,
        }
    }
}

/// The smoothed poses of `frames` (one jaw, consecutive frames), each tracked frame fitted
/// over the tracked frames within [`SmoothParams::half_window`]; a tracked frame with too few
/// tracked neighbours for the degree (fewer than `degree + 2` samples in its window), and
/// every untracked frame, keeps its pose. The flags, energies and counts stay as tracked.
///
/// The fit is weighted by each frame's mask pixels over the median of the tracked frames'
/// ([`sample_weights`]): a frame whose teeth are nearly hidden behind the lips was fitted to
/// a few hundred pixels and counts for little, so its neighbours decide its pose.
pub fn smooth_poses(frames: &[JawFrame], jaw: &JawModel, p: &SmoothParams) -> Vec<Pose> {
    let tracked: Vec<bool> = frames.iter().map(|f| f.flag.is_tracked()).collect();
    let weights = sample_weights(frames);
    (0..frames.len())
        .map(|k| {
            if p.half_window == 0 || !tracked[k] {
                return frames[k].pose;
            }
            let lo = k.saturating_sub(p.half_window);
            let hi = (k + p.half_window).min(frames.len() - 1);
            let samples: Vec<Sample> = (lo..=hi)
                .filter(|&i| tracked[i])
                .map(|i| Sample {
                    time: i as f64 - k as f64,
                    weight: weights[i],
                    pose: frames[i].pose,
                })
                .collect();
            smooth_one(&samples, &frames[k].pose, jaw.centroid, p.degree).unwrap_or(frames[k].pose)
        })
        .collect()
}

/// The lowest weight of a frame in the fit (a frame with no mask pixels at all still counts a
/// little, so that a window of such frames stays solvable).
pub const MIN_WEIGHT: f64 = 0.02;

/// Per frame, its mask pixels over the median of the tracked frames', within
/// [`MIN_WEIGHT`]..=1 (all 1 where no frame has a pixel count).
pub fn sample_weights(frames: &[JawFrame]) -> Vec<f64> {
    let mut px: Vec<u64> = frames
        .iter()
        .filter(|f| f.flag.is_tracked())
        .map(|f| f.mask_px)
        .collect();
    px.sort_unstable();
    let reference = px.get(px.len() / 2).copied().unwrap_or(0);
    frames
        .iter()
        .map(|f| match reference {
            0 => 1.0,
            r => (f.mask_px as f64 / r as f64).clamp(MIN_WEIGHT, 1.0),
        })
        .collect()
}

/// One frame in a smoothing window: its time relative to the smoothed frame, its weight and
/// its pose.
#[derive(Clone, Copy, Debug)]
struct Sample {
    time: f64,
    weight: f64,
    pose: Pose,
}

/// Replaces the poses of the tracked frames by [`smooth_poses`]' (flags unchanged).
pub fn smooth_frames(frames: &mut [JawFrame], jaw: &JawModel, p: &SmoothParams) {
    let poses = smooth_poses(frames, jaw, p);
    for (f, pose) in frames.iter_mut().zip(poses) {
        if f.flag != Flag::Hidden {
            f.pose = pose;
        }
    }
}

/// The local polynomial's value at time 0 from the samples around `at` (the raw pose at time
/// 0, the linearisation point); `None` with fewer than `degree + 2` samples.
fn smooth_one(samples: &[Sample], at: &Pose, centroid: DVec3, degree: usize) -> Option<Pose> {
    if samples.len() < degree + 2 {
        return None;
    }
    let coefficients = weighted_value_at_zero(
        samples.iter().map(|s| s.time),
        samples.iter().map(|s| s.weight),
        degree,
    )?;
    let mut c = DVec3::ZERO;
    let mut w = DVec3::ZERO;
    for (s, a) in samples.iter().zip(&coefficients) {
        c += *a * s.pose.transform_point(centroid);
        w += *a * so3_log(s.pose.rotation * at.rotation.inverse());
    }
    let rotation: DQuat = (so3_exp(w) * at.rotation).normalize();
    Some(Pose::new(rotation, c - rotation * centroid))
}

/// The weights `a_i` such that `Σ a_i y_i` is the value at t = 0 of the least-squares
/// polynomial of `degree` through the samples `(t_i, y_i)`: the first row of
/// `(VᵀV)⁻¹ Vᵀ` for the Vandermonde matrix `V`. `None` if the fit is singular.
pub fn value_at_zero(times: impl Iterator<Item = f64>, degree: usize) -> Option<Vec<f64>> {
    let times: Vec<f64> = times.collect();
    let ones = vec![1.0; times.len()];
    weighted_value_at_zero(times.into_iter(), ones.into_iter(), degree)
}

/// [`value_at_zero`] for the weighted least-squares polynomial (sample i's squared residual
/// counts `w_i`): the first row of `(VᵀWV)⁻¹ VᵀW`.
pub fn weighted_value_at_zero(
    times: impl Iterator<Item = f64>,
    weights: impl Iterator<Item = f64>,
    degree: usize,
) -> Option<Vec<f64>> {
    let times: Vec<f64> = times.collect();
    let weights: Vec<f64> = weights.collect();
    let v = DMatrix::from_fn(times.len(), degree + 1, |i, j| times[i].powi(j as i32));
    let wv = DMatrix::from_fn(times.len(), degree + 1, |i, j| weights[i] * v[(i, j)]);
    let inverse = (v.transpose() * &wv).try_inverse()?;
    let mut e0 = DVector::zeros(degree + 1);
    e0[0] = 1.0;
    let row = wv * (inverse * e0);
    Some(row.iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use jawkit_geometry::Mesh;

    fn jaw() -> JawModel {
        let mesh = Mesh {
            positions: vec![
                DVec3::new(10.0, 0.0, 0.0),
                DVec3::new(0.0, 20.0, 0.0),
                DVec3::new(0.0, 0.0, 5.0),
            ],
            triangles: vec![[0, 1, 2]],
            boi: vec![false],
        };
        JawModel::new("test", mesh)
    }

    fn frame(pose: Pose, flag: Flag) -> JawFrame {
        JawFrame {
            pose,
            energy: 0.0,
            area_error_pct: 0.0,
            iterations: 0,
            evaluations: 0,
            flag,
            cameras: Vec::new(),
            mask_px: 1000,
            curvature: f64::NAN,
            seed: crate::Seed {
                pose,
                area_error_pct: 0.0,
                energy: 1.0,
            },
        }
    }

    /// A pose whose centroid moves quadratically and whose rotation angle about a fixed axis
    /// grows quadratically in time.
    fn quadratic(t: f64, centroid: DVec3) -> Pose {
        let axis = DVec3::new(1.0, 2.0, -0.5).normalize();
        let r = DQuat::from_axis_angle(axis, 0.02 * t + 0.003 * t * t);
        let c = DVec3::new(1.0, -2.0, 3.0)
            + DVec3::new(0.5, 0.1, -0.3) * t
            + DVec3::new(0.02, -0.01, 0.03) * t * t;
        Pose::new(r, c - r * centroid)
    }

    #[test]
    fn savitzky_golay_weights_are_the_known_values() {
        // The classic 5-point quadratic smoothing weights: (−3, 12, 17, 12, −3) / 35.
        let a = value_at_zero([-2.0, -1.0, 0.0, 1.0, 2.0].into_iter(), 2).unwrap();
        let want = [-3.0, 12.0, 17.0, 12.0, -3.0].map(|x| x / 35.0);
        for (g, w) in a.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{a:?}");
        }
        // Degree 0 is the mean.
        let a = value_at_zero([-1.0, 0.0, 1.0].into_iter(), 0).unwrap();
        assert!(a.iter().all(|x| (x - 1.0 / 3.0).abs() < 1e-12));
    }

    #[test]
    fn quadratic_motion_is_kept_exactly_and_noise_is_reduced() {
        let jaw = jaw();
        let truth: Vec<Pose> = (0..20).map(|k| quadratic(k as f64, jaw.centroid)).collect();
        let mut frames: Vec<JawFrame> = truth.iter().map(|p| frame(*p, Flag::Ok)).collect();
        frames[7].flag = Flag::Lost; // a gap: irregular samples
        let p = SmoothParams::default();
        let got = smooth_poses(&frames, &jaw, &p);
        for (k, (g, t)) in got.iter().zip(&truth).enumerate() {
            let d = jawkit_geometry::max_vertex_distance(&jaw.mesh, g, t);
            assert!(d < 1e-9, "frame {k}: {d}");
        }
        // Alternating ±0.1 mm noise along x (the worst case for a smoother's small windows is
        // white noise; alternation is its highest frequency): mostly removed.
        let noisy: Vec<JawFrame> = truth
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let s = if k % 2 == 0 { 0.1 } else { -0.1 };
                frame(
                    Pose::new(t.rotation, t.translation + DVec3::X * s),
                    Flag::Ok,
                )
            })
            .collect();
        let got = smooth_poses(&noisy, &jaw, &p);
        for k in 4..16 {
            let err = (got[k].translation - truth[k].translation).length();
            assert!(err < 0.03, "frame {k}: {err}");
        }
    }

    #[test]
    fn weighted_weights_reproduce_polynomials_and_a_light_sample_counts_less() {
        let t = [-2.0, -1.0, 0.0, 1.0, 2.0];
        let w = [1.0, 0.5, 0.02, 1.0, 0.3];
        let a = weighted_value_at_zero(t.into_iter(), w.into_iter(), 2).unwrap();
        // Exact on any quadratic: Σ a_i = 1, Σ a_i t_i = 0, Σ a_i t_i² = 0.
        let moment = |p: i32| a.iter().zip(t).map(|(a, t)| a * t.powi(p)).sum::<f64>();
        assert!(
            (moment(0) - 1.0).abs() < 1e-12 && moment(1).abs() < 1e-12 && moment(2).abs() < 1e-12
        );
        let even = value_at_zero(t.into_iter(), 2).unwrap();
        assert!(a[2].abs() < even[2].abs(), "{a:?} vs {even:?}");
    }

    #[test]
    fn a_frame_with_few_mask_pixels_takes_its_neighbours_pose() {
        let jaw = jaw();
        let truth: Vec<Pose> = (0..9).map(|k| quadratic(k as f64, jaw.centroid)).collect();
        let mut frames: Vec<JawFrame> = truth.iter().map(|p| frame(*p, Flag::Ok)).collect();
        // Frame 4 fitted to 20 pixels, 2 mm off.
        frames[4].mask_px = 20;
        frames[4].pose = Pose::new(truth[4].rotation, truth[4].translation + DVec3::X * 2.0);
        let weights = sample_weights(&frames);
        assert_eq!(weights[4], MIN_WEIGHT);
        assert_eq!(weights[0], 1.0);
        let got = smooth_poses(&frames, &jaw, &SmoothParams::default());
        let d = jawkit_geometry::max_vertex_distance(&jaw.mesh, &got[4], &truth[4]);
        assert!(d < 0.1, "{d}");
    }

    #[test]
    fn untracked_frames_keep_their_poses_and_take_no_part() {
        let jaw = jaw();
        let truth: Vec<Pose> = (0..9).map(|k| quadratic(k as f64, jaw.centroid)).collect();
        let mut frames: Vec<JawFrame> = truth.iter().map(|p| frame(*p, Flag::Ok)).collect();
        let far = Pose::new(DQuat::IDENTITY, DVec3::new(100.0, 0.0, 0.0));
        frames[4] = frame(far, Flag::Lost);
        let got = smooth_poses(&frames, &jaw, &SmoothParams::default());
        assert_eq!(got[4], far);
        for k in [2, 3, 5, 6] {
            let d = jawkit_geometry::max_vertex_distance(&jaw.mesh, &got[k], &truth[k]);
            assert!(d < 1e-9, "frame {k}: {d}");
        }
    }
}
