//! jawkit-sim: image formation for synthetic actors, and the capture-folder writer.
//!
//! A synthetic actor (`jawkit-actor`: meshes, true poses, landmarks, motion passages) is
//! filmed by three simulated GoPro-like cameras. Everything the pipeline will later estimate is
//! made here from first principles and written as a capture folder (`capture-format.md`) with
//! its `truth/`:
//!
//! * calibration views of a checkerboard ([`calib`]),
//! * video frames with a lights-off-and-on flash and per-camera start offsets,
//! * teeth masks with lip/tongue occlusion, boundary noise, segmentation errors and gaps,
//! * first-frame clicks (`init.yaml`).
//!
//! Image formation is independent of the tracker's camera code (issue 3): every pixel is
//! undistorted by this crate's own iteration ([`distortion`]) and ray cast against BVHs
//! ([`bvh`]) and analytic soft tissue ([`scene`]). A convention bug in either path therefore
//! shows up as a disagreement in the self-consistency tests instead of cancelling out.
//!
//! Work is split into items (each calibration shot, then each moment of the video timeline,
//! all cameras together) so that the engine can cache and resume per item, and so that
//! [`write_capture`] can run them in parallel. Every item draws its noise from its own RNG
//! seeded by (seed, item), so a folder is byte-identical for the same preset, options and seed,
//! whatever the thread scheduling.
//!
//! # Timeline and synchronisation convention
//! Synchronised frame k is camera c's frame `k + offsets[c]` (offsets ≥ 0, the smallest is 0:
//! the camera that started last). Before the actor's motion script the sim adds a still
//! pre-roll of `preroll` frames in which the lights go off and on again (the flash); the
//! script's frame f is synchronised frame `preroll + f`, and `init.yaml` names that first
//! script frame. With `subframe`, camera c's frame j is exposed over `[j − o_c, j − o_c + 1)`
//! of cam0's clock with `o_c = offsets[c] + subframe[c]` (`subframe[cam0] = 0`), the flash edges
//! fall between frame boundaries, and each frame shows the (interpolated) pose at the start of
//! its exposure — exactly the layout of `jawkit_capture::TruthSync`.

#![warn(missing_docs)]

pub mod bvh;
pub mod calib;
pub mod distortion;
pub mod image_ops;
pub mod masks;
pub mod render;
pub mod rig;
pub mod scene;

use anyhow::{Context, Result, bail};
use glam::DVec3;
use jawkit_capture as cap;
use jawkit_geometry::{Mesh, Pose};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

pub use render::{Lights, View};
pub use rig::SimCamera;
pub use scene::{Label, Occluders, Placement, Scene, TissueState};

/// Options of one simulated capture.
#[derive(Clone, Debug, PartialEq)]
pub struct SimOptions {
    /// Frames of the actor's motion script (the sim adds a short still pre-roll with the flash).
    pub frames: usize,
    /// Seed of everything random (actor motion noise, rig, noise, errors).
    pub seed: u64,
    /// Image size (width, height) of video, masks and calibration views.
    pub size: (u32, u32),
    /// Simulate sub-frame camera offsets (exposure integration of the flash, interpolated poses).
    pub subframe: bool,
}

impl Default for SimOptions {
    /// 120 frames at 640×360, seed 0, with sub-frame offsets.
    fn default() -> Self {
        Self {
            frames: 120,
            seed: 0,
            size: (640, 360),
            subframe: true,
        }
    }
}

/// How imperfect the simulated measurements are.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Noise {
    /// Amplitude of the wavy mask-boundary displacement at 1920 px width (px; scaled with the
    /// image width, at least 1 px).
    pub mask_boundary_px: f64,
    /// Probability that a mask gets a segmentation error (a blob added or removed).
    pub mask_error_rate: f64,
    /// Probability that a camera frame was not segmented (both mask files missing).
    pub mask_missing_rate: f64,
    /// Standard deviation of the init.yaml clicks at 1920 px width (px; scaled with the image
    /// width, at least 0.75 px).
    pub click_px: f64,
    /// Sensor noise standard deviation (grey levels of 255).
    pub sensor: f64,
    /// How much lips and tongue cover the teeth: 0 (lips held well apart) to 1 (often over the
    /// incisal edges and the boundary of interest).
    pub occlusion: f64,
}

impl Default for Noise {
    fn default() -> Self {
        Self {
            mask_boundary_px: 2.0,
            mask_error_rate: 0.03,
            mask_missing_rate: 0.01,
            click_px: 2.0,
            sensor: 2.5,
            occlusion: 0.5,
        }
    }
}

/// Everything the sim needs from an actor (the shape of `jawkit_actor::ActorTruth`).
#[derive(Clone, Debug)]
pub struct ActorInput {
    /// Actor name (capture.yaml `actor`).
    pub name: String,
    /// Upper teeth (scan frame = CT frame, arches in occlusion).
    pub upper: Mesh,
    /// Lower teeth.
    pub lower: Mesh,
    /// Mandible (same frame).
    pub mandible: Mesh,
    /// Skull (same frame).
    pub skull: Mesh,
    /// T_head_from_upper per script frame.
    pub upper_poses: Vec<Pose>,
    /// T_head_from_lower per script frame.
    pub lower_poses: Vec<Pose>,
    /// Lower incisal point, left and right condyle centres (lower-teeth frame, mm).
    pub landmarks: [DVec3; 3],
    /// Motion-script passages in script frames.
    pub passages: Vec<cap::Passage>,
    /// The actor generator's parameters.
    pub generator: serde_json::Value,
    /// Measurement noise.
    pub noise: Noise,
}

/// Number of calibration shots. 40 rather than 20: with 20, the principal point (and with it
/// each camera's rotation) is determined to about 0.03° (1 σ), so about one rig in ten misses
/// 0.05°; with 40 the worst rotation error over actor-a/b/c is 0.02–0.03°
/// (`src/calib/sim_check.rs`).
pub const CALIBRATION_SHOTS: usize = 40;
/// Checkerboard used for calibration: 9×6 inner corners of 12 mm squares (the corners span
/// about 9 % of a 640×360 view, the sheet about 17 %, when every camera sees it whole; the
/// close-ups of `calib::board_poses` fill far more of one camera's view).
pub const BOARD: calib::Board = calib::Board {
    cols: 9,
    rows: 6,
    square: 12.0,
};
/// JPEG quality of video frames (fixed: deterministic bytes).
pub const JPEG_QUALITY: u8 = 90;
/// Frames per second written to capture.yaml (the paper's GoPros ran at 24p).
pub const FPS: f64 = 24.0;

/// Smooth pseudo-random curve in [-1, 1]: a normalised sum of three sinusoids.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
struct Wiggle {
    waves: [[f64; 3]; 3], // frequency (rad/frame), phase, weight
}

impl Wiggle {
    fn new(rng: &mut impl Rng, min_period: f64, max_period: f64) -> Self {
        let mut waves = [[0.0; 3]; 3];
        for w in &mut waves {
            let period = rng.random_range(min_period..max_period);
            *w = [
                std::f64::consts::TAU / period,
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(0.4..1.0),
            ];
        }
        Self { waves }
    }
    /// The first sinusoid alone (reaches ±1 once per period).
    fn first(&self, t: f64) -> f64 {
        (self.waves[0][0] * t + self.waves[0][1]).sin()
    }
    fn at(&self, t: f64) -> f64 {
        let total: f64 = self.waves.iter().map(|w| w[2]).sum();
        self.waves
            .iter()
            .map(|w| w[2] * (w[0] * t + w[1]).sin())
            .sum::<f64>()
            / total
    }
}

/// A configured simulation: actor, rig, timeline and noise, ready to produce files.
pub struct Simulation {
    opts: SimOptions,
    actor: ActorInput,
    scene: Scene,
    cams: Vec<SimCamera>,
    world_from_head: Pose,
    /// T_world_from_upper / lower per synchronised frame (pre-roll included).
    world_upper: Vec<Pose>,
    world_lower: Vec<Pose>,
    preroll: usize,
    offsets: Vec<i64>,
    subframe: Vec<f64>,
    /// Lights off over [flash.0, flash.1) of cam0's clock.
    flash: (f64, f64),
    board_poses: Vec<Pose>,
    lamps: Vec<DVec3>,
    gains: Vec<f64>,
    lips: [Wiggle; 4],
    tongue: [Wiggle; 3],
    init: cap::InitYaml,
}

fn mix(seed: u64, a: u64, b: u64) -> u64 {
    // SplitMix64 over the combined words: a per-item seed that does not depend on scheduling.
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn rng_for(seed: u64, stream: u64, index: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix(seed, stream, index))
}

const STREAM_RIG: u64 = 1;
const STREAM_TIMELINE: u64 = 2;
const STREAM_CALIB: u64 = 3;

/// The random stream from which [`Simulation`] places the calibration board (`index` =
/// `u64::MAX`) and renders shot s in camera c (`index` = 16 s + c: blur, gain, then the sensor
/// noise of `calib::render_board`). Public for tools that re-render the views with another
/// number of shots (`jawkit-calib`'s `sim_check`).
pub fn calibration_rng(seed: u64, index: u64) -> ChaCha8Rng {
    rng_for(seed, STREAM_CALIB, index)
}
const STREAM_VIDEO: u64 = 4;
const STREAM_INIT: u64 = 5;
const STREAM_TISSUE: u64 = 6;

fn lerp_pose(a: &Pose, b: &Pose, f: f64) -> Pose {
    Pose::new(
        a.rotation.slerp(b.rotation, f).normalize(),
        a.translation.lerp(b.translation, f),
    )
}

/// The capture format's name of an actor passage kind (the actor crate does not know the
/// format, so the two enums are kept apart and matched here, checked by the compiler).
fn passage_kind(k: jawkit_actor::PassageKind) -> cap::PassageKind {
    use jawkit_actor::PassageKind as A;
    match k {
        A::Opening => cap::PassageKind::Opening,
        A::Lateral => cap::PassageKind::Lateral,
        A::Protrusion => cap::PassageKind::Protrusion,
        A::Chewing => cap::PassageKind::Chewing,
        A::Free => cap::PassageKind::Free,
    }
}

/// Maps the actor crate's truth into the sim's input.
fn actor_input(preset: &str, frames: usize, seed: u64) -> Result<ActorInput> {
    let p = jawkit_actor::preset(preset)?;
    let t = jawkit_actor::generate(&p, frames, seed)?;
    let passages = t
        .passages
        .iter()
        .map(|ps| cap::Passage {
            kind: passage_kind(ps.kind),
            first: ps.first as i64,
            last: ps.last as i64,
        })
        .collect();
    let noise = Noise {
        mask_boundary_px: t.noise.mask_boundary_px,
        mask_error_rate: t.noise.segmentation_error_rate,
        mask_missing_rate: t.noise.missing_mask_rate,
        click_px: t.noise.click_noise_px,
        sensor: t.noise.sensor_noise,
        occlusion: t.noise.occlusion,
    };
    Ok(ActorInput {
        name: p.name.clone(),
        upper: t.upper,
        lower: t.lower,
        mandible: t.mandible,
        skull: t.skull,
        upper_poses: t.upper_poses,
        lower_poses: t.lower_poses,
        landmarks: [
            t.landmarks.incisal,
            t.landmarks.condyle_left,
            t.landmarks.condyle_right,
        ],
        passages,
        generator: t.generator,
        noise,
    })
}

impl Simulation {
    /// A simulation of the named `jawkit-actor` preset.
    pub fn new(preset: &str, opts: &SimOptions) -> Result<Simulation> {
        let actor = actor_input(preset, opts.frames, opts.seed)
            .with_context(|| format!("generating actor preset {preset}"))?;
        Self::from_actor(actor, opts)
    }

    /// A simulation of an explicitly given actor (tests, custom actors).
    pub fn from_actor(actor: ActorInput, opts: &SimOptions) -> Result<Simulation> {
        let (w, h) = opts.size;
        if w < 64 || h < 48 {
            bail!("image size {w}x{h} is too small: use at least 64x48 (e.g. --size 640x360)");
        }
        let n = actor.upper_poses.len();
        if n == 0 || actor.lower_poses.len() != n {
            bail!(
                "actor {} has {} upper and {} lower poses: need the same non-zero count",
                actor.name,
                n,
                actor.lower_poses.len()
            );
        }
        let scene = Scene::new(actor.upper.clone(), actor.lower.clone());
        // The mouth target: between the incisal edges, a little behind the incisors.
        let tis = &scene.tissue;
        let target_head = actor.upper_poses[0].transform_point(DVec3::new(
            tis.xc,
            tis.y_front + 8.0,
            tis.z_corner,
        ));
        let mut rng = rng_for(opts.seed, STREAM_RIG, 0);
        let spec = rig::RigSpec {
            size: opts.size,
            ..Default::default()
        };
        let (cams, world_from_head) = rig::build_rig(&spec, target_head, &mut rng);
        let gains: Vec<f64> = (0..cams.len())
            .map(|_| rng.random_range(0.9..1.1))
            .collect();
        let up_world = world_from_head.transform_vector(DVec3::Z);
        let lamps: Vec<DVec3> = cams.iter().map(|c| c.centre() + 45.0 * up_world).collect();
        // Timeline: offsets several frames apart, flash early in the pre-roll.
        let mut trng = rng_for(opts.seed, STREAM_TIMELINE, 0);
        let mut offsets: Vec<i64>;
        loop {
            offsets = (0..cams.len()).map(|_| trng.random_range(0..28)).collect();
            let ok =
                (0..offsets.len()).all(|i| (0..i).all(|j| (offsets[i] - offsets[j]).abs() >= 4));
            if ok {
                break;
            }
        }
        let min = *offsets.iter().min().unwrap();
        offsets.iter_mut().for_each(|o| *o -= min);
        let subframe: Vec<f64> = (0..cams.len())
            .map(|c| {
                if opts.subframe && c > 0 {
                    trng.random_range(-0.45..0.45)
                } else {
                    0.0
                }
            })
            .collect();
        let off_start = 4.0
            + trng.random_range(0..3) as f64
            + if opts.subframe {
                trng.random_range(0.15..0.85)
            } else {
                0.0
            };
        let off_len = trng.random_range(4..8) as f64
            + if opts.subframe {
                trng.random_range(0.0..1.0)
            } else {
                0.0
            };
        let flash = (off_start, off_start + off_len);
        let preroll = (flash.1.ceil() as usize) + 4;
        let mut world_upper = Vec::with_capacity(preroll + n);
        let mut world_lower = Vec::with_capacity(preroll + n);
        for k in 0..preroll + n {
            let f = k.saturating_sub(preroll);
            world_upper.push(world_from_head * actor.upper_poses[f]);
            world_lower.push(world_from_head * actor.lower_poses[f]);
        }
        let board_target = world_from_head.transform_point(target_head);
        let mut crng = calibration_rng(opts.seed, u64::MAX);
        let board_poses =
            calib::board_poses(&BOARD, &cams, board_target, CALIBRATION_SHOTS, &mut crng);
        if board_poses.len() < CALIBRATION_SHOTS {
            bail!(
                "could not place {CALIBRATION_SHOTS} checkerboard views that every camera sees at {w}x{h}"
            );
        }
        let mut srng = rng_for(opts.seed, STREAM_TISSUE, 0);
        let lips = [
            Wiggle::new(&mut srng, 30.0, 140.0),
            Wiggle::new(&mut srng, 30.0, 140.0),
            Wiggle::new(&mut srng, 30.0, 90.0),
            Wiggle::new(&mut srng, 30.0, 90.0),
        ];
        let tongue = [
            Wiggle::new(&mut srng, 40.0, 160.0),
            Wiggle::new(&mut srng, 40.0, 160.0),
            Wiggle::new(&mut srng, 40.0, 160.0),
        ];
        let mut sim = Simulation {
            opts: opts.clone(),
            actor,
            scene,
            cams,
            world_from_head,
            world_upper,
            world_lower,
            preroll,
            offsets,
            subframe,
            flash,
            board_poses,
            lamps,
            gains,
            lips,
            tongue,
            init: cap::InitYaml {
                frame: 0,
                upper: vec![],
                lower: vec![],
            },
        };
        sim.init = sim.make_init()?;
        Ok(sim)
    }

    /// The simulated cameras (truth).
    pub fn cameras(&self) -> &[SimCamera] {
        &self.cams
    }

    /// The cameras as `jawkit_geometry::Camera` (the tracker's type).
    pub fn geometry_cameras(&self) -> Vec<jawkit_geometry::Camera> {
        self.cams
            .iter()
            .map(|c| jawkit_geometry::Camera {
                width: c.width,
                height: c.height,
                fx: c.fx,
                fy: c.fy,
                cx: c.cx,
                cy: c.cy,
                dist: c.dist.coeffs,
                extrinsic: c.extrinsic,
            })
            .collect()
    }

    /// T_world_from_head: where the head frame sits in cam0's frame.
    pub fn world_from_head(&self) -> Pose {
        self.world_from_head
    }

    /// Number of synchronised frames with truth poses (pre-roll + script).
    pub fn frame_count(&self) -> usize {
        self.world_upper.len()
    }

    /// The still pre-roll length (frames) before the motion script; also init.yaml's frame.
    pub fn preroll(&self) -> usize {
        self.preroll
    }

    /// True T_world_from_upper and T_world_from_lower at synchronised frame k.
    pub fn true_poses(&self, k: usize) -> (Pose, Pose) {
        (self.world_upper[k], self.world_lower[k])
    }

    /// Integer offsets per camera (synchronised frame k = camera frame k + offset).
    pub fn offsets(&self) -> &[i64] {
        &self.offsets
    }

    /// Sub-frame parts of the offsets (0 without `subframe`).
    pub fn subframes(&self) -> &[f64] {
        &self.subframe
    }

    /// Number of video frames camera `c` recorded.
    pub fn camera_frames(&self, c: usize) -> usize {
        self.frame_count() + self.offsets[c] as usize
    }

    /// The scene (meshes, BVHs, tissue model).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    fn max_offset(&self) -> i64 {
        *self.offsets.iter().max().unwrap()
    }

    fn tissue_at(&self, tau: f64) -> TissueState {
        let init = self.preroll as f64;
        // Lips open wide enough around the first tracked frame for the clicks.
        let bump = (-((tau - init) / 8.0).powi(2)).exp();
        let occ = self.actor.noise.occlusion.clamp(0.0, 1.0);
        // Episodes in which a lip slides over the incisal edge (the boundary of interest):
        // whenever an episode curve passes a threshold that drops as `occlusion` grows.
        let threshold = 0.6 - 0.4 * occ;
        let episode = |w: &Wiggle| ((w.first(tau) - threshold) / (1.0 - threshold)).clamp(0.0, 1.0);
        // Near the init frame, blend each gap up to at least 4.5 mm.
        let open_init = |g: f64| g + (4.5 - g).max(0.0) * bump;
        let upper_gap =
            open_init(7.0 - 4.0 * occ + 4.0 * self.lips[0].at(tau) - 10.0 * episode(&self.lips[2]));
        let lower_gap =
            open_init(7.0 - 4.0 * occ + 4.0 * self.lips[1].at(tau) - 10.0 * episode(&self.lips[3]));
        let tongue_offset = DVec3::new(
            2.5 * self.tongue[0].at(tau),
            -3.0 + 5.0 * self.tongue[1].at(tau),
            1.0 + (1.5 + 3.0 * occ) * self.tongue[2].at(tau),
        );
        TissueState {
            upper_gap,
            lower_gap,
            tongue_offset,
        }
    }

    /// Placement of the scene at continuous time `tau` (cam0 clock, frames).
    pub fn placement_at(&self, tau: f64) -> Placement {
        let n = self.frame_count();
        let t = tau.clamp(0.0, (n - 1) as f64);
        let k = (t.floor() as usize).min(n - 1);
        let f = t - k as f64;
        let (upper, lower) = if k + 1 < n && f > 0.0 {
            (
                lerp_pose(&self.world_upper[k], &self.world_upper[k + 1], f),
                lerp_pose(&self.world_lower[k], &self.world_lower[k + 1], f),
            )
        } else {
            (self.world_upper[k], self.world_lower[k])
        };
        Placement {
            upper,
            lower,
            tissue: self.tissue_at(t),
        }
    }

    /// Fraction of the exposure `[tau, tau + 1)` with the lights on.
    pub fn light_level(&self, tau: f64) -> f64 {
        let (a, b) = self.flash;
        let dark = (tau + 1.0).min(b) - tau.max(a);
        1.0 - dark.clamp(0.0, 1.0)
    }

    /// Renders camera `c` at synchronised frame `k` with the given occluders (no noise).
    pub fn render(&self, c: usize, k: usize, video: bool, occ: Occluders) -> View {
        let tau = k as f64 - self.subframe[c];
        let lights = Lights {
            positions: self.lamps.clone(),
            level: self.light_level(tau),
            gain: self.gains[c],
        };
        render::render_view(
            &self.scene,
            &self.cams[c],
            &self.placement_at(tau),
            &lights,
            video,
            occ,
        )
    }

    /// Whether the point `p` (world) is the first surface seen from camera `c` at `place`.
    fn visible(&self, c: usize, place: &Placement, p: DVec3, label: Label) -> bool {
        let cam = &self.cams[c];
        let o = cam.centre();
        let v = p - o;
        let dist = v.length();
        let d = v / dist;
        let hit = self.scene.trace(
            place,
            &(place.upper.inverse(), place.lower.inverse()),
            o,
            d,
            Occluders::All,
        );
        let Some(px) = cam.pixel_of(p) else {
            return false;
        };
        let m = 0.03 * cam.width as f64;
        hit.label == label
            && (hit.t - dist).abs() < 0.05
            && px.x > m
            && px.y > m
            && px.x < cam.width as f64 - m
            && px.y < cam.height as f64 - m
    }

    fn make_init(&self) -> Result<cap::InitYaml> {
        let k = self.preroll;
        let place = self.placement_at(k as f64);
        let mut rng = rng_for(self.opts.seed, STREAM_INIT, 0);
        let mut jaws = Vec::new();
        for (jaw, mesh, pose, label) in [
            ("upper", &self.scene.upper, place.upper, Label::Upper),
            ("lower", &self.scene.lower, place.lower, Label::Lower),
        ] {
            let normals = mesh.vertex_normals();
            let mut cands: Vec<(u32, Vec<usize>)> = Vec::new();
            for _ in 0..600 {
                let v = rng.random_range(0..mesh.positions.len());
                let p = pose.transform_point(mesh.positions[v]);
                let n = pose.transform_vector(normals[v]);
                // Nudge off the surface so the visibility ray does not stop a hair short.
                let seen: Vec<usize> = (0..self.cams.len())
                    .filter(|&c| {
                        (self.cams[c].centre() - p).normalize().dot(n) > 0.35
                            && self.visible(c, &place, p, label)
                    })
                    .collect();
                if seen.len() >= 2 {
                    cands.push((v as u32, seen));
                }
            }
            cands.sort_by_key(|c| c.0);
            cands.dedup_by_key(|c| c.0);
            if cands.len() < 4 {
                bail!(
                    "only {} {jaw} vertices are visible in two cameras at frame {k}: cannot write init.yaml",
                    cands.len()
                );
            }
            // Farthest-point choice of 6 well spread vertices.
            let pos = |v: u32| mesh.positions[v as usize];
            let mut chosen = vec![0usize];
            while chosen.len() < 6.min(cands.len()) {
                let next = (0..cands.len())
                    .filter(|i| !chosen.contains(i))
                    .max_by(|&a, &b| {
                        let da = chosen
                            .iter()
                            .map(|&c| pos(cands[a].0).distance(pos(cands[c].0)))
                            .fold(f64::INFINITY, f64::min);
                        let db = chosen
                            .iter()
                            .map(|&c| pos(cands[b].0).distance(pos(cands[c].0)))
                            .fold(f64::INFINITY, f64::min);
                        da.total_cmp(&db).then(b.cmp(&a))
                    })
                    .unwrap();
                chosen.push(next);
            }
            chosen.sort_by_key(|&i| cands[i].0);
            let mut clicks = Vec::new();
            for i in chosen {
                let (v, ref seen) = cands[i];
                let mut pixels = BTreeMap::new();
                for &c in seen {
                    let tau = k as f64 - self.subframe[c];
                    let pc = self.placement_at(tau);
                    let pw = if label == Label::Upper {
                        pc.upper
                    } else {
                        pc.lower
                    }
                    .transform_point(mesh.positions[v as usize]);
                    let px = self.cams[c].pixel_of(pw).unwrap();
                    let sigma =
                        (self.actor.noise.click_px * self.cams[c].width as f64 / 1920.0).max(0.75);
                    let nx = sigma * image_ops::gaussian(&mut rng);
                    let ny = sigma * image_ops::gaussian(&mut rng);
                    pixels.insert(
                        self.cams[c].name.clone(),
                        [round2(px.x + nx), round2(px.y + ny)],
                    );
                }
                clicks.push(cap::Click { vertex: v, pixels });
            }
            jaws.push(clicks);
        }
        let lower = jaws.pop().unwrap();
        let upper = jaws.pop().unwrap();
        Ok(cap::InitYaml {
            frame: k as i64,
            upper,
            lower,
        })
    }

    fn camera_names(&self) -> Vec<String> {
        self.cams.iter().map(|c| c.name.clone()).collect()
    }

    /// Cheap files: capture.yaml, meshes, init.yaml and truth/* as (relative path, bytes).
    pub fn static_files(&self) -> Result<Vec<(String, Vec<u8>)>> {
        let mut files = Vec::new();
        let (w, h) = self.opts.size;
        let capture = cap::CaptureYaml {
            format: cap::FORMAT_VERSION.to_string(),
            actor: self.actor.name.clone(),
            units: "mm".into(),
            fps: FPS,
            cameras: self.camera_names(),
            image_size: [w, h],
            board: cap::Board {
                kind: "checkerboard".into(),
                inner_corners: [BOARD.cols, BOARD.rows],
                square: BOARD.square,
            },
            sync: cap::SyncSpec {
                kind: "flash".into(),
            },
            extra: BTreeMap::new(),
        };
        files.push(("capture.yaml".into(), cap::to_yaml(&capture)?.into_bytes()));
        for (name, mesh) in [
            ("upper", &self.actor.upper),
            ("lower", &self.actor.lower),
            ("mandible", &self.actor.mandible),
            ("skull", &self.actor.skull),
        ] {
            files.push((
                format!("meshes/{name}.obj"),
                mesh.to_obj_string().into_bytes(),
            ));
        }
        files.push(("init.yaml".into(), cap::to_yaml(&self.init)?.into_bytes()));
        let mut cameras = BTreeMap::new();
        for c in &self.cams {
            let mut y = cap::CameraYaml {
                fx: c.fx,
                fy: c.fy,
                cx: c.cx,
                cy: c.cy,
                distortion: c.dist.coeffs,
                r: [[0.0; 3]; 3],
                t: [0.0; 3],
                image_size: [c.width, c.height],
            };
            y.set_extrinsic(&c.extrinsic);
            cameras.insert(c.name.clone(), y);
        }
        files.push((
            "truth/cameras.yaml".into(),
            cap::to_yaml(&cap::TruthCameras { cameras })?.into_bytes(),
        ));
        let sync = cap::TruthSync {
            offsets: self
                .cams
                .iter()
                .zip(&self.offsets)
                .map(|(c, &o)| (c.name.clone(), o))
                .collect(),
            subframe: self.opts.subframe.then(|| {
                self.cams
                    .iter()
                    .zip(&self.subframe)
                    .map(|(c, &s)| (c.name.clone(), s))
                    .collect()
            }),
        };
        files.push(("truth/sync.yaml".into(), cap::to_yaml(&sync)?.into_bytes()));
        let mut rows = Vec::new();
        for k in 0..self.frame_count() {
            rows.push(cap::PoseRow {
                frame: k as i64,
                jaw: cap::Jaw::Upper,
                pose: self.world_upper[k],
            });
            rows.push(cap::PoseRow {
                frame: k as i64,
                jaw: cap::Jaw::Lower,
                pose: self.world_lower[k],
            });
        }
        files.push((
            "truth/poses.parquet".into(),
            cap::poses_to_parquet_bytes(&rows)?,
        ));
        let [inc, l, r] = self.actor.landmarks;
        let landmarks = cap::Landmarks {
            incisal: inc.to_array(),
            condyle_left: l.to_array(),
            condyle_right: r.to_array(),
        };
        files.push((
            "truth/landmarks.yaml".into(),
            cap::to_yaml(&landmarks)?.into_bytes(),
        ));
        let p = self.preroll as i64;
        let passages = self
            .actor
            .passages
            .iter()
            .map(|ps| cap::Passage {
                kind: ps.kind,
                first: ps.first + p,
                last: ps.last + p,
            })
            .collect();
        let mut params = BTreeMap::new();
        params.insert("seed".into(), serde_json::json!(self.opts.seed));
        params.insert("actor".into(), self.actor.generator.clone());
        let tis = &self.scene.tissue;
        params.insert(
            "sim".into(),
            serde_json::json!({
                "crate": "jawkit-sim",
                "frames": self.opts.frames,
                "size": [w, h],
                "subframe": self.opts.subframe,
                "preroll_frames": self.preroll,
                "script_first_frame": self.preroll,
                "flash_dark_interval": [self.flash.0, self.flash.1],
                "flash_clock": "cameras[0], frames; lights off over [first, second)",
                "calibration_shots": CALIBRATION_SHOTS,
                "board": {"inner_corners": [BOARD.cols, BOARD.rows], "square": BOARD.square},
                "jpeg_quality": JPEG_QUALITY,
                "camera_gains": self.gains,
                "world_from_head": {"q": [self.world_from_head.rotation.w, self.world_from_head.rotation.x, self.world_from_head.rotation.y, self.world_from_head.rotation.z], "t": self.world_from_head.translation.to_array()},
                "noise": self.actor.noise,
                "tissue": {"ellipse_centre": [tis.xc, tis.yc], "semi_axes": [tis.a, tis.b], "corner_angle_deg": tis.corner_angle.to_degrees(),
                           "upper_gap_mm": "7 - 4 occlusion + 4 w1(t) - 10 episode(w3(t)), >= 4.5 near the init frame", "lower_gap_mm": "7 - 4 occlusion + 4 w2(t) - 10 episode(w4(t))",
                           "episode": "clamp((sin(2 pi t / T + phase) - (0.6 - 0.4 occlusion)) / (0.4 + 0.4 occlusion), 0, 1), T in 30..90 frames",
                           "gap_meaning": "lip line distance beyond the incisal edge; negative covers the incisal edge (boundary of interest)"},
            }),
        );
        files.push((
            "truth/generator.yaml".into(),
            cap::to_yaml(&cap::Generator { passages, params })?.into_bytes(),
        ));
        Ok(files)
    }

    /// Number of expensive items: calibration shots, then every moment of the video timeline.
    pub fn item_count(&self) -> usize {
        CALIBRATION_SHOTS + self.frame_count() + self.max_offset() as usize
    }

    /// Stable name of item `i` (`calibration/shot07`, `video/t000123`).
    pub fn item_name(&self, i: usize) -> String {
        if i < CALIBRATION_SHOTS {
            format!("calibration/shot{i:02}")
        } else {
            format!("video/t{:06}", i - CALIBRATION_SHOTS)
        }
    }

    /// Files of item `i`: one calibration shot in every camera, or every camera's video frame
    /// (and masks) at one moment.
    pub fn item_files(&self, i: usize) -> Result<Vec<(String, Vec<u8>)>> {
        if i >= self.item_count() {
            bail!(
                "item {i} out of range: this simulation has {} items",
                self.item_count()
            );
        }
        let (w, h) = self.opts.size;
        let mut files = Vec::new();
        if i < CALIBRATION_SHOTS {
            for (c, cam) in self.cams.iter().enumerate() {
                let mut rng = calibration_rng(self.opts.seed, (i * 16 + c) as u64);
                let blur = rng.random_range(0.5..1.0);
                let gain = rng.random_range(0.85..1.1);
                let px = calib::render_board(
                    &BOARD,
                    cam,
                    &self.board_poses[i],
                    blur,
                    self.actor.noise.sensor * 0.6,
                    gain,
                    &mut rng,
                );
                files.push((
                    format!("calibration/{}/shot{i:02}.png", cam.name),
                    image_ops::png_grey(&px, w, h)?,
                ));
            }
            return Ok(files);
        }
        let m = (i - CALIBRATION_SHOTS) as i64;
        let k = m - self.max_offset(); // synchronised frame of this moment
        let n = self.frame_count() as i64;
        for (c, cam) in self.cams.iter().enumerate() {
            let j = k + self.offsets[c];
            if j < 0 {
                continue;
            }
            let mut rng = rng_for(self.opts.seed, STREAM_VIDEO, (m as u64) * 16 + c as u64);
            let tau = k as f64 - self.subframe[c];
            let lights = Lights {
                positions: self.lamps.clone(),
                level: self.light_level(tau),
                gain: self.gains[c] * rng.random_range(0.99..1.01),
            };
            let place = self.placement_at(tau);
            let view = render::render_view(&self.scene, cam, &place, &lights, true, Occluders::All);
            files.push((
                format!("video/{}/{j:06}.jpg", cam.name),
                encode_video(&view, self.actor.noise.sensor, &mut rng)?,
            ));
            // Masks: for every synchronised frame with truth, unless the frame is too dark to
            // segment or was (randomly) left unsegmented. The init frame is always segmented.
            let segmentable = lights.level > 0.25;
            let missing = rng.random::<f64>() < self.actor.noise.mask_missing_rate
                && k != self.preroll as i64;
            if (0..n).contains(&k) && segmentable && !missing {
                let scale = (w as f64 / 640.0).max(0.25);
                let amp = (self.actor.noise.mask_boundary_px * w as f64 / 1920.0).max(1.0);
                for (jaw, mask) in [("upper", &view.upper), ("lower", &view.lower)] {
                    let mut noisy =
                        masks::wobble(mask, w as usize, h as usize, amp, scale, &mut rng);
                    if rng.random::<f64>() < self.actor.noise.mask_error_rate {
                        let add = rng.random::<bool>();
                        masks::blob(&mut noisy, w as usize, h as usize, add, scale, &mut rng);
                    }
                    let px: Vec<u8> = noisy.iter().map(|&b| if b { 255 } else { 0 }).collect();
                    files.push((
                        format!("masks/{}/{jaw}/{j:06}.png", cam.name),
                        image_ops::png_grey(&px, w, h)?,
                    ));
                }
            }
        }
        Ok(files)
    }
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

/// A table of standard normal samples for fast per-pixel sensor noise (built once,
/// deterministically).
fn normal_table() -> &'static [f32; 4096] {
    static TABLE: std::sync::OnceLock<[f32; 4096]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(0x6a61_776b_6974);
        let mut t = [0f32; 4096];
        t.iter_mut()
            .for_each(|v| *v = image_ops::gaussian(&mut rng) as f32);
        t
    })
}

/// sRGB-like display gamma (1/2.2) as a table over u = sqrt(linear value) in [0, 1].
fn gamma_table() -> &'static [f32; 4096] {
    static TABLE: std::sync::OnceLock<[f32; 4096]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0f32; 4096];
        t.iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v = ((i as f64 / 4095.0).powf(2.0 / 2.2) * 255.0) as f32);
        t
    })
}

/// Gamma-encodes a linear view with sensor noise into a JPEG frame.
fn encode_video(view: &View, sensor: f64, rng: &mut ChaCha8Rng) -> Result<Vec<u8>> {
    let table = normal_table();
    let gamma = gamma_table();
    let mut out = Vec::with_capacity(view.rgb.len() * 3);
    for px in &view.rgb {
        let r = rng.next_u64();
        for (ch, &v) in px.iter().enumerate() {
            // Index by sqrt(v): fine steps near black, where the gamma curve is steep.
            let u = v.clamp(0.0, 1.0).sqrt();
            let g = gamma[(u * 4095.0).round() as usize];
            let sigma = sensor as f32 * (0.6 + 0.4 * (g / 255.0).sqrt());
            let z = table[((r >> (ch * 12)) & 4095) as usize];
            out.push((g + sigma * z).round().clamp(0.0, 255.0) as u8);
        }
    }
    image_ops::jpeg_rgb(&out, view.width, view.height, JPEG_QUALITY)
}

/// Writes `bytes` to `root/rel` atomically (temporary file in the same folder, then rename).
fn write_atomic(root: &Path, rel: &str, bytes: &[u8]) -> Result<()> {
    let path = root.join(rel);
    let dir = path.parent().expect("relative path has a parent");
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let name = path.file_name().unwrap().to_string_lossy();
    let tmp = dir.join(format!(".{name}.tmp"));
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

/// Writes a whole capture folder: the static files, then every item in parallel (each file
/// atomically). `progress(done, total)` is called after each item.
pub fn write_capture(
    sim: &Simulation,
    out: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("creating capture folder {}", out.display()))?;
    for (rel, bytes) in sim.static_files()? {
        write_atomic(out, &rel, &bytes)?;
    }
    let total = sim.item_count();
    let done = std::sync::atomic::AtomicUsize::new(0);
    (0..total).into_par_iter().try_for_each(|i| -> Result<()> {
        let files = sim
            .item_files(i)
            .with_context(|| format!("simulating {}", sim.item_name(i)))?;
        for (rel, bytes) in files {
            write_atomic(out, &rel, &bytes)?;
        }
        let d = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
        progress(d, total);
        Ok(())
    })
}
