//! A start for a jaw that the tracker lost: the last pose moved so that the model's silhouette
//! centroid meets the mask's in every camera.
//!
//! A jaw that moves while the lips hide it (the mandible opening behind closed lips) comes
//! back several millimetres from where it was last tracked, beyond the reach of the rings of
//! small rotations and translations around that pose; the fit from there settles in a wrong
//! minimum and walks back over several frames. The masks say where the teeth are: per camera,
//! the centroid of the mask's pixels against the centroid of the model's silhouette at the last
//! pose gives an image shift; the jaw centre's projection shifted by it in two or more cameras
//! triangulates to the jaw centre's new position. The start is the last pose translated
//! there (the rotation is left to the optimiser).

use glam::{DVec2, DVec3};
use jawkit_geometry::{Camera, Pose, triangulate};
use jawkit_render::cpu::{IdBuffer, Rect, rasterise_ids};
use jawkit_render::{Mask, project_mesh_with_depth};

use crate::JawModel;

/// The last pose `from`, translated so that the model's silhouette centroid meets the mask's
/// centroid in every view (`(camera, mask)`); `None` with fewer than two views where both
/// the mask and the silhouette have pixels, or where the centres do not triangulate.
pub fn centroid_start(jaw: &JawModel, views: &[(&Camera, &Mask)], from: &Pose) -> Option<Pose> {
    let centre = from.transform_point(jaw.centroid);
    let targets: Vec<(&Camera, DVec2)> = views
        .iter()
        .filter_map(|&(cam, mask)| {
            let shift = mask_centroid(mask)? - silhouette_centroid(jaw, from, cam, mask)?;
            Some((cam, cam.project(centre)? + shift))
        })
        .collect();
    if targets.len() < 2 {
        return None;
    }
    let moved = triangulate(&targets)?;
    Some(translated(from, moved - centre))
}

/// `p` moved by `d` (world).
fn translated(p: &Pose, d: DVec3) -> Pose {
    Pose::new(p.rotation, p.translation + d)
}

/// The mean pixel position of the mask's teeth pixels (`None` if it has none).
pub fn mask_centroid(mask: &Mask) -> Option<DVec2> {
    mean_position(mask.width, mask.data.iter().map(|&b| b != 0))
}

/// The mean pixel position of the model's silhouette at `pose` in `cam`, within the image of
/// `mask`'s size (`None` if it covers no pixel).
fn silhouette_centroid(jaw: &JawModel, pose: &Pose, cam: &Camera, mask: &Mask) -> Option<DVec2> {
    let (pm, depth) = project_mesh_with_depth(&jaw.mesh, pose, cam);
    let ids = rasterise_ids(&pm, &depth, Rect::full(mask.width, mask.height));
    mean_position(mask.width, ids.ids.iter().map(|&t| t != IdBuffer::NONE))
}

/// The mean (x, y) of the set pixels of a row-major image `width` pixels wide (`None` if none
/// is set).
fn mean_position(width: u32, set: impl Iterator<Item = bool>) -> Option<DVec2> {
    let w = width.max(1) as usize;
    let (mut sum, mut n) = (DVec2::ZERO, 0u64);
    for (i, _) in set.enumerate().filter(|(_, on)| *on) {
        sum += DVec2::new((i % w) as f64, (i / w) as f64);
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mask_centroid_is_the_mean_pixel() {
        let mut data = vec![0u8; 6 * 4];
        for (x, y) in [(1, 1), (3, 1), (2, 3)] {
            data[y * 6 + x] = 255;
        }
        let m = Mask {
            width: 6,
            height: 4,
            data,
        };
        assert_eq!(mask_centroid(&m), Some(DVec2::new(2.0, 5.0 / 3.0)));
        let empty = Mask {
            width: 6,
            height: 4,
            data: vec![0; 24],
        };
        assert_eq!(mask_centroid(&empty), None);
    }
}
