//! jawkit-actor: the synthetic actor whose jaw jawkit films and then learns.
//!
//! No capture like the paper's (Yang et al. 2019) is public, so jawkit makes its own, and the
//! truth must be a real joint for the comparison of PCA and NLPCA to mean anything. This crate
//! is the anatomy and kinematics half of that: it knows the teeth and bones
//! ([`anatomy`]), the temporomandibular joint ([`joint`]), what the actor does over the
//! recording ([`motion`]) and the named actors ([`preset`]). It renders nothing; jawkit-sim
//! turns an [`ActorTruth`] into images.
//!
//! Frames: the *head frame* is the CT frame at the rest head position (mm; +z up, −y anterior,
//! +x the actor's left). The teeth models are stored in their scan frame, which is that same
//! CT frame with the teeth in occlusion, so `T_upper⁻¹ T_lower` is the identity in occlusion.
//!
//! Everything is deterministic: the same preset, frame count and seed give bit-identical truth.

pub mod anatomy;
pub mod assets;
pub mod joint;
pub mod motion;
pub mod preset;
mod ser;
pub mod spatial;

use anyhow::{Result, bail};
use glam::DVec3;
use jawkit_geometry::{Mesh, Pose};
use rand::SeedableRng;
use serde::Serialize;

pub use anatomy::{Anatomy, TeethSource};
pub use joint::{Controls, Eminence, EminenceShape, Joint, JointParams, JointState, Side};
pub use motion::{Passage, PassageKind};
pub use preset::{NoiseLevels, Preset, preset, preset_names};

/// Landmarks in the lower-teeth frame (mm).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Landmarks {
    /// The lower incisal point (midpoint of the central incisors' incisal edges).
    #[serde(serialize_with = "ser::vec3")]
    pub incisal: DVec3,
    /// Left condyle centre (+x).
    #[serde(serialize_with = "ser::vec3")]
    pub condyle_left: DVec3,
    /// Right condyle centre.
    #[serde(serialize_with = "ser::vec3")]
    pub condyle_right: DVec3,
}

/// The whole truth of one synthetic recording.
#[derive(Clone, Debug)]
pub struct ActorTruth {
    /// Upper teeth model, scan frame (BOI faces last).
    pub upper: Mesh,
    /// Lower teeth model, scan frame, in occlusion with `upper`.
    pub lower: Mesh,
    /// Mandible (error metric), lower-teeth frame.
    pub mandible: Mesh,
    /// Skull (maxilla), upper-teeth frame.
    pub skull: Mesh,
    /// Per frame: T_head_from_upper.
    pub upper_poses: Vec<Pose>,
    /// Per frame: T_head_from_lower.
    pub lower_poses: Vec<Pose>,
    /// Incisal point and condyle centres in the lower-teeth frame.
    pub landmarks: Landmarks,
    /// The passages of the script with their frame ranges.
    pub passages: Vec<Passage>,
    /// Every parameter and the seed (for `truth/generator.yaml`).
    pub generator: serde_json::Value,
    /// Noise amounts for the image formation.
    pub noise: NoiseLevels,
    /// The joint: both eminences in the upper-teeth (skull) frame, and the control law.
    pub joint: Joint,
    /// Per frame: the joint controls that produced the pose.
    pub controls: Vec<Controls>,
}

impl ActorTruth {
    /// Per frame: the relative jaw pose T_upper_from_lower = T_upper⁻¹ T_lower.
    pub fn relative_poses(&self) -> Vec<Pose> {
        self.upper_poses
            .iter()
            .zip(&self.lower_poses)
            .map(|(u, l)| u.inverse() * *l)
            .collect()
    }
}

/// The two eminences of a preset (left, right), in the upper-teeth frame of its anatomy.
pub fn eminences(preset: &Preset) -> Result<(Eminence, Eminence)> {
    Ok(eminences_of(preset, &actor_anatomy(preset)?))
}

fn eminences_of(preset: &Preset, a: &Anatomy) -> (Eminence, Eminence) {
    (
        Eminence::new(Side::Left, a.condyle_left, preset.eminence_left.clone()),
        Eminence::new(Side::Right, a.condyle_right, preset.eminence_right.clone()),
    )
}

/// The preset's anatomy at its size and width.
pub fn actor_anatomy(preset: &Preset) -> Result<Anatomy> {
    if !(0.5..=2.0).contains(&preset.scale) || !(0.5..=2.0).contains(&preset.width) {
        bail!(
            "preset {}: scale {} and width {} must lie in 0.5..2",
            preset.name,
            preset.scale,
            preset.width
        );
    }
    Ok(anatomy::base_anatomy(preset.teeth)?.stretched(preset.scale, preset.width))
}

/// Generates the truth of a recording of `frames` frames of `preset` with random `seed`.
pub fn generate(preset: &Preset, frames: usize, seed: u64) -> Result<ActorTruth> {
    if frames == 0 {
        bail!(
            "preset {}: a recording needs at least one frame",
            preset.name
        );
    }
    let anatomy = actor_anatomy(preset)?;
    let (left, right) = eminences_of(preset, &anatomy);
    let joint = Joint::new(left, right, preset.joint.clone());
    let segments = motion::script();
    let (times, passages) = motion::schedule(&segments, frames);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let random = motion::MotionRandom::draw(&mut rng);
    let mut upper_poses = Vec::with_capacity(frames);
    let mut lower_poses = Vec::with_capacity(frames);
    let mut controls = Vec::with_capacity(frames);
    for ft in &times {
        let c = motion::controls(
            &segments[ft.segment],
            ft.phase,
            ft.time,
            &preset.motion,
            &random,
        );
        let head = motion::head_pose(&preset.motion, &random, ft.time);
        let jaw = joint.solve(&c).pose;
        upper_poses.push(head);
        lower_poses.push(head * jaw);
        controls.push(c);
    }
    let landmarks = Landmarks {
        incisal: anatomy.incisal,
        condyle_left: anatomy.condyle_left,
        condyle_right: anatomy.condyle_right,
    };
    let generator = serde_json::json!({
        "generator": "jawkit-actor",
        "version": env!("CARGO_PKG_VERSION"),
        "preset": preset,
        "frames": frames,
        "seed": seed,
        "anatomy": anatomy.build,
        "landmarks": landmarks,
        "eminence_left": joint.left,
        "eminence_right": joint.right,
        "script": segments,
        "random": random,
        "passages": passages,
    });
    Ok(ActorTruth {
        upper: anatomy.upper,
        lower: anatomy.lower,
        mandible: anatomy.mandible,
        skull: anatomy.skull,
        upper_poses,
        lower_poses,
        landmarks,
        passages,
        generator,
        noise: preset.noise.clone(),
        joint,
        controls,
    })
}

/// The ranges of motion a truth exercises, measured from its poses (mm and degrees), in the
/// upper-teeth frame. These are what the tests hold against the published bands.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Ranges {
    /// Largest displacement of the incisal point from occlusion (mm).
    pub incisal_opening_mm: f64,
    /// Largest incisal movement to the actor's left (+x) in lateral passages (mm).
    pub lateral_left_mm: f64,
    /// Largest incisal movement to the actor's right (−x) in lateral passages (mm).
    pub lateral_right_mm: f64,
    /// Largest forward (−y) incisal movement in protrusion passages (mm).
    pub protrusion_mm: f64,
    /// Largest backward (+y) incisal movement while retruding near occlusion (mm).
    pub retrusion_mm: f64,
    /// Largest straight-line travel of a condyle centre (mm).
    pub condylar_travel_mm: f64,
    /// Largest rotation angle of the relative pose (degrees).
    pub opening_rotation_deg: f64,
    /// Bennett angle: horizontal angle of the orbiting condyle's path at full lateral
    /// excursion with the teeth closed, mean of both sides (degrees).
    pub bennett_deg: f64,
    /// Sagittal condylar inclination over the first 10 mm of travel, mean of both (degrees).
    pub inclination_deg: f64,
    /// Smallest clearance of either condyle above its eminence over all frames (mm).
    pub min_clearance_mm: f64,
    /// Intercondylar distance (mm).
    pub intercondylar_mm: f64,
    /// Distance from the left condyle centre to the incisal point (mm).
    pub condyle_incisor_mm: f64,
}

/// Measures the [`Ranges`] of a truth.
pub fn measure(truth: &ActorTruth) -> Ranges {
    let rel = truth.relative_poses();
    let lm = &truth.landmarks;
    let kind_of = |i: usize| {
        truth
            .passages
            .iter()
            .find(|p| p.first <= i && i <= p.last)
            .map(|p| p.kind)
    };
    let mut r = Ranges {
        incisal_opening_mm: 0.0,
        lateral_left_mm: 0.0,
        lateral_right_mm: 0.0,
        protrusion_mm: 0.0,
        retrusion_mm: 0.0,
        condylar_travel_mm: 0.0,
        opening_rotation_deg: 0.0,
        bennett_deg: 0.0,
        inclination_deg: 0.5
            * (truth.joint.left.inclination_deg(10.0) + truth.joint.right.inclination_deg(10.0)),
        min_clearance_mm: f64::INFINITY,
        intercondylar_mm: (lm.condyle_left - lm.condyle_right).length(),
        condyle_incisor_mm: (lm.condyle_left - lm.incisal).length(),
    };
    let mut bennett = [(0.0f64, 0.0f64); 2];
    for (i, p) in rel.iter().enumerate() {
        let d = p.transform_point(lm.incisal) - lm.incisal;
        let c = &truth.controls[i];
        r.incisal_opening_mm = r.incisal_opening_mm.max(d.length());
        r.opening_rotation_deg = r
            .opening_rotation_deg
            .max(p.rotation.angle_between(glam::DQuat::IDENTITY).to_degrees());
        let cl = p.transform_point(lm.condyle_left);
        let cr = p.transform_point(lm.condyle_right);
        r.condylar_travel_mm = r
            .condylar_travel_mm
            .max((cl - lm.condyle_left).length())
            .max((cr - lm.condyle_right).length());
        r.min_clearance_mm = r
            .min_clearance_mm
            .min(truth.joint.left.clearance(cl))
            .min(truth.joint.right.clearance(cr));
        match kind_of(i) {
            Some(PassageKind::Lateral) => {
                r.lateral_left_mm = r.lateral_left_mm.max(d.x);
                r.lateral_right_mm = r.lateral_right_mm.max(-d.x);
            }
            Some(PassageKind::Protrusion) => r.protrusion_mm = r.protrusion_mm.max(-d.y),
            _ => {}
        }
        if c.opening < 0.02 && c.protrusion < 0.0 {
            r.retrusion_mm = r.retrusion_mm.max(d.y);
        }
        if c.opening < 0.02 && c.lateral.abs() > 0.9 {
            // lateral > 0 moves left: the right condyle orbits.
            let (k, e, moved) = if c.lateral > 0.0 {
                (1, &truth.joint.right, cr - lm.condyle_right)
            } else {
                (0, &truth.joint.left, cl - lm.condyle_left)
            };
            if c.lateral.abs() > bennett[k].0 {
                bennett[k] = (
                    c.lateral.abs(),
                    moved.dot(e.medial).atan2(moved.dot(e.forward)).to_degrees(),
                );
            }
        }
    }
    let sides: Vec<f64> = bennett.iter().filter(|b| b.0 > 0.0).map(|b| b.1).collect();
    r.bennett_deg = if sides.is_empty() {
        f64::NAN
    } else {
        sides.iter().sum::<f64>() / sides.len() as f64
    };
    r
}

#[cfg(test)]
mod tests;
