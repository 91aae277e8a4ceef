//! Checkerboard calibration views: every camera photographs the same board pose ("shot"),
//! rendered by exact ray–plane intersection through each camera's own inverse distortion,
//! supersampled 4×4 where a pixel straddles a square edge, then blurred and noised.

use crate::image_ops::{gaussian, gaussian_blur};
use crate::rig::SimCamera;
use glam::{DQuat, DVec3, EulerRot};
use jawkit_geometry::Pose;
use rand::RngExt;

/// A planar checkerboard: `cols × rows` inner corners with square side `square` (mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Board {
    /// Inner corners along the board x axis.
    pub cols: u32,
    /// Inner corners along the board y axis.
    pub rows: u32,
    /// Square side, mm.
    pub square: f64,
}

impl Board {
    /// The board frame position of inner corner `(i, j)`: `(i s, j s, 0)`.
    pub fn corner(&self, i: u32, j: u32) -> DVec3 {
        DVec3::new(i as f64 * self.square, j as f64 * self.square, 0.0)
    }

    /// Outer corners of the printed sheet (squares plus a one-square white margin).
    pub fn sheet_corners(&self) -> [DVec3; 4] {
        let s = self.square;
        let (x0, y0, x1, y1) = (
            -2.0 * s,
            -2.0 * s,
            (self.cols as f64 + 1.0) * s,
            (self.rows as f64 + 1.0) * s,
        );
        [
            DVec3::new(x0, y0, 0.0),
            DVec3::new(x1, y0, 0.0),
            DVec3::new(x0, y1, 0.0),
            DVec3::new(x1, y1, 0.0),
        ]
    }

    /// Class of a board-plane point: 0 black square, 1 white (squares and margin), 2 off the sheet.
    pub fn class(&self, x: f64, y: f64) -> u8 {
        let s = self.square;
        let (cols, rows) = (self.cols as f64, self.rows as f64);
        if x < -2.0 * s || y < -2.0 * s || x > (cols + 1.0) * s || y > (rows + 1.0) * s {
            return 2;
        }
        if x < -s || y < -s || x > cols * s || y > rows * s {
            return 1;
        }
        let ci = (x / s).floor() as i64;
        let cj = (y / s).floor() as i64;
        if (ci + cj).rem_euclid(2) == 0 { 0 } else { 1 }
    }

    /// The board centre in its own frame.
    pub fn centre(&self) -> DVec3 {
        DVec3::new(
            (self.cols as f64 - 1.0) * self.square / 2.0,
            (self.rows as f64 - 1.0) * self.square / 2.0,
            0.0,
        )
    }
}

/// Draws `count` board poses (T_world_from_board) that every camera sees whole, from its
/// printed side (board −z towards the cameras) and at most 55° obliquely, around `target`.
pub fn board_poses(
    board: &Board,
    cams: &[SimCamera],
    target: DVec3,
    count: usize,
    rng: &mut impl rand::Rng,
) -> Vec<Pose> {
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < count && tries < 20000 {
        tries += 1;
        let (yaw, pitch, roll) = (
            rng.random_range(-0.45..0.45),
            rng.random_range(-0.4..0.4),
            rng.random_range(-0.5..0.5),
        );
        let rot = DQuat::from_euler(EulerRot::ZYX, roll, yaw, pitch);
        let centre = target
            + DVec3::new(
                rng.random_range(-25.0..25.0),
                rng.random_range(-20.0..20.0),
                rng.random_range(-50.0..40.0),
            );
        let pose = Pose::new(rot, centre - rot * board.centre());
        let normal = rot * DVec3::Z;
        let ok = cams.iter().all(|cam| {
            let to_cam = (cam.centre() - centre).normalize();
            let facing = -to_cam.dot(normal); // cos of the viewing angle on the printed side
            let margin = 0.04 * cam.width as f64;
            facing > 55f64.to_radians().cos()
                && board.sheet_corners().iter().all(|&c| {
                    cam.pixel_of(pose.transform_point(c)).is_some_and(|p| {
                        p.x > margin
                            && p.y > margin
                            && p.x < cam.width as f64 - 1.0 - margin
                            && p.y < cam.height as f64 - 1.0 - margin
                    })
                })
        });
        if ok {
            out.push(pose);
        }
    }
    out
}

/// Renders one camera's view of the board as 8-bit grey, with 4×4 supersampling on edges,
/// Gaussian blur `blur` (px), sensor noise `noise` (grey levels) and an exposure `gain`.
pub fn render_board(
    board: &Board,
    cam: &SimCamera,
    pose: &Pose,
    blur: f64,
    noise: f64,
    gain: f64,
    rng: &mut impl rand::Rng,
) -> Vec<u8> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let cam_from_board = cam.extrinsic * *pose;
    let board_from_cam = cam_from_board.inverse();
    let origin = board_from_cam.translation;
    let class_at = |px: f64, py: f64| -> u8 {
        let d = board_from_cam.transform_vector(cam.pixel_dir_camera(px, py));
        if d.z.abs() < 1e-12 {
            return 2;
        }
        let t = -origin.z / d.z;
        if t <= 0.0 {
            return 2;
        }
        let p = origin + t * d;
        board.class(p.x, p.y)
    };
    let level = |c: u8| -> f64 {
        match c {
            0 => 0.07,
            1 => 0.86,
            _ => 0.30,
        }
    };
    // Class at the pixel corners; a pixel whose four corners agree is taken as uniform.
    let mut corners = vec![0u8; (w + 1) * (h + 1)];
    for y in 0..=h {
        for x in 0..=w {
            corners[y * (w + 1) + x] = class_at(x as f64 - 0.5, y as f64 - 0.5);
        }
    }
    let mut img = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let c = [
                corners[y * (w + 1) + x],
                corners[y * (w + 1) + x + 1],
                corners[(y + 1) * (w + 1) + x],
                corners[(y + 1) * (w + 1) + x + 1],
            ];
            let v = if c.iter().all(|&k| k == c[0]) {
                level(c[0])
            } else {
                let mut acc = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        acc += level(class_at(
                            x as f64 + (sx as f64 + 0.5) / 4.0 - 0.5,
                            y as f64 + (sy as f64 + 0.5) / 4.0 - 0.5,
                        ));
                    }
                }
                acc / 16.0
            };
            // Gentle vignetting.
            let rx = (x as f64 - cam.cx) / cam.fx;
            let ry = (y as f64 - cam.cy) / cam.fy;
            let vig = 1.0 - 0.12 * (rx * rx + ry * ry);
            img[y * w + x] = (v * vig * gain) as f32;
        }
    }
    let img = gaussian_blur(&img, w, h, blur);
    img.iter()
        .map(|&v| {
            let g = (v.max(0.0) as f64).powf(1.0 / 2.2) * 255.0 + noise * gaussian(rng);
            g.round().clamp(0.0, 255.0) as u8
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::{RigSpec, build_rig};
    use rand::SeedableRng;

    #[test]
    fn board_classes() {
        let b = Board {
            cols: 9,
            rows: 6,
            square: 10.0,
        };
        assert_eq!(b.class(-5.0, -5.0), 0); // the first square is black
        assert_eq!(b.class(5.0, -5.0), 1);
        assert_eq!(b.class(5.0, 5.0), 0);
        assert_eq!(b.class(-15.0, 0.0), 1); // margin
        assert_eq!(b.class(-25.0, 0.0), 2); // off the sheet
        assert_eq!(b.class(85.0, 55.0), 1); // last square (8, 5): 8 + 5 odd -> white
    }

    #[test]
    fn every_camera_sees_every_board_and_the_image_has_contrast() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (cams, wfh) = build_rig(&RigSpec::default(), DVec3::new(0.0, -45.0, 0.0), &mut rng);
        let target = wfh.transform_point(DVec3::new(0.0, -45.0, 0.0));
        let board = Board {
            cols: 9,
            rows: 6,
            square: 12.0,
        };
        let poses = board_poses(&board, &cams, target, 20, &mut rng);
        assert_eq!(poses.len(), 20);
        let img = render_board(&board, &cams[1], &poses[0], 0.7, 1.5, 1.0, &mut rng);
        let dark = img.iter().filter(|&&v| v < 80).count();
        let bright = img.iter().filter(|&&v| v > 200).count();
        assert!(dark > 2000 && bright > 2000, "dark {dark} bright {bright}");
        // A corner's image position: the four quadrants around it alternate dark/bright.
        let c = cams[1]
            .pixel_of(poses[0].transform_point(board.corner(4, 3)))
            .unwrap();
        let at = |dx: f64, dy: f64| {
            img[((c.y + dy).round() as usize) * 640 + (c.x + dx).round() as usize] as i32
        };
        let q = [at(-4.0, -4.0), at(4.0, -4.0), at(-4.0, 4.0), at(4.0, 4.0)];
        assert!(
            (q[0] - q[1]).abs() > 60 && (q[0] - q[3]).abs() < 60 && (q[1] - q[2]).abs() < 60,
            "{q:?}"
        );
    }
}
/// tmp
pub const MAX_VIEW_ANGLE_DEG: f64 = 55.0;
