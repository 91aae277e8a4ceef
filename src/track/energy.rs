//! The paper's energy of one jaw at one pose in one frame (Eq. 6–9), summed over the cameras
//! that have a mask for the frame.

use std::cell::Cell;

use anyhow::{Result, bail};
use jawkit_geometry::Pose;
use jawkit_render::{Counts, Mask, Rasteriser, View, project_mesh};

use crate::{JawModel, TrackCamera};

/// The energy of one pose over the frame's cameras.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energy {
    /// E = E_SP + λ·E_BND.
    pub energy: f64,
    /// E_SP: mask pixels the model does not cover (all cameras).
    pub uncovered: u64,
    /// E_BND: boundary-of-interest pixels outside the mask (all cameras).
    pub boi_outside: u64,
    /// Mask pixels (all cameras).
    pub mask: u64,
}

impl Energy {
    /// The paper's accuracy figure, E_SP over the mask pixels, in percent.
    pub fn area_error_pct(&self) -> f64 {
        if self.mask == 0 {
            return f64::NAN;
        }
        100.0 * self.uncovered as f64 / self.mask as f64
    }

    fn add(&mut self, c: &Counts, lambda: f64) {
        self.uncovered += c.uncovered;
        self.boi_outside += c.boi_outside;
        self.mask += c.mask;
        self.energy += c.energy(lambda);
    }
}

/// The energy of one jaw in one frame as a function of its pose; counts its evaluations.
pub struct Evaluator<'a> {
    jaw: &'a JawModel,
    all_cameras: &'a [TrackCamera],
    /// The cameras with a mask, and the mask.
    views: Vec<(&'a TrackCamera, &'a Mask)>,
    rasteriser: &'a dyn Rasteriser,
    lambda: f64,
    evaluations: Cell<u64>,
}

impl<'a> Evaluator<'a> {
    /// The evaluator over the cameras whose mask is `Some` (`masks` in the order of `cameras`).
    /// A mask whose size is not its camera's image size is an error naming the camera.
    pub fn new(
        jaw: &'a JawModel,
        cameras: &'a [TrackCamera],
        masks: &[Option<&'a Mask>],
        rasteriser: &'a dyn Rasteriser,
        lambda: f64,
    ) -> Result<Evaluator<'a>> {
        if masks.len() != cameras.len() {
            bail!(
                "{} masks given for {} cameras (one entry per camera, None where missing)",
                masks.len(),
                cameras.len()
            );
        }
        let mut views = Vec::new();
        for (cam, mask) in cameras.iter().zip(masks) {
            let Some(mask) = mask else { continue };
            let (w, h) = (cam.camera.width, cam.camera.height);
            if (mask.width, mask.height) != (w, h) {
                bail!(
                    "camera {}: the {} mask is {}x{} px but the camera's image is {w}x{h}",
                    cam.name,
                    jaw.name,
                    mask.width,
                    mask.height
                );
            }
            views.push((cam, *mask));
        }
        Ok(Evaluator {
            jaw,
            all_cameras: cameras,
            views,
            rasteriser,
            lambda,
            evaluations: Cell::new(0),
        })
    }

    /// The cameras that take part.
    pub fn views(&self) -> &[(&'a TrackCamera, &'a Mask)] {
        &self.views
    }

    /// The index of `camera` among all the cameras (not only those with a mask).
    pub fn camera_index(&self, camera: &TrackCamera) -> Option<usize> {
        self.all_cameras
            .iter()
            .position(|c| std::ptr::eq(c, camera))
    }

    /// The jaw.
    pub fn jaw(&self) -> &'a JawModel {
        self.jaw
    }

    /// λ.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// Energy evaluations so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations.get()
    }

    /// The energy at `pose` (`T_world_from_mesh`).
    pub fn energy(&self, pose: &Pose) -> Result<Energy> {
        self.evaluations.set(self.evaluations.get() + 1);
        let projected: Vec<_> = self
            .views
            .iter()
            .map(|(cam, _)| project_mesh(&self.jaw.mesh, pose, &cam.camera))
            .collect();
        let views: Vec<View> = projected
            .iter()
            .zip(&self.views)
            .map(|(mesh, (_, mask))| View { mesh, mask })
            .collect();
        let counts = self.rasteriser.count(&views)?;
        let mut e = Energy::default();
        for c in &counts {
            e.add(c, self.lambda);
        }
        Ok(e)
    }
}
