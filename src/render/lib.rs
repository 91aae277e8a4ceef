//! Silhouette rendering for teeth tracking (the paper's §4): a mesh is projected through a
//! calibrated camera ([`project`]) into a [`ProjectedMesh`], and a [`Rasteriser`] counts, per
//! view, how its silhouette and its boundary of interest overlap a binary [`Mask`]
//! ([`Counts`], the paper's Eq. 7–9).
//!
//! Two backends implement one coverage rule (below): [`cpu::CpuRasteriser`] and, behind the
//! cargo feature `wgpu`, a GPU backend in `gpu.rs`. This crate reads no files and knows no jaws
//! beyond "teeth" and "boundary of interest".
//!
//! For the reports, the same rule fills two kinds of picture: [`shade`] renders meshes from an
//! orthographic view with a z-buffer per mesh and Lambert shading (several meshes in their own
//! colours, opaque or translucent, outlined), and [`overlay`] draws silhouettes and mask
//! outlines over a camera's frame.
//!
//! # The coverage rule
//! - No depth test: the model silhouette is the union of its triangles (front or back facing);
//!   the boundary-of-interest silhouette is the union of its boi triangles.
//! - Vertices are snapped to 1/256 px (8 sub-pixel bits) before the test.
//! - Pixel (i, j) is covered by a triangle when its centre (i, j) lies inside it; a centre
//!   exactly on an edge counts by the top-left rule (as D3D/Vulkan rasterisers do).
//! - Degenerate (zero-area) triangles cover nothing. Pixels outside the buffer are not counted.
//!
//! ```
//! use jawkit_render::{Mask, ProjectedMesh, Rasteriser, View, cpu::CpuRasteriser};
//! // A 4x3 px rectangle of two triangles, on pixel centres: the top-left rule keeps its top
//! // row and left column, so it covers exactly 4 x 3 pixels.
//! let mesh = ProjectedMesh {
//!     vertices: vec![[2.0, 1.0], [6.0, 1.0], [6.0, 4.0], [2.0, 4.0]],
//!     triangles: vec![[0, 1, 2], [0, 2, 3]],
//!     boi: vec![false, true],
//! };
//! let mask = Mask { width: 10, height: 8, data: vec![0; 80] };
//! let counts = CpuRasteriser::new().count(&[View { mesh: &mesh, mask: &mask }]).unwrap();
//! assert_eq!(counts[0].covered, 12);
//! assert_eq!(counts[0].uncovered, 0);
//! ```

#![warn(missing_docs)]

pub mod cpu;
#[cfg(feature = "wgpu")]
pub mod gpu;
pub mod overlay;
pub mod project;
pub mod shade;
pub mod timing;

pub use cpu::CpuRasteriser;
pub use project::{project_mesh, project_mesh_with_depth};

/// One view's model, already projected: vertices in pixel coordinates (OpenCV: x right,
/// y down, the centre of pixel (i, j) at (i, j)), triangles tagged teeth or boundary of interest.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ProjectedMesh {
    /// Vertex pixels; a vertex that could not be projected is NaN (no triangle uses it).
    pub vertices: Vec<[f32; 2]>,
    /// Triangles as indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle: part of the boundary of interest.
    pub boi: Vec<bool>,
}

/// A binary mask: `width * height` bytes, row-major, non-zero = teeth.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Mask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` bytes, row-major; non-zero = teeth.
    pub data: Vec<u8>,
}

impl Mask {
    /// The number of teeth (non-zero) pixels.
    pub fn count(&self) -> u64 {
        // `filter().count()` vectorises (byte compares); a `u64` sum per byte did not.
        self.data.iter().filter(|&&b| b != 0).count() as u64
    }

    /// Whether pixel (x, y) is teeth; pixels outside the mask are not.
    pub fn get(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && x < i64::from(self.width)
            && y < i64::from(self.height)
            && self.data[y as usize * self.width as usize + x as usize] != 0
    }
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

impl Counts {
    /// The paper's energy E = E_SP + λ·E_BND of this view.
    pub fn energy(&self, lambda: f64) -> f64 {
        self.uncovered as f64 + lambda * self.boi_outside as f64
    }
}

/// One view to count: the model's projection and the mask it is compared with (same size).
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    /// The projected model.
    pub mesh: &'a ProjectedMesh,
    /// The mask it is compared with; its size is the buffer size.
    pub mask: &'a Mask,
}

/// A silhouette counter.
pub trait Rasteriser: Send + Sync {
    /// "cpu" or "wgpu (<adapter name>)".
    fn name(&self) -> String;
    /// The counts of every view, in order.
    fn count(&self, views: &[View<'_>]) -> anyhow::Result<Vec<Counts>>;
}
