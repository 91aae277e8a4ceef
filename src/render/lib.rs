//! Silhouette counts for jawkit: the model's projection against a camera's mask (the paper's
//! Eq. 7-9), behind one trait with a CPU and a wgpu backend.
//!
//! This file holds the interface agreed in RENDER-API.md. The crate reads no files and knows no
//! jaws beyond "teeth" and "boundary of interest".
//!
//! The coverage rule (both backends):
//! - no depth test: the model silhouette is the union of its triangles (front or back facing),
//!   the boundary-of-interest silhouette the union of its boi triangles;
//! - vertices are snapped to 1/256 px (8 sub-pixel bits) before the test;
//! - pixel (i, j) is covered by a triangle when its centre (i, j) lies inside it; a centre exactly
//!   on an edge counts by the top-left rule (as D3D/Vulkan rasterisers do);
//! - degenerate (zero-area) triangles cover nothing; pixels outside the buffer are not counted.

#[cfg(feature = "wgpu")]
pub mod gpu;

/// One view's model, already projected: vertices in pixel coordinates (OpenCV: x right,
/// y down, the centre of pixel (i, j) at (i, j)), triangles tagged teeth or boundary of interest.
pub struct ProjectedMesh {
    /// Vertex positions in pixels.
    pub vertices: Vec<[f32; 2]>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle: part of the boundary of interest.
    pub boi: Vec<bool>,
}

/// A binary mask: `width * height` bytes, row-major, non-zero = teeth.
pub struct Mask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` bytes, row-major; non-zero = teeth.
    pub data: Vec<u8>,
}

/// What one view counts (the paper's Eq. 7-9).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Mask pixels.
    pub mask: u64,
    /// E_SP: mask pixels that no model triangle covers.
    pub uncovered: u64,
    /// E_BND: pixels covered by a boundary-of-interest triangle that are outside the mask.
    pub boi_outside: u64,
    /// Pixels covered by any model triangle.
    pub covered: u64,
}

/// One view to count: the model's projection and the mask it is compared with (same size).
pub struct View<'a> {
    /// The projected model.
    pub mesh: &'a ProjectedMesh,
    /// The mask, which also gives the buffer size.
    pub mask: &'a Mask,
}

/// A silhouette counter.
pub trait Rasteriser: Send + Sync {
    /// "cpu" or "wgpu (<adapter name>)".
    fn name(&self) -> String;
    /// The counts of every view, in order.
    fn count(&self, views: &[View<'_>]) -> anyhow::Result<Vec<Counts>>;
}
