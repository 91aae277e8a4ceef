//! The first frame's pose from clicked correspondences (the paper's bootstrap): each clicked
//! model vertex is triangulated from its pixels in two or more cameras (DLT, then refinement on
//! the reprojection error, in `jawkit_geometry::triangulate`), and the model's vertices are
//! fitted to the points by Kabsch.

use anyhow::{Result, bail};
use glam::DVec2;
use jawkit_geometry::{Mesh, Pose, kabsch, triangulate::triangulate_with_residual};

use crate::TrackCamera;

/// One clicked model vertex and where it was seen.
#[derive(Clone, Debug, PartialEq)]
pub struct InitClick {
    /// The vertex id in the mesh (0-based `v` line of its OBJ).
    pub vertex: u32,
    /// Per camera (by name), the clicked pixel (pixel centres at integers).
    pub pixels: Vec<(String, [f64; 2])>,
}

/// A triangulated point whose reprojection error (RMS over its cameras) exceeds this many
/// pixels at 640 px of image width is refused: the clicks do not show one point. The limit
/// grows with the image ([`click_tolerance_px`]): a click is as far off in pixels as the image
/// is wide, and at 1280×720 the simulator's clicks of grazing vertices miss by up to 11 px.
pub const MAX_CLICK_RESIDUAL_PX: f64 = 8.0;

/// The residual limit (px) for clicks in cameras up to `width` pixels wide:
/// [`MAX_CLICK_RESIDUAL_PX`] × max(1, width / 640).
pub fn click_tolerance_px(width: u32) -> f64 {
    MAX_CLICK_RESIDUAL_PX * (f64::from(width) / 640.0).max(1.0)
}

/// The pose `T_world_from_mesh` that fits the clicked vertices of `mesh` (jaw `jaw`, for the
/// messages) to their triangulated positions. Needs at least 3 clicks, each in at least 2
/// cameras, not all on one line; an error names the click, vertex and cameras at fault.
pub fn initial_pose(
    mesh: &Mesh,
    jaw: &str,
    clicks: &[InitClick],
    cameras: &[TrackCamera],
) -> Result<Pose> {
    if clicks.len() < 3 {
        bail!(
            "init.yaml: {jaw} has {} clicked points; at least 3 (the paper uses 4), each seen in 2 or more cameras, are needed to place the model",
            clicks.len()
        );
    }
    let mut src = Vec::with_capacity(clicks.len());
    let mut dst = Vec::with_capacity(clicks.len());
    for (k, click) in clicks.iter().enumerate() {
        let Some(vertex) = mesh.positions.get(click.vertex as usize) else {
            bail!(
                "init.yaml: {jaw} click {k}: vertex {} does not exist (the mesh has {} vertices)",
                click.vertex,
                mesh.positions.len()
            );
        };
        dst.push(triangulate_click(jaw, k, click, cameras)?);
        src.push(*vertex);
    }
    let centre = src.iter().sum::<glam::DVec3>() / src.len() as f64;
    let spread = src
        .iter()
        .map(|p| (*p - centre).length())
        .fold(0.0, f64::max);
    let collinear = src.iter().all(|p| {
        let d = src[0] - centre;
        d.length() < 1e-9 || (*p - centre).cross(d.normalize()).length() < 1e-6 * spread.max(1.0)
    });
    if collinear {
        bail!(
            "init.yaml: the {jaw} clicks lie on one line of the model; click vertices that span the arch"
        );
    }
    Ok(kabsch::align(&src, &dst, None))
}

/// The world point of one click.
fn triangulate_click(
    jaw: &str,
    k: usize,
    click: &InitClick,
    cameras: &[TrackCamera],
) -> Result<glam::DVec3> {
    let mut obs = Vec::with_capacity(click.pixels.len());
    for (name, px) in &click.pixels {
        let Some(cam) = cameras.iter().find(|c| &c.name == name) else {
            let known: Vec<&str> = cameras.iter().map(|c| c.name.as_str()).collect();
            bail!(
                "init.yaml: {jaw} click {k} (vertex {}) names camera {name:?}, which is not one of {known:?}",
                click.vertex
            );
        };
        obs.push((&cam.camera, DVec2::new(px[0], px[1])));
    }
    let names: Vec<&str> = click.pixels.iter().map(|(n, _)| n.as_str()).collect();
    if obs.len() < 2 {
        bail!(
            "init.yaml: {jaw} click {k} (vertex {}) is seen in {} camera(s) {names:?}; it needs 2 or more",
            click.vertex,
            obs.len()
        );
    }
    let tolerance = click_tolerance_px(obs.iter().map(|(c, _)| c.width).max().unwrap_or(0));
    match triangulate_with_residual(&obs) {
        Some((p, rms)) if rms <= tolerance => Ok(p),
        Some((_, rms)) => bail!(
            "init.yaml: {jaw} click {k} (vertex {}) in cameras {names:?} does not triangulate: its pixels miss one common point by {rms:.1} px RMS (at most {tolerance} px); check that every camera's click is on the same vertex",
            click.vertex
        ),
        None => bail!(
            "init.yaml: {jaw} click {k} (vertex {}) in cameras {names:?} does not triangulate (rays parallel, or the point would lie behind a camera); check the clicked pixels",
            click.vertex
        ),
    }
}
