//! The synthetic actors' rigs, calibrated from the simulator's own checkerboard views and
//! compared with the truth cameras (issue 5: rotation within 0.05°, centres within 0.2 mm,
//! intrinsics within 0.2 %).
//!
//! The whole pipeline takes minutes; this check renders only the calibration shots of one
//! preset (in memory, exactly the PNGs `jawkit-sim` writes) and runs [`calibrate_rig`] on them.
//! Besides the pipeline's path it splits the error into its causes:
//!
//! - exact corners (the truth cameras' projections of the truth boards): the solver and the
//!   view geometry alone;
//! - the detector's mean offset from the truth (a bias, unlike noise, does not average out);
//! - the detected corners with the intrinsics held at the truth: the extrinsics' own share;
//! - exact corners plus independent Gaussian noise of the detector's measured RMS: what the
//!   noise alone costs with these views, over several draws;
//! - the solver's predicted rotation σ with each group of intrinsics held at the truth
//!   (`sim_proxy_designs`, no rendering): which parameter the rotation error comes through.
//!
//! Run with
//! `cargo test --release -p jawkit-calib sim_check -- --ignored --nocapture`
//! (`JAWKIT_PRESETS=actor-a,actor-b,actor-c`, `JAWKIT_SEED=2` for another rig,
//! `JAWKIT_SHOTS=40` to render another number of shots than the simulator's 20) and
//! `JAWKIT_SHOTS=20,40 cargo test --release -p jawkit-calib sim_proxy -- --ignored --nocapture`.
//! The fast, always-run test here checks the design's predicted σ without rendering.

use crate::bundle::{Observation, State, solve, solve_masked};
use crate::model::N_INTRINSICS;
use crate::{
    CameraViews, CornerError, CornerOptions, Intrinsics, RigResult, ShotCorners, board_points,
    calibrate_rig, calibrate_rig_corners, find_corners,
};
use glam::DVec3;
use image::GrayImage;
use jawkit_geometry::Pose;
use jawkit_sim::{BOARD, CALIBRATION_SHOTS, SimCamera, SimOptions, Simulation};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// One preset's truth and calibration views.
pub(crate) struct Setup {
    /// The truth cameras.
    pub cams: Vec<SimCamera>,
    /// T_world_from_board per shot (truth; world = cam0).
    pub boards: Vec<Pose>,
    /// Per camera: `(shot, image)`, as `calibrate_rig` takes them.
    pub views: BTreeMap<String, Vec<(String, GrayImage)>>,
}

/// The simulation of `preset` (the pipeline's default options but `seed`), its cameras, and
/// `shots` board poses from the simulator's own placement and random stream.
fn placement(
    preset: &str,
    seed: u64,
    shots: usize,
) -> (Simulation, SimOptions, Vec<SimCamera>, Vec<Pose>) {
    let opts = SimOptions {
        frames: 833,
        seed,
        ..Default::default()
    };
    let sim = Simulation::new(preset, &opts).unwrap();
    let cams = sim.cameras().to_vec();
    let tis = &sim.scene().tissue;
    let target =
        sim.true_poses(0)
            .0
            .transform_point(DVec3::new(tis.xc, tis.y_front + 8.0, tis.z_corner));
    let mut rng = jawkit_sim::calibration_rng(seed, u64::MAX);
    let boards = jawkit_sim::calib::board_poses(&BOARD, &cams, target, shots, &mut rng);
    assert_eq!(
        boards.len(),
        shots,
        "the placement found room for too few shots"
    );
    (sim, opts, cams, boards)
}

/// Renders `shots` calibration shots of `preset` (the pipeline's default options but `seed`):
/// the simulator's own files when `shots` is its `CALIBRATION_SHOTS`, else the same
/// placement and rendering (`board_poses`, `render_board` with the per-view blur, gain and
/// noise drawn as `Simulation::item_files` draws them) for another number of shots, to see
/// what changing that constant would give. The copy is checked against the simulator's files.
pub(crate) fn setup(preset: &str, seed: u64, shots: usize) -> Setup {
    use rand::RngExt;
    let (sim, opts, cams, boards) = placement(preset, seed, shots);
    let sensor = jawkit_actor::preset(preset).unwrap().noise.sensor_noise * 0.6;
    let (w, h) = opts.size;
    let render = |i: usize, c: usize| -> GrayImage {
        let mut rng = jawkit_sim::calibration_rng(seed, (i * 16 + c) as u64);
        let blur = rng.random_range(0.5..1.0);
        let gain = rng.random_range(0.85..1.1);
        let px = jawkit_sim::calib::render_board(
            &BOARD, &cams[c], &boards[i], blur, sensor, gain, &mut rng,
        );
        GrayImage::from_raw(w, h, px).unwrap()
    };
    // The copy of the simulator's rendering must give its files exactly.
    for (path, png) in sim.item_files(0).unwrap() {
        let c = cams
            .iter()
            .position(|c| path.contains(&format!("/{}/", c.name)))
            .unwrap();
        let file = image::load_from_memory(&png).unwrap().to_luma8();
        assert!(
            file == render(0, c),
            "{path}: the copy of item_files differs"
        );
    }
    let imgs: Vec<Vec<GrayImage>> = (0..shots)
        .into_par_iter()
        .map(|i| (0..cams.len()).map(|c| render(i, c)).collect())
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

/// The truth camera's intrinsics in this crate's type.
pub(crate) fn truth_intrinsics(c: &SimCamera) -> Intrinsics {
    Intrinsics {
        fx: c.fx,
        fy: c.fy,
        cx: c.cx,
        cy: c.cy,
        dist: c.dist.coeffs,
    }
}

/// Exact image positions of every board corner, in the sim board's order `j·cols + i`
/// (`None` when a corner is behind the camera).
pub(crate) fn truth_corners(cam: &SimCamera, board: &Pose) -> Option<Vec<[f64; 2]>> {
    (0..BOARD.rows)
        .flat_map(|j| (0..BOARD.cols).map(move |i| (i, j)))
        .map(|(i, j)| {
            let p = cam.pixel_of(board.transform_point(BOARD.corner(i, j)))?;
            Some([p.x, p.y])
        })
        .collect()
}

/// Corners per camera and shot, `None` where the view was rejected.
pub(crate) type Corners = Vec<Vec<Option<Vec<[f64; 2]>>>>;

/// Detected corners of every camera and shot, reordered to the sim board's order (each
/// matched to the nearest truth corner, which must be within 1 px and one to one); `None`
/// where the detector rejected the view (a close-up of another camera).
pub(crate) fn detected_in_truth_order(s: &Setup) -> Corners {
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
pub(crate) type CamErrors = [f64; 6];

fn errors_of(intr: &Intrinsics, pose: &Pose, truth: &SimCamera) -> CamErrors {
    [
        intr.fx - truth.fx,
        intr.fy - truth.fy,
        intr.cx - truth.cx,
        intr.cy - truth.cy,
        pose.rotation
            .angle_between(truth.extrinsic.rotation)
            .to_degrees(),
        (pose.inverse().translation - truth.centre()).length(),
    ]
}

/// The rig's errors against the truth, camera by camera.
pub(crate) fn rig_errors(rig: &RigResult, cams: &[SimCamera]) -> Vec<CamErrors> {
    rig.cameras
        .iter()
        .map(|rc| {
            let truth = cams.iter().find(|c| c.name == rc.name).unwrap();
            errors_of(&rc.calibration.intrinsics(), &rc.extrinsic, truth)
        })
        .collect()
}

/// Per camera, the solver's predicted standard deviation of the rotation error (the root sum
/// of squares of its three components), degrees.
fn rotation_sigma(rig: &RigResult) -> String {
    rig.cameras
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

fn print_errors(label: &str, names: &[String], e: &[CamErrors]) {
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

/// The largest relative error of fx, fy, cx, cy over the rig (the stage's
/// `intrinsics_rel_err_max`).
fn intrinsics_rel_err_max(rig: &RigResult, cams: &[SimCamera]) -> f64 {
    rig.cameras
        .iter()
        .map(|rc| {
            let t = cams.iter().find(|c| c.name == rc.name).unwrap();
            let c = &rc.calibration;
            [(c.fx, t.fx), (c.fy, t.fy), (c.cx, t.cx), (c.cy, t.cy)]
                .iter()
                .map(|(a, b)| ((a - b) / b).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// Corner sets (sim order) as `calibrate_rig_corners` input.
fn as_views(s: &Setup, pts: &Corners) -> Vec<CameraViews> {
    s.cams
        .iter()
        .zip(pts)
        .map(|(cam, shots)| CameraViews {
            name: cam.name.clone(),
            size: (cam.width, cam.height),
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
fn observations(s: &Setup, pts: &Corners) -> (Vec<Observation>, Vec<Pose>) {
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
fn extrinsics_with_true_intrinsics(s: &Setup, pts: &Corners) -> Vec<CamErrors> {
    let object = board_points(BOARD.cols, BOARD.rows, BOARD.square);
    let (obs, board) = observations(s, pts);
    let mut st = State {
        intr: s.cams.iter().map(truth_intrinsics).collect(),
        cam_pose: s.cams.iter().map(|c| c.extrinsic).collect(),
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
fn masked_sigma(s: &Setup, pts: &Corners, fixed: [bool; N_INTRINSICS]) -> Vec<f64> {
    let object = board_points(BOARD.cols, BOARD.rows, BOARD.square);
    let (obs, board) = observations(s, pts);
    let mut st = State {
        intr: s.cams.iter().map(truth_intrinsics).collect(),
        cam_pose: s.cams.iter().map(|c| c.extrinsic).collect(),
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
fn with_noise(pts: &Corners, sigma: f64, rng: &mut ChaCha8Rng) -> Corners {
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

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    use rand::RngExt;
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Prints the view geometry: per camera, the viewing angle of every shot and the share of
/// the image the board's corners span.
fn print_geometry(s: &Setup, det: &Corners) {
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
                let i = ((p[0] / cam.width as f64) * 8.0).clamp(0.0, 7.0) as usize;
                let j = ((p[1] / cam.height as f64) * 6.0).clamp(0.0, 5.0) as usize;
                cells[j][i] = true;
            }
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for p in &t {
                x0 = x0.min(p[0]);
                y0 = y0.min(p[1]);
                x1 = x1.max(p[0]);
                y1 = y1.max(p[1]);
            }
            cover.push((x1 - x0) * (y1 - y0) / (cam.width as f64 * cam.height as f64));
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
pub(crate) fn check_preset(preset: &str, seed: u64, shots: usize) -> Vec<CamErrors> {
    let t = Instant::now();
    let s = setup(preset, seed, shots);
    let names: Vec<String> = s.cams.iter().map(|c| c.name.clone()).collect();
    eprintln!(
        "{preset} seed {seed}, {shots} shots: rendered in {:?}",
        t.elapsed()
    );
    let t = Instant::now();
    let rig = calibrate_rig(&s.views, "cam0", BOARD.cols, BOARD.rows, BOARD.square).unwrap();
    eprintln!(
        "  calibrate_rig on the images: {:?}, RMS {:.4} px",
        t.elapsed(),
        rig.rms
    );
    let pipeline = rig_errors(&rig, &s.cams);
    print_errors("images -> calibrate_rig (the pipeline)", &names, &pipeline);
    eprintln!(
        "    predicted rotation σ (deg): {}; intrinsics within {:.3} % of the truth",
        rotation_sigma(&rig),
        100.0 * intrinsics_rel_err_max(&rig, &s.cams)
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
        calibrate_rig_corners(&as_views(&s, &exact), BOARD.cols, BOARD.rows, BOARD.square).unwrap();
    print_errors("exact corners", &names, &rig_errors(&r, &s.cams));
    let r =
        calibrate_rig_corners(&as_views(&s, &det), BOARD.cols, BOARD.rows, BOARD.square).unwrap();
    print_errors(
        "detected corners (sim order) -> calibrate_rig_corners",
        &names,
        &rig_errors(&r, &s.cams),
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
        let r = calibrate_rig_corners(&as_views(&s, &noisy), BOARD.cols, BOARD.rows, BOARD.square)
            .unwrap();
        let e = rig_errors(&r, &s.cams);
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
fn usable_view(cam: &SimCamera, board: &Pose) -> bool {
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
    if shortest < jawkit_sim::calib::MIN_SQUARE_PX * (cam.width as f64 / 640.0).min(1.0) {
        return false;
    }
    let centre = board.transform_point(BOARD.centre());
    let to_cam = (cam.centre() - centre).normalize();
    let facing = -to_cam.dot(board.transform_vector(DVec3::Z));
    facing > jawkit_sim::calib::MAX_VIEW_ANGLE_DEG.to_radians().cos()
        && truth_corners(cam, board).is_some_and(|t| {
            t.iter().all(|p| {
                p[0] >= 10.0
                    && p[1] >= 10.0
                    && p[0] <= cam.width as f64 - 11.0
                    && p[1] <= cam.height as f64 - 11.0
            })
        })
}

/// The view design alone, without rendering: `shots` board poses from the simulator's
/// placement, the views a detector would take, exact corners plus noise of `sigma` px per
/// axis; prints the solver's predicted rotation σ and the errors of a few noise draws.
fn proxy(preset: &str, seed: u64, shots: usize, sigma: f64) {
    let (_, _, cams, boards) = placement(preset, seed, shots);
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
        let r = calibrate_rig_corners(&as_views(&s, &noisy), BOARD.cols, BOARD.rows, BOARD.square)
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
            rig_errors(&r, &s.cams)
                .iter()
                .map(|e| e[4])
                .fold(0.0, f64::max),
        );
    }
    let mean = worst.iter().sum::<f64>() / worst.len() as f64;
    eprintln!("    max rot over 6 noise draws: {worst:.4?} deg (mean {mean:.4})");
}

/// One calibration of the simulator's shot design without rendering: the default rig, the
/// views a detector takes well, exact corners plus 0.04 px of noise per axis (the detector's
/// RMS on the rendered views is 0.05–0.07 px). Returns the solver's predicted rotation σ per
/// camera (deg, root sum of squares of the three components) and the errors.
fn design_check(shots: usize) -> (Vec<f64>, Vec<CamErrors>, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let spec = jawkit_sim::rig::RigSpec::default();
    let (cams, wfh) = jawkit_sim::rig::build_rig(&spec, DVec3::new(0.0, -45.0, 0.0), &mut rng);
    let target = wfh.transform_point(DVec3::new(0.0, -45.0, 0.0));
    let boards = jawkit_sim::calib::board_poses(&BOARD, &cams, target, shots, &mut rng);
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
    let r =
        calibrate_rig_corners(&as_views(&s, &pts), BOARD.cols, BOARD.rows, BOARD.square).unwrap();
    let sigma: Vec<f64> = r
        .cameras
        .iter()
        .map(|c| c.rotation_std_deg.iter().map(|v| v * v).sum::<f64>().sqrt())
        .collect();
    let rel = intrinsics_rel_err_max(&r, &s.cams);
    (sigma, rig_errors(&r, &s.cams), rel)
}

/// The design's predicted rotation σ: 0.05–0.06° with the old shots that every camera had to
/// see whole, now below 0.035° with 20 shots (close-ups in the image corners) and below
/// 0.025° with 40, where one draw of the errors meets issue 5 (rotation 0.05°, centres 0.2 mm,
/// intrinsics 0.2 %). With 20 shots σ ≈ 0.03° still lets about one rig in ten exceed 0.05°.
#[test]
fn the_simulators_shots_determine_the_camera_rotations() {
    let (sigma, _, _) = design_check(20);
    eprintln!("20 shots: predicted rotation σ {sigma:.4?} deg");
    assert!(sigma.iter().all(|&v| v < 0.035), "σ {sigma:?}");
    let (sigma, errors, rel) = design_check(40);
    eprintln!(
        "40 shots: predicted rotation σ {sigma:.4?} deg, errors {:.4?}",
        errors.iter().map(|e| e[4]).collect::<Vec<_>>()
    );
    assert!(sigma.iter().all(|&v| v < 0.025), "σ {sigma:?}");
    assert!(
        errors.iter().all(|e| e[4] < 0.05 && e[5] < 0.2),
        "{errors:?}"
    );
    assert!(rel < 0.002, "intrinsics {rel}");
}

#[test]
#[ignore = "view design only: JAWKIT_SHOTS=20,40 cargo test --release -p jawkit-calib sim_proxy -- --ignored --nocapture"]
fn sim_proxy_designs() {
    let seed: u64 = std::env::var("JAWKIT_SEED")
        .ok()
        .map(|s| s.parse().unwrap())
        .unwrap_or(1);
    let shots = std::env::var("JAWKIT_SHOTS").unwrap_or_else(|_| "20".into());
    for n in shots.split(',') {
        proxy("actor-a", seed, n.parse().unwrap(), 0.04);
    }
}

#[test]
#[ignore = "renders a preset's calibration views: run with --release --ignored --nocapture"]
fn sim_check_presets() {
    let presets = std::env::var("JAWKIT_PRESETS").unwrap_or_else(|_| "actor-a".into());
    let seed: u64 = std::env::var("JAWKIT_SEED")
        .ok()
        .map(|s| s.parse().unwrap())
        .unwrap_or(1);
    let shots: usize = std::env::var("JAWKIT_SHOTS")
        .ok()
        .map(|s| s.parse().unwrap())
        .unwrap_or(CALIBRATION_SHOTS);
    for p in presets.split(',') {
        check_preset(p, seed, shots);
    }
}
