//! Stereo and multi-camera calibration.
//!
//! Each camera is first calibrated alone (Zhang + LM), which also gives `T_cam_from_board` for
//! each of its shots. Cameras are then placed one by one, starting from the world camera: a
//! camera sharing shots with placed cameras gets `T_cam_from_world = T_cam_from_board ·
//! T_world_from_board`, averaged over the shared shots (quaternion mean, translation mean).
//! Finally one bundle adjustment refines every camera's intrinsics and distortion, the camera
//! extrinsics (the world camera held at the identity) and every shot's board pose. Shots seen
//! by a single camera stay in the adjustment (they constrain that camera's intrinsics) and are
//! listed so the user knows they did not help the extrinsics.

use crate::bundle::{Observation, Solution, State, solve};
use crate::intrinsics::{Single, calibrate_single, per_view_rms};
use crate::{
    CalibError, CalibrationResult, CornerError, MIN_VIEWS, RejectedView, board_points, check_sizes,
    detect_all, too_few,
};
use glam::{DQuat, DVec3};
use image::GrayImage;
use jawkit_geometry::Pose;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// One camera of a calibrated camera set.
#[derive(Clone, Debug, Serialize)]
pub struct CalibratedCamera {
    /// Camera name.
    pub name: String,
    /// Intrinsics, distortion and fit of this camera from the joint adjustment.
    #[serde(flatten)]
    pub calibration: CalibrationResult,
    /// Rotation of the extrinsic `x_cam = R x_world + t`, row-major.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation of the extrinsic, in the square's unit.
    pub t: [f64; 3],
    /// Standard deviation of the extrinsic rotation (rotation vector, degrees, camera frame).
    pub rotation_std_deg: [f64; 3],
    /// Standard deviation of the extrinsic translation.
    pub translation_std: [f64; 3],
    /// The extrinsic as a pose (`T_cam_from_world`).
    #[serde(skip)]
    pub extrinsic: Pose,
}

impl CalibratedCamera {
    /// The camera as jawkit's camera type.
    pub fn to_camera(&self) -> jawkit_geometry::camera::Camera {
        let c = &self.calibration;
        jawkit_geometry::camera::Camera {
            width: c.width,
            height: c.height,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            dist: c.dist,
            extrinsic: self.extrinsic,
        }
    }
}

/// A calibrated camera set: cameras in the order given (the world camera first).
#[derive(Clone, Debug, Serialize)]
pub struct CameraSetResult {
    /// The camera whose frame is the world.
    pub world_camera: String,
    /// RMS reprojection error over all cameras' corners, px.
    pub rms: f64,
    /// Cameras, world camera first.
    pub cameras: Vec<CalibratedCamera>,
    /// Shots used (seen by at least one camera).
    pub shots_used: Vec<String>,
    /// Shots whose board only one camera saw: used for that camera's intrinsics only.
    pub seen_by_one_camera: Vec<RejectedView>,
    /// Solver iterations of the joint adjustment.
    pub iterations: usize,
}

/// The relative pose of a stereo pair: `x_second = R x_first + T`.
#[derive(Clone, Debug, Serialize)]
pub struct StereoPose {
    /// Rotation, row-major.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation, in squares (or the square's unit).
    #[serde(rename = "T")]
    pub t: [f64; 3],
    /// |T|.
    pub baseline: f64,
    /// Angle of R, degrees.
    pub rotation_deg: f64,
    /// RMS reprojection error over both cameras, px.
    pub rms: f64,
}

/// A calibrated stereo pair, shaped like the CLI JSON: the first camera's fields at the top,
/// then `second` and `stereo`.
#[derive(Clone, Debug, Serialize)]
pub struct StereoResult {
    /// The first camera.
    #[serde(flatten)]
    pub first: CalibrationResult,
    /// The second camera.
    pub second: CalibrationResult,
    /// The pose of the second camera relative to the first.
    pub stereo: StereoPose,
    /// Pairs where only one image showed the board.
    pub seen_by_one_camera: Vec<RejectedView>,
}

/// One camera's detection in one shot.
#[derive(Clone, Debug)]
pub struct ShotCorners {
    /// The shot (board placement) name, shared across cameras.
    pub shot: String,
    /// The view's label for messages (image path or `camera/shot`).
    pub label: String,
    /// The corners in OpenCV's order, or why the board was rejected.
    pub corners: Result<Vec<[f64; 2]>, CornerError>,
}

/// Corner detections of one camera, ready for [`calibrate_camera_set_corners`].
#[derive(Clone, Debug)]
pub struct CameraViews {
    /// Camera name.
    pub name: String,
    /// Image size (width, height), px.
    pub size: (u32, u32),
    /// Per shot: `(shot, view label for messages, corners or why the board was rejected)`.
    pub shots: Vec<ShotCorners>,
}

/// Calibrates a stereo pair; `first[i]` and `second[i]` are the same board placement.
pub fn calibrate_stereo(
    first: &[(String, GrayImage)],
    second: &[(String, GrayImage)],
    cols: u32,
    rows: u32,
    square: f64,
) -> Result<StereoResult, CalibError> {
    if first.len() != second.len() {
        return Err(CalibError::Input(format!(
            "{} images for the first camera but {} for the second: stereo images pair up by order, give as many of each",
            first.len(),
            second.len()
        )));
    }
    let mut cams = Vec::new();
    for (name, views) in [("first", first), ("second", second)] {
        let labels: Vec<String> = views.iter().map(|(n, _)| n.clone()).collect();
        let named: Vec<(String, &GrayImage)> = views.iter().map(|(n, i)| (n.clone(), i)).collect();
        let size = check_sizes(&named)?;
        let found = detect_all(&named, cols, rows);
        let shots = labels
            .into_iter()
            .zip(found)
            .enumerate()
            .map(|(i, (label, corners))| ShotCorners {
                shot: format!("pair{:03}", i + 1),
                label,
                corners,
            })
            .collect();
        cams.push(CameraViews {
            name: name.to_string(),
            size,
            shots,
        });
    }
    let set = calibrate_camera_set_corners(&cams, cols, rows, square)?;
    let mut it = set.cameras.into_iter();
    let (a, b) = (
        it.next().expect("two cameras"),
        it.next().expect("two cameras"),
    );
    let rel = b.extrinsic * a.extrinsic.inverse();
    let stereo = StereoPose {
        r: rows_of(&rel),
        t: rel.translation.to_array(),
        baseline: rel.translation.length(),
        rotation_deg: rel.rotation.angle_between(DQuat::IDENTITY).to_degrees(),
        rms: set.rms,
    };
    Ok(StereoResult {
        first: a.calibration,
        second: b.calibration,
        stereo,
        seen_by_one_camera: set.seen_by_one_camera,
    })
}

/// Calibrates a set of cameras from images: per camera, `(shot, image)`; shots with the same name are
/// the same board placement. `world_camera` names the camera whose frame is the world; the
/// other cameras follow in map order.
pub fn calibrate_camera_set(
    views: &BTreeMap<String, Vec<(String, GrayImage)>>,
    world_camera: &str,
    cols: u32,
    rows: u32,
    square: f64,
) -> Result<CameraSetResult, CalibError> {
    if !views.contains_key(world_camera) {
        return Err(CalibError::Input(format!(
            "world camera {world_camera} has no calibration views (cameras: {})",
            views.keys().cloned().collect::<Vec<_>>().join(", ")
        )));
    }
    let order = std::iter::once(world_camera).chain(
        views
            .keys()
            .map(|k| k.as_str())
            .filter(|k| *k != world_camera),
    );
    let mut cams = Vec::new();
    for name in order {
        let shots = &views[name];
        let named: Vec<(String, &GrayImage)> = shots
            .iter()
            .map(|(s, img)| (format!("{name}/{s}"), img))
            .collect();
        let size = check_sizes(&named)?;
        let found = detect_all(&named, cols, rows);
        let shots = shots
            .iter()
            .zip(named)
            .zip(found)
            .map(|(((s, _), (label, _)), corners)| ShotCorners {
                shot: s.clone(),
                label,
                corners,
            })
            .collect();
        cams.push(CameraViews {
            name: name.to_string(),
            size,
            shots,
        });
    }
    calibrate_camera_set_corners(&cams, cols, rows, square)
}

fn rows_of(p: &Pose) -> [[f64; 3]; 3] {
    let m = p.rotation_matrix();
    [
        [m.x_axis.x, m.y_axis.x, m.z_axis.x],
        [m.x_axis.y, m.y_axis.y, m.z_axis.y],
        [m.x_axis.z, m.y_axis.z, m.z_axis.z],
    ]
}

/// Mean of rotations (sign-aligned quaternion average) and translations.
fn mean_pose(ps: &[Pose]) -> Pose {
    let q0 = ps[0].rotation;
    let mut q = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    let mut t = DVec3::ZERO;
    for p in ps {
        let r = if p.rotation.dot(q0) < 0.0 {
            -p.rotation
        } else {
            p.rotation
        };
        q += r;
        t += p.translation;
    }
    Pose::new(q.normalize(), t / ps.len() as f64)
}

/// Calibrates a set of cameras from detected corners; the first camera is the world.
pub fn calibrate_camera_set_corners(
    cams: &[CameraViews],
    cols: u32,
    rows: u32,
    square: f64,
) -> Result<CameraSetResult, CalibError> {
    if cams.is_empty() {
        return Err(CalibError::Input("no cameras given".into()));
    }
    if !(square.is_finite() && square > 0.0) {
        return Err(CalibError::BadSquare { square });
    }
    let object = board_points(cols, rows, square);
    let acc = cams.iter().map(accepted).collect::<Result<Vec<_>, _>>()?;
    // Each camera alone.
    let singles: Vec<Single> = cams
        .par_iter()
        .zip(acc.par_iter())
        .map(|(cam, a)| {
            calibrate_single(&object, &a.corners, cam.size.0, cam.size.1).ok_or_else(|| {
                CalibError::Degenerate {
                    camera: cam.name.clone(),
                }
            })
        })
        .collect::<Result<_, _>>()?;
    let shots = Shots::of(&acc);
    let pose_of = |c: usize, s: usize| -> Option<Pose> {
        acc[c]
            .shots
            .iter()
            .position(|x| *x == shots.names[s])
            .map(|i| singles[c].poses[i])
    };
    let cam_pose = place_cameras(cams, &shots, &pose_of)?;
    // Board poses in the world from the first camera that saw each shot.
    let board: Vec<Pose> = shots
        .seen_by
        .iter()
        .enumerate()
        .map(|(s, by)| cam_pose[by[0]].inverse() * pose_of(by[0], s).unwrap())
        .collect();
    let obs = observations(&acc, &shots);
    let mut st = State {
        intr: singles.iter().map(|s| s.intr).collect(),
        cam_pose,
        board,
    };
    let sol = solve(&object, &obs, &mut st, false, 200);
    let view_rms = per_view_rms(&object, &obs, &st);
    let mut cameras = calibrated_cameras(cams, &acc, &st, &sol, &view_rms, object.len());
    for (c, single) in cameras.iter_mut().zip(&singles) {
        c.calibration.views_defect = crate::coverage::view_set_defect(&single.poses);
    }
    Ok(CameraSetResult {
        world_camera: cams[0].name.clone(),
        rms: (sol.rss / sol.n_points.max(1) as f64).sqrt(),
        cameras,
        seen_by_one_camera: seen_by_one_camera(cams, &acc, &shots),
        shots_used: shots.names,
        iterations: sol.iterations,
    })
}

/// One camera's accepted views (in input order) and its rejected ones.
struct Accepted {
    shots: Vec<String>,
    labels: Vec<String>,
    corners: Vec<Vec<[f64; 2]>>,
    rejected: Vec<RejectedView>,
}

/// Splits a camera's views into accepted and rejected; fewer than [`MIN_VIEWS`] accepted is
/// an error that lists the reasons.
fn accepted(cam: &CameraViews) -> Result<Accepted, CalibError> {
    let mut a = Accepted {
        shots: vec![],
        labels: vec![],
        corners: vec![],
        rejected: vec![],
    };
    for ShotCorners {
        shot,
        label,
        corners,
    } in &cam.shots
    {
        match corners {
            Ok(c) => {
                a.shots.push(shot.clone());
                a.labels.push(label.clone());
                a.corners.push(c.clone());
            }
            Err(e) => a.rejected.push(RejectedView {
                view: label.clone(),
                reason: e.to_string(),
            }),
        }
    }
    if a.corners.len() < MIN_VIEWS {
        return Err(too_few(
            &format!("camera {}", cam.name),
            a.corners.len(),
            cam.shots.len(),
            &a.rejected,
        ));
    }
    Ok(a)
}

/// The shots that some camera accepted, in name order, and which cameras accepted each.
struct Shots {
    names: Vec<String>,
    index: BTreeMap<String, usize>,
    seen_by: Vec<Vec<usize>>,
}

impl Shots {
    fn of(acc: &[Accepted]) -> Shots {
        let names: Vec<String> = acc
            .iter()
            .flat_map(|a| a.shots.iter().cloned())
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let index = names
            .iter()
            .enumerate()
            .map(|(i, s)| (s.clone(), i))
            .collect();
        let seen_by = names
            .iter()
            .map(|s| {
                (0..acc.len())
                    .filter(|&c| acc[c].shots.iter().any(|x| x == s))
                    .collect()
            })
            .collect();
        Shots {
            names,
            index,
            seen_by,
        }
    }
}

/// T_cam_from_world of every camera: the world camera at the identity, then, round after
/// round, each camera that shares shots with placed cameras at the mean of
/// `T_cam_from_board · T_world_from_board` over those shots. A camera that is never linked is
/// an error naming the shots it saw alone. `pose_of(c, s)` is camera c's T_cam_from_board of
/// shot s from its own calibration.
fn place_cameras(
    cams: &[CameraViews],
    shots: &Shots,
    pose_of: &dyn Fn(usize, usize) -> Option<Pose>,
) -> Result<Vec<Pose>, CalibError> {
    let mut cam_pose: Vec<Option<Pose>> = vec![None; cams.len()];
    cam_pose[0] = Some(Pose::IDENTITY);
    loop {
        let mut progress = false;
        for c in 1..cams.len() {
            if cam_pose[c].is_some() {
                continue;
            }
            let mut est = Vec::new();
            for (s, by) in shots.seen_by.iter().enumerate() {
                if !by.contains(&c) {
                    continue;
                }
                if let Some(&p) = by.iter().find(|&&p| cam_pose[p].is_some()) {
                    let t_wb = cam_pose[p].unwrap().inverse() * pose_of(p, s).unwrap();
                    est.push(pose_of(c, s).unwrap() * t_wb.inverse());
                }
            }
            if !est.is_empty() {
                cam_pose[c] = Some(mean_pose(&est));
                progress = true;
            }
        }
        if !progress {
            break;
        }
    }
    if let Some(c) = cam_pose.iter().position(|p| p.is_none()) {
        let alone: Vec<String> = shots
            .seen_by
            .iter()
            .enumerate()
            .filter(|(_, by)| by.as_slice() == [c])
            .map(|(s, _)| shots.names[s].clone())
            .collect();
        return Err(CalibError::Unlinked {
            camera: cams[c].name.clone(),
            world: cams[0].name.clone(),
            alone: alone.join(", "),
        });
    }
    Ok(cam_pose.into_iter().map(|p| p.unwrap()).collect())
}

/// The solver's observations: every accepted view, camera by camera in input order.
fn observations(acc: &[Accepted], shots: &Shots) -> Vec<Observation> {
    let mut obs = Vec::new();
    for (c, a) in acc.iter().enumerate() {
        for (shot, pts) in a.shots.iter().zip(&a.corners) {
            obs.push(Observation {
                cam: c,
                board: shots.index[shot],
                pts: pts.clone(),
            });
        }
    }
    obs
}

/// The shots that only one camera accepted (with more than one camera), each with what the
/// other cameras made of it.
fn seen_by_one_camera(cams: &[CameraViews], acc: &[Accepted], shots: &Shots) -> Vec<RejectedView> {
    let mut out = Vec::new();
    for (s, by) in shots.seen_by.iter().enumerate() {
        if by.len() != 1 || cams.len() < 2 {
            continue;
        }
        let c = by[0];
        let name = &shots.names[s];
        let others: Vec<String> = (0..cams.len())
            .filter(|&o| o != c)
            .map(|o| match cams[o].shots.iter().find(|x| x.shot == *name) {
                Some(ShotCorners {
                    label,
                    corners: Err(e),
                    ..
                }) => format!("{label}: {e}"),
                Some(_) => format!("{}: not used", cams[o].name),
                None => format!("{}: no such shot", cams[o].name),
            })
            .collect();
        let label = &acc[c].labels[acc[c].shots.iter().position(|x| x == name).unwrap()];
        out.push(RejectedView {
            view: label.clone(),
            reason: format!(
                "board seen by camera {} only (used for its intrinsics, not for the extrinsics); {}",
                cams[c].name,
                others.join("; ")
            ),
        });
    }
    out
}

/// Every camera's result from the joint adjustment: intrinsics with their σ and per-view
/// fit (`view_rms` in observation order), and the extrinsic with its σ.
fn calibrated_cameras(
    cams: &[CameraViews],
    acc: &[Accepted],
    st: &State,
    sol: &Solution,
    view_rms: &[f64],
    corners_per_view: usize,
) -> Vec<CalibratedCamera> {
    let mut cameras = Vec::new();
    let mut at = 0;
    for (c, a) in acc.iter().enumerate() {
        let n = a.corners.len();
        let rms = &view_rms[at..at + n];
        at += n;
        let rss: f64 = rms.iter().map(|r| r * r * corners_per_view as f64).sum();
        let fits = a.labels.iter().cloned().zip(rms.iter().copied()).collect();
        let calibration = CalibrationResult::build(
            st.intr[c],
            &sol.intr_std[c],
            rss,
            n * corners_per_view,
            cams[c].size,
            fits,
            a.rejected.clone(),
        );
        let s = sol.cam_std[c];
        cameras.push(CalibratedCamera {
            name: cams[c].name.clone(),
            calibration,
            r: rows_of(&st.cam_pose[c]),
            t: st.cam_pose[c].translation.to_array(),
            rotation_std_deg: [s[0].to_degrees(), s[1].to_degrees(), s[2].to_degrees()],
            translation_std: [s[3], s[4], s[5]],
            extrinsic: st.cam_pose[c],
        });
    }
    cameras
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Intrinsics;

    /// Exact corners of 8 board shots seen by three cameras on an arc; `visible(c, s)` says
    /// whether camera c sees shot s. Returns the views and the true intrinsics and poses.
    fn synthetic_camera_set(
        visible: impl Fn(usize, usize) -> bool,
    ) -> (Vec<CameraViews>, [crate::Intrinsics; 3], [Pose; 3]) {
        let object = board_points(9, 6, 10.0);
        let truth_k = [
            Intrinsics {
                fx: 1200.0,
                fy: 1198.0,
                cx: 640.0,
                cy: 360.0,
                dist: [-0.12, 0.05, 0.0005, -0.0003, 0.0],
            },
            Intrinsics {
                fx: 1150.0,
                fy: 1152.0,
                cx: 630.0,
                cy: 370.0,
                dist: [-0.1, 0.03, 0.0, 0.0, 0.0],
            },
            Intrinsics {
                fx: 1250.0,
                fy: 1249.0,
                cx: 650.0,
                cy: 355.0,
                dist: [-0.08, 0.02, 0.0, 0.0001, 0.0],
            },
        ];
        let truth_pose = [
            Pose::IDENTITY,
            Pose::new(DQuat::from_rotation_y(-0.35), DVec3::new(120.0, 0.0, 20.0)),
            Pose::new(DQuat::from_rotation_y(-0.7), DVec3::new(230.0, 5.0, 80.0)),
        ];
        let boards: Vec<Pose> = (0..8)
            .map(|s| {
                let a = s as f64;
                Pose::new(
                    DQuat::from_euler(
                        glam::EulerRot::XYZ,
                        0.3 * (a * 1.1).sin(),
                        0.25 + 0.1 * (a * 0.9).cos(),
                        0.15 * a,
                    ),
                    DVec3::new(-20.0 + 4.0 * a, -30.0, 420.0 + 10.0 * a),
                )
            })
            .collect();
        let mut cams = Vec::new();
        for c in 0..3 {
            let shots = (0..8)
                .filter(|&s| visible(c, s))
                .map(|s| {
                    let pts = object
                        .iter()
                        .map(|x| {
                            truth_k[c].project(
                                truth_pose[c].transform_point(boards[s].transform_point(*x)),
                            )
                        })
                        .collect();
                    ShotCorners {
                        shot: format!("shot{s}"),
                        label: format!("cam{c}/shot{s}"),
                        corners: Ok(pts),
                    }
                })
                .collect();
            cams.push(CameraViews {
                name: format!("cam{c}"),
                size: (1280, 720),
                shots,
            });
        }
        (cams, truth_k, truth_pose)
    }

    /// Three cameras on an arc, 8 shots; camera 2 sees only the shots camera 1 sees, so it is
    /// placed through camera 1. Exact corners: the cameras must come back exactly.
    #[test]
    fn recovers_three_cameras_through_a_chain() {
        let (cams, truth_k, truth_pose) =
            synthetic_camera_set(|c, s| if c == 0 { s < 5 } else { s >= 3 });
        let r = calibrate_camera_set_corners(&cams, 9, 6, 10.0).unwrap();
        assert!(r.rms < 1e-6, "rms {}", r.rms);
        assert_eq!(r.shots_used.len(), 8);
        for c in 0..3 {
            let got = &r.cameras[c];
            let want = truth_k[c];
            assert!(
                (got.calibration.fx - want.fx).abs() < 1e-4
                    && (got.calibration.cy - want.cy).abs() < 1e-4
            );
            assert!((got.extrinsic.translation - truth_pose[c].translation).length() < 1e-4);
            assert!(got.extrinsic.rotation.angle_between(truth_pose[c].rotation) < 1e-8);
            let cam = got.to_camera();
            assert_eq!((cam.width, cam.height), (1280, 720));
        }
        // shot0..2 only camera 0 saw; shot5..7 only cameras 1 and 2.
        let alone: Vec<&str> = r
            .seen_by_one_camera
            .iter()
            .map(|v| v.view.as_str())
            .collect();
        assert_eq!(alone, ["cam0/shot0", "cam0/shot1", "cam0/shot2"]);
    }

    /// A camera that shares no shot with the others cannot be placed: the error names it, the
    /// shots it saw alone, and what to add.
    #[test]
    fn a_camera_sharing_no_shot_is_named() {
        let (cams, _, _) = synthetic_camera_set(|c, s| if c == 2 { s >= 4 } else { s < 4 });
        let e = calibrate_camera_set_corners(&cams, 9, 6, 10.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("camera cam2")
                && e.contains("shot4, shot5, shot6, shot7")
                && e.contains("add"),
            "{e}"
        );
    }
}
