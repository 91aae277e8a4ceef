//! The named actors. They differ in teeth, size, intercondylar width, eminence shape and
//! inclination, range of motion, asymmetry and noise, so that comparing models "across
//! actors" means something.

use anyhow::{Result, bail};
use serde::Serialize;

use crate::anatomy::TeethSource;
use crate::joint::{EminenceShape, JointParams};
use crate::motion::MotionParams;

/// Noise amounts the image formation (jawkit-sim) applies for this actor. The simulator
/// scales the pixel amounts with the image width (they are given at 1920 px).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NoiseLevels {
    /// Amplitude of the smooth, wavy displacement of the mask boundary (pixels at 1920 px
    /// image width; at least 1 px after scaling).
    pub mask_boundary_px: f64,
    /// Probability that a mask has a segmentation error (a blob added or cut away), per mask.
    pub segmentation_error_rate: f64,
    /// Probability that a camera frame was not segmented (both its mask files missing), per
    /// camera and frame; the init frame is always segmented.
    pub missing_mask_rate: f64,
    /// How much lips and tongue cover the teeth: 0 (lips held well apart) to 1 (often over the
    /// incisal edges and the boundary of interest).
    pub occlusion: f64,
    /// Standard deviation of the init.yaml click positions (pixels at 1920 px width; at least
    /// 0.75 px after scaling).
    pub click_noise_px: f64,
    /// Standard deviation of the sensor noise (grey levels of 255; calibration views get 0.6
    /// of it).
    pub sensor_noise: f64,
}

/// A named actor: anatomy, joint, motion and noise. Serialised whole into `generator.yaml`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Preset {
    /// The preset's name.
    pub name: String,
    /// One line on what sets it apart.
    pub description: String,
    /// Which teeth meshes.
    pub teeth: TeethSource,
    /// Overall size factor of the anatomy (about the CT origin).
    pub scale: f64,
    /// Extra factor on the width (x): intercondylar and arch width.
    pub width: f64,
    /// Left eminence shape.
    pub eminence_left: EminenceShape,
    /// Right eminence shape.
    pub eminence_right: EminenceShape,
    /// Control law of the joint (ranges of motion).
    pub joint: JointParams,
    /// Head motion and small freedoms.
    pub motion: MotionParams,
    /// Noise for the image formation.
    pub noise: NoiseLevels,
    /// Frame count when the caller gives none.
    pub default_frames: usize,
}

/// The names of the presets.
pub fn preset_names() -> &'static [&'static str] {
    &["actor-a", "actor-b", "actor-c", "tiny"]
}

fn actor_a() -> Preset {
    let mut right = EminenceShape::artisynth(12.0);
    right.tilt_deg = 13.5;
    Preset {
        name: "actor-a".into(),
        description: "ArtiSynth dynjaw CT teeth and bones at natural size, ArtiSynth's TMJ curve"
            .into(),
        teeth: TeethSource::ArtisynthCt,
        scale: 1.0,
        width: 1.0,
        eminence_left: EminenceShape::artisynth(12.0),
        eminence_right: right,
        joint: JointParams {
            opening_rotation_deg: 35.0,
            opening_travel_mm: 15.5,
            opening_travel_exponent: 2.0,
            opening_asymmetry: 0.03,
            protrusion_travel_mm: 10.5,
            retrusion_travel_mm: 2.0,
            lateral_travel_mm: 13.0,
            working_travel_mm: 0.4,
            bennett_deg: 9.0,
            range_shrink: 0.6,
            side_play_mm: 0.4,
            lead_mm: 0.8,
            lift_mm: 0.3,
        },
        motion: MotionParams {
            head_rotation_deg: 3.0,
            head_translation_mm: 2.5,
            extras: 1.0,
        },
        noise: NoiseLevels {
            mask_boundary_px: 1.5,
            segmentation_error_rate: 0.03,
            missing_mask_rate: 0.01,
            occlusion: 0.5,
            click_noise_px: 2.0,
            sensor_noise: 3.0,
        },
        default_frames: 120,
    }
}

fn actor_b() -> Preset {
    let left = EminenceShape {
        length_mm: 13.0,
        drop_mm: 6.0,
        start_slope_deg: 48.0,
        end_slope_deg: 14.0,
        tilt_deg: 6.0,
        medial_convergence_deg: 4.0,
        medial_wall_per_mm: 0.08,
    };
    let mut right = left.clone();
    right.start_slope_deg = 45.0;
    Preset {
        name: "actor-b".into(),
        description: "SJTU crown scans on the CT bones, slightly larger, steeper eminences, wider Bennett movement".into(),
        teeth: TeethSource::SjtuCrowns,
        scale: 1.04,
        width: 1.03,
        eminence_left: left,
        eminence_right: right,
        joint: JointParams {
            opening_rotation_deg: 35.0,
            opening_travel_mm: 14.0,
            opening_travel_exponent: 1.8,
            opening_asymmetry: -0.04,
            protrusion_travel_mm: 10.2,
            retrusion_travel_mm: 2.2,
            lateral_travel_mm: 12.5,
            working_travel_mm: 0.2,
            bennett_deg: 12.0,
            range_shrink: 0.5,
            side_play_mm: 0.5,
            lead_mm: 1.0,
            lift_mm: 0.4,
        },
        motion: MotionParams { head_rotation_deg: 4.0, head_translation_mm: 3.0, extras: 1.0 },
        noise: NoiseLevels {
            mask_boundary_px: 2.5,
            segmentation_error_rate: 0.06,
            missing_mask_rate: 0.02,
            occlusion: 0.7,
            click_noise_px: 3.0,
            sensor_noise: 5.0,
        },
        default_frames: 120,
    }
}

fn actor_c() -> Preset {
    let left = EminenceShape {
        length_mm: 14.0,
        drop_mm: 5.0,
        start_slope_deg: 36.0,
        end_slope_deg: 8.0,
        tilt_deg: 15.0,
        medial_convergence_deg: 2.0,
        medial_wall_per_mm: 0.04,
    };
    let mut right = left.clone();
    right.tilt_deg = 18.5;
    right.start_slope_deg = 40.0;
    Preset {
        name: "actor-c".into(),
        description:
            "CT teeth scaled up and widened, flatter but more tilted and asymmetric eminences"
                .into(),
        teeth: TeethSource::ArtisynthCt,
        scale: 1.05,
        width: 1.05,
        eminence_left: left,
        eminence_right: right,
        joint: JointParams {
            opening_rotation_deg: 33.0,
            opening_travel_mm: 15.0,
            opening_travel_exponent: 2.3,
            opening_asymmetry: 0.07,
            protrusion_travel_mm: 11.0,
            retrusion_travel_mm: 2.3,
            lateral_travel_mm: 14.5,
            working_travel_mm: 0.6,
            bennett_deg: 7.0,
            range_shrink: 0.7,
            side_play_mm: 0.3,
            lead_mm: 0.6,
            lift_mm: 0.25,
        },
        motion: MotionParams {
            head_rotation_deg: 2.0,
            head_translation_mm: 2.0,
            extras: 0.8,
        },
        noise: NoiseLevels {
            mask_boundary_px: 1.0,
            segmentation_error_rate: 0.02,
            missing_mask_rate: 0.005,
            occlusion: 0.35,
            click_noise_px: 1.5,
            sensor_noise: 2.0,
        },
        default_frames: 120,
    }
}

fn tiny() -> Preset {
    let mut p = actor_a();
    p.name = "tiny".into();
    p.description = "actor-a's anatomy and joint, few frames and low noise, for unit tests".into();
    p.noise = NoiseLevels {
        mask_boundary_px: 0.5,
        segmentation_error_rate: 0.0,
        missing_mask_rate: 0.0,
        occlusion: 0.2,
        click_noise_px: 1.0,
        sensor_noise: 1.0,
    };
    p.default_frames = 24;
    p
}

/// The preset of that name; the error lists the valid names.
pub fn preset(name: &str) -> Result<Preset> {
    Ok(match name {
        "actor-a" => actor_a(),
        "actor-b" => actor_b(),
        "actor-c" => actor_c(),
        "tiny" => tiny(),
        _ => bail!(
            "unknown actor preset {name:?}; valid presets are: {}",
            preset_names().join(", ")
        ),
    })
}
