//! Projection of a mesh at a pose through a calibrated camera, distortion included, per vertex.
//!
//! A triangle is straight only in the undistorted image; with Brown–Conrady distortion its
//! image edges are curves, which per-vertex projection approximates by chords. For teeth scans
//! (edges of a fraction of a millimetre, a pixel or two in the image) the chord error is far
//! below the 1/256 px snapping of the rasteriser.
//!
//! Triangles behind the camera are rejected, not clipped: a triangle with a vertex at or behind
//! [`NEAR`] is left out. Clipping would not give the true image of such a triangle anyway (its
//! distorted image is not a polygon), and a teeth model in front of the camera never has one.
//! A vertex so far off axis that the distortion is no longer monotonic (where the image folds
//! back onto itself, `d(r·L(r))/dr ≤ 0`) is rejected likewise, with its triangles.

use glam::DVec2;
use jawkit_geometry::{Camera, Mesh, Pose};

use crate::ProjectedMesh;

/// Depth (camera z, in the mesh's units) at or below which a vertex counts as behind the camera.
pub const NEAR: f64 = 1e-6;

/// The projection of `mesh`, placed in the world by `pose` (`T_world_from_mesh`), into
/// `camera`'s image (pixel centres at integers).
pub fn project_mesh(mesh: &Mesh, pose: &Pose, camera: &Camera) -> ProjectedMesh {
    project_mesh_with_depth(mesh, pose, camera).0
}

/// [`project_mesh`] and each vertex's depth (camera z; NaN where rejected).
pub fn project_mesh_with_depth(
    mesh: &Mesh,
    pose: &Pose,
    camera: &Camera,
) -> (ProjectedMesh, Vec<f32>) {
    let cam_from_mesh = camera.extrinsic.compose(pose);
    let r = cam_from_mesh.rotation_matrix();
    let t = cam_from_mesh.translation;
    let mut vertices = Vec::with_capacity(mesh.positions.len());
    let mut depth = Vec::with_capacity(mesh.positions.len());
    for p in &mesh.positions {
        let pc = r * *p + t;
        match project_checked(camera, pc) {
            Some(px) => {
                vertices.push([px.x as f32, px.y as f32]);
                depth.push(pc.z as f32);
            }
            None => {
                vertices.push([f32::NAN; 2]);
                depth.push(f32::NAN);
            }
        }
    }
    let mut triangles = Vec::with_capacity(mesh.triangles.len());
    let mut boi = Vec::with_capacity(mesh.triangles.len());
    for (i, tri) in mesh.triangles.iter().enumerate() {
        if tri.iter().all(|&v| !vertices[v as usize][0].is_nan()) {
            triangles.push(*tri);
            boi.push(mesh.is_boi(i));
        }
    }
    let projected = ProjectedMesh {
        vertices,
        triangles,
        boi,
    };
    (projected, depth)
}

/// The pixel of a camera-frame point, or `None` behind [`NEAR`] or beyond the distortion's
/// monotonic range.
fn project_checked(camera: &Camera, pc: glam::DVec3) -> Option<DVec2> {
    if pc.z <= NEAR {
        return None;
    }
    let xn = DVec2::new(pc.x / pc.z, pc.y / pc.z);
    let [k1, k2, _, _, k3] = camera.dist;
    let r2 = xn.length_squared();
    // d/dr (r (1 + k1 r² + k2 r⁴ + k3 r⁶)) = 1 + 3 k1 r² + 5 k2 r⁴ + 7 k3 r⁶.
    let slope = 1.0 + r2 * (3.0 * k1 + r2 * (5.0 * k2 + r2 * 7.0 * k3));
    if slope <= 0.0 {
        return None;
    }
    Some(camera.normalised_to_pixel(camera.distort(xn)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, DVec3};

    fn camera() -> Camera {
        let mut c = Camera::pinhole(
            640,
            360,
            700.0,
            690.0,
            319.5,
            179.5,
            Camera::look_at(DVec3::new(30.0, -250.0, 10.0), DVec3::ZERO, DVec3::Z),
        );
        c.dist = [-0.12, 0.05, 0.001, -0.002, 0.01];
        c
    }

    #[test]
    fn vertices_match_camera_project() {
        let mesh = Mesh {
            positions: vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(20.0, 3.0, -5.0),
                DVec3::new(-15.0, 8.0, 12.0),
            ],
            triangles: vec![[0, 1, 2]],
            boi: vec![true],
        };
        let pose = Pose::new(
            DQuat::from_euler(glam::EulerRot::ZYX, 0.1, -0.2, 0.05),
            DVec3::new(2.0, -3.0, 4.0),
        );
        let cam = camera();
        let (pm, depth) = project_mesh_with_depth(&mesh, &pose, &cam);
        for (i, p) in mesh.positions.iter().enumerate() {
            let w = pose.transform_point(*p);
            let want = cam.project(w).unwrap();
            let got = pm.vertices[i];
            assert!((f64::from(got[0]) - want.x).abs() < 1e-3, "vertex {i}");
            assert!((f64::from(got[1]) - want.y).abs() < 1e-3, "vertex {i}");
            let z = cam.world_to_camera(w).z;
            assert!((f64::from(depth[i]) - z).abs() < 1e-3);
        }
        assert_eq!(pm.triangles, mesh.triangles);
        assert_eq!(pm.boi, vec![true]);
    }

    #[test]
    fn triangles_behind_the_camera_are_rejected() {
        let cam = Camera::pinhole(100, 100, 100.0, 100.0, 50.0, 50.0, Pose::IDENTITY);
        let mesh = Mesh {
            positions: vec![
                DVec3::new(0.0, 0.0, 10.0),
                DVec3::new(1.0, 0.0, 10.0),
                DVec3::new(0.0, 1.0, 10.0),
                DVec3::new(0.0, 1.0, -1.0),
            ],
            triangles: vec![[0, 1, 2], [0, 1, 3]],
            boi: vec![false, true],
        };
        let pm = project_mesh(&mesh, &Pose::IDENTITY, &cam);
        assert_eq!(pm.triangles, vec![[0, 1, 2]]);
        assert_eq!(pm.boi, vec![false]);
        assert!(pm.vertices[3][0].is_nan());
    }

    #[test]
    fn folded_distortion_is_rejected() {
        let mut cam = Camera::pinhole(100, 100, 100.0, 100.0, 50.0, 50.0, Pose::IDENTITY);
        cam.dist = [-0.5, 0.0, 0.0, 0.0, 0.0];
        // 1 + 3 k1 r² ≤ 0 from r² = 2/3 on: a point at r = 1 folds back.
        assert!(project_checked(&cam, DVec3::new(1.0, 0.0, 1.0)).is_none());
        assert!(project_checked(&cam, DVec3::new(0.5, 0.0, 1.0)).is_some());
    }
}
