//! A frame's start state as integers: the part of a per-frame cache key that says where the
//! frame starts (see the `tracking` stage's documentation).
//!
//! A frame starts from a [`Start`] made from the frames before it. Its poses are rounded to a
//! grid ([`quantise_pose`]: rotation vector to [`ROTATION_STEP_RAD`], translation to
//! [`TRANSLATION_STEP_MM`]) and its reference area error to quarter-octave buckets
//! ([`quantise_reference`]); the tracker then starts from exactly the rounded start
//! ([`StartKey::start`]), so a frame's result is a function of its key, and a re-tracked frame
//! whose result rounds to the same integers leaves the next frame's key unchanged (the cascade
//! of an incremental re-tracking stops there).

use glam::{DQuat, DVec3};
use jawkit_geometry::Pose;

use crate::Start;

/// Step of the quantised rotation vector (rad), 0.57°: about 0.3 mm at the teeth, the size of
/// the translation step.
///
/// Why this coarse: a re-tracked frame leaves the next frame's key unchanged only where its
/// result rounds to the same integers, so the grid must be coarse against how far the result
/// moves when the start moves by one step. The tracker converges to a few µm in clear
/// passages, but a re-segmentation still moves its result by 0.01–0.1 mm, and on the old grid
/// (1e-3 rad, 0.05 mm) that crossed a step in most frames: on actor-a 5 re-segmentations
/// re-tracked 122 of 833 frames (60 of them in a lip episode) and 123 of the first 240. On this
/// grid, 8 of 833 and 5 of 240 (`track_capture --cascade true`); 5e-3 rad and 0.25 mm re-tracked
/// 16 and 44. Starting up to half a step (0.25 mm) off the previous pose is well inside the
/// optimiser's reach (the jaws move up to 5 mm between frames); the smoothed `relative_mm`
/// median moved from 0.500 to 0.527 mm on that run, p95 4.09 to 4.05 mm.
pub const ROTATION_STEP_RAD: f64 = 1e-2;
/// Step of the quantised translation (mm); see [`ROTATION_STEP_RAD`].
pub const TRANSLATION_STEP_MM: f64 = 0.5;
/// Buckets per octave of the quantised reference area error.
pub const REFERENCE_BUCKETS_PER_OCTAVE: f64 = 4.0;

/// A pose as integers: its rotation vector (quaternion with w ≥ 0, angle ≤ π) in steps of
/// [`ROTATION_STEP_RAD`] and its translation in steps of [`TRANSLATION_STEP_MM`], rounded.
pub fn quantise_pose(p: &Pose) -> [i64; 6] {
    let q = if p.rotation.w < 0.0 {
        -p.rotation
    } else {
        p.rotation
    };
    let v = q.normalize().to_scaled_axis();
    let t = p.translation;
    let r = |x: f64, s: f64| (x / s).round() as i64;
    [
        r(v.x, ROTATION_STEP_RAD),
        r(v.y, ROTATION_STEP_RAD),
        r(v.z, ROTATION_STEP_RAD),
        r(t.x, TRANSLATION_STEP_MM),
        r(t.y, TRANSLATION_STEP_MM),
        r(t.z, TRANSLATION_STEP_MM),
    ]
}

/// The pose of quantised integers ([`quantise_pose`]'s inverse up to the rounding).
pub fn dequantise_pose(q: &[i64; 6]) -> Pose {
    let v = DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64) * ROTATION_STEP_RAD;
    let t = DVec3::new(q[3] as f64, q[4] as f64, q[5] as f64) * TRANSLATION_STEP_MM;
    Pose::new(DQuat::from_scaled_axis(v), t)
}

/// The pose rounded to the quantisation grid.
pub fn quantised(p: &Pose) -> Pose {
    dequantise_pose(&quantise_pose(p))
}

/// A reference area error (%) as its bucket: round(4·log2(max(r, 0.01))), a quarter octave
/// (19 %) wide. The reference only sets the lost-tracking limit (a multiple of it), so a
/// coarse bucket keeps a slightly different area error of one frame from re-tracking the ten
/// frames whose reference it enters.
pub fn quantise_reference(r: f64) -> i64 {
    (r.max(0.01).log2() * REFERENCE_BUCKETS_PER_OCTAVE).round() as i64
}

/// The reference area error (%) of a bucket.
pub fn dequantise_reference(b: i64) -> f64 {
    (b as f64 / REFERENCE_BUCKETS_PER_OCTAVE).exp2()
}

/// A start state as integers: the previous pose, the pose before (or none), the reference
/// bucket (or none).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StartKey {
    /// [`Start::previous`], quantised.
    pub previous: [i64; 6],
    /// [`Start::before`], quantised.
    pub before: Option<[i64; 6]>,
    /// [`Start::reference_area_error_pct`], as its bucket.
    pub reference: Option<i64>,
    /// [`Start::lost_fit`], quantised.
    pub lost_fit: Option<[i64; 6]>,
    /// [`Start::reference_mask_px`], as its bucket ([`quantise_reference`]).
    pub mask_reference: Option<i64>,
    /// Whether the start has a [`Start::motion`] (then the motion of `previous` and `before`).
    pub motion: bool,
}

impl StartKey {
    /// The integers of a start.
    pub fn of(s: &Start) -> StartKey {
        StartKey {
            previous: quantise_pose(&s.previous),
            before: s.before.as_ref().map(quantise_pose),
            reference: s.reference_area_error_pct.map(quantise_reference),
            lost_fit: s.lost_fit.as_ref().map(quantise_pose),
            mask_reference: s.reference_mask_px.map(quantise_reference),
            motion: s.motion.is_some() && s.before.is_some(),
        }
    }

    /// The start the tracker runs from: the integers as poses and a reference.
    pub fn start(&self) -> Start {
        let previous = dequantise_pose(&self.previous);
        let before = self.before.as_ref().map(dequantise_pose);
        Start {
            previous,
            before,
            motion: Start::step_motion(&previous, before.as_ref()).filter(|_| self.motion),
            reference_area_error_pct: self.reference.map(dequantise_reference),
            lost_fit: self.lost_fit.as_ref().map(dequantise_pose),
            reference_mask_px: self.mask_reference.map(dequantise_reference),
        }
    }

    /// The text a cache key hashes: every integer in order, then whether `before` and the
    /// reference are present (so that a missing part cannot alias the integers of another),
    /// then the lost fit's integers after the word `lost` and the mask reference's bucket after
    /// the word `mask` where there are such, and the word `motion` where the start has one (so
    /// a key without them reads as before they were parts of a start).
    pub fn key_text(&self) -> String {
        let ints: Vec<i64> = self
            .previous
            .iter()
            .chain(self.before.iter().flatten())
            .copied()
            .chain(self.reference.iter().copied())
            .collect();
        let lost = match &self.lost_fit {
            Some(q) => format!(" lost {q:?}"),
            None => String::new(),
        };
        let mask = match self.mask_reference {
            Some(b) => format!(" mask {b}"),
            None => String::new(),
        };
        let motion = if self.motion { " motion" } else { "" };
        format!(
            "{ints:?} {} {}{lost}{mask}{motion}",
            self.before.is_some(),
            self.reference.is_some()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantised_poses_are_on_the_grid_and_idempotent() {
        let p = Pose::new(
            DQuat::from_scaled_axis(DVec3::new(0.3, -1.2, 0.05)),
            DVec3::new(10.00049, -3.2, 7.77777),
        );
        let q = quantise_pose(&p);
        let expect = |v: f64, step: f64| (v / step).round() as i64;
        assert_eq!(
            q,
            [
                expect(0.3, ROTATION_STEP_RAD),
                expect(-1.2, ROTATION_STEP_RAD),
                expect(0.05, ROTATION_STEP_RAD),
                expect(10.00049, TRANSLATION_STEP_MM),
                expect(-3.2, TRANSLATION_STEP_MM),
                expect(7.77777, TRANSLATION_STEP_MM),
            ]
        );
        let back = dequantise_pose(&q);
        assert_eq!(quantise_pose(&back), q);
        assert_eq!(quantised(&back), back);
        // Half a step per component at most.
        assert!(back.rotation.angle_between(p.rotation) < ROTATION_STEP_RAD);
        assert!((back.translation - p.translation).length() < TRANSLATION_STEP_MM);
        // q and -q are the same rotation: the same integers.
        let neg = Pose::new(-p.rotation, p.translation);
        assert_eq!(quantise_pose(&neg), q);
    }

    #[test]
    fn reference_buckets_are_a_quarter_octave() {
        assert_eq!(quantise_reference(1.0), 0);
        assert_eq!(quantise_reference(2.0), 4);
        assert_eq!(quantise_reference(1.05), 0);
        assert_eq!(quantise_reference(0.0), quantise_reference(0.01));
        assert!((dequantise_reference(4) - 2.0).abs() < 1e-12);
        assert_eq!(quantise_reference(dequantise_reference(-7)), -7);
    }

    #[test]
    fn starts_round_trip_through_their_integers() {
        let s = Start {
            previous: Pose::new(DQuat::from_rotation_z(0.5), DVec3::new(1.0, 2.0, 3.0)),
            before: Some(Pose::IDENTITY),
            motion: Some(Pose::new(
                DQuat::from_rotation_z(0.5),
                DVec3::new(1.0, 2.0, 3.0),
            )),
            reference_area_error_pct: Some(0.8),
            lost_fit: Some(Pose::new(
                DQuat::from_rotation_x(0.1),
                DVec3::new(0.0, 5.0, 0.0),
            )),
            reference_mask_px: Some(4000.0),
        };
        let q = StartKey::of(&s);
        assert_eq!(StartKey::of(&q.start()), q);
        assert!(q.lost_fit.is_some());
        assert_eq!(q.mask_reference, Some(quantise_reference(4000.0)));
        assert_eq!(StartKey::of(&Start::initial(Pose::IDENTITY)).before, None);
    }

    #[test]
    fn the_key_text_tells_missing_parts_from_integers() {
        let full = StartKey {
            previous: [1, 2, 3, 4, 5, 6],
            before: Some([0; 6]),
            reference: Some(-3),
            lost_fit: None,
            mask_reference: None,
            motion: false,
        };
        assert_eq!(
            full.key_text(),
            "[1, 2, 3, 4, 5, 6, 0, 0, 0, 0, 0, 0, -3] true true"
        );
        let bare = StartKey {
            before: None,
            reference: None,
            ..full
        };
        assert_eq!(bare.key_text(), "[1, 2, 3, 4, 5, 6] false false");
        // Six more integers from `before` or one from the reference read differently.
        let only_reference = StartKey {
            before: None,
            ..full
        };
        assert_ne!(only_reference.key_text(), full.key_text());
        assert!(only_reference.key_text().ends_with("false true"));
        // A lost fit adds its integers after a word of its own.
        let lost = StartKey {
            lost_fit: Some([7; 6]),
            ..full
        };
        assert_eq!(
            lost.key_text(),
            format!("{} lost [7, 7, 7, 7, 7, 7]", full.key_text())
        );
        let mask = StartKey {
            mask_reference: Some(47),
            ..lost
        };
        assert_eq!(mask.key_text(), format!("{} mask 47", lost.key_text()));
        let moving = StartKey {
            motion: true,
            ..mask
        };
        assert_eq!(moving.key_text(), format!("{} motion", mask.key_text()));
    }

    #[test]
    fn a_start_keeps_its_motion_through_its_integers_only_where_it_had_one() {
        let previous = Pose::new(DQuat::from_rotation_x(0.2), DVec3::new(0.0, 40.0, 240.0));
        let before = Pose::new(DQuat::from_rotation_x(0.17), DVec3::new(0.0, 39.0, 239.0));
        let s = Start {
            previous,
            before: Some(before),
            motion: Start::step_motion(&previous, Some(&before)),
            reference_area_error_pct: None,
            lost_fit: None,
            reference_mask_px: None,
        };
        let back = StartKey::of(&s).start();
        let (p, b) = (back.previous, back.before.unwrap());
        assert_eq!(back.motion, Start::step_motion(&p, Some(&b)));
        // The motion of the rounded poses: within the rounding of two poses of the original
        // (here a 0.03 rad turn and a 1.4 mm step, 240 mm from the origin).
        let (m, got) = (s.motion.unwrap(), back.motion.unwrap());
        assert!(got.rotation.angle_between(m.rotation) < 2.0 * ROTATION_STEP_RAD);
        let at_jaw = DVec3::new(0.0, 40.0, 240.0);
        let moved = (got.transform_point(at_jaw) - m.transform_point(at_jaw)).length();
        assert!(
            moved < 2.0 * TRANSLATION_STEP_MM + 2.0 * ROTATION_STEP_RAD * 50.0,
            "{moved}"
        );
        let still = StartKey::of(&Start { motion: None, ..s }).start();
        assert_eq!((still.motion, still.before.is_some()), (None, true));
    }
}
