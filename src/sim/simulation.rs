//! A configured simulation: the actor, the cameras, the timeline and the tissue motion, and
//! what they give at any moment (placement, lights, renders). The files are made by
//! [`crate::writer`], the calibration views by [`crate::shots`], the clicks by
//! [`crate::clicks`].

use crate::cameras::{self, CameraLayout, SimCamera};
use crate::render::{self, Lights, View};
use crate::scene::{Occluders, Placement, Scene};
use crate::streams::{self, rng_for};
use crate::timeline::{self, Timeline};
use crate::tissue::TissueMotion;
use crate::{CALIBRATION_SHOTS, SimOptions, clicks, shots};
use anyhow::{Context, Result, bail};
use glam::DVec3;
use jawkit_actor::ActorTruth;
use jawkit_capture as cap;
use jawkit_geometry::Pose;
use rand::RngExt;

/// A configured simulation: actor, cameras, timeline and noise, ready to produce files.
pub struct Simulation {
    pub(crate) opts: SimOptions,
    /// Actor name (capture.yaml `actor`).
    pub(crate) name: String,
    pub(crate) actor: ActorTruth,
    pub(crate) scene: Scene,
    pub(crate) cams: Vec<SimCamera>,
    pub(crate) world_from_head: Pose,
    /// T_world_from_upper / lower per synchronised frame (pre-roll included).
    pub(crate) world_upper: Vec<Pose>,
    pub(crate) world_lower: Vec<Pose>,
    pub(crate) timeline: Timeline,
    /// Where the calibration boards are aimed (world).
    pub(crate) board_target: DVec3,
    pub(crate) board_poses: Vec<Pose>,
    pub(crate) lamps: Vec<DVec3>,
    pub(crate) gains: Vec<f64>,
    pub(crate) tissue: TissueMotion,
    pub(crate) init: cap::InitYaml,
}

impl Simulation {
    /// A simulation of the named `jawkit-actor` preset.
    pub fn new(preset: &str, opts: &SimOptions) -> Result<Simulation> {
        let generate = || -> Result<(String, ActorTruth)> {
            let p = jawkit_actor::preset(preset)?;
            Ok((
                p.name.clone(),
                jawkit_actor::generate(&p, opts.frames, opts.seed)?,
            ))
        };
        let (name, actor) =
            generate().with_context(|| format!("generating actor preset {preset}"))?;
        Self::from_actor(&name, actor, opts)
    }

    /// A simulation of an explicitly given actor called `name` (tests, custom actors).
    pub fn from_actor(name: &str, actor: ActorTruth, opts: &SimOptions) -> Result<Simulation> {
        check_input(name, &actor, opts)?;
        let scene = Scene::new(actor.upper.clone(), actor.lower.clone());
        // The mouth target: between the incisal edges, a little behind the incisors.
        let tis = &scene.tissue;
        let target_head = actor.upper_poses[0].transform_point(DVec3::new(
            tis.xc,
            tis.y_front + 8.0,
            tis.z_corner,
        ));
        let mut rng = rng_for(opts.seed, streams::CAMERAS, 0);
        let layout = CameraLayout {
            size: opts.size,
            ..Default::default()
        };
        let (cams, world_from_head) = cameras::place_cameras(&layout, target_head, &mut rng);
        let gains: Vec<f64> = (0..cams.len())
            .map(|_| rng.random_range(0.9..1.1))
            .collect();
        let up_world = world_from_head.transform_vector(DVec3::Z);
        let lamps: Vec<DVec3> = cams.iter().map(|c| c.centre() + 45.0 * up_world).collect();
        let mut trng = rng_for(opts.seed, streams::TIMELINE, 0);
        let timeline = Timeline::draw(cams.len(), opts.subframe, &mut trng);
        let world_upper = timeline.world_poses(world_from_head, &actor.upper_poses);
        let world_lower = timeline.world_poses(world_from_head, &actor.lower_poses);
        let board_target = world_from_head.transform_point(target_head);
        let board_poses = shots::place_boards(opts.seed, &cams, board_target, CALIBRATION_SHOTS);
        if board_poses.len() < CALIBRATION_SHOTS {
            let (w, h) = opts.size;
            bail!(
                "could not place {CALIBRATION_SHOTS} checkerboard views that every camera sees at {w}x{h}"
            );
        }
        let mut srng = rng_for(opts.seed, streams::TISSUE, 0);
        let tissue = TissueMotion::draw(actor.noise.occlusion, timeline.preroll as f64, &mut srng);
        let mut sim = Simulation {
            opts: opts.clone(),
            name: name.to_string(),
            actor,
            scene,
            cams,
            world_from_head,
            world_upper,
            world_lower,
            timeline,
            board_target,
            board_poses,
            lamps,
            gains,
            tissue,
            init: cap::InitYaml {
                frame: 0,
                upper: vec![],
                lower: vec![],
            },
        };
        sim.init = clicks::make_init(&sim)?;
        Ok(sim)
    }

    /// The simulated cameras (truth).
    pub fn cameras(&self) -> &[SimCamera] {
        &self.cams
    }

    /// The cameras as `jawkit_geometry::Camera` (the tracker's type).
    pub fn geometry_cameras(&self) -> Vec<jawkit_geometry::Camera> {
        self.cams.iter().map(|c| c.camera).collect()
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
        self.timeline.preroll
    }

    /// True T_world_from_upper and T_world_from_lower at synchronised frame k.
    pub fn true_poses(&self, k: usize) -> (Pose, Pose) {
        (self.world_upper[k], self.world_lower[k])
    }

    /// Integer offsets per camera (synchronised frame k = camera frame k + offset).
    pub fn offsets(&self) -> &[i64] {
        &self.timeline.offsets
    }

    /// Sub-frame parts of the offsets (0 without `subframe`).
    pub fn subframes(&self) -> &[f64] {
        &self.timeline.subframe
    }

    /// Number of video frames camera `c` recorded.
    pub fn camera_frames(&self, c: usize) -> usize {
        self.frame_count() + self.timeline.offsets[c] as usize
    }

    /// The scene (meshes, BVHs, tissue model).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Placement of the scene at continuous time `tau` (cam0 clock, frames).
    pub fn placement_at(&self, tau: f64) -> Placement {
        let t = tau.clamp(0.0, (self.frame_count() - 1) as f64);
        Placement {
            upper: timeline::pose_at(&self.world_upper, t),
            lower: timeline::pose_at(&self.world_lower, t),
            tissue: self.tissue.at(t),
        }
    }

    /// Fraction of the exposure `[tau, tau + 1)` with the lights on.
    pub fn light_level(&self, tau: f64) -> f64 {
        self.timeline.light_level(tau)
    }

    /// The lamps at the exposure starting at `tau` with camera gain `gain`.
    pub(crate) fn lights(&self, tau: f64, gain: f64) -> Lights {
        Lights {
            positions: self.lamps.clone(),
            level: self.light_level(tau),
            gain,
        }
    }

    /// Renders camera `c` at synchronised frame `k` with the given occluders (no noise).
    pub fn render(&self, c: usize, k: usize, video: bool, occ: Occluders) -> View {
        let tau = self.timeline.exposure_start(c, k as i64);
        render::render_view(
            &self.scene,
            &self.cams[c],
            &self.placement_at(tau),
            &self.lights(tau, self.gains[c]),
            video,
            occ,
        )
    }
}

/// Refuses image sizes too small to simulate and actors without matching pose sequences.
fn check_input(name: &str, actor: &ActorTruth, opts: &SimOptions) -> Result<()> {
    let (w, h) = opts.size;
    if w < 64 || h < 48 {
        bail!("image size {w}x{h} is too small: use at least 64x48 (e.g. --size 640x360)");
    }
    let n = actor.upper_poses.len();
    if n == 0 || actor.lower_poses.len() != n {
        bail!(
            "actor {name} has {n} upper and {} lower poses: need the same non-zero count",
            actor.lower_poses.len()
        );
    }
    Ok(())
}
