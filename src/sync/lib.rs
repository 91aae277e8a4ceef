//! Flash synchronisation (issue 5): the lights are switched off and on again while every camera
//! records; the frames where the mean intensity drops and returns are matched across cameras
//! to give each camera its frame offset, and the partial exposure of the transition frames
//! gives the sub-frame part (unsynchronised cameras are up to half a frame apart, which at jaw
//! speeds is millimetres).
//!
//! Three pure layers, so the pipeline stage can cache per frame: [`intensity`] (one number per
//! frame, decoded in parallel), [`flash`] (flashes in one camera's series) and [`offsets`](mod@offsets)
//! (matching across cameras). Conventions are those of `capture-format.md`: synchronised
//! frame k is frame `k + offset[c]` of camera c; see [`mod@offsets`] for the sub-frame part.

#![warn(missing_docs)]

pub mod flash;
pub mod intensity;
pub mod offsets;

pub use flash::{
    Flash, FlashAnalysis, FlashParams, Rejected, analyse_series, find_flashes, noise_sigma,
};
pub use intensity::{
    Transfer, mean_intensities, mean_intensity, mean_intensity_of_dynamic, mean_intensity_of_image,
    mean_intensity_of_image_with,
};
pub use offsets::{SyncError, SyncResult, offsets, offsets_from_flashes, offsets_with_reference};
