//! Geometry that every part of jawkit shares: rigid poses, the se(3) exponential and
//! logarithm, the OpenCV camera model, triangle meshes, Kabsch alignment and triangulation.
//!
//! This crate knows nothing of files beyond reading and writing an OBJ, and nothing of jaws.
//! Units are whatever the caller uses; jawkit uses millimetres and radians throughout.
//!
//! ```
//! use glam::{DVec2, DVec3};
//! use jawkit_geometry::{Camera, Pose, se3, triangulate};
//!
//! // A relative jaw pose as an se(3) vector (ω in rad, then v in mm) and back.
//! let xi = [0.2, 0.01, -0.02, 0.5, -3.0, 1.0];
//! let pose: Pose = se3::exp(xi);
//! let back = se3::log(&pose);
//! assert!((0..6).all(|i| (back[i] - xi[i]).abs() < 1e-12));
//!
//! // Two cameras 250 mm in front of the mouth see one point; triangulate it back.
//! let target = DVec3::new(0.0, -45.0, 0.0);
//! let cams: Vec<Camera> = [-60.0, 60.0]
//!     .map(|x| {
//!         let eye = DVec3::new(x, -295.0, 0.0);
//!         Camera::pinhole(1280, 960, 1400.0, 1400.0, 639.5, 479.5, Camera::look_at(eye, target, DVec3::Z))
//!     })
//!     .to_vec();
//! let p = DVec3::new(3.0, -40.0, 2.0);
//! let obs: Vec<(&Camera, DVec2)> = cams.iter().map(|c| (c, c.project(p).unwrap())).collect();
//! assert!((triangulate(&obs).unwrap() - p).length() < 1e-9);
//! ```

#![warn(missing_docs)]

pub mod camera;
pub mod distance;
pub mod kabsch;
pub mod mesh;
pub mod pose;
pub mod se3;
pub mod triangulate;

pub use camera::Camera;
pub use distance::VertexDistance;
pub use kabsch::align;
pub use mesh::{Mesh, MeshError, max_point_distance, max_vertex_distance};
pub use pose::Pose;
pub use triangulate::triangulate;
