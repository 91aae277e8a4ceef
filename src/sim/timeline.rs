//! The video timeline: the still pre-roll with the flash, the cameras' integer and sub-frame
//! start offsets, and the jaw poses per synchronised frame (interpolated between frames).
//!
//! Synchronised frame k is camera c's frame `k + offsets[c]` (offsets ≥ 0, the smallest is 0:
//! the camera that started last). Camera c's frame j is exposed over `[j − o_c, j − o_c + 1)`
//! of cam0's clock with `o_c = offsets[c] + subframe[c]` (`subframe[cam0] = 0`).

use jawkit_geometry::Pose;
use rand::{Rng, RngExt};

/// Offsets, flash and pre-roll of one simulated recording.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Timeline {
    /// Still frames before the motion script; also init.yaml's frame.
    pub preroll: usize,
    /// Integer start offset per camera (≥ 0, the smallest 0, any two at least 4 apart).
    pub offsets: Vec<i64>,
    /// Sub-frame part of each camera's offset (0 for cam0 and without `subframe`).
    pub subframe: Vec<f64>,
    /// Lights off over [flash.0, flash.1) of cam0's clock.
    pub flash: (f64, f64),
}

impl Timeline {
    /// Draws the offsets of `cameras` cameras, their sub-frame parts (with `subframe`) and the
    /// flash early in the pre-roll, in that order from `rng`.
    pub(crate) fn draw(cameras: usize, subframe: bool, rng: &mut impl Rng) -> Timeline {
        let offsets = spread_offsets(cameras, rng);
        let subframe_parts: Vec<f64> = (0..cameras)
            .map(|c| {
                if subframe && c > 0 {
                    rng.random_range(-0.45..0.45)
                } else {
                    0.0
                }
            })
            .collect();
        let mut off_start = 4.0 + rng.random_range(0..3) as f64;
        if subframe {
            off_start += rng.random_range(0.15..0.85);
        }
        let mut off_len = rng.random_range(4..8) as f64;
        if subframe {
            off_len += rng.random_range(0.0..1.0);
        }
        let flash = (off_start, off_start + off_len);
        Timeline {
            preroll: (flash.1.ceil() as usize) + 4,
            offsets,
            subframe: subframe_parts,
            flash,
        }
    }

    /// The largest integer offset.
    pub(crate) fn max_offset(&self) -> i64 {
        *self.offsets.iter().max().unwrap()
    }

    /// Start of camera `c`'s exposure of synchronised frame `k` on cam0's clock.
    pub(crate) fn exposure_start(&self, c: usize, k: i64) -> f64 {
        k as f64 - self.subframe[c]
    }

    /// Fraction of the exposure `[tau, tau + 1)` with the lights on.
    pub(crate) fn light_level(&self, tau: f64) -> f64 {
        let (a, b) = self.flash;
        let dark = (tau + 1.0).min(b) - tau.max(a);
        1.0 - dark.clamp(0.0, 1.0)
    }

    /// T_world_from_jaw per synchronised frame: the script's first pose held over the
    /// pre-roll, then the script (`head_poses` are T_head_from_jaw per script frame).
    pub(crate) fn world_poses(&self, world_from_head: Pose, head_poses: &[Pose]) -> Vec<Pose> {
        (0..self.preroll + head_poses.len())
            .map(|k| world_from_head * head_poses[k.saturating_sub(self.preroll)])
            .collect()
    }
}

/// Integer offsets in 0..28 drawn until any two are at least 4 frames apart, then shifted so
/// that the smallest is 0.
fn spread_offsets(cameras: usize, rng: &mut impl Rng) -> Vec<i64> {
    let mut offsets: Vec<i64>;
    loop {
        offsets = (0..cameras).map(|_| rng.random_range(0..28)).collect();
        let ok = (0..offsets.len()).all(|i| (0..i).all(|j| (offsets[i] - offsets[j]).abs() >= 4));
        if ok {
            break;
        }
    }
    let min = *offsets.iter().min().unwrap();
    offsets.iter_mut().for_each(|o| *o -= min);
    offsets
}

/// The pose a fraction `f` of the way from `a` to `b` (slerp of the rotation, lerp of the
/// translation).
pub(crate) fn lerp_pose(a: &Pose, b: &Pose, f: f64) -> Pose {
    Pose::new(
        a.rotation.slerp(b.rotation, f).normalize(),
        a.translation.lerp(b.translation, f),
    )
}

/// The pose at continuous frame `t` (clamped to the sequence) of a per-frame sequence.
pub(crate) fn pose_at(poses: &[Pose], t: f64) -> Pose {
    let n = poses.len();
    let t = t.clamp(0.0, (n - 1) as f64);
    let k = (t.floor() as usize).min(n - 1);
    let f = t - k as f64;
    if k + 1 < n && f > 0.0 {
        lerp_pose(&poses[k], &poses[k + 1], f)
    } else {
        poses[k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, DVec3};
    use rand::SeedableRng;

    #[test]
    fn offsets_are_spread_and_start_at_zero_and_the_flash_ends_in_the_preroll() {
        for seed in 0..20 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let t = Timeline::draw(3, true, &mut rng);
            assert_eq!(*t.offsets.iter().min().unwrap(), 0);
            for i in 0..3 {
                for j in 0..i {
                    assert!((t.offsets[i] - t.offsets[j]).abs() >= 4, "{:?}", t.offsets);
                }
            }
            assert_eq!(t.subframe[0], 0.0);
            assert!(t.subframe.iter().all(|s| s.abs() < 0.45));
            assert!(t.flash.0 >= 4.0 && t.flash.1 > t.flash.0 + 4.0);
            assert!(t.flash.1 + 4.0 <= t.preroll as f64 && t.preroll as f64 <= t.flash.1 + 5.0);
        }
    }

    #[test]
    fn light_level_is_the_lit_share_of_the_exposure() {
        let t = Timeline {
            preroll: 14,
            offsets: vec![0],
            subframe: vec![0.0],
            flash: (4.25, 9.5),
        };
        assert_eq!(t.light_level(2.0), 1.0);
        assert!((t.light_level(4.0) - 0.25).abs() < 1e-12);
        assert_eq!(t.light_level(6.0), 0.0);
        assert!((t.light_level(9.0) - 0.5).abs() < 1e-12);
        assert_eq!(t.light_level(9.5), 1.0);
    }

    #[test]
    fn pose_at_interpolates_between_frames_and_clamps_outside() {
        let a = Pose::new(DQuat::IDENTITY, DVec3::ZERO);
        let b = Pose::new(DQuat::from_rotation_z(0.2), DVec3::new(2.0, 0.0, 0.0));
        let poses = [a, b];
        let mid = pose_at(&poses, 0.5);
        assert!((mid.translation - DVec3::new(1.0, 0.0, 0.0)).length() < 1e-12);
        assert!(mid.rotation.angle_between(DQuat::from_rotation_z(0.1)) < 1e-12);
        assert_eq!(pose_at(&poses, -3.0), a);
        assert_eq!(pose_at(&poses, 7.0), b);
    }
}
