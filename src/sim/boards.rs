//! Checkerboard calibration views: every camera photographs the same board pose ("shot"),
//! rendered by exact ray–plane intersection through each camera's own inverse distortion,
//! supersampled 4×4 where a pixel straddles a square edge, then blurred and noised.
//!
//! The shots ([`board_poses`]) mix boards that every camera sees whole with close-ups that
//! fill one camera's image corners, as a set of cameras is calibrated by hand; the close-ups are what
//! pin the principal points, and so the camera rotations, to the accuracy issue 5 asks for.
//! A camera that sees a close-up only partly, or from behind (the plain back of the sheet),
//! gets a view the detector rejects, as a real one would.

use crate::cameras::SimCamera;
use crate::image_ops::{gaussian, gaussian_blur};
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

/// Largest angle between the board normal and the line of sight for a usable view.
pub const MAX_VIEW_ANGLE_DEG: f64 = 55.0;

/// Margin kept between a fully visible sheet and the image border, as a share of the width.
const MARGIN: f64 = 0.04;

/// The pixel bounding box test: the whole sheet inside `cam`'s image, `MARGIN` from the border.
fn sheet_in_view(board: &Board, cam: &SimCamera, pose: &Pose) -> bool {
    let margin = MARGIN * cam.camera.width as f64;
    board.sheet_corners().iter().all(|&c| {
        cam.pixel_of(pose.transform_point(c)).is_some_and(|p| {
            p.x > margin
                && p.y > margin
                && p.x < cam.camera.width as f64 - 1.0 - margin
                && p.y < cam.camera.height as f64 - 1.0 - margin
        })
    })
}

/// Smallest image length of a square edge (px) for a usable view at 640 px width (scaled
/// down for smaller images): below it the detector's 11×11 refinement window spans several
/// squares and the corners drift by up to a pixel.
pub const MIN_SQUARE_PX: f64 = 10.0;

/// The shortest image length of any square edge between inner corners, px.
fn shortest_square_edge(board: &Board, cam: &SimCamera, pose: &Pose) -> f64 {
    let px = |i: u32, j: u32| cam.pixel_of(pose.transform_point(board.corner(i, j)));
    let mut shortest = f64::MAX;
    for j in 0..board.rows {
        for i in 0..board.cols {
            let Some(a) = px(i, j) else { return 0.0 };
            for (di, dj) in [(1, 0), (0, 1)] {
                if i + di < board.cols && j + dj < board.rows {
                    let Some(b) = px(i + di, j + dj) else {
                        return 0.0;
                    };
                    shortest = shortest.min((b - a).length());
                }
            }
        }
    }
    shortest
}

/// A view the detector takes well: the printed side at most [`MAX_VIEW_ANGLE_DEG`]
/// obliquely, squares at least [`MIN_SQUARE_PX`] long.
fn good_angle_and_size(board: &Board, cam: &SimCamera, pose: &Pose) -> bool {
    let min_px = MIN_SQUARE_PX * (cam.camera.width as f64 / 640.0).min(1.0);
    facing(board, cam, pose) > MAX_VIEW_ANGLE_DEG.to_radians().cos()
        && shortest_square_edge(board, cam, pose) >= min_px
}

/// Cosine of the angle between the line of sight from `cam` and the printed side's normal
/// (board −z); negative when the camera looks at the back of the sheet.
fn facing(board: &Board, cam: &SimCamera, pose: &Pose) -> f64 {
    let centre = pose.transform_point(board.centre());
    let to_cam = (cam.centre() - centre).normalize();
    -to_cam.dot(pose.transform_vector(DVec3::Z))
}

/// Where the inner corners fall in `cam`'s image: `Some(true)` when all are at least
/// `inside` px within the border, `Some(false)` when some corner is clearly out of the image
/// (a square or more beyond the border, or behind the camera) so that the detector cannot find
/// the whole board, `None` in between (a view the detector might or might not accept).
fn inner_corners_in_view(board: &Board, cam: &SimCamera, pose: &Pose, inside: f64) -> Option<bool> {
    let (w, h) = (cam.camera.width as f64, cam.camera.height as f64);
    let mut all_inside = true;
    for j in 0..board.rows {
        for i in 0..board.cols {
            let p = pose.transform_point(board.corner(i, j));
            if cam.camera.extrinsic.transform_point(p).z <= 1.0 {
                return Some(false);
            }
            let a = cam.pixel_of(p)?;
            // One square's image length near this corner.
            let s = cam
                .pixel_of(pose.transform_point(board.corner(i, j) + DVec3::X * board.square))
                .map_or(4.0, |b| (b - a).length().max(4.0));
            if a.x < -s || a.y < -s || a.x > w - 1.0 + s || a.y > h - 1.0 + s {
                return Some(false);
            }
            all_inside &= a.x >= inside
                && a.y >= inside
                && a.x <= w - 1.0 - inside
                && a.y <= h - 1.0 - inside;
        }
    }
    all_inside.then_some(true)
}

/// Draws `count` calibration shots (board poses T_world_from_board) around `target` the way
/// a set of cameras is calibrated by hand, because their geometry decides how well the principal points,
/// and through them the camera rotations, are determined (issue 5):
///
/// - 20 % are **shared** shots that every camera sees whole: they tie the cameras together.
///   Their tilts go up, down, left and right in turn.
/// - the rest are **close-ups** of one camera each, in turn: the board 110–200 mm from it,
///   tilted 35–55° from the image plane about a random axis, and pushed into one corner of
///   its image after another (of up to 24 acceptable draws, the one whose corners reach
///   farthest out; where a corner has no room, the next corner).
/// - if close-ups find no room at all (cameras close together), more shared shots.
///
/// Why: boards that three converging cameras must all see whole stay small (~9 % of the
/// image) and central, where a principal-point shift is almost indistinguishable from a board
/// rotation plus tangential distortion (p1, p2); with 20 such shots the principal points
/// wander by ~0.4 px, which at f ≈ 330 px turns a camera by ~0.07°. Corners far out in the
/// image tell them apart (`examples/calib_sim_check.rs` measures σ(rotation) 0.05–0.06° before,
/// 0.02–0.03° after).
///
/// A usable view shows the printed side (board −z towards the camera) at most
/// [`MAX_VIEW_ANGLE_DEG`] obliquely, squares at least [`MIN_SQUARE_PX`] long and the whole
/// sheet in the image. Another camera may see a close-up from the back, at a usable angle and
/// size (whole: one more shared shot; cut by its border: the detector rejects the view and the
/// shot serves the one camera's intrinsics), or clearly cut by its border, but never as a
/// grazing or tiny whole board the detector might take with corners off by up to a pixel.
/// With one camera every shot is a close-up. Returns fewer than `count` poses only if the
/// cameras leave no room even for shared shots.
pub fn board_poses(
    board: &Board,
    cams: &[SimCamera],
    target: DVec3,
    count: usize,
    rng: &mut impl rand::Rng,
) -> Vec<Pose> {
    let shared = if cams.len() > 1 { count.div_ceil(5) } else { 0 };
    let mut out = Vec::with_capacity(count);
    // Shared shots: tilt directions in turn, offsets drawn over the common field of view.
    for k in 0..shared {
        out.extend(shared_shot(board, cams, target, k, rng));
    }
    // Close-ups, camera after camera, each pushed into one corner of its image in turn
    // (there the principal point and the tangential distortion are told apart): of up to
    // `CANDIDATES` acceptable poses the one whose corners reach farthest from the centre.
    const CANDIDATES: usize = 24;
    const TRIES: usize = 4000;
    let mut k = 0usize;
    while out.len() < count && k < 4 * count {
        let c = k % cams.len();
        let round = k / cams.len();
        k += 1;
        let cam = &cams[c];
        // The assigned corner, else the next corners.
        for turn in 0..4 {
            let quadrant = (round + c + turn) % 4;
            let mut best: Option<(f64, Pose)> = None;
            let mut found = 0;
            for _ in 0..TRIES {
                if found == CANDIDATES {
                    break;
                }
                // In the camera frame: spun about the optical axis, tilted about a random axis
                // in the image plane, then moved into the corner. (Tilting relative to the line
                // of sight to the corner instead leaves the board nearer parallel to the image
                // plane, which tells the calibration less: σ(rotation) 0.03–0.04° instead of
                // 0.02–0.03°; tilt directions assigned in turn leave some corners without room.)
                let spin = DQuat::from_rotation_z(rng.random_range(-0.4..0.4));
                let phi = rng.random_range(0.0..std::f64::consts::TAU);
                let tilt = DQuat::from_axis_angle(
                    DVec3::new(phi.cos(), phi.sin(), 0.0),
                    rng.random_range(35f64..55.0).to_radians(),
                );
                let dist = rng.random_range(110.0..200.0);
                let Some(pose) = into_corner(board, cam, tilt * spin, dist, quadrant) else {
                    continue;
                };
                let usable = |o: &SimCamera| {
                    good_angle_and_size(board, o, &pose) && sheet_in_view(board, o, &pose)
                };
                if !usable(cam) {
                    continue;
                }
                // Every other camera sees the back, a board clearly cut by its image border, or
                // the print at a good angle and size (the detector then takes the whole board,
                // or rejects it where corners fall off the image): never a grazing or tiny view
                // the detector might take.
                let others_ok = cams.iter().enumerate().all(|(o, other)| {
                    o == c
                        || facing(board, other, &pose) < 0.0
                        || good_angle_and_size(board, other, &pose)
                        || inner_corners_in_view(board, other, &pose, 10.0) == Some(false)
                });
                if !others_ok {
                    continue;
                }
                found += 1;
                let reach = reach(board, cam, &pose);
                if best.is_none_or(|(b, _)| reach > b) {
                    best = Some((reach, pose));
                }
            }
            if let Some((_, pose)) = best {
                out.push(pose);
                break;
            }
        }
    }
    // Where close-ups found no room (cameras close together), more shared shots.
    let mut k = shared;
    while out.len() < count && k < 4 * count {
        out.extend(shared_shot(board, cams, target, k, rng));
        k += 1;
    }
    out
}

/// A shot every camera sees whole at a usable angle, tilted along the `k`-th of four
/// directions in turn (up, down, left, right), around `target`; `None` if 20000 draws found
/// none.
fn shared_shot(
    board: &Board,
    cams: &[SimCamera],
    target: DVec3,
    k: usize,
    rng: &mut impl rand::Rng,
) -> Option<Pose> {
    let tilt_dir = [(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0)][k % 4];
    for _ in 0..20000 {
        let (yaw, pitch, roll) = (
            tilt_dir.0 * rng.random_range(0.05..0.3) + rng.random_range(-0.08..0.08),
            tilt_dir.1 * rng.random_range(0.3..0.75) + rng.random_range(-0.1..0.1),
            rng.random_range(-0.5..0.5),
        );
        let rot = DQuat::from_euler(EulerRot::ZYX, roll, yaw, pitch);
        let centre = target
            + DVec3::new(
                rng.random_range(-70.0..70.0),
                rng.random_range(-50.0..50.0),
                rng.random_range(-110.0..20.0),
            );
        let pose = Pose::new(rot, centre - rot * board.centre());
        if cams
            .iter()
            .all(|cam| good_angle_and_size(board, cam, &pose) && sheet_in_view(board, cam, &pose))
        {
            return Some(pose);
        }
    }
    None
}

/// Mean squared distance of the board's inner corners from `cam`'s image centre, in units of
/// the half width and half height.
fn reach(board: &Board, cam: &SimCamera, pose: &Pose) -> f64 {
    let (hw, hh) = (
        cam.camera.width as f64 / 2.0,
        cam.camera.height as f64 / 2.0,
    );
    let mut sum = 0.0;
    for j in 0..board.rows {
        for i in 0..board.cols {
            if let Some(p) = cam.pixel_of(pose.transform_point(board.corner(i, j))) {
                sum += ((p.x - hw) / hw).powi(2) + ((p.y - hh) / hh).powi(2);
            }
        }
    }
    sum / (board.rows * board.cols) as f64
}

/// The board at `dist` mm in front of `cam`, turned by `rot` (camera frame; identity = the
/// print facing the camera square on) and moved parallel to the image plane until its sheet
/// touches the margin in image corner `quadrant` (0 top left, 1 top right, 2 bottom left,
/// 3 bottom right). `None` when the sheet does not fit in the image at that distance.
fn into_corner(
    board: &Board,
    cam: &SimCamera,
    rot: DQuat,
    dist: f64,
    quadrant: usize,
) -> Option<Pose> {
    let (w, h) = (cam.camera.width as f64, cam.camera.height as f64);
    let margin = (MARGIN + 0.01) * w;
    let mut centre = DVec3::new(0.0, 0.0, dist);
    let world_from_cam = cam.camera.extrinsic.inverse();
    let rot = world_from_cam.rotation * rot;
    for _ in 0..6 {
        let pose = Pose::new(
            rot,
            world_from_cam.transform_point(centre) - rot * board.centre(),
        );
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for c in board.sheet_corners() {
            let p = cam.pixel_of(pose.transform_point(c))?;
            x0 = x0.min(p.x);
            y0 = y0.min(p.y);
            x1 = x1.max(p.x);
            y1 = y1.max(p.y);
        }
        if x1 - x0 > w - 1.0 - 2.0 * margin || y1 - y0 > h - 1.0 - 2.0 * margin {
            return None;
        }
        let dx = if quadrant.is_multiple_of(2) {
            margin - x0
        } else {
            w - 1.0 - margin - x1
        };
        let dy = if quadrant / 2 == 0 {
            margin - y0
        } else {
            h - 1.0 - margin - y1
        };
        if dx.abs() < 0.5 && dy.abs() < 0.5 {
            return Some(pose);
        }
        centre.x += dx * centre.z / cam.camera.fx;
        centre.y += dy * centre.z / cam.camera.fy;
    }
    None
}

/// Renders one camera's view of the board as 8-bit grey (the printed side, or the plain back
/// of the sheet from behind), with 4×4 supersampling on edges,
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
    let (w, h) = (cam.camera.width as usize, cam.camera.height as usize);
    let cam_from_board = cam.camera.extrinsic * *pose;
    let board_from_cam = cam_from_board.inverse();
    let origin = board_from_cam.translation;
    // The print is on the board's −z side; a camera behind the sheet sees its plain back.
    let back = origin.z > 0.0;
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
        match board.class(p.x, p.y) {
            2 => 2,
            _ if back => 3,
            c => c,
        }
    };
    let level = |c: u8| -> f64 {
        match c {
            0 => 0.07,
            1 => 0.86,
            3 => 0.55,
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
            let rx = (x as f64 - cam.camera.cx) / cam.camera.fx;
            let ry = (y as f64 - cam.camera.cy) / cam.camera.fy;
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
    use crate::cameras::{CameraLayout, place_cameras};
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

    const BOARD: Board = Board {
        cols: 9,
        rows: 6,
        square: 12.0,
    };

    /// The default cameras around a mouth at (0, −45, 0) of the head frame, and the target in the
    /// world frame.
    fn cameras(seed: u64) -> (Vec<SimCamera>, DVec3, rand_chacha::ChaCha8Rng) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (cams, wfh) = place_cameras(
            &CameraLayout::default(),
            DVec3::new(0.0, -45.0, 0.0),
            &mut rng,
        );
        let target = wfh.transform_point(DVec3::new(0.0, -45.0, 0.0));
        (cams, target, rng)
    }

    fn usable(cam: &SimCamera, pose: &Pose) -> bool {
        good_angle_and_size(&BOARD, cam, pose) && sheet_in_view(&BOARD, cam, pose)
    }

    #[test]
    fn shots_are_shared_views_then_close_ups_reaching_the_image_corners() {
        for seed in [1, 2] {
            let (cams, target, mut rng) = cameras(seed);
            let poses = board_poses(&BOARD, &cams, target, 20, &mut rng);
            assert_eq!(poses.len(), 20);
            // The first 20 % every camera sees whole.
            for p in &poses[..4] {
                assert!(cams.iter().all(|c| usable(c, p)));
            }
            for cam in &cams {
                let (w, h) = (cam.camera.width as f64, cam.camera.height as f64);
                // At least three image corners have a usable view with an inner corner within
                // 30 % of the image size from it (the sheet's margin and outer squares keep
                // inner corners some 70–90 px from the border at these distances; a corner can
                // be out of reach when every draw there would give another camera a bad view).
                let mut corner_reached = [false; 4];
                for p in poses.iter().filter(|p| usable(cam, p)) {
                    for j in 0..BOARD.rows {
                        for i in 0..BOARD.cols {
                            let q = cam.pixel_of(p.transform_point(BOARD.corner(i, j))).unwrap();
                            let (fx, fy) = (q.x / w, q.y / h);
                            for (k, reached) in corner_reached.iter_mut().enumerate() {
                                let dx = if k % 2 == 0 { fx } else { 1.0 - fx };
                                let dy = if k / 2 == 0 { fy } else { 1.0 - fy };
                                *reached |= dx < 0.3 && dy < 0.3;
                            }
                        }
                    }
                }
                let reached = corner_reached.iter().filter(|&&r| r).count();
                assert!(reached >= 3, "{} seed {seed}: {corner_reached:?}", cam.name);
                // No view the detector might take badly: usable, cut by the border, seen from
                // behind, or whole with every inner corner well inside at a usable angle.
                for p in &poses {
                    let f = facing(&BOARD, cam, p);
                    let ok = usable(cam, p)
                        || f < 0.0
                        || good_angle_and_size(&BOARD, cam, p)
                        || inner_corners_in_view(&BOARD, cam, p, 10.0) == Some(false);
                    assert!(ok, "{} seed {seed}: an ambiguous view", cam.name);
                }
            }
            // Same seed, same shots.
            let (cams2, target2, mut rng2) = cameras(seed);
            assert_eq!(board_poses(&BOARD, &cams2, target2, 20, &mut rng2), poses);
        }
    }

    #[test]
    fn every_image_size_gets_its_shots() {
        for size in [(320, 180), (1280, 720), (640, 480)] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            let spec = CameraLayout {
                size,
                ..Default::default()
            };
            let (cams, wfh) = place_cameras(&spec, DVec3::new(0.0, -45.0, 0.0), &mut rng);
            let target = wfh.transform_point(DVec3::new(0.0, -45.0, 0.0));
            let poses = board_poses(&BOARD, &cams, target, 20, &mut rng);
            assert_eq!(poses.len(), 20, "{size:?}");
            for cam in &cams {
                let seen = poses.iter().filter(|p| usable(cam, p)).count();
                assert!(seen >= 10, "{size:?} {}: {seen} usable views", cam.name);
            }
        }
    }

    #[test]
    fn the_back_of_the_sheet_is_plain() {
        let (cams, _, mut rng) = cameras(1);
        // The board 150 mm in front of cam0, square on; seen from the front, then turned
        // round (the print away from the camera).
        let front = Pose::new(DQuat::IDENTITY, DVec3::new(-48.0, -30.0, 150.0));
        let turned = Pose::new(
            DQuat::from_rotation_y(std::f64::consts::PI),
            DVec3::new(48.0, -30.0, 150.0),
        );
        for (pose, printed) in [(front, true), (turned, false)] {
            assert!(inner_corners_in_view(&BOARD, &cams[0], &pose, 10.0) == Some(true));
            let img = render_board(&BOARD, &cams[0], &pose, 0.7, 1.0, 1.0, &mut rng);
            let dark = img.iter().filter(|&&v| v < 100).count();
            assert_eq!(dark > 2000, printed, "dark pixels {dark}");
        }
    }

    #[test]
    fn a_view_has_contrast_and_its_corners_where_projected() {
        let (cams, target, mut rng) = cameras(1);
        let poses = board_poses(&BOARD, &cams, target, 20, &mut rng);
        let board = BOARD;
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
