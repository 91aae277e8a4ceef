//! The motion script: what the actor does over the recording, independent of the frame count.
//!
//! The script is a fixed list of passages with nominal durations (seconds). A recording of N
//! frames shares its frames out over the passages in proportion to their durations (largest
//! remainder, ties to the earlier passage), and each passage's frames sample its own phase
//! 0 ≤ φ < 1 evenly, so the frame count sets only how densely the whole script is sampled.
//! Every passage starts and ends with the teeth in occlusion, so its first frame has the
//! identity relative pose. Short passages of large motion are the "fast" passages.
//!
//! Throughout, the head moves smoothly (sums of a few sinusoids of random phase, a few
//! degrees and millimetres), so the upper teeth pose varies too.

use glam::{DQuat, DVec3};
use jawkit_geometry::Pose;
use rand::{Rng, RngExt};
use serde::Serialize;

use crate::joint::Controls;

/// What a passage exercises (the capture format's `passages` kinds).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PassageKind {
    /// Opening and closing cycles.
    Opening,
    /// Lateral excursions (at some opening).
    Lateral,
    /// Protrusion and retrusion.
    Protrusion,
    /// Chewing cycles.
    Chewing,
    /// Free combinations of everything.
    Free,
}

/// A passage of the recording: frames `first..=last`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Passage {
    /// What it exercises.
    pub kind: PassageKind,
    /// First frame (inclusive).
    pub first: usize,
    /// Last frame (inclusive).
    pub last: usize,
}

/// How one passage drives the controls over its phase.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Open-close cycles to the given peak openings.
    Cycles {
        /// Peak opening of each cycle (0..1).
        peaks: Vec<f64>,
    },
    /// Hold an opening, sweep lateral to the left then to the right.
    Lateral {
        /// The held opening.
        opening: f64,
    },
    /// Hold an opening, protrude fully, then retrude fully.
    Protrusion {
        /// The held opening.
        opening: f64,
    },
    /// Chewing loops: open, swing to the working side, close from there.
    Chewing {
        /// Number of cycles.
        cycles: usize,
        /// +1: chewing on the left, −1: on the right.
        side: f64,
        /// Peak opening (0..1).
        peak: f64,
    },
    /// Random smooth combination of opening, lateral and protrusion.
    Free,
}

/// One passage of the script.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Segment {
    /// Passage kind.
    pub kind: PassageKind,
    /// Nominal duration (s).
    pub duration_s: f64,
    /// The control profile.
    pub profile: Profile,
}

/// The actor's script: every range, several speeds (see the module docs).
pub fn script() -> Vec<Segment> {
    use PassageKind as K;
    use Profile as P;
    let seg = |kind, duration_s, profile| Segment {
        kind,
        duration_s,
        profile,
    };
    vec![
        seg(
            K::Opening,
            4.0,
            P::Cycles {
                peaks: vec![1.0, 0.85],
            },
        ),
        seg(K::Lateral, 3.0, P::Lateral { opening: 0.0 }),
        seg(K::Protrusion, 2.5, P::Protrusion { opening: 0.0 }),
        seg(
            K::Opening,
            2.5,
            P::Cycles {
                peaks: vec![0.6, 1.0, 0.8],
            },
        ),
        seg(K::Lateral, 2.5, P::Lateral { opening: 0.3 }),
        seg(K::Lateral, 2.5, P::Lateral { opening: 0.6 }),
        seg(K::Protrusion, 2.0, P::Protrusion { opening: 0.35 }),
        seg(
            K::Chewing,
            4.0,
            P::Chewing {
                cycles: 5,
                side: -1.0,
                peak: 0.35,
            },
        ),
        seg(
            K::Chewing,
            3.0,
            P::Chewing {
                cycles: 4,
                side: 1.0,
                peak: 0.3,
            },
        ),
        seg(K::Free, 4.0, P::Free),
        seg(K::Lateral, 1.5, P::Lateral { opening: 0.15 }),
        seg(K::Opening, 2.5, P::Cycles { peaks: vec![1.0] }),
    ]
}

/// Where each frame falls in the script.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameTime {
    /// Index into [`script`].
    pub segment: usize,
    /// Phase within the passage, 0 ≤ φ < 1.
    pub phase: f64,
    /// Global script time, 0..1 (for the head and the small freedoms).
    pub time: f64,
}

/// Shares `frames` out over the script's passages and lists the passages that got frames.
pub fn schedule(segments: &[Segment], frames: usize) -> (Vec<FrameTime>, Vec<Passage>) {
    let total: f64 = segments.iter().map(|s| s.duration_s).sum();
    let exact: Vec<f64> = segments
        .iter()
        .map(|s| frames as f64 * s.duration_s / total)
        .collect();
    let mut counts: Vec<usize> = exact.iter().map(|e| e.floor() as usize).collect();
    let mut left = frames - counts.iter().sum::<usize>();
    let mut order: Vec<usize> = (0..segments.len()).collect();
    order.sort_by(|&a, &b| {
        (exact[b] - exact[b].floor())
            .total_cmp(&(exact[a] - exact[a].floor()))
            .then(a.cmp(&b))
    });
    for &i in order.iter().cycle() {
        if left == 0 {
            break;
        }
        counts[i] += 1;
        left -= 1;
    }
    let mut times = Vec::with_capacity(frames);
    let mut passages = Vec::new();
    let mut start = 0.0;
    for (k, (seg, &n)) in segments.iter().zip(&counts).enumerate() {
        if n > 0 {
            passages.push(Passage {
                kind: seg.kind,
                first: times.len(),
                last: times.len() + n - 1,
            });
        }
        for j in 0..n {
            let phase = j as f64 / n as f64;
            times.push(FrameTime {
                segment: k,
                phase,
                time: (start + phase * seg.duration_s) / total,
            });
        }
        start += seg.duration_s;
    }
    (times, passages)
}

/// 0 → 1 → 0 over one period (a Hann window).
fn hann(x: f64) -> f64 {
    0.5 - 0.5 * (std::f64::consts::TAU * x).cos()
}

/// Smooth step from 0 at `a` to 1 at `b`.
fn smoothstep(a: f64, b: f64, x: f64) -> f64 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Hold 1 in the middle, ramp in over the first and out over the last 15 %.
fn plateau(x: f64) -> f64 {
    smoothstep(0.0, 0.15, x) * (1.0 - smoothstep(0.85, 1.0, x))
}

/// A smooth random signal: a sum of sinusoids with random frequencies and phases.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Wiggle {
    /// `(cycles over the domain, phase (rad), weight)` of each term.
    pub terms: Vec<(f64, f64, f64)>,
}

impl Wiggle {
    /// `n` terms with frequencies in `cycles` and weights normalised so |value| ≤ 1.
    pub fn random(rng: &mut impl Rng, n: usize, cycles: (f64, f64)) -> Self {
        let mut terms: Vec<(f64, f64, f64)> = (0..n)
            .map(|_| {
                (
                    rng.random_range(cycles.0..cycles.1),
                    rng.random_range(0.0..std::f64::consts::TAU),
                    rng.random_range(0.5..1.0),
                )
            })
            .collect();
        let sum: f64 = terms.iter().map(|t| t.2).sum();
        for t in &mut terms {
            t.2 /= sum;
        }
        Self { terms }
    }

    /// The value at `x` in 0..1, within −1..1.
    pub fn at(&self, x: f64) -> f64 {
        self.terms
            .iter()
            .map(|(f, p, w)| w * (std::f64::consts::TAU * f * x + p).sin())
            .sum()
    }
}

/// How the actor moves apart from the script: the head and the small freedoms.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MotionParams {
    /// Largest head rotation about each axis (degrees).
    pub head_rotation_deg: f64,
    /// Largest head translation along each axis (mm).
    pub head_translation_mm: f64,
    /// Scale of the small freedoms (side play, lead, lift), 0..1.
    pub extras: f64,
}

/// The random parts of one actor's motion, drawn from the seed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MotionRandom {
    /// Head rotation about x, y, z.
    pub head_rotation: [Wiggle; 3],
    /// Head translation along x, y, z.
    pub head_translation: [Wiggle; 3],
    /// Free passage: opening, lateral, protrusion.
    pub free: [Wiggle; 3],
    /// Side play, lead, left lift, right lift.
    pub extras: [Wiggle; 4],
}

impl MotionRandom {
    /// Draws everything in a fixed order from `rng`.
    pub fn draw(rng: &mut impl Rng) -> Self {
        let mut w = |n, c| Wiggle::random(rng, n, c);
        Self {
            head_rotation: [w(3, (0.5, 3.0)), w(3, (0.5, 3.0)), w(3, (0.5, 3.0))],
            head_translation: [w(3, (0.5, 3.0)), w(3, (0.5, 3.0)), w(3, (0.5, 3.0))],
            free: [w(3, (1.0, 3.0)), w(3, (1.0, 3.0)), w(3, (1.0, 3.0))],
            extras: [
                w(3, (4.0, 15.0)),
                w(3, (4.0, 15.0)),
                w(3, (4.0, 15.0)),
                w(3, (4.0, 15.0)),
            ],
        }
    }
}

/// Head pivot for the head motion: roughly the upper cervical spine, behind and below the
/// teeth (CT frame, mm).
pub const HEAD_PIVOT: DVec3 = DVec3::new(0.0, 70.0, -10.0);

/// T_head_from_upper at script time `t`: a rotation about [`HEAD_PIVOT`] and a translation.
pub fn head_pose(params: &MotionParams, random: &MotionRandom, t: f64) -> Pose {
    let r = params.head_rotation_deg.to_radians();
    let rot = DQuat::from_euler(
        glam::EulerRot::XYZ,
        r * random.head_rotation[0].at(t),
        r * random.head_rotation[1].at(t),
        r * random.head_rotation[2].at(t),
    );
    let tr = params.head_translation_mm
        * DVec3::new(
            random.head_translation[0].at(t),
            random.head_translation[1].at(t),
            random.head_translation[2].at(t),
        );
    Pose::new(rot, HEAD_PIVOT - rot * HEAD_PIVOT + tr)
}

/// The joint controls of segment `seg` at phase `phase` (global time `t` for the freedoms).
pub fn controls(
    seg: &Segment,
    phase: f64,
    t: f64,
    params: &MotionParams,
    random: &MotionRandom,
) -> Controls {
    let x = phase.clamp(0.0, 1.0);
    let mut c = Controls::default();
    match &seg.profile {
        Profile::Cycles { peaks } => {
            let n = peaks.len().max(1);
            let k = ((x * n as f64).floor() as usize).min(n - 1);
            c.opening = peaks[k] * hann(x * n as f64 - k as f64);
        }
        Profile::Lateral { opening } => {
            c.opening = opening * plateau(x);
            let inner = ((x - 0.15) / 0.7).clamp(0.0, 1.0);
            c.lateral = (std::f64::consts::TAU * inner).sin();
        }
        Profile::Protrusion { opening } => {
            c.opening = opening * plateau(x);
            let inner = ((x - 0.15) / 0.7).clamp(0.0, 1.0);
            c.protrusion = (std::f64::consts::TAU * inner).sin();
        }
        Profile::Chewing { cycles, side, peak } => {
            let n = (*cycles).max(1) as f64;
            let y = x * n - (x * n).floor();
            c.opening = peak * hann(y);
            // The lateral swing peaks after the opening does: the loop of a chewing cycle.
            c.lateral = side * 0.5 * (std::f64::consts::PI * y.powf(1.5)).sin().powi(2);
        }
        Profile::Free => {
            let env = plateau(x);
            c.opening = env * (0.45 + 0.45 * random.free[0].at(x));
            c.lateral = env * 0.8 * random.free[1].at(x);
            c.protrusion = env * 0.7 * random.free[2].at(x);
        }
    }
    // The small freedoms vanish in occlusion (the teeth lock the mandible there).
    let activity = smoothstep(0.0, 0.2, c.opening + c.lateral.abs() + c.protrusion.abs());
    let e = params.extras * activity;
    c.side_play = e * random.extras[0].at(t);
    c.lead = e * random.extras[1].at(t);
    c.lift_left = e * random.extras[2].at(t).max(0.0);
    c.lift_right = e * random.extras[3].at(t).max(0.0);
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn schedule_covers_every_frame_once() {
        let s = script();
        for frames in [1, 7, 24, 120, 833] {
            let (times, passages) = schedule(&s, frames);
            assert_eq!(times.len(), frames);
            let mut next = 0;
            for p in &passages {
                assert_eq!(p.first, next);
                assert!(p.last >= p.first);
                next = p.last + 1;
            }
            assert_eq!(next, frames);
            assert!(times.windows(2).all(|w| w[0].time < w[1].time));
        }
        // With enough frames every passage appears.
        assert_eq!(schedule(&s, 120).1.len(), s.len());
    }

    #[test]
    fn passages_start_in_occlusion() {
        let s = script();
        let params = MotionParams {
            head_rotation_deg: 3.0,
            head_translation_mm: 2.0,
            extras: 1.0,
        };
        let random = MotionRandom::draw(&mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
        for seg in &s {
            let c = controls(seg, 0.0, 0.3, &params, &random);
            assert_eq!(c, Controls::default(), "{:?}", seg.kind);
        }
    }

    #[test]
    fn head_motion_is_small_and_smooth() {
        let params = MotionParams {
            head_rotation_deg: 3.0,
            head_translation_mm: 2.0,
            extras: 1.0,
        };
        let random = MotionRandom::draw(&mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
        let mut prev = head_pose(&params, &random, 0.0);
        for i in 1..=1000 {
            let p = head_pose(&params, &random, i as f64 / 1000.0);
            let angle = p.rotation.angle_between(DQuat::IDENTITY).to_degrees();
            assert!(angle <= 3.0 * 3f64.sqrt() + 1e-9);
            let step = (p.transform_point(DVec3::new(0.0, -45.0, 45.0))
                - prev.transform_point(DVec3::new(0.0, -45.0, 45.0)))
            .length();
            assert!(step < 0.2, "head jumped {step} mm");
            prev = p;
        }
    }
}
