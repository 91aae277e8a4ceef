//! One jaw in one frame, start to flag: the start pose (the previous frame's, or a
//! constant-velocity prediction from the two before), the mode's optimiser, the lost-tracking
//! checks and, for a lost frame, a re-initialisation from the previous pose and from a wider
//! ring of starts.

use anyhow::{Context, Result};
use jawkit_geometry::{Pose, max_vertex_distance};
use jawkit_render::{Mask, Rasteriser};

use crate::energy::Evaluator;
use crate::euler::perturb;
use crate::paper::Outcome;
use crate::smooth::sample_weights;
use crate::{JawModel, Mode, Params, TrackCamera, fast, gaps, paper, reacquire};

/// How a frame's pose came about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flag {
    /// Tracked from its start pose and passed the checks.
    Ok,
    /// Failed the checks from its start pose; a re-initialisation passed them.
    Reinitialised,
    /// Failed the checks even after re-initialisation: the pose is the best found, not to be
    /// trusted.
    Lost,
    /// No camera had a mask: not tracked; the pose is the start pose carried over.
    Skipped,
    /// The jaw is (nearly) hidden in every mask (fewer than [`LostParams::min_mask_px`] mask
    /// pixels over all cameras, e.g. behind the lips): not tracked; the previous pose is held
    /// ([`Tracker::track_pair`] then interpolates it between the tracked frames around it,
    /// [`fill_hidden_pair`]).
    Hidden,
}

impl Flag {
    /// "ok", "reinitialised", "lost", "skipped" or "hidden".
    pub fn as_str(self) -> &'static str {
        match self {
            Flag::Ok => "ok",
            Flag::Reinitialised => "reinitialised",
            Flag::Lost => "lost",
            Flag::Skipped => "skipped",
            Flag::Hidden => "hidden",
        }
    }

    /// Every flag.
    pub const ALL: [Flag; 5] = [
        Flag::Ok,
        Flag::Reinitialised,
        Flag::Lost,
        Flag::Skipped,
        Flag::Hidden,
    ];

    /// The flag of its name ([`Flag::as_str`]); an error names an unknown one.
    pub fn parse(s: &str) -> Result<Flag> {
        Flag::ALL
            .into_iter()
            .find(|f| f.as_str() == s)
            .ok_or_else(|| anyhow::anyhow!("unknown tracking flag {s:?}"))
    }

    /// Whether the pose can seed the next frame and count as tracked.
    pub fn is_tracked(self) -> bool {
        matches!(self, Flag::Ok | Flag::Reinitialised)
    }
}

/// The result for one jaw in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct JawFrame {
    /// `T_world_from_mesh`.
    pub pose: Pose,
    /// The paper energy E = E_SP + λ·E_BND over the cameras used (NaN when skipped), at
    /// `pose`; after a second pass that saw the cameras at their exposures
    /// ([`TrackCamera::exposure_offset`]), with the cameras so.
    pub energy: f64,
    /// E_SP over the mask pixels, in percent (NaN when skipped), as `energy`.
    pub area_error_pct: f64,
    /// Outer iterations of the optimiser (all starts together).
    pub iterations: u32,
    /// Paper-energy evaluations (all starts together) with the cameras at the synchronised
    /// time; a second pass at the exposures adds its one final evaluation uncounted.
    pub evaluations: u64,
    /// How the pose came about.
    pub flag: Flag,
    /// The cameras whose masks took part, in camera order.
    pub cameras: Vec<String>,
    /// The jaw's mask pixels over those cameras: how much the fit had to go on (the smoother
    /// weighs frames by it).
    pub mask_px: u64,
    /// Fast mode: how firmly the masks fix the pose, the data cost's weakest curvature at it
    /// ([`fast::weakest_curvature`], squared pixels per mm² of model motion); NaN where the
    /// jaw was not fitted or the paper's optimiser fitted it. On actor-a about 100–700 where
    /// the teeth show, under 10 where the lips leave a sliver (the fit slides there).
    pub curvature: f64,
    /// What the frame hands on to the next frame's start.
    pub seed: Seed,
}

/// What a frame hands on to the next frame's start ([`start_from`]): its first pass' fit and
/// that fit's area error. The fast mode's second pass ([`fast::Refine`]) refines only the pose
/// reported, so the chain of starts, the lost checks and the flags are the same with it or
/// without it: a second pass cannot lose a jaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seed {
    /// The first pass' pose.
    pub pose: Pose,
    /// Its E_SP over the mask pixels, % (NaN where not evaluated).
    pub area_error_pct: f64,
    /// Its paper energy E = E_SP + λ·E_BND (NaN where not evaluated), every camera seen at the
    /// synchronised time: the energy [`crate::backward::prefer_backward`] compares (the
    /// reported pose's may see the cameras at their exposures, with a motion one chain has and
    /// the other may not).
    pub energy: f64,
}

/// Where a frame starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Start {
    /// The previous frame's pose (for the first frame, the clicked initial pose).
    pub previous: Pose,
    /// The pose of the frame before that, for a constant-velocity prediction.
    pub before: Option<Pose>,
    /// The jaw's motion over one frame forward in time (`T(k + 1) ≈ motion · T(k)`, world
    /// frame), where known: each camera then sees the jaw where it is at that camera's
    /// exposure ([`TrackCamera::exposure_offset`], [`crate::exposed_cameras`]). [`start_from`]
    /// takes it from the two previous seeds where both were [`Flag::Ok`], in the order of the
    /// frames given: a chain run backwards in time turns it round with
    /// [`Start::reversed_in_time`] ([`Pair::backwards`]). Only the fast mode's second pass
    /// uses it.
    pub motion: Option<Pose>,
    /// The area error of the recent tracked frames at their best (%), for the jump check: the
    /// lower quartile of the last ten, so that a run of fits a few times worse than the jaw's
    /// usual (a wrong minimum after the lips part: 4–5 % where the jaw fits to 1 %) does not
    /// become its own reference. The median let such a run pass as tracked for 25 frames, 13 mm
    /// off; the lower quartile restarts it (on actor-a the upper jaw's p95 fell from 1.5 to
    /// 0.65 mm, the lost frames rose from 33 to 69 jaw-frames).
    pub reference_area_error_pct: Option<f64>,
    /// The previous frame's own fit when that frame was [`Flag::Lost`]: one more start of the
    /// re-initialisation, so that a run of lost frames, each fitted to its masks, can walk to
    /// a jaw that moved away while it was hidden (the ring around the last tracked pose
    /// reaches a few mm only).
    pub lost_fit: Option<Pose>,
    /// The largest mask of the jaw in the recent tracked frames (pixels, all cameras), for the
    /// sliver check ([`LostParams::min_mask_fraction`]): the largest, not the median, since a
    /// mask shrinking between the lips over a few frames drags a median down with it.
    pub reference_mask_px: Option<f64>,
}

impl Start {
    /// The first frame: from the initial pose, no velocity, no reference.
    pub fn initial(pose: Pose) -> Start {
        Start {
            previous: pose,
            before: None,
            motion: None,
            reference_area_error_pct: None,
            lost_fit: None,
            reference_mask_px: None,
        }
    }

    /// The constant-velocity prediction `(T_prev T_before⁻¹) T_prev`, or the previous pose.
    pub fn prediction(&self) -> Pose {
        match self.before {
            Some(b) => self.previous.compose(&b.inverse()).compose(&self.previous),
            None => self.previous,
        }
    }

    /// The motion over one frame from the two previous poses, `T_prev T_before⁻¹`: forward in
    /// time when the frames ran forward ([`Start::motion`]).
    pub fn step_motion(previous: &Pose, before: Option<&Pose>) -> Option<Pose> {
        before.map(|b| previous.compose(&b.inverse()))
    }

    /// The same start for a chain that runs backwards in time: its frames came in reverse
    /// order, so the motion over one of its steps is the inverse of the motion forward in
    /// time.
    pub fn reversed_in_time(self) -> Start {
        Start {
            motion: self.motion.map(|m| m.inverse()),
            ..self
        }
    }
}

/// When a frame counts as lost.
#[derive(Clone, Debug, PartialEq)]
pub struct LostParams {
    /// An area error above this (%) is lost whatever the recent frames did.
    pub max_area_error_pct: f64,
    /// An area error above this many times the recent reference is lost.
    pub area_jump_factor: f64,
    /// With a velocity known, a pose whose vertices end further than this (mm) from the
    /// prediction's is lost.
    pub max_jump_mm: f64,
    /// Re-initialisation: the ring of extra starts, rotation (degrees) about each axis ...
    pub ring_rot_deg: f64,
    /// ... and translation (mm) along each axis, both signs.
    pub ring_trans_mm: f64,
    /// A frame whose masks of the jaw have fewer pixels than this, all cameras together, is
    /// [`Flag::Hidden`] (0: never).
    pub min_mask_px: u64,
    /// The ring is repeated at these multiples of its size (fast motion needs wide rings).
    pub ring_scales: Vec<f64>,
    /// A frame whose masks of the jaw have fewer pixels than this fraction of the recent
    /// tracked frames' ([`Start::reference_mask_px`]) is [`Flag::Hidden`] too (0: never): a
    /// sliver of teeth between the lips does not fix a pose, and a fit to it slides (up to
    /// 16 mm on actor-a's lip episodes) and takes the next frames' starts with it.
    pub min_mask_fraction: f64,
    /// Re-initialisation also starts from the previous pose moved so that the model's
    /// silhouette centroid meets the mask's in every camera ([`reacquire::centroid_start`]):
    /// a jaw that moved while hidden comes back beyond the rings' reach. Off by default: on
    /// actor-a's default run it changed little (lost jaw-frames 80 → 75, `relative_mm`
    /// 0.479 / 3.97 → 0.482 / 3.98 mm, Eq. 5 0.997 → 1.027 mm), but with
    /// `min_mask_fraction` 0.25 it keeps the lower jaw found (p95 5.1 mm, 46 mm without it).
    pub centroid_start: bool,
}

impl Default for LostParams {
    fn default() -> Self {
        LostParams {
            max_area_error_pct: 8.0,
            area_jump_factor: 3.0,
            max_jump_mm: 4.0,
            ring_rot_deg: 4.0,
            ring_trans_mm: 2.5,
            min_mask_px: 50,
            ring_scales: vec![1.0],
            min_mask_fraction: 0.1,
            centroid_start: false,
        }
    }
}

/// Tracks jaws frame by frame for one set of cameras.
pub struct Tracker {
    /// The cameras, in the order of every frame's masks.
    pub cameras: Vec<TrackCamera>,
    /// The settings.
    pub params: Params,
    rasteriser: Box<dyn Rasteriser>,
}

impl Tracker {
    /// A tracker counting with `rasteriser`.
    pub fn new(cameras: Vec<TrackCamera>, params: Params, rasteriser: Box<dyn Rasteriser>) -> Self {
        Tracker {
            cameras,
            params,
            rasteriser,
        }
    }

    /// The rasteriser's name.
    pub fn backend(&self) -> String {
        self.rasteriser.name()
    }

    /// The energy evaluator of one jaw in one frame (`masks` in camera order, `None` where a
    /// camera has no mask).
    pub fn evaluator<'a>(
        &'a self,
        jaw: &'a JawModel,
        masks: &[Option<&'a Mask>],
    ) -> Result<Evaluator<'a>> {
        self.evaluator_with(jaw, &self.cameras, masks)
    }

    /// The energy evaluator of one jaw in one frame seen by `cameras` (e.g. one camera, or the
    /// tracker's at an exposure), counting with this tracker's rasteriser and λ.
    pub fn evaluator_with<'a>(
        &'a self,
        jaw: &'a JawModel,
        cameras: &'a [TrackCamera],
        masks: &[Option<&'a Mask>],
    ) -> Result<Evaluator<'a>> {
        Evaluator::new(
            jaw,
            cameras,
            masks,
            self.rasteriser.as_ref(),
            self.params.lambda,
        )
    }

    /// Tracks one jaw in one frame. A camera without a mask is left out; with none the frame
    /// is [`Flag::Skipped`]. A mask of the wrong size is an error naming the camera.
    /// `occluders` (camera order; empty for none) are the other jaw's masks of the frame: the
    /// fast mode lets them hide this jaw's boundary of interest (the paper energy, reported,
    /// does not use them). `other` (fast mode; then leave `occluders` empty) is the other jaw
    /// at its current pose, which hides this jaw by depth.
    pub fn track_frame(
        &self,
        jaw: &JawModel,
        masks: &[Option<&Mask>],
        occluders: &[Option<&Mask>],
        other: Option<&fast::OtherJaw<'_>>,
        start: &Start,
    ) -> Result<JawFrame> {
        let eval = self.evaluator(jaw, masks)?;
        let cameras: Vec<String> = eval.views().iter().map(|(c, _)| c.name.clone()).collect();
        if cameras.is_empty() {
            return Ok(JawFrame {
                pose: start.prediction(),
                energy: f64::NAN,
                area_error_pct: f64::NAN,
                iterations: 0,
                evaluations: 0,
                flag: Flag::Skipped,
                cameras,
                mask_px: 0,
                curvature: f64::NAN,
                seed: Seed {
                    pose: start.prediction(),
                    area_error_pct: f64::NAN,
                    energy: f64::NAN,
                },
            });
        }
        let mask_px: u64 = eval.views().iter().map(|(_, m)| m.count()).sum();
        if self.too_few_pixels(mask_px, start) {
            let e = eval.energy(&start.previous)?;
            return Ok(JawFrame {
                pose: start.previous,
                energy: e.energy,
                area_error_pct: e.area_error_pct(),
                iterations: 0,
                evaluations: eval.evaluations(),
                flag: Flag::Hidden,
                cameras,
                mask_px,
                curvature: f64::NAN,
                seed: Seed {
                    pose: start.previous,
                    area_error_pct: e.area_error_pct(),
                    energy: e.energy,
                },
            });
        }
        let prepared = match self.params.mode {
            Mode::Fast => fast::prepare(&eval, occluders, other, &self.params.fast),
            Mode::Paper => Vec::new(),
        };
        let run = |from: &Pose| -> Result<Outcome> {
            match self.params.mode {
                Mode::Paper => paper::optimise(&eval, from, &self.params.paper),
                Mode::Fast => fast::optimise(&eval, &prepared, from, &self.params.fast),
            }
        };
        let first = match self.params.mode {
            Mode::Paper => start.previous,
            Mode::Fast => start.prediction(),
        };
        let mut best = run(&first)?;
        let mut iterations = best.iterations;
        if self.params.mode == Mode::Fast
            && self.params.fast.also_from_previous
            && first != start.previous
        {
            let o = run(&start.previous)?;
            iterations += o.iterations;
            if o.energy.energy < best.energy.energy {
                best = o;
            }
        }
        let mut flag = Flag::Ok;
        let lost = self.is_lost(jaw, &best, start);
        let rescued = match lost {
            true => self.rescue(&eval, &prepared, &best, jaw, masks, start)?,
            false => None,
        };
        if lost && rescued.is_none() {
            flag = Flag::Lost;
            for from in self.restarts(&eval, start) {
                let o = run(&from)?;
                iterations += o.iterations;
                if o.energy.energy < best.energy.energy {
                    best = o;
                }
            }
            if !self.is_lost(jaw, &best, start) {
                flag = Flag::Reinitialised;
            }
        }
        let seed = Seed {
            pose: best.pose,
            area_error_pct: best.energy.area_error_pct(),
            energy: best.energy.energy,
        };
        if let Some(r) = rescued {
            iterations += r.iterations - best.iterations;
            best = r;
        } else if self.params.mode == Mode::Fast && flag.is_tracked() {
            let more = best.iterations;
            best = self.refine(&eval, prepared, best, jaw, masks, start)?;
            iterations += best.iterations - more;
        }
        Ok(JawFrame {
            pose: best.pose,
            energy: best.energy.energy,
            area_error_pct: best.energy.area_error_pct(),
            iterations,
            evaluations: eval.evaluations(),
            flag,
            cameras,
            mask_px,
            curvature: best.curvature.unwrap_or(f64::NAN),
            seed,
        })
    }

    /// The fast mode's second pass ([`fast::refine`]) from the first pass' outcome `first`.
    /// Where the start has a motion and a camera an exposure offset, the second pass sees
    /// each camera's masks at that camera's exposure ([`Tracker::exposed`]); the first pass,
    /// and so the chain of starts, the lost checks and the flags, see every camera at the
    /// synchronised time. On actor-a the exposures in both passes moved the clear frames'
    /// `relative_mm` median from 0.381 to 0.316 mm, but the lip episodes' fits, chaotic in
    /// their starts, lost the upper jaw for 25 frames (p95 1.99 → 5.0 mm).
    fn refine(
        &self,
        eval: &Evaluator<'_>,
        prepared: Vec<fast::PreparedView<'_>>,
        first: Outcome,
        jaw: &JawModel,
        masks: &[Option<&Mask>],
        start: &Start,
    ) -> Result<Outcome> {
        let Some(exposed) = self.exposed(start) else {
            return fast::refine(eval, &prepared, first, &self.params.fast);
        };
        let eval = self.evaluator_with(jaw, &exposed, masks)?;
        let prepared = fast::exposed_views(prepared, &exposed);
        fast::refine(&eval, &prepared, first, &self.params.fast)
    }

    /// A first pass judged lost, saved by the second pass at the cameras' exposures: where
    /// the start has a motion, its second pass ([`Tracker::refine`]) from the first pass'
    /// fit, if that passes the lost checks at the exposures (`None` otherwise, and where
    /// there is no motion or no second pass). A first pass sees every camera at the
    /// synchronised time, so where the jaw moves fast no one pose meets every camera's masks:
    /// on actor-a's fastest openings (frames 274–285) a first pass started at the true poses
    /// ends 0.9–1.8 mm off at 8–9 % area error and is judged lost, and the restarts end as
    /// far, while the second pass from it comes back to 0.1–0.4 mm. The first pass' fit stays
    /// the frame's [`Seed`], as for every tracked frame.
    fn rescue(
        &self,
        eval: &Evaluator<'_>,
        prepared: &[fast::PreparedView<'_>],
        first: &Outcome,
        jaw: &JawModel,
        masks: &[Option<&Mask>],
        start: &Start,
    ) -> Result<Option<Outcome>> {
        let runs = fast::second_pass(first, &self.params.fast).is_some();
        if self.params.mode != Mode::Fast || !runs || self.exposed(start).is_none() {
            return Ok(None);
        }
        let r = self.refine(eval, prepared.to_vec(), *first, jaw, masks, start)?;
        Ok((!self.is_lost(jaw, &r, start)).then_some(r))
    }

    /// The paper energy of `jaw` at `pose` on a frame's masks (in camera order), each camera
    /// seen at its exposure where `motion` (over one frame, forward in time) is given: what a
    /// pose that no fit produced scores, e.g. one filled between tracked frames
    /// ([`fill_hidden_pair`]), comparable with the second pass' energies.
    pub fn energy_at(
        &self,
        jaw: &JawModel,
        masks: &[Option<&Mask>],
        pose: &Pose,
        motion: Option<&Pose>,
    ) -> Result<crate::energy::Energy> {
        match self.exposed_by(motion) {
            Some(cams) => self.evaluator_with(jaw, &cams, masks)?.energy(pose),
            None => self.evaluator(jaw, masks)?.energy(pose),
        }
    }

    /// The cameras as they see the jaw of this start ([`crate::exposed_cameras`] with its
    /// motion); none where the motion is unknown or no camera has an exposure offset, so that
    /// the cameras as they are serve.
    fn exposed(&self, start: &Start) -> Option<Vec<TrackCamera>> {
        self.exposed_by(start.motion.as_ref())
    }

    /// The cameras seen through `motion` ([`Tracker::exposed`]).
    fn exposed_by(&self, motion: Option<&Pose>) -> Option<Vec<TrackCamera>> {
        let motion = motion?;
        self.cameras
            .iter()
            .any(|c| c.exposure_offset != 0.0)
            .then(|| crate::exposed_cameras(&self.cameras, motion))
    }

    /// Whether the jaw shows too few mask pixels to be fitted: fewer than
    /// [`LostParams::min_mask_px`], or than [`LostParams::min_mask_fraction`] of the largest
    /// mask of the recent tracked frames ([`Start::reference_mask_px`]).
    fn too_few_pixels(&self, mask_px: u64, start: &Start) -> bool {
        let l = &self.params.lost;
        let sliver = start
            .reference_mask_px
            .is_some_and(|r| (mask_px as f64) < l.min_mask_fraction * r);
        mask_px < l.min_mask_px || sliver
    }

    /// The lost-tracking checks: area error above the absolute limit or far above the recent
    /// reference, or (with a velocity) a pose far from the prediction.
    fn is_lost(&self, jaw: &JawModel, o: &Outcome, start: &Start) -> bool {
        let l = &self.params.lost;
        let area = o.energy.area_error_pct();
        let limit = match start.reference_area_error_pct {
            Some(r) => l.max_area_error_pct.min(l.area_jump_factor * r.max(0.1)),
            None => l.max_area_error_pct,
        };
        let jumped = start.before.is_some()
            && max_vertex_distance(&jaw.mesh, &o.pose, &start.prediction()) > l.max_jump_mm;
        area.is_nan() || area > limit || jumped
    }

    /// The re-initialisation starts: the previous pose (no velocity), the previous frame's
    /// lost fit if any ([`Start::lost_fit`]), and, only where there is none, rings of
    /// rotations about each axis and translations along each axis, both signs, around the
    /// previous pose, one ring per [`LostParams::ring_scales`]. After a lost frame the ring
    /// around the same stale pose was futile: on actor-a dropping it there cut the tracking
    /// time by a fifth (279 → 216 ms per frame) at the same accuracy.
    fn restarts(&self, eval: &Evaluator<'_>, start: &Start) -> Vec<Pose> {
        let jaw = eval.jaw();
        let mut out = vec![start.previous];
        out.extend(start.lost_fit);
        if self.params.lost.centroid_start {
            let views: Vec<_> = eval.views().iter().map(|(c, m)| (&c.camera, *m)).collect();
            out.extend(reacquire::centroid_start(jaw, &views, &start.previous));
        }
        if start.lost_fit.is_some() {
            // The frame before was lost after its own ring: a ring around the same stale pose
            // again is futile; the lost fit is what walks to the jaw.
            return out;
        }
        let l = &self.params.lost;
        let centre = start.previous.transform_point(jaw.centroid);
        let r = l.ring_rot_deg.to_radians();
        for &scale in &l.ring_scales {
            for k in 0..12 {
                let mut x = [0.0; 6];
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                x[k / 2] = sign * scale * if k < 6 { r } else { l.ring_trans_mm };
                out.push(perturb(&start.previous, centre, &x));
            }
        }
        out
    }

    /// Tracks frames in order from `initial` (the first frame's start pose): `frames[k]` holds
    /// frame k's masks in camera order. Each frame starts from the last tracked frames (lost
    /// and skipped frames seed nothing). `occluders[k]` (or none where `occluders` is shorter)
    /// are frame k's masks of the other jaw. An error names the frame (index into `frames`).
    pub fn track_sequence(
        &self,
        jaw: &JawModel,
        frames: &[Vec<Option<&Mask>>],
        occluders: &[Vec<Option<&Mask>>],
        initial: Pose,
    ) -> Result<Vec<JawFrame>> {
        let mut out: Vec<JawFrame> = Vec::with_capacity(frames.len());
        for (k, masks) in frames.iter().enumerate() {
            let start = start_from(&out, initial);
            let frame = self
                .track_frame(
                    jaw,
                    masks,
                    occluders.get(k).map_or(&[][..], |o| &o[..]),
                    None,
                    &start,
                )
                .with_context(|| format!("frame {k}, {} jaw", jaw.name))?;
            out.push(frame);
        }
        Ok(out)
    }
}

/// A later turn of a jaw in [`Tracker::track_pair_frame`] is skipped when the other jaw has
/// moved less than this (mm, max vertex distance) since the jaw's previous turn: what hides the
/// jaw is then the same, and the turn would start from its own result on the same masks.
pub const SAME_OCCLUDER_MM: f64 = 0.02;

/// Both jaws of a frame sequence, tracked jointly: `frames[j][k]` holds frame k's masks of jaw j
/// (0 upper, 1 lower) in camera order.
pub struct Pair<'a, 'm> {
    /// The upper and the lower model.
    pub jaws: [&'a JawModel; 2],
    /// Per jaw and frame, the masks in camera order.
    pub frames: [&'a [Vec<Option<&'m Mask>>]; 2],
    /// The first frame's start poses.
    pub initial: [Pose; 2],
    /// The frames run backwards in time (the last first): each start's motion, taken from the
    /// frames before it in this order, is turned round ([`Start::reversed_in_time`]) so that
    /// the cameras' exposures see the jaw move the right way.
    pub backwards: bool,
}

impl Tracker {
    /// One frame of [`Tracker::track_pair`]: both jaws from the given starts, taking turns
    /// `rounds` times (at least once), each hidden by the other at the other's latest pose; a
    /// later turn is skipped where the other jaw has not moved ([`SAME_OCCLUDER_MM`]).
    /// Iterations and evaluations add up over the turns. A stage that caches every frame on its
    /// own calls this with starts of its choosing.
    pub fn track_pair_frame(
        &self,
        jaws: [&JawModel; 2],
        masks: [&[Option<&Mask>]; 2],
        starts: &[Start; 2],
        rounds: u32,
    ) -> Result<[JawFrame; 2]> {
        let mut current = [starts[0].prediction(), starts[1].prediction()];
        let mut result: [Option<JawFrame>; 2] = [None, None];
        // The other jaw's pose at each jaw's latest turn.
        let mut seen: [Option<Pose>; 2] = [None, None];
        for round in 0..rounds.max(1) {
            for j in 0..2 {
                if let Some(s) = seen[j]
                    && max_vertex_distance(&jaws[1 - j].mesh, &s, &current[1 - j])
                        < SAME_OCCLUDER_MM
                {
                    continue; // nothing that hides this jaw moved: the turn would repeat itself
                }
                seen[j] = Some(current[1 - j]);
                let other = fast::OtherJaw {
                    model: jaws[1 - j],
                    pose: current[1 - j],
                };
                let start = match (round, &result[j]) {
                    (0, _) | (_, None) => starts[j],
                    (_, Some(r)) => Start {
                        previous: r.seed.pose,
                        before: None,
                        motion: starts[j].motion,
                        reference_area_error_pct: starts[j].reference_area_error_pct,
                        lost_fit: starts[j].lost_fit,
                        reference_mask_px: starts[j].reference_mask_px,
                    },
                };
                let f = self
                    .track_frame(jaws[j], masks[j], &[], Some(&other), &start)
                    .with_context(|| format!("{} jaw", jaws[j].name))?;
                current[j] = f.seed.pose;
                result[j] = Some(merge(result[j].take(), f));
            }
        }
        let [u, l] = result;
        Ok([u.context("upper tracked")?, l.context("lower tracked")?])
    }

    /// Tracks both jaws frame by frame; in each frame the jaws take turns `rounds` times (at
    /// least once), each hidden by the other at the other's latest pose (by depth, fast mode;
    /// paper mode ignores it). The first turn of the upper jaw sees the lower at its
    /// prediction. Iterations and evaluations add up over the turns. An error names the frame.
    pub fn track_pair(&self, pair: &Pair<'_, '_>, rounds: u32) -> Result<[Vec<JawFrame>; 2]> {
        let n = pair.frames[0].len().min(pair.frames[1].len());
        let mut out: [Vec<JawFrame>; 2] = [Vec::with_capacity(n), Vec::with_capacity(n)];
        for k in 0..n {
            let frame = self
                .track_pair_frame(pair.jaws, pair.masks(k), &pair.starts(&out), rounds)
                .with_context(|| format!("frame {k}"))?;
            for (j, f) in frame.into_iter().enumerate() {
                out[j].push(f);
            }
        }
        pair.fill(&mut out);
        Ok(out)
    }
}

impl Pair<'_, '_> {
    /// Frame `k`'s masks of both jaws.
    pub fn masks(&self, k: usize) -> [&[Option<&Mask>]; 2] {
        [&self.frames[0][k][..], &self.frames[1][k][..]]
    }

    /// The starts of the frame after `done` (both jaws' frames so far), as
    /// [`Tracker::track_pair`] takes them.
    pub fn starts(&self, done: &[Vec<JawFrame>; 2]) -> [Start; 2] {
        [0, 1].map(|j| {
            let s = start_from(&done[j], self.initial[j]);
            if self.backwards {
                s.reversed_in_time()
            } else {
                s
            }
        })
    }

    /// Fills the untracked frames of a finished sequence as [`Tracker::track_pair`] does
    /// ([`fill_hidden_pair`] by the default [`gaps::GapRule`]).
    pub fn fill(&self, done: &mut [Vec<JawFrame>; 2]) {
        let [upper, lower] = done;
        fill_hidden_pair([upper, lower], self.jaws, &gaps::GapRule::default());
    }
}

/// Gives every frame that is not tracked ([`Flag::Hidden`], [`Flag::Lost`] or
/// [`Flag::Skipped`]) and has tracked frames before and after it the pose filled between the
/// nearest ones, for both jaws of a sequence (`frames = [upper, lower]`, the same frames), by
/// `rule` ([`gaps::fill_pair`]): a lost frame's best fit is not to be trusted, and its
/// neighbours' motion is the better estimate. A Hermite velocity is taken only from frames
/// whose fit had at least [`gaps::GapRule::velocity_min_weight`] of the jaw's median mask.
/// Flags stay as they are; a frame without a tracked frame on both sides keeps its pose.
pub fn fill_hidden_pair(frames: [&mut [JawFrame]; 2], jaws: [&JawModel; 2], rule: &gaps::GapRule) {
    let [upper, lower] = frames;
    let n = upper.len().min(lower.len());
    let (wu, wl) = (sample_weights(upper), sample_weights(lower));
    let known: Vec<[bool; 2]> = (0..n)
        .map(|k| [upper[k].flag.is_tracked(), lower[k].flag.is_tracked()])
        .collect();
    let steady: Vec<[bool; 2]> = (0..n)
        .map(|k| [wu[k], wl[k]].map(|w| w >= rule.velocity_min_weight))
        .collect();
    let mask_px: Vec<[Option<u64>; 2]> = (0..n)
        .map(|k| [&upper[k], &lower[k]].map(|f| (f.flag != Flag::Skipped).then_some(f.mask_px)))
        .collect();
    let mut poses: Vec<[Pose; 2]> = (0..n).map(|k| [upper[k].pose, lower[k].pose]).collect();
    let centroids = [jaws[0].centroid, jaws[1].centroid];
    gaps::fill_pair(&mut poses, &known, &steady, &mask_px, centroids, rule);
    for (k, [u, l]) in poses.into_iter().enumerate() {
        upper[k].pose = u;
        lower[k].pose = l;
    }
}

/// A later turn's result with the earlier turns' iterations and evaluations added.
fn merge(earlier: Option<JawFrame>, mut later: JawFrame) -> JawFrame {
    if let Some(e) = earlier {
        later.iterations += e.iterations;
        later.evaluations += e.evaluations;
    }
    later
}

/// Which tracked frames the masks did not fix: those whose [`JawFrame::curvature`] is below
/// `fraction` of the median over the tracked frames with one (none where `fraction` is 0 or
/// no frame has one). Such a fit (a sliver of teeth between the lips) slides along the motion
/// the masks leave free, so its pose is better filled between its neighbours, as a hidden
/// frame's is. A relative limit, like [`gaps::GapRule::velocity_min_weight`]'s, because the
/// curvature scales with the image size and the cameras.
pub fn undetermined_fits(frames: &[JawFrame], fraction: f64) -> Vec<bool> {
    let tracked: Vec<f64> = frames
        .iter()
        .filter(|f| f.flag.is_tracked())
        .map(|f| f.curvature)
        .collect();
    // NaN (no finite curvature among them) compares false below: nothing is undetermined.
    let limit = fraction * crate::measure::quantile(&tracked, 0.5);
    frames
        .iter()
        .map(|f| f.flag.is_tracked() && f.curvature < limit)
        .collect()
}

/// The start of the next frame from the results so far (their [`Seed`]s): the last two tracked
/// poses (if they are consecutive frames), the lower quartile of the last ten tracked frames'
/// area errors and the largest of their mask sizes, and the last frame's fit if it was lost.
pub fn start_from(done: &[JawFrame], initial: Pose) -> Start {
    let tracked: Vec<(usize, &JawFrame)> = done
        .iter()
        .enumerate()
        .filter(|(_, f)| f.flag.is_tracked())
        .collect();
    let Some(&(last_k, last)) = tracked.last() else {
        return Start::initial(initial);
    };
    let before = tracked
        .len()
        .checked_sub(2)
        .map(|i| tracked[i])
        .filter(|&(k, _)| k + 1 == last_k && last_k + 1 == done.len())
        .map(|(_, f)| f.seed.pose);
    let recent = |value: fn(&JawFrame) -> f64| -> Vec<f64> {
        tracked
            .iter()
            .rev()
            .take(10)
            .map(|(_, f)| value(f))
            .collect()
    };
    Start {
        previous: last.seed.pose,
        before,
        motion: Start::step_motion(&last.seed.pose, before.as_ref())
            .filter(|_| firm_motion(done, last_k)),
        reference_area_error_pct: lower_quartile(recent(|f| f.seed.area_error_pct)),
        lost_fit: lost_fit(done),
        reference_mask_px: recent(|f| f.mask_px as f64).into_iter().reduce(f64::max),
    }
}

/// Whether the two frames up to `last` were both [`Flag::Ok`] (not re-initialised), so that
/// their fits' motion is one the chain followed. A re-initialised fit can jump by a
/// millimetre from the one before, and a motion from it, applied to the cameras' exposures,
/// took the upper jaw of actor-a off its masks for good after a lip episode.
fn firm_motion(done: &[JawFrame], last: usize) -> bool {
    let ok = |k: usize| done.get(k).is_some_and(|f| f.flag == Flag::Ok);
    last >= 1 && ok(last) && ok(last - 1)
}

/// The lower quartile of `v` (none when empty).
fn lower_quartile(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 4).copied()
}

/// The last frame's pose when it is [`Flag::Lost`] ([`Start::lost_fit`]).
fn lost_fit(done: &[JawFrame]) -> Option<Pose> {
    done.last()
        .filter(|f| f.flag == Flag::Lost)
        .map(|f| f.seed.pose)
}
