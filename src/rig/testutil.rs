//! A small trained rig for the unit tests: a jaw that hinges about the intercondylar axis while
//! its centre slides down a curved path, with a lateral swing that narrows as it opens and a
//! protrusion (deterministic grid of poses, short trainings).

use glam::{DQuat, DVec3};
use jawkit_geometry::{Mesh, Pose, se3};
use jawkit_learn::{Nlpca, NlpcaConfig};
use jawkit_model::rig::{RefineConfig, RefinedRig, Rig};
use jawkit_model::{Bounds, Xi};

use crate::model::{Decoder, RigModel, spans};

/// The incisal point of the test jaw (lower-teeth frame, mm).
pub const INCISAL: DVec3 = DVec3::new(0.0, -45.0, 0.0);

fn jaw_pose(a: f64, b: f64, c: f64) -> Pose {
    let centre = DVec3::new(0.0, 10.0, 20.0);
    let r = DQuat::from_rotation_z(0.09 * b) * DQuat::from_rotation_x(0.55 * a);
    let slide = DVec3::new(1.2 * b, -9.0 * a - 5.0 * c, -5.0 * a * a - 1.5 * c);
    Pose::new(r, centre + slide - r * centre)
}

fn poses() -> Vec<Xi> {
    let mut out = Vec::new();
    for i in 0..8 {
        for j in 0..6 {
            for k in 0..4 {
                let a = i as f64 / 7.0;
                let b = (j as f64 / 2.5 - 1.0) * (1.0 - 0.6 * a);
                let c = (k as f64 / 3.0 * 1.2 - 0.2) * (1.0 - 0.5 * a);
                out.push(se3::log(&jaw_pose(a, b, c)));
            }
        }
    }
    out
}

/// A mandible-like point set: the arch from the incisors back to the condyles.
fn mandible() -> Mesh {
    let mut positions = vec![
        INCISAL,
        DVec3::new(50.0, 10.0, 20.0),
        DVec3::new(-50.0, 10.0, 20.0),
    ];
    for i in 0..=20 {
        let s = i as f64 / 20.0 * std::f64::consts::PI;
        positions.push(DVec3::new(45.0 * s.cos(), -45.0 * s.sin(), -5.0));
    }
    Mesh {
        triangles: (0..positions.len() as u32 - 2)
            .map(|i| [0, i + 1, i + 2])
            .collect(),
        boi: vec![false; positions.len() - 2],
        positions,
    }
}

/// The trained test rig (refined decoder) with its bounds (α = 0.3).
pub fn model() -> RigModel {
    let data = poses();
    let quick = |k: usize, seed: u64| NlpcaConfig {
        iterations: 300,
        seed,
        ..NlpcaConfig::new(k)
    };
    let general = Nlpca::train(&data, &quick(5, 1)).unwrap();
    let eq5 = Rig::build(&general, &data, &quick(1, 2), INCISAL).unwrap();
    let cfg = RefineConfig {
        hidden: 8,
        weight_decay: 1e-6,
        iterations: 200,
        seed: 1,
    };
    let refined = RefinedRig::fit(&eq5, &data, &cfg).unwrap();
    let captured: Vec<[f64; 3]> = data.iter().map(|x| eq5.encode(x)).collect();
    let bounds = Bounds::new(&captured, 0.3).unwrap();
    RigModel {
        actor: "test".into(),
        region: crate::region::Region::new(&bounds),
        bounds,
        alpha: 0.3,
        frames: (0..captured.len() as i64).collect(),
        span: spans(&captured),
        captured,
        eq5,
        refined,
        decoder: Decoder::Refined,
        mandible: mandible(),
        skull: None,
        incisal: INCISAL,
    }
}
