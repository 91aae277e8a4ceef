//! jawkit-sim: image formation for synthetic actors, and the capture-folder writer.
//!
//! A synthetic actor (`jawkit-actor`: meshes, true poses, landmarks, motion passages) is
//! filmed by three simulated GoPro-like cameras. Everything the pipeline will later estimate is
//! made here from first principles and written as a capture folder (`capture-format.md`) with
//! its `truth/`:
//!
//! * calibration views of a checkerboard ([`boards`], [`shots`]),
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
//! seeded by (seed, item) (`streams`), so a folder is byte-identical for the same preset,
//! options and seed, whatever the thread scheduling.
//!
//! # Files
//! [`simulation`] holds a configured [`Simulation`] (actor, cameras, timeline, tissue motion);
//! `timeline` the offsets, flash and poses over time; `tissue` the lips' and tongue's motion;
//! `streams` the random streams; [`shots`] the calibration shot stream; `clicks` the
//! init.yaml clicks; `video` the JPEG frames; [`writer`] the capture folder; [`mp4`] MP4 videos made from the
//! frames. Image formation:
//! [`cameras`], [`distortion`], [`scene`], [`bvh`], [`render`], [`masks`], [`boards`].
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

pub mod boards;
pub mod bvh;
pub mod cameras;
mod clicks;
pub mod distortion;
pub mod image_ops;
pub mod masks;
pub mod mp4;
pub mod render;
pub mod scene;
pub mod shots;
pub mod simulation;
mod streams;
mod timeline;
mod tissue;
mod video;
pub mod writer;

pub use cameras::SimCamera;
pub use jawkit_actor::{ActorTruth, NoiseLevels};
pub use render::{Lights, View};
pub use scene::{Label, Occluders, Placement, Scene, TissueState};
pub use simulation::Simulation;
pub use writer::{write_capture, write_capture_atomically};

/// Options of one simulated capture.
#[derive(Clone, Debug, PartialEq)]
pub struct SimOptions {
    /// Frames of the actor's motion script (the sim adds a short still pre-roll with the flash).
    pub frames: usize,
    /// Seed of everything random (actor motion noise, cameras, noise, errors).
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

/// Number of calibration shots. 40 rather than 20: with 20, the principal point (and with it
/// each camera's rotation) is determined to about 0.03° (1 σ), so about one set of cameras in
/// ten misses 0.05°; with 40 the worst rotation error over actor-a/b/c is 0.02–0.03°
/// (`examples/calib_sim_check.rs`).
pub const CALIBRATION_SHOTS: usize = 40;
/// Checkerboard used for calibration: 9×6 inner corners of 12 mm squares (the corners span
/// about 9 % of a 640×360 view, the sheet about 17 %, when every camera sees it whole; the
/// close-ups of `boards::board_poses` fill far more of one camera's view).
pub const BOARD: boards::Board = boards::Board {
    cols: 9,
    rows: 6,
    square: 12.0,
};
/// JPEG quality of video frames (fixed: deterministic bytes).
pub const JPEG_QUALITY: u8 = 90;
/// Frames per second written to capture.yaml (the paper's GoPros ran at 24p).
pub const FPS: f64 = 24.0;
