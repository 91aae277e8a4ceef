//! Poses for the frames a tracker could not fit (hidden, lost, skipped), from the tracked
//! frames around each gap.
//!
//! - [`Gap::Linear`]: the centroid linearly and the rotation by slerp, in proportion to the
//!   frame number;
//! - [`Gap::Hermite`]: a cubic Hermite curve through the two ends with the velocities of the
//!   tracked frames next to them (over up to [`VELOCITY_FRAMES`]; centroid and rotation vector
//!   about the first end), where both sides have one; a jaw that keeps moving through a gap
//!   is followed further than a straight line follows it. An end's velocity is the derivative
//!   at the end of a quadratic through those frames for a gap of up to [`SHORT_GAP_FRAMES`],
//!   their mean velocity for a longer one.
//!
//! - **through the bite** ([`GapRule::bite_below_px`]): a lower jaw's gap over frames where
//!   no tooth of either jaw shows (the lips closed) stops at the bite, the arches as scanned
//!   (T_upper⁻¹ T_lower = I), at rest, at the middle of those frames, and each half is filled
//!   by the jaw's rule from its end to the stop ([`bite_stops`], [`BITE_BELOW_PX`] says why).
//!
//! [`GapRule`] picks one per jaw. Its default, linear for the upper jaw (the head moves
//! slowly, so an end's velocity is mostly its fit's noise) and Hermite for the lower, was
//! measured on actor-a's default run of an earlier tracker (833 frames; `relative_mm` over
//! all frames, after the smoothing stage; every Hermite row with the mean velocities):
//!
//! | lower jaw's rule | mean | median | p95 | p99 | max (mm) |
//! |---|---|---|---|---|---|
//! | linear | 1.03 | 0.474 | 5.21 | 11.0 | 15.7 |
//! | Hermite, velocities from every tracked frame | 1.02 | 0.479 | 2.93 | 15.7 | 24.6 |
//! | Hermite, velocities from frames of ≥ ¼ the median mask (the default then) | 0.91 | 0.479 | 3.68 | 8.9 | 15.7 |
//! | the same, ≥ ½ | 0.98 | 0.478 | 4.56 | 8.9 | 15.7 |
//!
//! Without the mask guard ([`GapRule::velocity_min_weight`]) the curve carries a fit's slide
//! on a shrinking mask (the lips closing) across the gap: 24 mm at worst. The gap floor, the
//! truth filled over the same hidden frames by the default rule ([`crate::measure::gap_floor`]),
//! was 0.55 mm at the p95 then (2.03 by the linear rule). With today's tracker, which hides
//! more frames (weak fits too), it is 1.02 mm with the mean velocities and 0.79 mm with the
//! short gaps' quadratic ones ([`SHORT_GAP_FRAMES`]).
//!
//! [`fill_gaps`] works on plain poses and a known/unknown mask so that the same rule gives
//! the tracker its poses and the truth measure its floor ([`crate::measure::gap_floor`]).

use glam::DVec3;
use jawkit_geometry::Pose;
use jawkit_geometry::se3::{so3_exp, so3_log};

/// How a gap between tracked frames is filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gap {
    /// Straight between the ends.
    Linear,
    /// Cubic Hermite with the ends' velocities, each over up to this many frames next to the
    /// end (linear where an end has none).
    Hermite(usize),
}

/// How both jaws' gaps are filled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GapRule {
    /// The upper jaw's rule.
    pub upper: Gap,
    /// The lower jaw's rule.
    pub lower: Gap,
    /// Fill the lower jaw's pose relative to the upper (T_upper⁻¹ T_lower, composed with the
    /// upper's pose, tracked or filled), not in the world: the head's motion then comes from
    /// the upper jaw and only the mandible's own motion is interpolated.
    pub lower_relative: bool,
    /// A frame's velocity counts for a Hermite fill only if its fit had at least this fraction
    /// of the jaw's median mask pixels ([`crate::smooth::sample_weights`]; 0: every tracked
    /// frame): a fit to a sliver between the lips slides, and a Hermite curve would carry the
    /// slide on across the gap.
    pub velocity_min_weight: f64,
    /// A frame where neither jaw shows this many mask pixels (all cameras together; both jaws
    /// segmented) has the lips closed ([`lips_closed`]); a gap of the lower jaw that holds such
    /// frames is filled through the bite ([`BITE_BELOW_PX`]; 0: never).
    pub bite_below_px: u64,
}

impl Default for GapRule {
    fn default() -> Self {
        GapRule {
            upper: Gap::Linear,
            lower: Gap::Hermite(VELOCITY_FRAMES),
            lower_relative: false,
            velocity_min_weight: VELOCITY_MIN_WEIGHT,
            bite_below_px: BITE_BELOW_PX,
        }
    }
}

/// The default [`GapRule::bite_below_px`]: four times the tracker's own limit for a jaw to be
/// fitted at all ([`crate::tracker::LostParams::min_mask_px`]), so that a tooth's corner
/// showing in one camera does not count as an open mouth.
///
/// Why fill through the bite: the lower teeth vanish when the jaw closes, behind the upper
/// incisors (overbite) and the lips, so a lower jaw's long gaps are where the mouth closes
/// and opens again, and a curve from the ends, which are open, stays open across it. On
/// actor-a every lower gap of five frames or more passes within 0.2 mm of the bite, and one
/// 19 frames long ends 5.4 mm off at the bite with a curve from its ends. Where no tooth of
/// either jaw shows, the lips are closed, and a mouth with closed lips is, in a recording of
/// the jaw's range of motion, at or near the bite: the fill then runs from each end's pose and
/// velocity to the bite at rest (T_upper⁻¹ T_lower = I, velocity zero) at the middle of the
/// closed frames ([`bite_stops`]). On the default runs (`relative_mm` over all 833 frames,
/// frames over 1 mm and p95, through the bite against from the ends): actor-a 52 / 1.12 mm
/// against 64 / 1.49, actor-b (not tuned on) 196 / 3.83 against 208 / 4.61; the mean area
/// error at the smoothed poses falls too (actor-a 2.77 → 2.57 %, actor-b 5.43 → 4.65 %), so
/// the masks agree. Thresholds of 50 and 500 px gave 49 and 50 frames over 1 mm on actor-a.
/// The bite is reached at rest: arriving with the speed of a quadratic from the end's
/// velocity fits the truth better (the gap floor's frames over 1 mm 30 → 21) but carries the
/// end velocity's noise twice (54 frames over 1 mm). A capture whose actor holds the lips
/// closed over an open mouth wants `bite_below_px: 0`.
pub const BITE_BELOW_PX: u64 = 200;

/// The default distance from the bite within which a lower jaw is also tried at the bite
/// ([`from_bite_mm`]; the smoothing stage's `bite_snap_mm`), and kept there where the masks
/// fit it better (a lower paper energy).
///
/// Why: a jaw rests at the bite between movements, with the lips apart, and there the lower
/// teeth show only below the upper incisors, so their fit slides: on actor-a, frames
/// 178–197 and 119–124 are at the bite to the digit and their smoothed poses 0.3–1.6 mm off,
/// where the bite's paper energy is lower than theirs (245 against 758 at frame 122). Tried
/// on actor-a's default run first (the smoothed lower jaw at the bite where its energy is
/// lower, `relative_mm` frames over 1 mm and median, from 52 and 0.278 mm): within 0.5 mm 52,
/// 0.266 mm; 1 mm 50, 0.261; 1.5 mm 47–48, 0.260; 2 mm 50–51. In the smoothing stage, within
/// 1.5 mm: actor-a 48 frames, median 0.261 mm, p95 1.12 → 1.03 mm, area error 2.57 → 2.54 %;
/// actor-b (not tuned on) 196 → 184 frames, median 0.475 → 0.461 mm. Further out the jaw is
/// moving, and the bite is another pose.
pub const BITE_SNAP_MM: f64 = 1.5;

/// How far a lower pose is from the bite (mm): the largest distance of the lower `mesh`'s
/// vertices between `lower` and the bite with the upper jaw at `upper`, where the arches are
/// as scanned (T_upper⁻¹ T_lower = I, so the lower jaw's pose is the upper's).
pub fn from_bite_mm(mesh: &jawkit_geometry::Mesh, upper: &Pose, lower: &Pose) -> f64 {
    jawkit_geometry::max_vertex_distance(mesh, lower, upper)
}

/// Per frame, whether the lips are closed: both jaws' masks exist (`Some` pixel counts, all
/// cameras together) and neither has [`GapRule::bite_below_px`] pixels (all false where that
/// is 0).
pub fn lips_closed(mask_px: &[[Option<u64>; 2]], rule: &GapRule) -> Vec<bool> {
    mask_px
        .iter()
        .map(|px| {
            rule.bite_below_px > 0 && px.iter().all(|p| p.is_some_and(|p| p < rule.bite_below_px))
        })
        .collect()
}

/// The frames where a jaw not `known` stops at the bite: the middle frame of each run of
/// `closed` frames that lies inside a gap (a known frame before it and after it).
pub fn bite_stops(known: &[bool], closed: &[bool]) -> Vec<usize> {
    let first = known.iter().position(|&k| k);
    let last = known.iter().rposition(|&k| k);
    let (Some(first), Some(last)) = (first, last) else {
        return Vec::new();
    };
    let closed_at = |k: usize| !known[k] && closed.get(k).copied().unwrap_or(false);
    let mut stops = Vec::new();
    let mut k = first;
    while k < last {
        if !closed_at(k) {
            k += 1;
            continue;
        }
        let start = k;
        while closed_at(k) {
            k += 1;
        }
        stops.push((start + k - 1) / 2);
    }
    stops
}

/// Fills both jaws' gaps (`poses[k] = [upper, lower]`, `known[k]` likewise) by `rule`, a
/// Hermite velocity taken only from known frames that are also `steady`; `centroids` are the
/// jaws' rotation centres in mesh coordinates. A gap of the lower jaw over frames where the
/// lips are closed ([`lips_closed`] of the jaws' `mask_px`; a frame beyond its end counts as
/// open) runs through the bite at rest ([`bite_stops`]).
pub fn fill_pair(
    poses: &mut [[Pose; 2]],
    known: &[[bool; 2]],
    steady: &[[bool; 2]],
    mask_px: &[[Option<u64>; 2]],
    centroids: [DVec3; 2],
    rule: &GapRule,
) {
    let mut upper = column(poses, 0);
    let (known_upper, steady_upper) = (column(known, 0), column(steady, 0));
    fill_steady(
        &mut upper,
        &known_upper,
        &steady_upper,
        centroids[0],
        rule.upper,
    );
    let (known_lower, steady_lower) = (column(known, 1), column(steady, 1));
    let stops = bite_stops(&known_lower, &lips_closed(mask_px, rule));
    let mut lower = column(poses, 1);
    if rule.lower_relative {
        let mut rel: Vec<Pose> = upper
            .iter()
            .zip(&lower)
            .map(|(u, l)| u.inverse().compose(l))
            .collect();
        let at_bite = |_: usize| Pose::IDENTITY;
        let frames = stopped_at_bite(&known_lower, &steady_lower, &stops, at_bite, &mut rel);
        fill_frames(&mut rel, &frames, centroids[1], rule.lower);
        lower = upper.iter().zip(rel).map(|(u, r)| u.compose(&r)).collect();
    } else {
        // at the bite the two arches are as scanned: T_lower = T_upper
        let at_bite = |k: usize| upper[k];
        let frames = stopped_at_bite(&known_lower, &steady_lower, &stops, at_bite, &mut lower);
        fill_frames(&mut lower, &frames, centroids[1], rule.lower);
    }
    for ((p, u), l) in poses.iter_mut().zip(upper).zip(lower) {
        *p = [u, l];
    }
}

/// One jaw's values of a per-frame `[upper, lower]` sequence.
fn column<T: Copy>(pairs: &[[T; 2]], jaw: usize) -> Vec<T> {
    pairs.iter().map(|p| p[jaw]).collect()
}

/// Gives every pose with `known[k] == false` that has known poses before and after it the
/// pose interpolated between the nearest ones (rotations about `centroid`, in mesh
/// coordinates). Known poses and poses outside the first and last known one stay.
pub fn fill_gaps(poses: &mut [Pose], known: &[bool], centroid: DVec3, gap: Gap) {
    fill_steady(poses, known, known, centroid, gap);
}

/// [`fill_gaps`] with the Hermite velocities taken only from known frames that are `steady`
/// (an end that is not, or whose neighbour is not, has no velocity, and its gap is filled
/// linearly).
pub fn fill_steady(poses: &mut [Pose], known: &[bool], steady: &[bool], centroid: DVec3, gap: Gap) {
    fill_frames(poses, &Frames::new(known, steady), centroid, gap);
}

/// What a fill knows of each frame.
struct Frames {
    /// The pose is given (tracked, or a stop at the bite).
    known: Vec<bool>,
    /// A Hermite fill may take a velocity from the frame (known and steady).
    velocity_from: Vec<bool>,
    /// The jaw is at rest there: a Hermite fill's velocity at this end is zero.
    at_rest: Vec<bool>,
}

impl Frames {
    /// The `known` frames, a velocity taken from those also `steady`, none at rest.
    fn new(known: &[bool], steady: &[bool]) -> Frames {
        Frames {
            known: known.to_vec(),
            velocity_from: known.iter().zip(steady).map(|(k, s)| *k && *s).collect(),
            at_rest: vec![false; known.len()],
        }
    }

    /// Frame `k` becomes known, at rest (its pose set by the caller).
    fn stop_at(&mut self, k: usize) {
        self.known[k] = true;
        self.at_rest[k] = true;
    }
}

/// [`Frames::new`] with each of `stops` known and at rest, its pose in `poses` set to
/// `at_bite(k)`.
fn stopped_at_bite(
    known: &[bool],
    steady: &[bool],
    stops: &[usize],
    at_bite: impl Fn(usize) -> Pose,
    poses: &mut [Pose],
) -> Frames {
    let mut frames = Frames::new(known, steady);
    for &k in stops {
        poses[k] = at_bite(k);
        frames.stop_at(k);
    }
    frames
}

/// Fills every pose between two known frames of `frames` ([`fill_steady`]).
fn fill_frames(poses: &mut [Pose], frames: &Frames, centroid: DVec3, gap: Gap) {
    let idx: Vec<usize> = (0..poses.len()).filter(|&k| frames.known[k]).collect();
    for w in idx.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b == a + 1 {
            continue;
        }
        let ends = End::pair(poses, frames, a, b, centroid, gap);
        for (i, p) in poses[a + 1..b].iter_mut().enumerate() {
            *p = ends.at((i + 1) as f64 / (b - a) as f64, centroid);
        }
    }
}

/// The two ends of a gap as centroid and rotation, with per-gap velocities (the change over
/// the whole gap, as a Hermite curve in `s ∈ [0, 1]` wants them), zero for linear.
struct End {
    start: Pose,
    centres: [DVec3; 2],
    /// The end rotation's vector relative to the start's.
    turn: DVec3,
    /// Velocities (per unit s) of the centroid and the rotation vector at both ends.
    velocity: Option<[(DVec3, DVec3); 2]>,
}

impl End {
    /// The gap between known frames `a` and `b`; a velocity comes only from frames where
    /// `velocity_from` holds, the end itself included, and is zero at an end at rest.
    fn pair(poses: &[Pose], frames: &Frames, a: usize, b: usize, c: DVec3, gap: Gap) -> End {
        let (pa, pb) = (poses[a], poses[b]);
        let turn = so3_log(pb.rotation * pa.rotation.inverse());
        let span = (b - a) as f64;
        let velocity = match gap {
            Gap::Linear => None,
            Gap::Hermite(n) => {
                let short = b - a - 1 <= SHORT_GAP_FRAMES;
                let from = &frames.velocity_from;
                let rest = Some((DVec3::ZERO, DVec3::ZERO));
                let before = if frames.at_rest[a] {
                    rest
                } else {
                    run_before(from, a, n)
                        .filter(|_| from[a])
                        .map(|m| end_velocity(&poses[a - m..=a], m, c, short))
                };
                let after = if frames.at_rest[b] {
                    rest
                } else {
                    run_after(from, b, n)
                        .filter(|_| from[b])
                        .map(|m| end_velocity(&poses[b..=b + m], 0, c, short))
                };
                before
                    .zip(after)
                    .map(|(va, vb)| [(va.0 * span, va.1 * span), (vb.0 * span, vb.1 * span)])
            }
        };
        End {
            start: pa,
            centres: [pa.transform_point(c), pb.transform_point(c)],
            turn,
            velocity,
        }
    }

    fn at(&self, s: f64, c: DVec3) -> Pose {
        let (centre, rotvec) = match self.velocity {
            None => (self.centres[0].lerp(self.centres[1], s), self.turn * s),
            Some([(ca, ra), (cb, rb)]) => (
                hermite(self.centres[0], self.centres[1], ca, cb, s),
                hermite(DVec3::ZERO, self.turn, ra, rb, s),
            ),
        };
        let rotation = (so3_exp(rotvec) * self.start.rotation).normalize();
        Pose::new(rotation, centre - rotation * c)
    }
}

/// The default [`GapRule::velocity_min_weight`]. It was 0.25 until the smoothing stage
/// filled the weak fits (those the masks fix less firmly than a quarter of the jaw's median
/// curvature): those are the slivers that slide, and they are no longer known frames. The
/// guard then also refused the velocity of good fits near a gap, where the lips close and
/// the mask shrinks, and the gap was filled straight through a jaw that turned inside it
/// (actor-a, frames 62–68: 3.0 mm off; filled from the true poses by the same rule, 0.19 mm).
/// On the default runs (`--set params.smoothing.velocity_min_weight=W --until
/// tracking_truth`, `relative_mm` p95 / mean / frames over 1 mm): actor-a 0.25 1.73 / 0.480 /
/// 71, 0.2 1.49 / 0.468 / 64, 0.15 and below 1.49 / 0.456 / 64; actor-b 0.25 5.63 / 1.28 /
/// 210, 0.2 4.60 / 1.21 / 208, 0.15 and below 4.61 / 1.20 / 208 (nothing tracked has under
/// a tenth of the median mask: [`crate::tracker::LostParams::min_mask_fraction`] hides it).
pub const VELOCITY_MIN_WEIGHT: f64 = 0.15;

/// The longest gap (frames between the known ends) whose ends' velocities are the
/// derivatives of a quadratic through the frames next to them ([`end_velocity`]); a longer
/// gap takes the mean velocity over those frames. On the default runs (the smoothing stage's
/// fill of the tracked poses, `relative_mm` over all 833 frames; quadratic / mean / split at
/// 12): actor-a p95 2.13 / 1.92 / 1.73 mm and 75 / 77 / 71 frames over 1 mm; actor-b mean
/// 1.40 / 1.30 / 1.28 mm, 213 / 218 / 212 frames over 1 mm. Any split from 9 to 16 frames
/// gives the same on both: their short gaps are 1–9 frames, their long ones 19–30.
pub const SHORT_GAP_FRAMES: usize = 12;

/// The default number of frames next to a gap's end that give its velocity: one frame's
/// difference carries a frame's tracking noise, which the tangent multiplies by the gap's
/// length.
pub const VELOCITY_FRAMES: usize = 3;

/// How many known frames (1..=`frames`) run back without a gap from known frame `a`; `None`
/// if frame `a − 1` is not known.
fn run_before(known: &[bool], a: usize, frames: usize) -> Option<usize> {
    let m = (1..=frames.min(a)).take_while(|&m| known[a - m]).count();
    (m > 0).then_some(m)
}

/// How many known frames (1..=`frames`) run on without a gap after known frame `b`; `None` if
/// frame `b + 1` is not known.
fn run_after(known: &[bool], b: usize, frames: usize) -> Option<usize> {
    let m = (1..=frames)
        .take_while(|&m| b + m < known.len() && known[b + m])
        .count();
    (m > 0).then_some(m)
}

/// The centroid's and the rotation vector's velocity (per frame) at `run[end]`, from the
/// consecutive frames `run` (2 or more): for a `short` gap the derivative there of a
/// quadratic fitted by least squares to the run (a straight line to two frames), else the
/// mean velocity over the run.
///
/// A gap's end is often where the jaw brakes or turns (the lips close on a jaw slowing
/// down), and the mean velocity is the velocity half the run before the end: at actor-a's
/// fastest openings, 8 mm a frame slowing to a stop within 5 frames, it overshoots a 2-frame
/// gap by 1.7 mm, where the quadratic's is 0.2 mm off. Over a long gap the jaw turns again
/// inside it, and the quadratic's noisier derivative, which the tangent multiplies by the
/// gap's length, costs more than its lag ([`SHORT_GAP_FRAMES`]).
fn end_velocity(run: &[Pose], end: usize, c: DVec3, short: bool) -> (DVec3, DVec3) {
    let at = run[end];
    let centre = at.transform_point(c);
    let weights = if short {
        derivative_weights(run.len(), end)
    } else {
        mean_velocity_weights(run.len())
    };
    run.iter()
        .zip(weights)
        .fold((DVec3::ZERO, DVec3::ZERO), |(vc, vr), (p, w)| {
            let dc = p.transform_point(c) - centre;
            let dr = so3_log(p.rotation * at.rotation.inverse());
            (vc + dc * w, vr + dr * w)
        })
}

/// The weights of the mean velocity over `n` samples, forward in time: the last minus the
/// first over `n − 1`.
fn mean_velocity_weights(n: usize) -> Vec<f64> {
    let span = (n - 1) as f64;
    (0..n)
        .map(|k| match k {
            0 => -1.0 / span,
            k if k == n - 1 => 1.0 / span,
            _ => 0.0,
        })
        .collect()
}

/// The weights `w` such that `Σ w[k] x[k]` is the derivative at sample `end` of the least
/// squares polynomial (degree 2, or 1 for two samples) through samples `x[k]` at times
/// `k = 0..n`. They sum to zero, so any constant offset of the samples drops out.
fn derivative_weights(n: usize, end: usize) -> Vec<f64> {
    let t: Vec<f64> = (0..n).map(|k| k as f64 - end as f64).collect();
    if n < 3 {
        let mean = t.iter().sum::<f64>() / n as f64;
        let var: f64 = t.iter().map(|x| (x - mean).powi(2)).sum();
        return t.iter().map(|x| (x - mean) / var).collect();
    }
    // Normal equations of x ≈ a + b t + q t²; b = row 1 of (AᵀA)⁻¹ Aᵀ.
    let moment = |p: i32| t.iter().map(|x| x.powi(p)).sum::<f64>();
    let normal = glam::DMat3::from_cols(
        DVec3::new(n as f64, moment(1), moment(2)),
        DVec3::new(moment(1), moment(2), moment(3)),
        DVec3::new(moment(2), moment(3), moment(4)),
    );
    let row = normal.inverse().row(1);
    t.iter()
        .map(|x| row.dot(DVec3::new(1.0, *x, x * x)))
        .collect()
}

/// The cubic Hermite curve from `p0` to `p1` with end tangents `m0`, `m1`, at `s ∈ [0, 1]`.
fn hermite(p0: DVec3, p1: DVec3, m0: DVec3, m1: DVec3, s: f64) -> DVec3 {
    let (s2, s3) = (s * s, s * s * s);
    p0 * (2.0 * s3 - 3.0 * s2 + 1.0)
        + m0 * (s3 - 2.0 * s2 + s)
        + p1 * (-2.0 * s3 + 3.0 * s2)
        + m1 * (s3 - s2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    fn pose_at(t: f64) -> Pose {
        // a jaw turning about x at 2°/frame and moving along y and z like a parabola
        let r = DQuat::from_rotation_x((2.0 * t).to_radians());
        Pose::new(r, DVec3::new(0.0, 0.5 * t, 0.02 * t * t))
    }

    fn gapped(n: usize, gap: std::ops::Range<usize>) -> (Vec<Pose>, Vec<bool>) {
        sampled(n, gap, pose_at)
    }

    /// `motion` at frames `0..n`, unknown (identity) in `gap`.
    fn sampled(
        n: usize,
        gap: std::ops::Range<usize>,
        motion: impl Fn(f64) -> Pose,
    ) -> (Vec<Pose>, Vec<bool>) {
        let known: Vec<bool> = (0..n).map(|k| !gap.contains(&k)).collect();
        let poses = (0..n)
            .map(|k| {
                if known[k] {
                    motion(k as f64)
                } else {
                    Pose::IDENTITY
                }
            })
            .collect();
        (poses, known)
    }

    fn worst(poses: &[Pose], c: DVec3) -> f64 {
        (0..poses.len())
            .map(|k| {
                let t = pose_at(k as f64);
                (poses[k].transform_point(c) - t.transform_point(c)).length()
                    + so3_log(poses[k].rotation * t.rotation.inverse()).length()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn known_poses_and_the_ends_stay() {
        let (mut p, known) = gapped(10, 0..2);
        let before = p.clone();
        fill_gaps(&mut p, &known, DVec3::ZERO, Gap::Hermite(3));
        assert_eq!(p, before, "a gap with no known pose before it is left");
    }

    #[test]
    fn hermite_follows_a_uniform_motion_exactly_and_the_velocity_spans_three_frames() {
        let c = DVec3::new(3.0, -1.0, 2.0);
        let uniform = |t: f64| {
            let r = DQuat::from_rotation_y((1.5 * t).to_radians());
            // the centroid moves uniformly: translation = centre(t) − r·c
            Pose::new(r, DVec3::new(0.3 * t, -0.2 * t, 0.1 * t) - r * c)
        };
        let (mut p, known) = sampled(20, 6..14, uniform);
        fill_gaps(&mut p, &known, c, Gap::Hermite(3));
        for (k, q) in p.iter().enumerate() {
            let t = uniform(k as f64);
            assert!(
                (q.transform_point(c) - t.transform_point(c)).length() < 1e-9,
                "frame {k}"
            );
            assert!(
                so3_log(q.rotation * t.rotation.inverse()).length() < 1e-9,
                "frame {k}"
            );
        }
        assert_eq!(run_before(&known, 5, 3), Some(3));
        assert_eq!(run_after(&known, 14, 3), Some(3));
        assert_eq!(run_after(&known, 18, 3), Some(1));
        assert_eq!(run_before(&known, 1, 3), Some(1));
        assert_eq!(run_before(&known, 0, 3), None);
        assert_eq!(run_before(&known, 5, 1), Some(1));
    }

    #[test]
    fn the_end_derivative_weights_have_known_values() {
        let close = |a: Vec<f64>, b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(derivative_weights(2, 1), &[-1.0, 1.0]));
        assert!(close(derivative_weights(2, 0), &[-1.0, 1.0]));
        // the one-sided second-order differences (3x₀ − 4x₁ + x₂)/2 and its mirror
        assert!(close(derivative_weights(3, 2), &[0.5, -2.0, 1.5]));
        assert!(close(derivative_weights(3, 0), &[-1.5, 2.0, -0.5]));
        // four samples: the least squares quadratic, exact on any quadratic
        let w = derivative_weights(4, 3);
        let x = |t: f64| 2.0 - 0.7 * t + 0.3 * t * t;
        let d: f64 = w.iter().enumerate().map(|(k, w)| w * x(k as f64)).sum();
        assert!((d - (-0.7 + 0.6 * 3.0)).abs() < 1e-12, "{d}");
        assert!(w.iter().sum::<f64>().abs() < 1e-12);
        let third = 1.0 / 3.0;
        assert!(close(mean_velocity_weights(4), &[-third, 0.0, 0.0, third]));
    }

    #[test]
    fn hermite_follows_a_braking_jaw_exactly_over_a_short_gap() {
        // The centroid brakes uniformly to a stop and turns back (x = 8t − 0.5t²), the
        // rotation likewise about a fixed axis: a cubic Hermite with the ends' true velocities
        // reproduces it, and the fitted quadratic's derivative is the true velocity.
        let c = DVec3::new(0.0, -20.0, 5.0);
        let braking = |t: f64| {
            let r = DQuat::from_rotation_x((1.2 * t - 0.08 * t * t).to_radians());
            Pose::new(r, DVec3::new(8.0 * t - 0.5 * t * t, 0.1 * t, 0.0) - r * c)
        };
        let (mut p, known) = sampled(16, 6..9, braking);
        fill_gaps(&mut p, &known, c, Gap::Hermite(3));
        for (k, q) in p.iter().enumerate().take(9).skip(6) {
            let t = braking(k as f64);
            let off = (q.transform_point(c) - t.transform_point(c)).length();
            assert!(off < 1e-9, "frame {k}: {off} mm");
            assert!(so3_log(q.rotation * t.rotation.inverse()).length() < 1e-9);
        }
    }

    #[test]
    fn linear_follows_a_uniform_motion_exactly() {
        let c = DVec3::new(0.0, 0.0, 0.0);
        let uniform = |t: f64| {
            Pose::new(
                DQuat::from_rotation_x((2.0 * t).to_radians()),
                DVec3::new(0.0, 0.5 * t, 0.0),
            )
        };
        let known: Vec<bool> = (0..12).map(|k| !(3..9).contains(&k)).collect();
        let mut p: Vec<Pose> = (0..12).map(|k| uniform(k as f64)).collect();
        for (k, q) in p.iter_mut().enumerate() {
            if !known[k] {
                *q = Pose::IDENTITY;
            }
        }
        fill_gaps(&mut p, &known, c, Gap::Linear);
        for (k, q) in p.iter().enumerate() {
            let t = uniform(k as f64);
            assert!((q.translation - t.translation).length() < 1e-9, "frame {k}");
            assert!(
                so3_log(q.rotation * t.rotation.inverse()).length() < 1e-9,
                "frame {k}"
            );
        }
    }

    #[test]
    fn hermite_follows_an_accelerating_motion_closer_than_linear() {
        let c = DVec3::new(1.0, 2.0, 3.0);
        let (mut lin, known) = gapped(30, 8..22);
        let mut her = lin.clone();
        fill_gaps(&mut lin, &known, c, Gap::Linear);
        fill_gaps(&mut her, &known, c, Gap::Hermite(3));
        let (el, eh) = (worst(&lin, c), worst(&her, c));
        assert!(eh < 0.5 * el, "hermite {eh} against linear {el}");
    }

    #[test]
    fn hermite_without_a_neighbour_velocity_is_linear() {
        let c = DVec3::ZERO;
        // the gap starts at frame 1: frame 0 is known but has no known frame before it
        let (mut lin, known) = gapped(10, 1..5);
        let mut her = lin.clone();
        fill_gaps(&mut lin, &known, c, Gap::Linear);
        fill_gaps(&mut her, &known, c, Gap::Hermite(3));
        assert_eq!(lin, her);
    }

    #[test]
    fn a_relative_fill_keeps_the_head_motion_of_the_tracked_upper_jaw() {
        // the head sways (not linear in time), the mandible opens uniformly relative to it;
        // the lower jaw is hidden in frames 5..12, the upper tracked throughout
        let c = [DVec3::new(0.0, 10.0, 0.0), DVec3::new(0.0, -10.0, 0.0)];
        let head = |k: usize| {
            let t = k as f64;
            Pose::new(
                DQuat::from_rotation_z(0.1 * (t * 0.7).sin()),
                DVec3::new(2.0 * (t * 0.5).sin(), 0.0, 0.0),
            )
        };
        // the opening turns about the lower jaw's centroid, which the fill rotates about
        let open = |k: usize| {
            let r = DQuat::from_rotation_x(0.01 * k as f64);
            Pose::new(r, c[1] - r * c[1])
        };
        let truth: Vec<[Pose; 2]> = (0..18)
            .map(|k| [head(k), head(k).compose(&open(k))])
            .collect();
        let known: Vec<[bool; 2]> = (0..18).map(|k| [true, !(5..12).contains(&k)]).collect();
        let rel_error = |rule: &GapRule| {
            let mut p = truth.clone();
            fill_pair(&mut p, &known, &known, &[], c, rule);
            (0..18)
                .map(|k| {
                    let got = p[k][0].inverse().compose(&p[k][1]);
                    let want = open(k);
                    (got.transform_point(c[1]) - want.transform_point(c[1])).length()
                        + so3_log(got.rotation * want.rotation.inverse()).length()
                })
                .fold(0.0, f64::max)
        };
        let relative = GapRule {
            upper: Gap::Linear,
            lower: Gap::Linear,
            lower_relative: true,
            velocity_min_weight: 0.0,
            bite_below_px: 0,
        };
        let world = GapRule {
            lower_relative: false,
            ..relative
        };
        assert!(rel_error(&relative) < 1e-9, "{}", rel_error(&relative));
        assert!(rel_error(&world) > 0.1, "{}", rel_error(&world));
    }

    #[test]
    fn an_end_whose_frames_are_not_steady_gives_no_velocity() {
        let c = DVec3::new(1.0, 2.0, 3.0);
        let (mut lin, known) = gapped(30, 8..22);
        let mut her = lin.clone();
        // the frames before the gap were fitted to slivers: no velocity there, so linear
        let steady: Vec<bool> = (0..30).map(|k| !(5..8).contains(&k)).collect();
        fill_gaps(&mut lin, &known, c, Gap::Linear);
        fill_steady(&mut her, &known, &steady, c, Gap::Hermite(3));
        assert_eq!(lin, her);
    }

    #[test]
    fn the_distance_from_the_bite_is_that_from_the_upper_jaw_s_pose() {
        let mesh = jawkit_geometry::Mesh {
            positions: vec![DVec3::new(10.0, 0.0, 0.0), DVec3::new(0.0, 5.0, 0.0)],
            ..Default::default()
        };
        let upper = Pose::new(DQuat::from_rotation_z(0.3), DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(from_bite_mm(&mesh, &upper, &upper), 0.0);
        // the lower jaw dropped 2 mm in its own frame: every vertex 2 mm off
        let lower = upper.compose(&Pose::new(DQuat::IDENTITY, DVec3::new(0.0, -2.0, 0.0)));
        assert!((from_bite_mm(&mesh, &upper, &lower) - 2.0).abs() < 1e-12);
        // turned by 0.1 rad about its origin: the far vertex moves 2 · 10 · sin(0.05)
        let lower = upper.compose(&Pose::new(DQuat::from_rotation_z(0.1), DVec3::ZERO));
        let want = 20.0 * 0.05f64.sin();
        assert!((from_bite_mm(&mesh, &upper, &lower) - want).abs() < 1e-12);
    }

    #[test]
    fn the_lips_are_closed_where_both_jaws_are_segmented_and_show_too_few_pixels() {
        let rule = GapRule {
            bite_below_px: 100,
            ..GapRule::default()
        };
        let px = [
            [Some(99), Some(0)],
            [Some(100), Some(0)],
            [Some(0), Some(100)],
            [None, Some(0)],
            [Some(0), None],
        ];
        assert_eq!(lips_closed(&px, &rule), [true, false, false, false, false]);
        let never = GapRule {
            bite_below_px: 0,
            ..rule
        };
        assert_eq!(lips_closed(&px, &never), [false; 5]);
    }

    #[test]
    fn a_stop_is_the_middle_of_each_closed_run_inside_a_gap() {
        //               0      1     2     3     4     5     6     7     8     9
        let known = [
            false, true, false, false, false, false, false, true, false, false,
        ];
        let closed = [
            true, false, true, true, false, true, false, true, true, true,
        ];
        // frame 0 is before the first known frame and 8..9 after the last: no stop there;
        // the known frame 7 is not a stop even where the lips are closed
        assert_eq!(bite_stops(&known, &closed), [2, 5]);
        // closed frames given for fewer frames than there are: the rest count as open
        assert_eq!(bite_stops(&known, &closed[..3]), [2]);
        assert_eq!(bite_stops(&known, &[]), Vec::<usize>::new());
        assert_eq!(bite_stops(&[false; 4], &[true; 4]), Vec::<usize>::new());
    }

    /// A lower jaw that closes onto the upper jaw (the identity relative pose) at frame 10 and
    /// opens again, hidden over frames 4..=16, the lips closed over 8..=12; the upper jaw
    /// moves with the head and is always known.
    fn closing(k: usize, head: bool) -> [Pose; 2] {
        let t = k as f64;
        let upper = if head {
            Pose::new(
                DQuat::from_rotation_z(0.002 * t),
                DVec3::new(0.1 * t, 0.0, 0.0),
            )
        } else {
            Pose::IDENTITY
        };
        let open = DQuat::from_rotation_x(0.02 * (t - 10.0).abs());
        [upper, upper.compose(&Pose::new(open, DVec3::ZERO))]
    }

    fn fill_closing(rule: &GapRule) -> Vec<[Pose; 2]> {
        let known: Vec<[bool; 2]> = (0..21).map(|k| [true, !(4..=16).contains(&k)]).collect();
        // the lips closed over 8..=12: neither jaw shows a pixel
        let px: Vec<[Option<u64>; 2]> = (0..21)
            .map(|k| {
                if (8..=12).contains(&k) {
                    [Some(0); 2]
                } else {
                    [Some(5000); 2]
                }
            })
            .collect();
        let mut poses: Vec<[Pose; 2]> = (0..21).map(|k| closing(k, true)).collect();
        for (p, k) in poses.iter_mut().zip(&known) {
            if !k[1] {
                p[1] = Pose::IDENTITY;
            }
        }
        let c = [DVec3::new(0.0, 10.0, 0.0), DVec3::new(0.0, 40.0, 5.0)];
        fill_pair(&mut poses, &known, &known, &px, c, rule);
        poses
    }

    fn relative_turn(p: &[Pose; 2]) -> f64 {
        so3_log(p[0].inverse().compose(&p[1]).rotation).length()
    }

    #[test]
    fn a_lower_gap_where_the_lips_close_runs_through_the_bite_at_rest() {
        for lower_relative in [false, true] {
            let rule = GapRule {
                lower_relative,
                ..GapRule::default()
            };
            let p = fill_closing(&rule);
            // the stop: the arches as scanned, T_upper⁻¹ T_lower = I
            let at = p[10][0].inverse().compose(&p[10][1]);
            assert!(at.translation.length() < 1e-9 && relative_turn(&p[10]) < 1e-9);
            // at rest there: the frames either side are as far from the bite as each other,
            // to first order (a jaw arriving with speed would be much further off)
            let (before, after) = (relative_turn(&p[9]), relative_turn(&p[11]));
            assert!(before < 0.01 && after < 0.01, "{before} {after}");
            assert!((before - after).abs() < 0.005, "{before} {after}");
            // the known frames stay, the upper jaw is its own
            for k in [0, 3, 17, 20] {
                let want = closing(k, true);
                assert_eq!(p[k][0], want[0], "frame {k}");
                let off = p[k][1].inverse().compose(&want[1]);
                assert!(
                    off.translation.length() < 1e-9 && relative_turn(&[off, Pose::IDENTITY]) < 1e-9
                );
            }
            // each half leaves its end towards the bite: the turn falls through the gap
            let turns: Vec<f64> = (3..=10).map(|k| relative_turn(&p[k])).collect();
            assert!(turns.windows(2).all(|w| w[1] < w[0]), "{turns:?}");
        }
    }

    #[test]
    fn without_the_bite_the_gap_is_filled_from_its_open_ends() {
        let rule = GapRule {
            bite_below_px: 0,
            ..GapRule::default()
        };
        let through = fill_closing(&GapRule::default());
        let open = fill_closing(&rule);
        // the ends are open by 0.12 rad and close at 0.02 rad a frame: a curve between them
        // stays open, the truth (and the stop) is closed at frame 10
        assert!(
            relative_turn(&open[10]) > 0.05,
            "{}",
            relative_turn(&open[10])
        );
        let error = |p: &[[Pose; 2]]| {
            (0..21)
                .map(|k| (relative_turn(&p[k]) - relative_turn(&closing(k, false))).abs())
                .fold(0.0, f64::max)
        };
        assert!(
            error(&through) < 0.5 * error(&open),
            "{} {}",
            error(&through),
            error(&open)
        );
    }
}
