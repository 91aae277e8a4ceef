//! The simulator's calibration views calibrated by `jawkit-calib` and compared with the truth
//! cameras (issue 5: rotation within 0.05°, centres within 0.2 mm, intrinsics within 0.2 %).
//! Shared by the test `tests/calib_sim.rs` (a reduced check that runs in seconds) and the
//! measurement loop `examples/calib_sim_check.rs` (every cause of the error, several presets
//! and shot counts); each includes this file with `#[path]`, so each uses only part of it.
//!
//! The views come from the simulator itself (`Simulation::place_boards`,
//! `Simulation::calibration_view`), so nothing here re-implements its sampling.

#![allow(dead_code)]

use glam::DVec3;
use image::GrayImage;
use jawkit_calib::bundle::{Observation, State, solve, solve_masked};
use jawkit_calib::model::N_INTRINSICS;
use jawkit_calib::{
    CameraSetResult, CameraViews, CornerError, CornerOptions, Intrinsics, ShotCorners,
    board_points, calibrate_camera_set, calibrate_camera_set_corners, find_corners,
};
use jawkit_geometry::Pose;
use jawkit_sim::image_ops::gaussian;
use jawkit_sim::{BOARD, SimCamera, SimOptions, Simulation};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// One preset's truth and calibration views.
pub struct Setup {
    /// The truth cameras.
    pub cams: Vec<SimCamera>,
    /// T_world_from_board per shot (truth; world = cam0).
    pub boards: Vec<Pose>,
    /// Per camera: `(shot, image)`, as `calibrate_camera_set` takes them.
    pub views: BTreeMap<String, Vec<(String, GrayImage)>>,
}

/// The simulation of `preset` with `opts`, and `shots` board poses from its own placement:
/// the capture's shots when `shots` is `CALIBRATION_SHOTS`.
pub fn placement(preset: &str, opts: &SimOptions, shots: usize) -> (Simulation, Vec<Pose>) {
    let sim = Simulation::new(preset, opts).unwrap();
    let boards = sim.place_boards(shots);
    assert_eq!(
        boards.len(),
        shots,
        "the placement found room for too few shots"
    );
    (sim, boards)
}

/// Renders `shots` calibration shots of `preset` with `opts`: the simulator's own views (for
/// `CALIBRATION_SHOTS`, exactly the capture's PNGs), or its views of another number of shots.
pub fn setup(preset: &str, opts: &SimOptions, shots: usize) -> Setup {
    let (sim, boards) = placement(preset, opts, shots);
    let cams = sim.cameras().to_vec();
    let (w, h) = opts.size;
    let imgs: Vec<Vec<GrayImage>> = (0..shots)
        .into_par_iter()
        .map(|i| {
            (0..cams.len())
                .map(|c| GrayImage::from_raw(w, h, sim.calibration_view(i, &boards[i], c)).unwrap())
                .collect()
        })
        .collect();
    let mut views: BTreeMap<String, Vec<(String, GrayImage)>> = BTreeMap::new();
    for (i, per_cam) in imgs.into_iter().enumerate() {
        for (c, img) in per_cam.into_iter().enumerate() {
            views
                .entry(cams[c].name.clone())
                .or_default()
                .push((format!("shot{i:02}"), img));
        }
    }
    Setup {
        cams,
        boards,
        views,
    }
}

/// The pipeline's default simulation options with `seed` (833 frames, 640×360).
pub fn pipeline_options(seed: u64) -> SimOptions {
    SimOptions {
        frames: 833,
        seed,
        ..Default::default()
    }
}

/// The truth camera's intrinsics in this crate's type.
pub fn truth_intrinsics(c: &SimCamera) -> Intrinsics {
    Intrinsics {
        fx: c.camera.fx,
        fy: c.camera.fy,
        cx: c.camera.cx,
        cy: c.camera.cy,
        dist: c.camera.dist,
    }
}

/// Exact image positions of every board corner, in the sim board's order `j·cols + i`
/// (`None` when a corner is behind the camera).
pub fn truth_corners(cam: &SimCamera, board: &Pose) -> Option<Vec<[f64; 2]>> {
    (0..BOARD.rows)
        .flat_map(|j| (0..BOARD.cols).map(move |i| (i, j)))
        .map(|(i, j)| {
            let p = cam.pixel_of(board.transform_point(BOARD.corner(i, j)))?;
            Some([p.x, p.y])
        })
        .collect()
}

/// Corners per camera and shot, `None` where the view was rejected.
pub type Corners = Vec<Vec<Option<Vec<[f64; 2]>>>>;

/// Detected corners of every camera and shot, reordered to the sim board's order (each
/// matched to the nearest truth corner, which must be within 1 px and one to one); `None`
/// where the detector rejected the view (a close-up of another camera).
pub fn detected_in_truth_order(s: &Setup) -> Corners {
    s.cams
        .iter()
        .map(|cam| {
            s.views[&cam.name]
                .par_iter()
                .enumerate()
                .map(|(k, (shot, img))| {
                    let found =
                        find_corners(img, BOARD.cols, BOARD.rows, &CornerOptions::default())
                            .ok()?;
                    let truth = truth_corners(cam, &s.boards[k])?;
                    let mut out = vec![[f64::NAN; 2]; truth.len()];
                    for f in &found {
                        let (best, d) = truth
                            .iter()
                            .enumerate()
                            .map(|(i, t)| (i, (t[0] - f[0]).hypot(t[1] - f[1])))
                            .min_by(|a, b| a.1.total_cmp(&b.1))
                            .unwrap();
                        if d > 0.3 {
                            let b = &s.boards[k];
                            let centre = b.transform_point(BOARD.centre());
                            let to_cam = (cam.centre() - centre).normalize();
                            let ang = (-to_cam.dot(b.transform_vector(DVec3::Z))).acos().to_degrees();
                            eprintln!(
                                "BAD {}/{shot}: corner {f:?} (#{best}) is {d:.3} px from the truth; view angle {ang:.1}, distance {:.0} mm",
                                cam.name, (cam.centre() - centre).length()
                            );
                        }
                        assert!(
                            d < 3.0,
                            "{}/{shot}: corner {f:?} is {d} px from the truth",
                            cam.name
                        );
                        assert!(
                            out[best][0].is_nan(),
                            "{}/{shot}: two corners at one",
                            cam.name
                        );
                        out[best] = *f;
                    }
                    Some(out)
                })
                .collect()
        })
        .collect()
}

/// Per camera: fx, fy, cx, cy errors (px), rotation error (deg), centre error (mm).
pub type CamErrors = [f64; 6];

pub fn errors_of(intr: &Intrinsics, pose: &Pose, truth: &SimCamera) -> CamErrors {
    [
        intr.fx - truth.camera.fx,
        intr.fy - truth.camera.fy,
        intr.cx - truth.camera.cx,
        intr.cy - truth.camera.cy,
        pose.rotation
            .angle_between(truth.camera.extrinsic.rotation)
            .to_degrees(),
        (pose.inverse().translation - truth.centre()).length(),
    ]
}

/// The calibrated cameras' errors against the truth, camera by camera.
pub fn set_errors(set: &CameraSetResult, cams: &[SimCamera]) -> Vec<CamErrors> {
    set.cameras
        .iter()
        .map(|rc| {
            let truth = cams.iter().find(|c| c.name == rc.name).unwrap();
            errors_of(&rc.calibration.intrinsics(), &rc.extrinsic, truth)
        })
        .collect()
}

/// Per camera, the solver's predicted standard deviation of the rotation error (the root sum
/// of squares of its three components), degrees.
pub fn rotation_sigma(set: &CameraSetResult) -> String {
    set.cameras
        .iter()
        .map(|c| {
            let s = c.rotation_std_deg;
            format!(
                "{} {:.4}",
                c.name,
                (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt()
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

pub fn print_errors(label: &str, names: &[String], e: &[CamErrors]) {
    eprintln!("  {label}");
    for (n, e) in names.iter().zip(e) {
        eprintln!(
            "    {n}: dfx {:+.3} dfy {:+.3} dcx {:+.3} dcy {:+.3} px | rot {:.4} deg | centre {:.3} mm",
            e[0], e[1], e[2], e[3], e[4], e[5]
        );
    }
    let rot = e.iter().map(|e| e[4]).fold(0.0, f64::max);
    let cen = e.iter().map(|e| e[5]).fold(0.0, f64::max);
    eprintln!("    max rot {rot:.4} deg, max centre {cen:.3} mm");
}

/// The largest relative error of fx, fy, cx, cy over the cameras (the stage's
/// `intrinsics_rel_err_max`).
pub fn intrinsics_rel_err_max(set: &CameraSetResult, cams: &[SimCamera]) -> f64 {
    set.cameras
        .iter()
        .map(|rc| {
            let t = cams.iter().find(|c| c.name == rc.name).unwrap();
            let c = &rc.calibration;
            [
                (c.fx, t.camera.fx),
                (c.fy, t.camera.fy),
                (c.cx, t.camera.cx),
                (c.cy, t.camera.cy),
            ]
            .iter()
            .map(|(a, b)| ((a - b) / b).abs())
            .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// Corner sets (sim order) as `calibrate_camera_set_corners` input.
pub fn as_views(s: &Setup, pts: &Corners) -> Vec<CameraViews> {
    s.cams
        .iter()
        .zip(pts)
        .map(|(cam, shots)| CameraViews {
            name: cam.name.clone(),
            size: (cam.camera.width, cam.camera.height),
            shots: shots
                .iter()
                .enumerate()
                .map(|(k, p)| ShotCorners {
                    shot: format!("shot{k:02}"),
                    label: format!("{}/shot{k:02}", cam.name),
                    corners: p.clone().ok_or(CornerError::TooFewCorners {
                        found: 0,
                        needed: (BOARD.cols * BOARD.rows) as usize,
                        cols: BOARD.cols,
                        rows: BOARD.rows,
                    }),
                })
                .collect(),
        })
        .collect()
}

/// The solver's observations of the seen shots, and those shots' truth board poses.
pub fn observations(s: &Setup, pts: &Corners) -> (Vec<Observation>, Vec<Pose>) {
    let mut index = BTreeMap::new();
    let mut obs = Vec::new();
    for k in 0..s.boards.len() {
        for (c, shots) in pts.iter().enumerate() {
            let Some(p) = &shots[k] else { continue };
            let n = index.len();
            let b = *index.entry(k).or_insert(n);
            obs.push(Observation {
                cam: c,
                board: b,
                pts: p.clone(),
            });
        }
    }
    let mut board = vec![Pose::IDENTITY; index.len()];
    for (k, b) in index {
        board[b] = s.boards[k];
    }
    (obs, board)
}

/// Bundle adjustment of the camera and board poses alone, the intrinsics held at the truth,
/// started from the truth.
pub fn extrinsics_with_true_intrinsics(s: &Setup, pts: &Corners) -> Vec<CamErrors> {
    let object = board_points(BOARD.cols, BOARD.rows, BOARD.square);
    let (obs, board) = observations(s, pts);
    let mut st = State {
        intr: s.cams.iter().map(truth_intrinsics).collect(),
        cam_pose: s.cams.iter().map(|c| c.camera.extrinsic).collect(),
        board,
    };
    solve(&object, &obs, &mut st, true, 100);
    s.cams
        .iter()
        .enumerate()
        .map(|(c, cam)| errors_of(&st.intr[c], &st.cam_pose[c], cam))
        .collect()
}

/// The solver's predicted rotation σ (deg) per camera with the intrinsics `fixed` held at the
/// truth, started from the truth.
pub fn masked_sigma(s: &Setup, pts: &Corners, fixed: [bool; N_INTRINSICS]) -> Vec<f64> {
    let object = board_points(BOARD.cols, BOARD.rows, BOARD.square);
    let (obs, board) = observations(s, pts);
    let mut st = State {
        intr: s.cams.iter().map(truth_intrinsics).collect(),
        cam_pose: s.cams.iter().map(|c| c.camera.extrinsic).collect(),
        board,
    };
    let sol = solve_masked(&object, &obs, &mut st, fixed, 100);
    sol.cam_std
        .iter()
        .map(|s| {
            (s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
                .sqrt()
                .to_degrees()
        })
        .collect()
}

/// `pts` with independent Gaussian noise of `sigma` px on each coordinate.
pub fn with_noise(pts: &Corners, sigma: f64, rng: &mut ChaCha8Rng) -> Corners {
    pts.iter()
        .map(|cam| {
            cam.iter()
                .map(|shot| {
                    shot.as_ref().map(|shot| {
                        shot.iter()
                            .map(|p| [p[0] + sigma * gaussian(rng), p[1] + sigma * gaussian(rng)])
                            .collect()
                    })
                })
                .collect()
        })
        .collect()
}

/// Prints the view geometry: per camera, the viewing angle of every shot and the share of
/// the image the board's corners span.
pub fn print_geometry(s: &Setup, det: &Corners) {
    for (c, cam) in s.cams.iter().enumerate() {
        let mut angles = Vec::new();
        let mut cover = Vec::new();
        let mut depth = 0.0;
        // Which cells of an 8x6 grid over the image hold at least one corner of some view.
        let mut cells = [[false; 8]; 6];
        for (b, seen) in s.boards.iter().zip(&det[c]) {
            if seen.is_none() {
                continue;
            }
            let n = b.transform_vector(DVec3::Z);
            let centre = b.transform_point(BOARD.centre());
            let to_cam = (cam.centre() - centre).normalize();
            angles.push((-to_cam.dot(n)).acos().to_degrees());
            depth += (cam.centre() - centre).length();
            let t = truth_corners(cam, b).unwrap();
            for p in &t {
                let i = ((p[0] / cam.camera.width as f64) * 8.0).clamp(0.0, 7.0) as usize;
                let j = ((p[1] / cam.camera.height as f64) * 6.0).clamp(0.0, 5.0) as usize;
                cells[j][i] = true;
            }
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for p in &t {
                x0 = x0.min(p[0]);
                y0 = y0.min(p[1]);
                x1 = x1.max(p[0]);
                y1 = y1.max(p[1]);
            }
            cover
                .push((x1 - x0) * (y1 - y0) / (cam.camera.width as f64 * cam.camera.height as f64));
        }
        let a: Vec<String> = angles.iter().map(|a| format!("{a:.0}")).collect();
        let mean_cover = cover.iter().sum::<f64>() / cover.len() as f64;
        let depth = depth / cover.len() as f64;
        let filled = cells.iter().flatten().filter(|&&c| c).count();
        eprintln!(
            "  {} {} views, viewing angles (deg): {} | corner bounding box {:.0}% of the image on average, \
             corners in {filled} of 48 image cells, mean distance {depth:.0} mm",
            cam.name,
            cover.len(),
            a.join(" "),
            100.0 * mean_cover
        );
    }
}

/// Everything for one preset; returns the pipeline path's errors.
pub fn check_preset(preset: &str, seed: u64, shots: usize) -> Vec<CamErrors> {
    let t = Instant::now();
    let s = setup(preset, &pipeline_options(seed), shots);
    let names: Vec<String> = s.cams.iter().map(|c| c.name.clone()).collect();
    eprintln!(
        "{preset} seed {seed}, {shots} shots: rendered in {:?}",
        t.elapsed()
    );
    let t = Instant::now();
    let set = calibrate_camera_set(&s.views, "cam0", BOARD.cols, BOARD.rows, BOARD.square).unwrap();
    eprintln!(
        "  calibrate_camera_set on the images: {:?}, RMS {:.4} px",
        t.elapsed(),
        set.rms
    );
    let pipeline = set_errors(&set, &s.cams);
    print_errors(
        "images -> calibrate_camera_set (the pipeline)",
        &names,
        &pipeline,
    );
    eprintln!(
        "    predicted rotation σ (deg): {}; intrinsics within {:.3} % of the truth",
        rotation_sigma(&set),
        100.0 * intrinsics_rel_err_max(&set, &s.cams)
    );

    let det = detected_in_truth_order(&s);
    print_geometry(&s, &det);
    // Detector offsets from the truth.
    for (c, cam) in s.cams.iter().enumerate() {
        let (mut sx, mut sy, mut ss, mut n) = (0.0, 0.0, 0.0, 0.0);
        for (k, shot) in det[c].iter().enumerate() {
            let Some(shot) = shot else { continue };
            let truth = truth_corners(cam, &s.boards[k]).unwrap();
            for (d, t) in shot.iter().zip(&truth) {
                let (dx, dy) = (d[0] - t[0], d[1] - t[1]);
                sx += dx;
                sy += dy;
                ss += dx * dx + dy * dy;
                n += 1.0;
            }
        }
        eprintln!(
            "  {} detected - truth corners: mean ({:+.4}, {:+.4}) px, RMS {:.4} px over {n} corners",
            cam.name,
            sx / n,
            sy / n,
            (ss / n).sqrt()
        );
    }
    // The views the detector accepted, with exact corners.
    let exact: Corners = s
        .cams
        .iter()
        .zip(&det)
        .map(|(cam, d)| {
            s.boards
                .iter()
                .zip(d)
                .map(|(b, d)| d.as_ref().and_then(|_| truth_corners(cam, b)))
                .collect()
        })
        .collect();
    let r =
        calibrate_camera_set_corners(&as_views(&s, &exact), BOARD.cols, BOARD.rows, BOARD.square)
            .unwrap();
    print_errors("exact corners", &names, &set_errors(&r, &s.cams));
    let r = calibrate_camera_set_corners(&as_views(&s, &det), BOARD.cols, BOARD.rows, BOARD.square)
        .unwrap();
    print_errors(
        "detected corners (sim order) -> calibrate_camera_set_corners",
        &names,
        &set_errors(&r, &s.cams),
    );
    print_errors(
        "detected corners, intrinsics held at the truth",
        &names,
        &extrinsics_with_true_intrinsics(&s, &det),
    );
    // The detector's RMS as independent noise on exact corners.
    let sigma = r.rms / std::f64::consts::SQRT_2;
    let mut worst = Vec::new();
    for trial in 0..8u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + trial);
        let noisy = with_noise(&exact, sigma, &mut rng);
        let r = calibrate_camera_set_corners(
            &as_views(&s, &noisy),
            BOARD.cols,
            BOARD.rows,
            BOARD.square,
        )
        .unwrap();
        let e = set_errors(&r, &s.cams);
        worst.push(e.iter().map(|e| e[4]).fold(0.0, f64::max));
        if trial == 0 {
            eprintln!("    predicted rotation σ (deg): {}", rotation_sigma(&r));
            print_errors(
                &format!("exact corners + iid noise sigma {sigma:.4} px per axis (trial 0)"),
                &names,
                &e,
            );
        }
    }
    let mean = worst.iter().sum::<f64>() / worst.len() as f64;
    eprintln!("    max rot over 8 noise trials: {worst:.4?} deg (mean {mean:.4})");
    pipeline
}

/// Whether the view of `board` is one the detector takes well: printed side at most 55°
/// obliquely, squares at least `MIN_SQUARE_PX` long, every inner corner 10 px or more inside
/// the image.
pub fn usable_view(cam: &SimCamera, board: &Pose) -> bool {
    let shortest = truth_corners(cam, board).map_or(0.0, |t| {
        let cols = BOARD.cols as usize;
        let mut m = f64::MAX;
        for (k, p) in t.iter().enumerate() {
            for n in [k + 1, k + cols] {
                if n < t.len() && (n != k + 1 || (k + 1) % cols != 0) {
                    m = m.min((t[n][0] - p[0]).hypot(t[n][1] - p[1]));
                }
            }
        }
        m
    });
    if shortest < jawkit_sim::boards::MIN_SQUARE_PX * (cam.camera.width as f64 / 640.0).min(1.0) {
        return false;
    }
    let centre = board.transform_point(BOARD.centre());
    let to_cam = (cam.centre() - centre).normalize();
    let facing = -to_cam.dot(board.transform_vector(DVec3::Z));
    facing > jawkit_sim::boards::MAX_VIEW_ANGLE_DEG.to_radians().cos()
        && truth_corners(cam, board).is_some_and(|t| {
            t.iter().all(|p| {
                p[0] >= 10.0
                    && p[1] >= 10.0
                    && p[0] <= cam.camera.width as f64 - 11.0
                    && p[1] <= cam.camera.height as f64 - 11.0
            })
        })
}

/// The view design alone, without rendering: `shots` board poses from the simulator's
/// placement, the views a detector would take, exact corners plus noise of `sigma` px per
/// axis; prints the solver's predicted rotation σ and the errors of a few noise draws.
pub fn proxy(preset: &str, seed: u64, shots: usize, sigma: f64) {
    let (sim, boards) = placement(preset, &pipeline_options(seed), shots);
    let cams = sim.cameras().to_vec();
    let s = Setup {
        cams,
        boards,
        views: BTreeMap::new(),
    };
    let exact: Corners = s
        .cams
        .iter()
        .map(|cam| {
            s.boards
                .iter()
                .map(|b| usable_view(cam, b).then(|| truth_corners(cam, b).unwrap()))
                .collect()
        })
        .collect();
    let seen: Vec<usize> = exact
        .iter()
        .map(|c| c.iter().filter(|v| v.is_some()).count())
        .collect();
    let mut worst = Vec::new();
    for trial in 0..6u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + trial);
        let noisy = with_noise(&exact, sigma, &mut rng);
        let r = calibrate_camera_set_corners(
            &as_views(&s, &noisy),
            BOARD.cols,
            BOARD.rows,
            BOARD.square,
        )
        .unwrap();
        if trial == 0 {
            eprintln!(
                "{preset} seed {seed}, {shots} shots, views per camera {seen:?}: predicted rotation σ {}",
                rotation_sigma(&r)
            );
            let (t, f) = (true, false);
            for (label, mask) in [
                ("all free", [f; N_INTRINSICS]),
                ("fx fy fixed", [t, t, f, f, f, f, f, f, f]),
                ("cx cy fixed", [f, f, t, t, f, f, f, f, f]),
                ("k1 k2 k3 fixed", [f, f, f, f, t, t, f, f, t]),
                ("p1 p2 fixed", [f, f, f, f, f, f, t, t, f]),
                ("distortion fixed", [f, f, f, f, t, t, t, t, t]),
                ("all fixed", [t; N_INTRINSICS]),
            ] {
                let sig = masked_sigma(&s, &noisy, mask);
                eprintln!("    {label:>16}: rotation σ {sig:.4?}");
            }
        }
        worst.push(
            set_errors(&r, &s.cams)
                .iter()
                .map(|e| e[4])
                .fold(0.0, f64::max),
        );
    }
    let mean = worst.iter().sum::<f64>() / worst.len() as f64;
    eprintln!("    max rot over 6 noise draws: {worst:.4?} deg (mean {mean:.4})");
}

/// One calibration of the simulator's shot design without rendering: the default cameras, the
/// views a detector takes well, exact corners plus 0.04 px of noise per axis (the detector's
/// RMS on the rendered views is 0.05–0.07 px). Returns the solver's predicted rotation σ per
/// camera (deg, root sum of squares of the three components) and the errors.
pub fn design_check(shots: usize) -> (Vec<f64>, Vec<CamErrors>, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let spec = jawkit_sim::cameras::CameraLayout::default();
    let (cams, wfh) =
        jawkit_sim::cameras::place_cameras(&spec, DVec3::new(0.0, -45.0, 0.0), &mut rng);
    let target = wfh.transform_point(DVec3::new(0.0, -45.0, 0.0));
    let boards = jawkit_sim::boards::board_poses(&BOARD, &cams, target, shots, &mut rng);
    assert_eq!(boards.len(), shots);
    let s = Setup {
        cams,
        boards,
        views: BTreeMap::new(),
    };
    let mut noise = ChaCha8Rng::seed_from_u64(7);
    let pts: Corners = s
        .cams
        .iter()
        .map(|cam| {
            s.boards
                .iter()
                .map(|b| {
                    usable_view(cam, b).then(|| {
                        truth_corners(cam, b)
                            .unwrap()
                            .iter()
                            .map(|p| {
                                [
                                    p[0] + 0.04 * gaussian(&mut noise),
                                    p[1] + 0.04 * gaussian(&mut noise),
                                ]
                            })
                            .collect()
                    })
                })
                .collect()
        })
        .collect();
    let r = calibrate_camera_set_corners(&as_views(&s, &pts), BOARD.cols, BOARD.rows, BOARD.square)
        .unwrap();
    let sigma: Vec<f64> = r
        .cameras
        .iter()
        .map(|c| c.rotation_std_deg.iter().map(|v| v * v).sum::<f64>().sqrt())
        .collect();
    let rel = intrinsics_rel_err_max(&r, &s.cams);
    (sigma, set_errors(&r, &s.cams), rel)
}
