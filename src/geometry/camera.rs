//! The OpenCV pinhole camera with Brown–Conrady distortion.
//!
//! Calibration (OpenCV checkerboards), image formation (the simulator) and tracking all have to
//! agree to the last digit on how a world point lands on a pixel, so this one model is shared.
//! Conventions, as in OpenCV and the capture format: camera axes x right, y down, z forward;
//! pixel centres at integer coordinates; the extrinsic maps world to camera,
//! `x_cam = R x_world + t`; distortion coefficients `(k1, k2, p1, p2, k3)` act on normalised
//! coordinates `(x, y) = (X/Z, Y/Z)`:
//!
//! ```text
//! r² = x² + y²,  L = 1 + k1 r² + k2 r⁴ + k3 r⁶
//! x' = x L + 2 p1 x y + p2 (r² + 2 x²)
//! y' = y L + p1 (r² + 2 y²) + 2 p2 x y
//! u = fx x' + cx,  v = fy y' + cy
//! ```

use glam::{DMat2, DVec2, DVec3};

use crate::pose::Pose;

/// A calibrated camera: image size, intrinsics, distortion and extrinsic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, in pixels.
    pub fx: f64,
    /// Focal length along y, in pixels.
    pub fy: f64,
    /// Principal point x, in pixels (pixel centres at integers).
    pub cx: f64,
    /// Principal point y, in pixels.
    pub cy: f64,
    /// Distortion `(k1, k2, p1, p2, k3)` in OpenCV's order.
    pub dist: [f64; 5],
    /// World to camera: `x_cam = R x_world + t` (i.e. `T_cam_from_world`).
    pub extrinsic: Pose,
}

/// Below this change in normalised coordinates (about 1e-9 px for a 1000 px focal length) the
/// undistortion iteration stops.
const UNDISTORT_TOLERANCE: f64 = 1e-12;

impl Camera {
    /// A camera without distortion.
    pub fn pinhole(
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        extrinsic: Pose,
    ) -> Camera {
        Camera {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            dist: [0.0; 5],
            extrinsic,
        }
    }

    /// The extrinsic (world to camera) of a camera at `centre` looking at `target`, turned
    /// about its axis so that the world direction `up` appears upwards in the image (towards
    /// −y, as OpenCV's y points down). `up` must not be parallel to the viewing direction.
    pub fn look_at(centre: DVec3, target: DVec3, up: DVec3) -> Pose {
        let z = (target - centre).normalize();
        let y = -(up - z * up.dot(z)).normalize();
        let x = y.cross(z);
        // Rows of R are the camera axes in world coordinates.
        let r = glam::DMat3::from_cols(x, y, z).transpose();
        Pose::from_rotation_matrix(r, -(r * centre))
    }

    /// A point from world to camera coordinates.
    pub fn world_to_camera(&self, p_world: DVec3) -> DVec3 {
        self.extrinsic.transform_point(p_world)
    }

    /// A point from camera to world coordinates.
    pub fn camera_to_world(&self, p_cam: DVec3) -> DVec3 {
        self.extrinsic.inverse().transform_point(p_cam)
    }

    /// The camera centre in world coordinates, `−Rᵀ t`.
    pub fn centre(&self) -> DVec3 {
        self.extrinsic.inverse().translation
    }

    /// The pixel of a world point; `None` if it is not in front of the camera (z ≤ 0).
    /// The pixel may lie outside the image; see [`Camera::contains`].
    pub fn project(&self, p_world: DVec3) -> Option<DVec2> {
        self.project_camera(self.world_to_camera(p_world))
    }

    /// The pixel of a point in camera coordinates; `None` if z ≤ 0.
    pub fn project_camera(&self, p_cam: DVec3) -> Option<DVec2> {
        if p_cam.z <= 0.0 {
            return None;
        }
        let xn = DVec2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        Some(self.normalised_to_pixel(self.distort(xn)))
    }

    /// The pixel of a world point and the 2x3 Jacobian of the pixel with respect to the world
    /// point (rows: du/dp, dv/dp); `None` if z ≤ 0.
    pub fn project_with_jacobian(&self, p_world: DVec3) -> Option<(DVec2, [DVec3; 2])> {
        let p = self.world_to_camera(p_world);
        if p.z <= 0.0 {
            return None;
        }
        let inv_z = 1.0 / p.z;
        let xn = DVec2::new(p.x * inv_z, p.y * inv_z);
        let (xd, jd) = self.distort_with_jacobian(xn);
        let pixel = self.normalised_to_pixel(xd);
        // d xn / d p_cam = [[1/z, 0, −x/z²], [0, 1/z, −y/z²]].
        let dn_x = DVec3::new(inv_z, 0.0, -xn.x * inv_z);
        let dn_y = DVec3::new(0.0, inv_z, -xn.y * inv_z);
        // Rows of d pixel / d p_cam = diag(fx, fy) · Jd · d xn / d p_cam.
        let row_u = (dn_x * jd.x_axis.x + dn_y * jd.y_axis.x) * self.fx;
        let row_v = (dn_x * jd.x_axis.y + dn_y * jd.y_axis.y) * self.fy;
        // d p_cam / d p_world = R, so a row r becomes Rᵀ r.
        let rt = self.extrinsic.rotation.conjugate();
        Some((pixel, [rt * row_u, rt * row_v]))
    }

    /// Applies the Brown–Conrady distortion to normalised coordinates, exactly as OpenCV.
    pub fn distort(&self, xn: DVec2) -> DVec2 {
        let [k1, k2, p1, p2, k3] = self.dist;
        let (x, y) = (xn.x, xn.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        DVec2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// [`Camera::distort`] and its 2x2 Jacobian (column-major: `x_axis` is d/dx).
    pub fn distort_with_jacobian(&self, xn: DVec2) -> (DVec2, DMat2) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let (x, y) = (xn.x, xn.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // dL/d(r²)
        let dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let d = DVec2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        );
        let dxdx = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x;
        let cross = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
        let dydy = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x;
        (
            d,
            DMat2::from_cols(DVec2::new(dxdx, cross), DVec2::new(cross, dydy)),
        )
    }

    /// Inverts [`Camera::distort`]: the ideal normalised coordinates whose distortion is
    /// `xn_distorted`.
    ///
    /// Newton's method on `distort(x) − xn_distorted` from `x = xn_distorted`, with step halving
    /// whenever a step would not reduce the residual. It converges to 1e-12 (in normalised
    /// units) within the image of any calibrated lens whose distortion is monotonic there; where
    /// no inverse exists it returns the point of smallest residual found.
    pub fn undistort(&self, xn_distorted: DVec2) -> DVec2 {
        if self.dist == [0.0; 5] {
            return xn_distorted;
        }
        let mut x = xn_distorted;
        let (d, mut jac) = self.distort_with_jacobian(x);
        let mut residual = d - xn_distorted;
        let mut err = residual.length_squared();
        for _ in 0..50 {
            if err < UNDISTORT_TOLERANCE * UNDISTORT_TOLERANCE * 1e-2 {
                break;
            }
            let det = jac.determinant();
            if det.abs() < 1e-300 {
                break;
            }
            let step = jac.inverse() * residual;
            let mut scale = 1.0;
            let mut improved = false;
            for _ in 0..30 {
                let candidate = x - step * scale;
                let (d, j) = self.distort_with_jacobian(candidate);
                let r = d - xn_distorted;
                let e = r.length_squared();
                if e < err {
                    x = candidate;
                    jac = j;
                    residual = r;
                    err = e;
                    improved = true;
                    break;
                }
                scale *= 0.5;
            }
            if !improved || (step * scale).length() < UNDISTORT_TOLERANCE * 1e-3 {
                break;
            }
        }
        x
    }

    /// Distorted normalised coordinates to pixels: `(fx x + cx, fy y + cy)`.
    pub fn normalised_to_pixel(&self, xn_distorted: DVec2) -> DVec2 {
        DVec2::new(
            self.fx * xn_distorted.x + self.cx,
            self.fy * xn_distorted.y + self.cy,
        )
    }

    /// Pixels to distorted normalised coordinates (only the intrinsics removed).
    pub fn pixel_to_distorted_normalised(&self, pixel: DVec2) -> DVec2 {
        DVec2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy)
    }

    /// Pixels to ideal (undistorted) normalised coordinates `(X/Z, Y/Z)` of the points that
    /// image there: intrinsics and distortion removed.
    pub fn pixel_to_normalised(&self, pixel: DVec2) -> DVec2 {
        self.undistort(self.pixel_to_distorted_normalised(pixel))
    }

    /// The viewing ray of a pixel: `(camera centre, unit direction)`, both in world
    /// coordinates. Every point `origin + s · direction` with `s > 0` projects to `pixel`.
    pub fn ray(&self, pixel: DVec2) -> (DVec3, DVec3) {
        let xn = self.pixel_to_normalised(pixel);
        let inv = self.extrinsic.inverse();
        let dir = inv.transform_vector(DVec3::new(xn.x, xn.y, 1.0).normalize());
        (inv.translation, dir)
    }

    /// The viewing direction (optical axis, +z of the camera) in world coordinates.
    pub fn forward(&self) -> DVec3 {
        self.extrinsic.rotation.conjugate() * DVec3::Z
    }

    /// Whether a pixel lies inside the image: `[-0.5, width − 0.5] × [-0.5, height − 0.5]`
    /// (pixel centres at integers, so the image border lies half a pixel out).
    pub fn contains(&self, pixel: DVec2) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x <= self.width as f64 - 0.5
            && pixel.y <= self.height as f64 - 0.5
    }

    /// The intrinsic matrix `K` as rows `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`.
    pub fn intrinsic_rows(&self) -> [[f64; 3]; 3] {
        [
            [self.fx, 0.0, self.cx],
            [0.0, self.fy, self.cy],
            [0.0, 0.0, 1.0],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    /// OpenCV's own calibration of its `left*.jpg` sample images (the regression values of
    /// its `test_calibration.py`, quoted in jawkit's shared data README), a strongly distorting lens.
    fn opencv_left() -> Camera {
        Camera {
            width: 640,
            height: 480,
            fx: 532.80992189,
            fy: 532.93346422,
            cx: 342.4952186,
            cy: 233.8879292,
            dist: [
                -0.281325576,
                0.0291130406,
                0.00121234330,
                -0.000140825372,
                0.154865844,
            ],
            extrinsic: Pose::new(
                DQuat::from_euler(glam::EulerRot::XYZ, 0.2, -0.1, 0.05),
                DVec3::new(10.0, -5.0, 300.0),
            ),
        }
    }

    #[test]
    fn known_value() {
        // x = (0.1, −0.2), r² = 0.05, k = (0.1, 0.01, 0.001), p = (0.001, 0.002):
        // L = 1 + 0.005 + 0.000025 + 0.000000125 = 1.005025125
        // x' = 0.1005025125 + 2·0.001·0.1·(−0.2) + 0.002·(0.05 + 0.02) = 0.1006025125
        // y' = −0.201005025 + 0.001·(0.05 + 0.08) + 2·0.002·0.1·(−0.2) = −0.200955025
        // u = 500 x' + 320 = 370.30125625, v = 510 y' + 240 = 137.51293725
        let cam = Camera {
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 510.0,
            cx: 320.0,
            cy: 240.0,
            dist: [0.1, 0.01, 0.001, 0.002, 0.001],
            extrinsic: Pose::new(DQuat::IDENTITY, DVec3::new(0.0, 0.0, 5.0)),
        };
        // World (0.25, −0.5, −2.5) is camera (0.25, −0.5, 2.5): normalised (0.1, −0.2).
        let p_world = DVec3::new(0.25, -0.5, -2.5);
        let px = cam.project(p_world).unwrap();
        assert!(
            (px - DVec2::new(370.30125625, 137.51293725)).length() < 1e-9,
            "{px}"
        );
        assert_eq!(cam.project(DVec3::new(0.0, 0.0, -5.0)), None);
        assert_eq!(cam.project(DVec3::new(0.0, 0.0, -6.0)), None);
        assert_eq!(cam.centre(), DVec3::new(0.0, 0.0, -5.0));
    }

    #[test]
    fn undistort_inverts_distort_across_the_image() {
        let cam = opencv_left();
        let mut worst: f64 = 0.0;
        for j in 0..=48 {
            for i in 0..=64 {
                let pixel = DVec2::new(
                    -0.5 + 640.0 * i as f64 / 64.0,
                    -0.5 + 480.0 * j as f64 / 48.0,
                );
                let xd = cam.pixel_to_distorted_normalised(pixel);
                let xu = cam.undistort(xd);
                worst = worst.max((cam.distort(xu) - xd).length());
                // And the other way: distort then undistort the ideal point.
                let back = cam.undistort(cam.distort(xu));
                assert!(
                    (back - xu).length() < 1e-12,
                    "pixel {pixel}: {back} vs {xu}"
                );
            }
        }
        assert!(worst < 1e-12, "worst residual {worst}");
        // Without distortion it is the identity.
        let plain = Camera {
            dist: [0.0; 5],
            ..cam
        };
        assert_eq!(
            plain.undistort(DVec2::new(0.3, -0.2)),
            DVec2::new(0.3, -0.2)
        );
    }

    #[test]
    fn distortion_jacobian_matches_finite_differences() {
        let cam = opencv_left();
        for xn in [
            DVec2::new(0.3, -0.2),
            DVec2::new(-0.5, 0.4),
            DVec2::new(0.01, 0.6),
        ] {
            let (_, j) = cam.distort_with_jacobian(xn);
            let h = 1e-6;
            let dx = (cam.distort(xn + DVec2::X * h) - cam.distort(xn - DVec2::X * h)) / (2.0 * h);
            let dy = (cam.distort(xn + DVec2::Y * h) - cam.distort(xn - DVec2::Y * h)) / (2.0 * h);
            assert!((j.x_axis - dx).length() < 1e-8);
            assert!((j.y_axis - dy).length() < 1e-8);
        }
    }

    #[test]
    fn projection_jacobian_matches_finite_differences() {
        let cam = opencv_left();
        let p = cam.camera_to_world(DVec3::new(40.0, -30.0, 250.0));
        let (px, [du, dv]) = cam.project_with_jacobian(p).unwrap();
        assert_eq!(px, cam.project(p).unwrap());
        let h = 1e-4;
        for (k, axis) in [DVec3::X, DVec3::Y, DVec3::Z].into_iter().enumerate() {
            let d = (cam.project(p + axis * h).unwrap() - cam.project(p - axis * h).unwrap())
                / (2.0 * h);
            assert!((d.x - du[k]).abs() < 1e-7, "du/dp{k}: {} vs {}", d.x, du[k]);
            assert!((d.y - dv[k]).abs() < 1e-7, "dv/dp{k}: {} vs {}", d.y, dv[k]);
        }
    }

    #[test]
    fn ray_and_project_agree() {
        let cam = opencv_left();
        let centre = cam.centre();
        assert!(cam.world_to_camera(centre).length() < 1e-12);
        for j in 0..=12 {
            for i in 0..=16 {
                let pixel =
                    DVec2::new(640.0 * i as f64 / 16.0 - 0.5, 480.0 * j as f64 / 12.0 - 0.5);
                let (origin, dir) = cam.ray(pixel);
                assert!((origin - centre).length() < 1e-12);
                assert!((dir.length() - 1.0).abs() < 1e-15);
                assert!(dir.dot(cam.forward()) > 0.0);
                for s in [10.0, 300.0, 5000.0] {
                    let px = cam.project(origin + dir * s).unwrap();
                    assert!((px - pixel).length() < 1e-8, "{pixel} at depth {s}: {px}");
                }
            }
        }
    }

    #[test]
    fn look_at_points_the_optical_axis() {
        let centre = DVec3::new(100.0, -300.0, 20.0);
        let target = DVec3::new(0.0, -40.0, 0.0);
        let cam = Camera {
            extrinsic: Camera::look_at(centre, target, DVec3::Z),
            ..opencv_left()
        };
        assert!((cam.centre() - centre).length() < 1e-12);
        let on_axis = cam.world_to_camera(target);
        assert!(on_axis.x.abs() < 1e-12 && on_axis.y.abs() < 1e-12 && on_axis.z > 0.0);
        // A point above the target appears higher in the image (smaller v).
        let up = cam.project(target + DVec3::Z).unwrap();
        assert!(up.y < cam.project(target).unwrap().y);
        // Identity case: looking along +z with world −y up.
        let p = Camera::look_at(DVec3::ZERO, DVec3::Z, -DVec3::Y);
        assert!(
            p.rotation.angle_between(DQuat::IDENTITY) < 1e-12 && p.translation.length() < 1e-15
        );
    }

    #[test]
    fn contains_uses_pixel_centres() {
        let cam = opencv_left();
        assert!(cam.contains(DVec2::new(-0.5, -0.5)));
        assert!(cam.contains(DVec2::new(639.5, 479.5)));
        assert!(!cam.contains(DVec2::new(639.6, 10.0)));
        assert!(!cam.contains(DVec2::new(10.0, -0.6)));
    }
}
