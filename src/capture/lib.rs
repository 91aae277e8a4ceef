//! The capture-folder contract (`capture-format.md`, version 1): serde types for its files,
//! `truth/poses.parquet`, opening a folder and validating it.
//!
//! The pipeline never writes into a capture folder. A synthetic capture (from `jawkit-sim`)
//! has the same layout plus `truth/`, so real and synthetic data go through the same code:
//! the simulator writes with the types and encoders here, and the stages read with
//! [`Capture::open`]. [`validate`] is the user-facing check that reports every defect at once,
//! each naming the file and what to fix.

#![warn(missing_docs)]

pub mod check;
pub mod folder;
pub mod images;
pub mod issue;
pub mod mesh_formats;
pub mod obj;
pub mod poses;
pub mod tables;
pub mod types;
mod validate;
pub mod video_file;

pub use folder::{
    Capture, CaptureError, FileCategory, FrameFile, MeshFiles, ShotFile, Truth, TruthFiles,
};
pub use images::{
    GrayF32Image, ImageHeader, Mask, load_gray_f32, load_gray8, load_mask, read_header,
};
pub use issue::{Issue, Severity, ValidationErrors, ValidationReport};
pub use mesh_formats::read_mesh;
pub use obj::read_obj;
pub use poses::{
    JawPoses, PoseRow, poses_from_parquet_bytes, poses_to_parquet_bytes, read_poses_parquet,
    write_poses_parquet,
};
pub use types::*;
pub use validate::{validate, validate_and_open};
pub use video_file::{VideoStream, is_video_file};
