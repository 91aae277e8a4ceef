//! The simulated cameras: three GoPro-like cameras (front, left, right) about 200 mm from the
//! mouth, each with its own intrinsics and a slight Brown–Conrady distortion.
//!
//! [`SimCamera`] holds a `jawkit_geometry::Camera` (the numbers) but projects with its own
//! pixel↔ray code (through [`crate::distortion`]), so that simulation and tracking share no
//! projection code (issue 3, "independent image formation").

use crate::distortion::BrownConrady;
use glam::{DMat3, DVec2, DVec3};
use jawkit_geometry::{Camera, Pose};
use rand::RngExt;

/// One named pinhole camera with OpenCV conventions (x right, y down, z forward; pixel centres
/// at integer coordinates; `x_cam = R x_world + t`). The numbers are `camera`'s; the
/// projection is this crate's own.
#[derive(Clone, Debug, PartialEq)]
pub struct SimCamera {
    /// Camera name as written in capture.yaml (`cam0`, ...).
    pub name: String,
    /// Image size, intrinsics, distortion and world → camera transform.
    pub camera: Camera,
}

impl SimCamera {
    /// The lens distortion, evaluated by this crate's own code.
    fn distortion(&self) -> BrownConrady {
        BrownConrady::new(self.camera.dist)
    }

    /// Distorted normalised coordinates of a pixel.
    fn normalised(&self, px: f64, py: f64) -> DVec2 {
        let c = &self.camera;
        DVec2::new((px - c.cx) / c.fx, (py - c.cy) / c.fy)
    }

    /// The camera centre in world coordinates.
    pub fn centre(&self) -> DVec3 {
        self.camera.extrinsic.inverse().translation
    }

    /// Ray through a (distorted) pixel position: origin (camera centre) and unit direction, in
    /// world coordinates. The pixel is converted to distorted normalised coordinates,
    /// undistorted by this crate's own Newton iteration and turned into a direction.
    pub fn pixel_ray(&self, px: f64, py: f64) -> (DVec3, DVec3) {
        let xn = self.distortion().undistort(self.normalised(px, py));
        let dir_cam = DVec3::new(xn.x, xn.y, 1.0).normalize();
        let world_from_cam = self.camera.extrinsic.inverse();
        (
            world_from_cam.translation,
            world_from_cam.transform_vector(dir_cam),
        )
    }

    /// Camera-frame ray direction (not normalised, z = 1) for a pixel.
    pub fn pixel_dir_camera(&self, px: f64, py: f64) -> DVec3 {
        let xn = self.distortion().undistort(self.normalised(px, py));
        DVec3::new(xn.x, xn.y, 1.0)
    }

    /// Pixel position of a world point (this crate's own forward model), or `None` behind the
    /// camera. Used for init.yaml clicks and for the conservative region of interest.
    pub fn pixel_of(&self, p_world: DVec3) -> Option<DVec2> {
        let c = &self.camera;
        let p = c.extrinsic.transform_point(p_world);
        if p.z <= 1e-9 {
            return None;
        }
        let d = self.distortion().distort(DVec2::new(p.x / p.z, p.y / p.z));
        Some(DVec2::new(c.fx * d.x + c.cx, c.fy * d.y + c.cy))
    }
}

/// A rotation whose camera z axis looks along `forward` with image-down roughly along `down`
/// (both in world coordinates); returned as R_cam_from_world.
pub fn look_rotation(forward: DVec3, down: DVec3) -> DMat3 {
    let z = forward.normalize();
    let x = down.cross(z).normalize();
    let y = z.cross(x);
    // Rows of R_cam_from_world are the camera axes in world coordinates.
    DMat3::from_cols(x, y, z).transpose()
}

/// Layout of the three cameras (angles in radians, distances in mm).
#[derive(Clone, Debug, PartialEq)]
pub struct CameraLayout {
    /// Image size (width, height), pixels.
    pub size: (u32, u32),
    /// Distance from each camera to the mouth target, mm.
    pub distance: f64,
    /// Azimuth of the side cameras from the front camera, radians.
    pub side_azimuth: f64,
    /// Nominal horizontal field of view, radians (GoPro "linear" ≈ 86–92°).
    pub hfov: f64,
}

impl Default for CameraLayout {
    fn default() -> Self {
        Self {
            size: (640, 360),
            distance: 200.0,
            side_azimuth: 38f64.to_radians(),
            hfov: 88f64.to_radians(),
        }
    }
}

/// Builds the three cameras around `target_head` (the mouth, in head coordinates) and returns
/// them together with T_world_from_head. The world frame is cam0's (front camera). The head
/// frame is the CT frame: +z up, -y anterior, +x the actor's left.
///
/// Each camera gets its own small variation of field of view, principal point, distortion,
/// distance and aim, drawn from `rng`.
pub fn place_cameras(
    spec: &CameraLayout,
    target_head: DVec3,
    rng: &mut impl rand::Rng,
) -> (Vec<SimCamera>, Pose) {
    let (w, h) = spec.size;
    let mut u = |lo: f64, hi: f64| rng.random_range(lo..hi);
    // Camera positions in the head frame. Front camera on the -y side looking +y.
    let names = ["cam0", "cam1", "cam2"];
    // Azimuth measured from the anterior direction towards the actor's left (+x).
    let azimuths = [
        u(-0.03, 0.03),
        spec.side_azimuth + u(-0.06, 0.06),
        -spec.side_azimuth + u(-0.06, 0.06),
    ];
    let mut cams_head = Vec::new(); // (R_cam_from_head, centre_head)
    for &az in &azimuths {
        let elev = u(-0.08, 0.08);
        let dist = spec.distance * u(0.95, 1.05);
        let dir_from_target = DVec3::new(az.sin() * elev.cos(), -az.cos() * elev.cos(), elev.sin());
        let centre = target_head + dist * dir_from_target;
        // Aim at the target with a few mm of error, image down = head -z, a little roll.
        let aim = target_head + DVec3::new(u(-4.0, 4.0), u(-4.0, 4.0), u(-4.0, 4.0));
        let roll = u(-0.04, 0.04);
        let forward = (aim - centre).normalize();
        let down = glam::DQuat::from_axis_angle(forward, roll) * DVec3::NEG_Z;
        cams_head.push((look_rotation(forward, down), centre));
    }
    // World = cam0 frame: T_world_from_head = T_cam0_from_head.
    let (r0, c0) = cams_head[0];
    let world_from_head = Pose::from_rotation_matrix(r0, -(r0 * c0));
    let head_from_world = world_from_head.inverse();
    let mut cams = Vec::new();
    for (i, &(r, c)) in cams_head.iter().enumerate() {
        let cam_from_head = Pose::from_rotation_matrix(r, -(r * c));
        let extrinsic = if i == 0 {
            Pose::IDENTITY
        } else {
            cam_from_head * head_from_world
        };
        let hfov = spec.hfov * u(0.97, 1.03);
        let fx = (w as f64 / 2.0) / (hfov / 2.0).tan();
        let fy = fx * u(0.998, 1.002);
        let cx = (w as f64 - 1.0) / 2.0 + u(-0.01, 0.01) * w as f64;
        let cy = (h as f64 - 1.0) / 2.0 + u(-0.01, 0.01) * h as f64;
        let dist = [
            u(-0.08, -0.02),
            u(0.0, 0.03),
            u(-5e-4, 5e-4),
            u(-5e-4, 5e-4),
            u(-0.01, 0.0),
        ];
        cams.push(SimCamera {
            name: names[i].to_string(),
            camera: Camera {
                width: w,
                height: h,
                fx,
                fy,
                cx,
                cy,
                dist,
                extrinsic,
            },
        });
    }
    (cams, world_from_head)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn cameras() -> (Vec<SimCamera>, Pose) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        place_cameras(
            &CameraLayout::default(),
            DVec3::new(0.0, -45.0, 0.0),
            &mut rng,
        )
    }

    #[test]
    fn pixel_ray_and_pixel_of_are_inverse() {
        let (cams, _) = cameras();
        for cam in &cams {
            for &(px, py) in &[(0.0, 0.0), (320.0, 180.0), (639.0, 359.0), (17.5, 301.25)] {
                let (o, d) = cam.pixel_ray(px, py);
                assert!((d.length() - 1.0).abs() < 1e-12);
                let back = cam.pixel_of(o + 150.0 * d).unwrap();
                assert!(
                    (back - DVec2::new(px, py)).length() < 1e-9,
                    "{} {px},{py} -> {back:?}",
                    cam.name
                );
            }
        }
    }

    #[test]
    fn world_is_cam0_and_all_cameras_see_the_mouth_at_about_200_mm() {
        let (cams, world_from_head) = cameras();
        assert_eq!(cams[0].camera.extrinsic, Pose::IDENTITY);
        let mouth = world_from_head.transform_point(DVec3::new(0.0, -45.0, 0.0));
        for cam in &cams {
            let d = (cam.centre() - mouth).length();
            assert!((185.0..215.0).contains(&d), "{}: {d} mm", cam.name);
            let p = cam.pixel_of(mouth).unwrap();
            assert!(
                (p.x - 320.0).abs() < 40.0 && (p.y - 180.0).abs() < 40.0,
                "{}: {p:?}",
                cam.name
            );
        }
        // Front camera: the actor's left (+x head) appears on the image right (+x camera),
        // head up (+z) appears up in the image (-y camera).
        let r = world_from_head.rotation_matrix();
        assert!((r * DVec3::X).x > 0.95);
        assert!((r * DVec3::Z).y < -0.95);
        // cam1 sits on the actor's left: its centre has larger head x than cam0's.
        let head_from_world = world_from_head.inverse();
        assert!(head_from_world.transform_point(cams[1].centre()).x > 80.0);
        assert!(head_from_world.transform_point(cams[2].centre()).x < -80.0);
    }

    #[test]
    fn field_of_view_is_gopro_linear_like() {
        let (cams, _) = cameras();
        for cam in &cams {
            let (_, a) = cam.pixel_ray(0.0, cam.camera.cy);
            let (_, b) = cam.pixel_ray(cam.camera.width as f64 - 1.0, cam.camera.cy);
            let fov = a.angle_between(b).to_degrees();
            assert!((80.0..98.0).contains(&fov), "{}: {fov}°", cam.name);
        }
    }
}
