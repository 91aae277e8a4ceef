//! Per-frame 6-DoF tracking of the upper and lower teeth models from multi-camera masks: the
//! paper's §4, in its own way ([`Mode::Paper`]) and a fast way ([`Mode::Fast`]).
//!
//! - [`init::initial_pose`]: the first frame's pose from clicked vertices (triangulation and
//!   Kabsch).
//! - [`energy::Evaluator`]: the paper's energy E = E_SP + λ·E_BND (Eq. 7–9) summed over the
//!   cameras that have a mask for the frame, counted by a [`jawkit_render::Rasteriser`]; the
//!   area error is E_SP over the mask pixels.
//! - [`paper`]: finite-difference gradient and golden-section line search, rotation and
//!   translation alternately, then dense sampling in a small neighbourhood.
//! - [`fast`]: Gauss–Newton on a smooth version of the same energy (distance transforms of the
//!   mask and of the rendered silhouette), in a region of interest, from a constant-velocity
//!   prediction.
//! - [`Tracker::track_frame`]: one jaw in one frame, with the lost-tracking checks and
//!   re-initialisation; [`Tracker::track_sequence`] runs one jaw's frames in order;
//!   [`Tracker::track_pair`] runs both jaws jointly (each frame: upper, lower, again, each
//!   hidden by the other at its latest pose), flags jaws without mask pixels
//!   [`Flag::Hidden`] and interpolates them between tracked frames ([`gaps`]). Build the
//!   models with [`JawModel::pair`] so that the fast mode knows on which side the lips are.
//! - [`reacquire`]: an optional re-initialisation start for a jaw that moved while hidden,
//!   from the masks' centroids.
//! - [`start_key`]: a frame's start as integers, the part of a per-frame cache key that says
//!   where the frame starts.
//! - [`backward`]: which stretches of a forward chain, where a jaw was lost, to track again
//!   backwards from the firm frames after them, and which fit a frame keeps.
//!
//! The crate reads no files: meshes, cameras, masks and clicks come in memory.

#![warn(missing_docs)]

pub mod backward;
pub mod edt;
pub mod energy;
pub mod euler;
pub mod fast;
pub mod gaps;
pub mod golden;
pub mod init;
pub mod measure;
pub mod paper;
pub mod reacquire;
pub mod smooth;
pub mod start_key;
pub mod tracker;

pub use energy::{Energy, Evaluator};
pub use fast::OtherJaw;
pub use init::{InitClick, initial_pose};
pub use tracker::{Flag, JawFrame, Pair, Seed, Start, Tracker};

use glam::DVec3;
use jawkit_geometry::{Camera, Mesh, Pose};

/// A calibrated camera and its name (as in the capture's `cameras:`).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackCamera {
    /// The camera's name, for messages and the per-frame list of cameras used.
    pub name: String,
    /// Intrinsics, distortion and extrinsic.
    pub camera: Camera,
    /// When the camera's frame of a synchronised frame k is exposed: at k + this, in frames of
    /// the synchronisation's time base (minus the `subframe` of `synchronisation.offsets`; 0
    /// for the reference camera). A jaw moving at 2 mm per frame is 0.5 mm from its pose at k
    /// in a camera a quarter of a frame off, so the tracker fits each camera's masks with the
    /// jaw moved by that much of its motion ([`exposed_cameras`]).
    pub exposure_offset: f64,
}

impl TrackCamera {
    /// A camera exposed at the synchronised frame's time (no sub-frame offset).
    pub fn new(name: impl Into<String>, camera: Camera) -> TrackCamera {
        TrackCamera {
            name: name.into(),
            camera,
            exposure_offset: 0.0,
        }
    }

    /// The camera as it sees a jaw that moves by `motion` per frame ([`exposed_cameras`]).
    pub fn exposed(&self, motion: &Pose) -> TrackCamera {
        let mut c = self.clone();
        if c.exposure_offset != 0.0 {
            let xi = jawkit_geometry::se3::log(motion);
            let shift = jawkit_geometry::se3::exp(xi.map(|x| x * c.exposure_offset));
            c.camera.extrinsic = c.camera.extrinsic.compose(&shift);
        }
        c
    }
}

/// The cameras as they see a jaw that moves by `motion` per frame (`T(k + 1) ≈ motion · T(k)`,
/// world frame): camera c's extrinsic becomes `E_c · motion^δ` with δ its
/// [`TrackCamera::exposure_offset`] (the screw motion scaled by δ), so that projecting the
/// jaw at its pose at the synchronised time shows it where it is at the camera's exposure.
/// Every pose then stays the pose at the synchronised time, as the truth and the later stages
/// read it. A camera with no offset is unchanged.
pub fn exposed_cameras(cameras: &[TrackCamera], motion: &Pose) -> Vec<TrackCamera> {
    cameras.iter().map(|c| c.exposed(motion)).collect()
}

/// One jaw's teeth model, with what the trackers precompute from it.
#[derive(Clone, Debug)]
pub struct JawModel {
    /// "upper" or "lower", for messages.
    pub name: String,
    /// The teeth mesh, its boundary-of-interest triangles tagged.
    pub mesh: Mesh,
    /// The mean of the vertices (mesh coordinates): the centre of the rotations.
    pub centroid: DVec3,
    /// Per triangle, its centroid (mesh coordinates).
    pub triangle_centres: Vec<DVec3>,
    /// Every edge once: its two vertices and the one or two triangles that share it (the
    /// candidates of the silhouette contour).
    pub edges: Vec<Edge>,
    /// The side of the lip (mesh coordinates, unit): away from the other jaw, along the
    /// occlusal plane's normal (see [`occlusal_axis`]). Where given, the fast mode lets the
    /// lip explain model pixels outside the mask on that side (boundary of interest and
    /// over-coverage) and counts them only on the occlusal side.
    pub lip_side: Option<DVec3>,
}

/// The normal of the occlusal plane, pointing from the lower teeth to the upper: the
/// smallest principal axis of both meshes' vertices together (they share the scan frame,
/// arches in occlusion), signed towards the upper mesh's centroid. `None` for empty meshes.
pub fn occlusal_axis(upper: &Mesh, lower: &Mesh) -> Option<DVec3> {
    let all: Vec<DVec3> = upper
        .positions
        .iter()
        .chain(&lower.positions)
        .copied()
        .collect();
    if upper.positions.is_empty() || lower.positions.is_empty() {
        return None;
    }
    let mean = all.iter().sum::<DVec3>() / all.len() as f64;
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for p in &all {
        let d = nalgebra::Vector3::new(p.x - mean.x, p.y - mean.y, p.z - mean.z);
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let v = eig.eigenvectors.column(k);
    let axis = DVec3::new(v[0], v[1], v[2]).normalize();
    let centroid = |m: &Mesh| m.positions.iter().sum::<DVec3>() / m.positions.len() as f64;
    let up = centroid(upper) - centroid(lower);
    Some(if axis.dot(up) < 0.0 { -axis } else { axis })
}

/// A mesh edge and the triangles on either side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Edge {
    /// The end vertices.
    pub vertices: [u32; 2],
    /// The triangle(s) sharing it; `[t, t]` for an edge of the mesh's border.
    pub triangles: [u32; 2],
}

/// The edges of a triangle list, each once, in order of first appearance; an edge shared by
/// more than two triangles (non-manifold) keeps its first two.
pub fn mesh_edges(triangles: &[[u32; 3]]) -> Vec<Edge> {
    let mut index: std::collections::HashMap<(u32, u32), usize> = std::collections::HashMap::new();
    let mut edges: Vec<Edge> = Vec::new();
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let key = (a.min(b), a.max(b));
            match index.get(&key) {
                Some(&e) if edges[e].triangles[0] == edges[e].triangles[1] => {
                    edges[e].triangles[1] = t as u32;
                }
                Some(_) => {}
                None => {
                    index.insert(key, edges.len());
                    edges.push(Edge {
                        vertices: [a, b],
                        triangles: [t as u32; 2],
                    });
                }
            }
        }
    }
    edges
}

impl JawModel {
    /// A model from its mesh.
    pub fn new(name: impl Into<String>, mesh: Mesh) -> JawModel {
        let n = mesh.positions.len().max(1) as f64;
        let centroid = mesh.positions.iter().sum::<DVec3>() / n;
        let triangle_centres = (0..mesh.triangles.len())
            .map(|t| {
                let [a, b, c] = mesh.triangle_positions(t);
                (a + b + c) / 3.0
            })
            .collect();
        let edges = mesh_edges(&mesh.triangles);
        JawModel {
            name: name.into(),
            mesh,
            centroid,
            triangle_centres,
            edges,
            lip_side: None,
        }
    }
}

impl JawModel {
    /// The upper and the lower model from their meshes (sharing the scan frame, arches in
    /// occlusion), their lip sides set from the [`occlusal_axis`]: the upper lip above the
    /// upper teeth, the lower lip below the lower.
    pub fn pair(upper: Mesh, lower: Mesh) -> [JawModel; 2] {
        let axis = occlusal_axis(&upper, &lower);
        let mut upper = JawModel::new("upper", upper);
        let mut lower = JawModel::new("lower", lower);
        upper.lip_side = axis;
        lower.lip_side = axis.map(|a| -a);
        [upper, lower]
    }
}

/// Which optimiser tracks a frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mode {
    /// The paper's: finite differences, golden section, alternation, dense sampling.
    Paper,
    /// Gauss–Newton on the smooth energy, then a short paper-energy polish.
    #[default]
    Fast,
}

/// Everything that steers the tracking.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    /// Which optimiser.
    pub mode: Mode,
    /// λ of E = E_SP + λ·E_BND (the paper: 0.4).
    pub lambda: f64,
    /// The paper optimiser's steps.
    pub paper: paper::PaperParams,
    /// The fast optimiser's settings.
    pub fast: fast::FastParams,
    /// When a frame counts as lost.
    pub lost: tracker::LostParams,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            mode: Mode::Fast,
            lambda: 0.4,
            paper: paper::PaperParams::default(),
            fast: fast::FastParams::default(),
            lost: tracker::LostParams::default(),
        }
    }
}

#[cfg(test)]
mod tests;
