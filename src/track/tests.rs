//! Tracking on a small synthetic scene: an asymmetric arch of boxes seen by three pinhole
//! cameras, its masks rendered by the CPU rasteriser's coverage rule at a known pose.

use glam::{DQuat, DVec2, DVec3};
use jawkit_geometry::{Camera, Mesh, Pose, max_vertex_distance};
use jawkit_render::cpu::{Rect, triangle_spans, triangle_vertices};
use jawkit_render::{CpuRasteriser, Mask, project_mesh};

use crate::gaps::{Gap, GapRule};
use crate::tracker::{fill_hidden_pair, start_from};
use crate::*;

/// Seven boxes of different sizes along a curved arch (mm); the top faces of the three front
/// boxes are the boundary of interest.
fn arch() -> Mesh {
    let mut mesh = Mesh::default();
    for k in 0..7 {
        let a = (k as f64 - 3.0) * 0.35;
        let centre = DVec3::new(22.0 * a.sin(), 14.0 * a.cos(), 0.0);
        let half = DVec3::new(3.0 + 0.4 * k as f64, 2.5, 4.0 + (k % 3) as f64);
        add_box(&mut mesh, centre, half, (2..5).contains(&k));
    }
    mesh
}

fn add_box(mesh: &mut Mesh, c: DVec3, h: DVec3, boi_top: bool) {
    let base = mesh.positions.len() as u32;
    for i in 0..8 {
        let s = |b: u32| if i & b != 0 { 1.0 } else { -1.0 };
        mesh.positions
            .push(c + DVec3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z));
    }
    // Faces as quads of corner bits; the +z face (bits 4) is the top.
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    for (f, q) in quads.iter().enumerate() {
        for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
            mesh.triangles.push(tri.map(|v| base + v));
            mesh.boi.push(boi_top && f == 1);
        }
    }
}

fn cameras() -> Vec<TrackCamera> {
    [(-90.0, 0.0), (0.0, 40.0), (90.0, -10.0)]
        .iter()
        .enumerate()
        .map(|(i, &(x, z))| {
            let eye = DVec3::new(x, -160.0, z);
            let extrinsic = Camera::look_at(eye, DVec3::new(0.0, 10.0, 0.0), DVec3::Z);
            TrackCamera::new(
                format!("cam{i}"),
                Camera::pinhole(320, 240, 520.0, 520.0, 159.5, 119.5, extrinsic),
            )
        })
        .collect()
}

fn truth() -> Pose {
    Pose::new(
        DQuat::from_rotation_z(0.15) * DQuat::from_rotation_x(-0.1),
        DVec3::new(1.0, -2.0, 3.0),
    )
}

/// The model's exact silhouette in a camera.
fn render_mask(mesh: &Mesh, pose: &Pose, cam: &Camera) -> Mask {
    let pm = project_mesh(mesh, pose, cam);
    let (w, h) = (cam.width, cam.height);
    let mut data = vec![0u8; (w * h) as usize];
    for t in 0..pm.triangles.len() {
        triangle_spans(
            triangle_vertices(&pm, t),
            Rect::full(w, h),
            |row, x0, x1| {
                data[(row * w + x0) as usize..=(row * w + x1) as usize].fill(255);
            },
        );
    }
    Mask {
        width: w,
        height: h,
        data,
    }
}

fn perturbed() -> Pose {
    let centre = truth().transform_point(JawModel::new("lower", arch()).centroid);
    euler::perturb(&truth(), centre, &[0.02, -0.015, 0.01, 0.6, -0.5, 0.4])
}

fn tracker(mode: Mode) -> Tracker {
    let params = Params {
        mode,
        ..Params::default()
    };
    Tracker::new(cameras(), params, Box::new(CpuRasteriser::new()))
}

fn masks_at(pose: &Pose) -> Vec<Mask> {
    let mesh = arch();
    cameras()
        .iter()
        .map(|c| render_mask(&mesh, pose, &c.camera))
        .collect()
}

#[test]
fn fast_mode_recovers_a_perturbed_pose() {
    let jaw = JawModel::new("lower", arch());
    let masks = masks_at(&truth());
    let refs: Vec<Option<&Mask>> = masks.iter().map(Some).collect();
    let start = perturbed();
    assert!(max_vertex_distance(&jaw.mesh, &start, &truth()) > 1.0);
    let f = tracker(Mode::Fast)
        .track_frame(&jaw, &refs, &[], None, &Start::initial(start))
        .unwrap();
    let err = max_vertex_distance(&jaw.mesh, &f.pose, &truth());
    // About half a pixel (0.3 mm/px here): the binary masks' staircase limits the smooth term.
    assert!(
        err < 0.25,
        "fast mode ends {err:.4} mm from the truth: {f:?}"
    );
    assert_eq!(f.flag, Flag::Ok);
    assert!(f.area_error_pct < 0.5, "{f:?}");
    assert_eq!(f.cameras, ["cam0", "cam1", "cam2"]);
}

#[test]
fn paper_mode_recovers_a_perturbed_pose() {
    let jaw = JawModel::new("lower", arch());
    let masks = masks_at(&truth());
    let refs: Vec<Option<&Mask>> = masks.iter().map(Some).collect();
    let f = tracker(Mode::Paper)
        .track_frame(&jaw, &refs, &[], None, &Start::initial(perturbed()))
        .unwrap();
    let err = max_vertex_distance(&jaw.mesh, &f.pose, &truth());
    // The pixel counts are flat over sub-pixel moves: the paper's optimiser stops on a plateau
    // within about two pixels (0.3 mm/px here) of a start more than 1 mm off.
    assert!(
        err < 0.75,
        "paper mode ends {err:.4} mm from the truth: {f:?}"
    );
    let start = tracker(Mode::Paper)
        .evaluator(&jaw, &refs)
        .unwrap()
        .energy(&perturbed())
        .unwrap();
    assert!(f.energy < 0.2 * start.energy, "{f:?} from {start:?}");
    assert!(
        f.evaluations > 729,
        "dense sampling alone is 728 evaluations: {f:?}"
    );
    assert!(f.area_error_pct < 1.0, "{f:?}");
}

#[test]
fn a_camera_without_a_mask_is_left_out_and_no_mask_skips() {
    let jaw = JawModel::new("lower", arch());
    let masks = masks_at(&truth());
    let refs = vec![Some(&masks[0]), None, Some(&masks[2])];
    let t = tracker(Mode::Fast);
    let f = t
        .track_frame(&jaw, &refs, &[], None, &Start::initial(perturbed()))
        .unwrap();
    assert_eq!(f.cameras, ["cam0", "cam2"]);
    assert!(
        max_vertex_distance(&jaw.mesh, &f.pose, &truth()) < 0.3,
        "{f:?}"
    );
    let none = t
        .track_frame(
            &jaw,
            &[None, None, None],
            &[],
            None,
            &Start::initial(perturbed()),
        )
        .unwrap();
    assert_eq!(none.flag, Flag::Skipped);
    assert!(none.cameras.is_empty() && none.energy.is_nan());
    // A mask of the wrong size names the camera.
    let small = Mask {
        width: 10,
        height: 10,
        data: vec![0; 100],
    };
    let err = t
        .track_frame(
            &jaw,
            &[Some(&masks[0]), Some(&small), None],
            &[],
            None,
            &Start::initial(truth()),
        )
        .unwrap_err();
    assert!(err.to_string().contains("cam1"), "{err}");
}

#[test]
fn lost_tracking_is_flagged_and_reinitialised() {
    let jaw = JawModel::new("lower", arch());
    let masks = masks_at(&truth());
    let refs: Vec<Option<&Mask>> = masks.iter().map(Some).collect();
    // A wild velocity puts the prediction 3 mm off; one short step cannot recover from there
    // (and no second pass follows it), but the restart from the previous pose can.
    let mut t = tracker(Mode::Fast);
    t.params.fast.max_iterations = 2;
    t.params.fast.max_step_mm = 0.4;
    t.params.fast.refine = None;
    let previous = euler::perturb(&truth(), DVec3::ZERO, &[0.0, 0.0, 0.0, 0.1, 0.0, 0.0]);
    let before = euler::perturb(&previous, DVec3::ZERO, &[0.0, 0.0, 0.0, -3.0, 0.0, 0.0]);
    let start = Start {
        previous,
        before: Some(before),
        motion: Start::step_motion(&previous, Some(&before)),
        reference_area_error_pct: Some(0.3),
        lost_fit: None,
        reference_mask_px: None,
    };
    let f = t.track_frame(&jaw, &refs, &[], None, &start).unwrap();
    assert_eq!(f.flag, Flag::Reinitialised, "{f:?}");
    // The jaw teleported 15 mm: no plausible pose explains the masks.
    let far = euler::perturb(&truth(), DVec3::ZERO, &[0.0, 0.0, 0.0, 15.0, 0.0, 0.0]);
    let far_masks = masks_at(&far);
    let refs: Vec<Option<&Mask>> = far_masks.iter().map(Some).collect();
    let start = Start {
        previous: truth(),
        before: Some(truth()),
        motion: Some(Pose::IDENTITY),
        reference_area_error_pct: Some(0.3),
        lost_fit: None,
        reference_mask_px: None,
    };
    let f = tracker(Mode::Fast)
        .track_frame(&jaw, &refs, &[], None, &start)
        .unwrap();
    assert_eq!(f.flag, Flag::Lost, "{f:?}");
}

#[test]
fn a_sequence_follows_a_moving_jaw() {
    let jaw = JawModel::new("lower", arch());
    let poses: Vec<Pose> = (0..5)
        .map(|k| {
            euler::perturb(
                &truth(),
                DVec3::ZERO,
                &[0.0, 0.0, 0.01 * k as f64, 0.3 * k as f64, 0.0, 0.0],
            )
        })
        .collect();
    let masks: Vec<Vec<Mask>> = poses.iter().map(masks_at).collect();
    let frames: Vec<Vec<Option<&Mask>>> =
        masks.iter().map(|m| m.iter().map(Some).collect()).collect();
    let out = tracker(Mode::Fast)
        .track_sequence(&jaw, &frames, &[], poses[0])
        .unwrap();
    for (k, f) in out.iter().enumerate() {
        assert_eq!(f.flag, Flag::Ok, "frame {k}");
        assert!(
            max_vertex_distance(&jaw.mesh, &f.pose, &poses[k]) < 0.25,
            "frame {k}: {f:?}"
        );
    }
}

fn clicks(pose: &Pose, vertices: &[u32], noise: f64) -> Vec<InitClick> {
    let mesh = arch();
    let cams = cameras();
    vertices
        .iter()
        .enumerate()
        .map(|(i, &v)| InitClick {
            vertex: v,
            pixels: cams
                .iter()
                .map(|c| {
                    let px = c
                        .camera
                        .project(pose.transform_point(mesh.positions[v as usize]))
                        .unwrap();
                    let d = DVec2::new((i as f64 * 1.7).sin(), (i as f64 * 2.3).cos()) * noise;
                    (c.name.clone(), [px.x + d.x, px.y + d.y])
                })
                .collect(),
        })
        .collect()
}

#[test]
fn initial_pose_from_clicks() {
    let mesh = arch();
    let vertices = [0, 13, 29, 44, 55];
    let pose = initial_pose(
        &mesh,
        "lower",
        &clicks(&truth(), &vertices, 0.3),
        &cameras(),
    )
    .unwrap();
    let err = max_vertex_distance(&mesh, &pose, &truth());
    assert!(err < 0.5, "clicked pose {err:.3} mm from the truth");
    let exact = initial_pose(
        &mesh,
        "lower",
        &clicks(&truth(), &vertices, 0.0),
        &cameras(),
    )
    .unwrap();
    assert!(max_vertex_distance(&mesh, &exact, &truth()) < 1e-6);
}

#[test]
fn clicks_that_do_not_triangulate_are_named() {
    let mesh = arch();
    let cams = cameras();
    let mut c = clicks(&truth(), &[0, 13, 29, 44], 0.0);
    c[1].pixels.truncate(1);
    let err = initial_pose(&mesh, "lower", &c, &cams)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("click 1") && err.contains("cam0") && err.contains("2 or more"),
        "{err}"
    );
    let mut c = clicks(&truth(), &[0, 13, 29, 44], 0.0);
    c[2].pixels[1].1[0] += 60.0;
    let err = initial_pose(&mesh, "lower", &c, &cams)
        .unwrap_err()
        .to_string();
    assert!(err.contains("click 2") && err.contains("cam1"), "{err}");
    let mut c = clicks(&truth(), &[0, 13, 29, 44], 0.0);
    c[3].pixels[0].0 = "camX".into();
    let err = initial_pose(&mesh, "lower", &c, &cams)
        .unwrap_err()
        .to_string();
    assert!(err.contains("camX"), "{err}");
    let c = clicks(&truth(), &[0, 13], 0.0);
    assert!(initial_pose(&mesh, "lower", &c, &cams).is_err());
    let mut c = clicks(&truth(), &[0, 13, 29], 0.0);
    c[0].vertex = 10_000;
    let err = initial_pose(&mesh, "lower", &c, &cams)
        .unwrap_err()
        .to_string();
    assert!(err.contains("vertex 10000"), "{err}");
}

/// The arch moved by `dz` along z: a second "jaw" in a shared scan frame.
fn shifted_arch(dz: f64) -> Mesh {
    let mut m = arch();
    m.positions.iter_mut().for_each(|p| p.z += dz);
    m
}

#[test]
fn occlusal_axis_is_the_flat_direction_towards_the_upper() {
    // Two flat slabs (thin along z), the "upper" one above: the axis is +z.
    let slab = |z: f64| {
        let mut m = Mesh::default();
        add_box(
            &mut m,
            DVec3::new(0.0, 0.0, z),
            DVec3::new(20.0, 15.0, 1.0),
            false,
        );
        m
    };
    let axis = occlusal_axis(&slab(3.0), &slab(-3.0)).unwrap();
    assert!((axis - DVec3::Z).length() < 1e-9, "{axis}");
    let axis = occlusal_axis(&slab(-3.0), &slab(3.0)).unwrap();
    assert!((axis + DVec3::Z).length() < 1e-9, "{axis}");
    assert!(occlusal_axis(&Mesh::default(), &slab(0.0)).is_none());
    let [u, l] = JawModel::pair(slab(3.0), slab(-3.0));
    assert!((u.lip_side.unwrap() - DVec3::Z).length() < 1e-9);
    assert!((l.lip_side.unwrap() + DVec3::Z).length() < 1e-9);
    assert_eq!((u.name.as_str(), l.name.as_str()), ("upper", "lower"));
}

#[test]
fn depth_buffer_holds_the_front_surface_depth() {
    // A box 10 mm deep straight ahead of a camera at the origin looking along +z.
    let mut m = Mesh::default();
    add_box(
        &mut m,
        DVec3::new(0.0, 0.0, 100.0),
        DVec3::new(10.0, 10.0, 5.0),
        false,
    );
    let cam = Camera::pinhole(64, 48, 100.0, 100.0, 31.5, 23.5, Pose::IDENTITY);
    let d = fast::DepthBuffer::new(&m, &Pose::IDENTITY, &cam, Rect::full(64, 48));
    // At the centre the front face (z = 95) is seen; its triangles' mean depth is 95.
    assert!((d.at(DVec2::new(31.5, 23.5)) - 95.0).abs() < 1e-4);
    assert!(d.at(DVec2::new(1.0, 1.0)).is_infinite());
    assert!(d.at(DVec2::new(-5.0, 1.0)).is_infinite());
}

#[test]
fn a_jaw_without_mask_pixels_is_hidden_and_held() {
    let jaw = JawModel::new("upper", arch());
    let empty = Mask {
        width: 320,
        height: 240,
        data: vec![0; 320 * 240],
    };
    let mut t = tracker(Mode::Fast);
    t.params.lost.min_mask_px = 10;
    let start = Start::initial(perturbed());
    let f = t
        .track_frame(&jaw, &[Some(&empty), Some(&empty), None], &[], None, &start)
        .unwrap();
    assert_eq!(f.flag, Flag::Hidden);
    assert_eq!(f.pose, perturbed());
    assert!(!f.flag.is_tracked());
}

#[test]
fn the_motion_prior_holds_a_jaw_the_masks_do_not_see_and_yields_to_one_they_do() {
    let jaw = JawModel::new("lower", arch());
    let mut t = tracker(Mode::Fast);
    t.params.fast.prior_weight = 2.0;
    t.params.fast.paper_safeguard = false;
    // Empty masks: only the prior speaks, and it keeps the start.
    let empty = Mask {
        width: 320,
        height: 240,
        data: vec![0; 320 * 240],
    };
    let eval = t.evaluator(&jaw, &[Some(&empty); 3]).unwrap();
    let views = fast::prepare(&eval, &[], None, &t.params.fast);
    let o = fast::optimise(&eval, &views, &perturbed(), &t.params.fast).unwrap();
    assert!(max_vertex_distance(&jaw.mesh, &o.pose, &perturbed()) < 1e-6);
    let start = Start::initial(perturbed());
    // Full masks: the data term wins against the prior.
    let masks = masks_at(&truth());
    let refs: Vec<Option<&Mask>> = masks.iter().map(Some).collect();
    let f = t.track_frame(&jaw, &refs, &[], None, &start).unwrap();
    let err = max_vertex_distance(&jaw.mesh, &f.pose, &truth());
    assert!(err < 0.3, "{err} mm from the truth with the prior");
}

/// Two arches, one 6 mm above the other, at [`truth`]; each jaw's masks are what is in front
/// of the other.
fn two_jaws_hiding_each_other() -> ([JawModel; 2], [Vec<Mask>; 2]) {
    let upper = JawModel::new("upper", shifted_arch(6.0));
    let lower = JawModel::new("lower", arch());
    let pose = truth();
    let mut masks: [Vec<Mask>; 2] = [Vec::new(), Vec::new()];
    for c in &cameras() {
        let [u, l] = [&upper, &lower].map(|j| render_mask(&j.mesh, &pose, &c.camera));
        let du = fast::DepthBuffer::new(&upper.mesh, &pose, &c.camera, Rect::full(320, 240));
        let dl = fast::DepthBuffer::new(&lower.mesh, &pose, &c.camera, Rect::full(320, 240));
        let front = |upper_wins: bool, m: &Mask| {
            let mut m = m.clone();
            for y in 0..240u32 {
                for x in 0..320u32 {
                    let p = DVec2::new(f64::from(x), f64::from(y));
                    let (a, b) = (du.at(p), dl.at(p));
                    if (upper_wins && b < a) || (!upper_wins && a < b) {
                        m.data[(y * 320 + x) as usize] = 0;
                    }
                }
            }
            m
        };
        masks[0].push(front(true, &u));
        masks[1].push(front(false, &l));
    }
    ([upper, lower], masks)
}

/// A caller that steps a pair frame by frame (the tracking bench takes turns between modes)
/// gets what [`Tracker::track_pair`] gives: the same starts, masks and fill.
#[test]
fn stepping_a_pair_by_its_starts_and_fill_is_track_pair() {
    let ([upper, lower], masks) = two_jaws_hiding_each_other();
    // Frames 0, 1 and 3 see both jaws; frame 2 has no mask of the lower (filled).
    let frames: [Vec<Vec<Option<&Mask>>>; 2] = [0, 1].map(|j| {
        (0..4)
            .map(|k| {
                masks[j]
                    .iter()
                    .map(|m| (j == 0 || k != 2).then_some(m))
                    .collect()
            })
            .collect()
    });
    let pair = Pair {
        jaws: [&upper, &lower],
        frames: [&frames[0], &frames[1]],
        initial: [perturbed(), perturbed()],
        backwards: false,
    };
    let t = tracker(Mode::Fast);
    let whole = t.track_pair(&pair, 1).unwrap();
    let mut done: [Vec<JawFrame>; 2] = [Vec::new(), Vec::new()];
    for k in 0..4 {
        let f = t
            .track_pair_frame(pair.jaws, pair.masks(k), &pair.starts(&done), 1)
            .unwrap();
        for (j, f) in f.into_iter().enumerate() {
            done[j].push(f);
        }
    }
    pair.fill(&mut done);
    assert_eq!(
        done[1][2].flag,
        Flag::Skipped,
        "the lower jaw has no mask in frame 2"
    );
    for j in 0..2 {
        for k in 0..4 {
            assert_eq!(done[j][k].pose, whole[j][k].pose, "jaw {j}, frame {k}");
            assert_eq!(done[j][k].flag, whole[j][k].flag, "jaw {j}, frame {k}");
        }
    }
}

#[test]
fn track_pair_tracks_two_jaws_that_hide_each_other() {
    let ([upper, lower], masks) = two_jaws_hiding_each_other();
    let pose = truth();
    let frames: [Vec<Vec<Option<&Mask>>>; 2] =
        [0, 1].map(|j| vec![masks[j].iter().map(Some).collect()]);
    let pair = Pair {
        jaws: [&upper, &lower],
        frames: [&frames[0], &frames[1]],
        initial: [perturbed(), perturbed()],
        backwards: false,
    };
    let out = tracker(Mode::Fast).track_pair(&pair, 2).unwrap();
    for (j, jaw) in [&upper, &lower].iter().enumerate() {
        let err = max_vertex_distance(&jaw.mesh, &out[j][0].pose, &pose);
        assert!(
            err < 0.35,
            "{} jaw ends {err:.3} mm from the truth",
            jaw.name
        );
        assert!(out[j][0].iterations > 0);
    }
}

#[test]
fn untracked_frames_are_interpolated_between_tracked_neighbours() {
    let jaw = JawModel::new("upper", arch());
    let frame = |pose: Pose, flag: Flag| JawFrame {
        pose,
        energy: 0.0,
        area_error_pct: 0.0,
        iterations: 0,
        evaluations: 0,
        flag,
        cameras: Vec::new(),
        mask_px: 1000,
        curvature: f64::NAN,
        seed: Seed {
            pose,
            area_error_pct: 0.0,
            energy: 1.0,
        },
    };
    let c = jaw.centroid;
    // Rotation by 0.2 rad about z through the centroid, plus 4 mm along x, over 4 frames.
    let end = {
        let r = DQuat::from_rotation_z(0.2);
        Pose::new(r, c - r * c + DVec3::new(4.0, 0.0, 0.0))
    };
    let mut frames = vec![frame(Pose::IDENTITY, Flag::Ok)];
    frames.extend((0..3).map(|_| frame(Pose::IDENTITY, Flag::Hidden)));
    frames[3].flag = Flag::Lost; // a lost frame between: interpolated too, flag kept
    frames.push(frame(end, Flag::Ok));
    frames.push(frame(end, Flag::Hidden));
    let mut other = frames.clone();
    let linear = GapRule {
        upper: Gap::Linear,
        lower: Gap::Linear,
        bite_below_px: 0,
        ..GapRule::default()
    };
    fill_hidden_pair([&mut frames, &mut other], [&jaw, &jaw], &linear);
    let r = DQuat::from_rotation_z(0.1);
    let half = Pose::new(r, c - r * c + DVec3::new(2.0, 0.0, 0.0));
    assert!(max_vertex_distance(&jaw.mesh, &frames[2].pose, &half) < 1e-9);
    assert_eq!(frames[2].flag, Flag::Hidden);
    let r = DQuat::from_rotation_z(0.15);
    let three_quarters = Pose::new(r, c - r * c + DVec3::new(3.0, 0.0, 0.0));
    assert!(max_vertex_distance(&jaw.mesh, &frames[3].pose, &three_quarters) < 1e-9);
    assert_eq!(frames[3].flag, Flag::Lost);
    // After the last tracked frame: held.
    assert_eq!(frames[5].pose, end);
}

#[test]
fn flags_parse_back() {
    for f in Flag::ALL {
        assert_eq!(Flag::parse(f.as_str()).unwrap(), f);
    }
    assert!(Flag::parse("odd").is_err());
}

#[test]
fn a_frame_is_occluded_when_lips_hide_most_of_a_jaws_clean_silhouette() {
    let upper = JawModel::new("upper", shifted_arch(6.0));
    let lower = JawModel::new("lower", arch());
    let pose = truth();
    let t = tracker(Mode::Fast);
    let full: [Vec<Mask>; 2] = [&upper, &lower].map(|j| {
        cameras()
            .iter()
            .map(|c| render_mask(&j.mesh, &pose, &c.camera))
            .collect()
    });
    fn refs(m: &[Mask]) -> Vec<Option<&Mask>> {
        m.iter().map(Some).collect()
    }
    let (u, l) = (refs(&full[0]), refs(&full[1]));
    // Masks that hold every pixel of each jaw: the clean silhouettes are all visible, although
    // each jaw hides part of the other (which the projected model alone would count).
    let f = measure::floor_frame(&t, [&upper, &lower], [&u, &l], [pose, pose]).unwrap();
    assert_eq!(f.visible_fraction, [1.0, 1.0]);
    assert!(!f.occluded);
    // A lip over all but the top fifth of the lower jaw's mask in every camera.
    let lipped: Vec<Mask> = full[1]
        .iter()
        .map(|m| {
            let rows: Vec<usize> = (0..m.height as usize)
                .filter(|&y| {
                    m.data[y * m.width as usize..][..m.width as usize]
                        .iter()
                        .any(|&b| b != 0)
                })
                .collect();
            let cut = rows[0] + (rows[rows.len() - 1] - rows[0]) / 5;
            let mut m = m.clone();
            m.data[cut * m.width as usize..].fill(0);
            m
        })
        .collect();
    let l = refs(&lipped);
    let f = measure::floor_frame(&t, [&upper, &lower], [&u, &l], [pose, pose]).unwrap();
    assert!(
        f.visible_fraction[1] < measure::OCCLUDED_VISIBLE_FRACTION,
        "{:?}",
        f.visible_fraction
    );
    assert_eq!(f.visible_fraction[0], 1.0);
    assert!(f.occluded);
}

#[test]
fn the_click_tolerance_grows_with_the_image() {
    use crate::init::click_tolerance_px;
    assert_eq!(click_tolerance_px(320), 8.0);
    assert_eq!(click_tolerance_px(640), 8.0);
    assert_eq!(click_tolerance_px(1280), 16.0);
    assert_eq!(click_tolerance_px(1920), 24.0);
}

/// A frame of `pose` with `mask_px` pixels and `flag`, for the start tests.
fn done_frame(pose: Pose, flag: Flag, mask_px: u64) -> JawFrame {
    JawFrame {
        pose,
        energy: 0.0,
        area_error_pct: 1.0,
        iterations: 0,
        evaluations: 0,
        flag,
        cameras: Vec::new(),
        mask_px,
        curvature: f64::NAN,
        seed: Seed {
            pose,
            area_error_pct: 1.0,
            energy: 1.0,
        },
    }
}

#[test]
fn a_start_carries_the_last_lost_fit_and_the_largest_recent_mask() {
    let a = Pose::new(DQuat::IDENTITY, DVec3::new(1.0, 0.0, 0.0));
    let b = Pose::new(DQuat::IDENTITY, DVec3::new(2.0, 0.0, 0.0));
    let lost = Pose::new(DQuat::IDENTITY, DVec3::new(9.0, 0.0, 0.0));
    let mut done = vec![
        done_frame(a, Flag::Ok, 4000),
        done_frame(b, Flag::Ok, 1000),
        done_frame(lost, Flag::Lost, 9000),
    ];
    done[0].area_error_pct = 4.0;
    let s = start_from(&done, Pose::IDENTITY);
    assert_eq!(s.previous, b, "lost frames seed no previous pose");
    // The reference is the recent tracked frames at their best (lower quartile), not 4 %.
    assert_eq!(s.reference_area_error_pct, Some(1.0));
    assert_eq!(s.lost_fit, Some(lost));
    // The largest of the tracked frames' masks: the lost frame's does not count.
    assert_eq!(s.reference_mask_px, Some(4000.0));
    done.push(done_frame(b, Flag::Hidden, 0));
    assert_eq!(start_from(&done, Pose::IDENTITY).lost_fit, None);
    assert_eq!(Start::initial(a).reference_mask_px, None);
}

#[test]
fn a_sliver_of_the_recent_mask_is_hidden_and_held() {
    let jaw = JawModel::new("lower", arch());
    let masks = masks_at(&truth());
    let refs: Vec<Option<&Mask>> = masks.iter().map(Some).collect();
    let px: u64 = masks.iter().map(Mask::count).sum();
    let t = tracker(Mode::Fast);
    let mut start = Start::initial(perturbed());
    // Against a typical mask 20 times larger, this one is a sliver: hidden, held.
    start.reference_mask_px = Some(px as f64 * 20.0);
    let f = t.track_frame(&jaw, &refs, &[], None, &start).unwrap();
    assert_eq!(f.flag, Flag::Hidden);
    assert_eq!(f.pose, perturbed());
    // Against one of its own size, it is tracked.
    start.reference_mask_px = Some(px as f64);
    let f = t.track_frame(&jaw, &refs, &[], None, &start).unwrap();
    assert!(f.flag.is_tracked(), "{f:?}");
}

#[test]
fn a_lost_fit_near_the_jaw_re_initialises_where_the_ring_cannot() {
    let jaw = JawModel::new("lower", arch());
    // The jaw moved 12 mm while hidden: beyond the ring around the last tracked pose.
    let moved = euler::perturb(&truth(), DVec3::ZERO, &[0.0, 0.0, 0.0, 12.0, 0.0, 0.0]);
    let masks = masks_at(&moved);
    let refs: Vec<Option<&Mask>> = masks.iter().map(Some).collect();
    let lost_fit = euler::perturb(&moved, DVec3::ZERO, &[0.0, 0.0, 0.0, -0.4, 0.2, 0.0]);
    let mut start = Start {
        previous: truth(),
        before: None,
        motion: None,
        reference_area_error_pct: Some(0.3),
        lost_fit: None,
        reference_mask_px: None,
    };
    // Short steps: no start walks more than about 2 mm. Without the centroid start (off by
    // default), only the lost fit reaches the jaw.
    let mut t = tracker(Mode::Fast);
    t.params.fast.max_iterations = 5;
    t.params.fast.max_step_mm = 0.4;
    assert_eq!(
        t.track_frame(&jaw, &refs, &[], None, &start).unwrap().flag,
        Flag::Lost
    );
    start.lost_fit = Some(lost_fit);
    let f = t.track_frame(&jaw, &refs, &[], None, &start).unwrap();
    assert_eq!(f.flag, Flag::Reinitialised, "{f:?}");
    assert!(
        max_vertex_distance(&jaw.mesh, &f.pose, &moved) < 0.3,
        "{f:?}"
    );
    // No lost fit, but the centroid start: it reaches the jaw too.
    start.lost_fit = None;
    t.params.lost.centroid_start = true;
    let f = t.track_frame(&jaw, &refs, &[], None, &start).unwrap();
    assert_eq!(f.flag, Flag::Reinitialised, "{f:?}");
    assert!(
        max_vertex_distance(&jaw.mesh, &f.pose, &moved) < 0.3,
        "{f:?}"
    );
}

#[test]
fn the_centroid_start_recovers_a_translation_and_keeps_the_rotation() {
    let jaw = JawModel::new("lower", arch());
    let cams = cameras();
    let last = truth();
    let moved = euler::perturb(&last, DVec3::ZERO, &[0.0, 0.0, 0.0, 6.0, -3.0, -8.0]);
    let masks = masks_at(&moved);
    let views: Vec<(&Camera, &Mask)> = cams.iter().map(|c| &c.camera).zip(&masks).collect();
    let got = crate::reacquire::centroid_start(&jaw, &views, &last).unwrap();
    assert_eq!(got.rotation, last.rotation);
    // A translation moves the silhouettes almost rigidly: within a fraction of a mm of 10.4.
    let err = (got.translation - moved.translation).length();
    assert!(err < 0.5, "{err} mm from the truth");
    assert!(crate::reacquire::centroid_start(&jaw, &views[..1], &last).is_none());
}

#[test]
fn the_curvature_falls_when_the_masks_show_only_a_sliver() {
    let jaw = JawModel::new("lower", arch());
    let t = tracker(Mode::Fast);
    let start = Start::initial(truth());
    let full = masks_at(&truth());
    let refs: Vec<Option<&Mask>> = full.iter().map(Some).collect();
    let whole = t.track_frame(&jaw, &refs, &[], None, &start).unwrap();
    // Keep the mask's top rows only (a few pixels of each camera's silhouette, as the lips
    // leave them): far less of the jaw's motion is pinned down (here about a tenth).
    let sliver: Vec<Mask> = full
        .iter()
        .map(|m| {
            let top = (0..m.height)
                .find(|&y| (0..m.width).any(|x| m.data[(y * m.width + x) as usize] != 0))
                .unwrap();
            let mut s = m.clone();
            for (i, p) in s.data.iter_mut().enumerate() {
                if i as u32 / m.width > top + 3 {
                    *p = 0;
                }
            }
            s
        })
        .collect();
    let refs: Vec<Option<&Mask>> = sliver.iter().map(Some).collect();
    let mut few = tracker(Mode::Fast);
    few.params.lost.min_mask_px = 0;
    few.params.lost.min_mask_fraction = 0.0;
    let thin = few.track_frame(&jaw, &refs, &[], None, &start).unwrap();
    assert!(whole.curvature.is_finite() && thin.curvature.is_finite());
    assert!(
        thin.curvature < 0.2 * whole.curvature,
        "sliver {} against whole {}",
        thin.curvature,
        whole.curvature
    );
    // The paper's optimiser has no curvature to give.
    let paper = tracker(Mode::Paper);
    let refs: Vec<Option<&Mask>> = full.iter().map(Some).collect();
    assert!(
        paper
            .track_frame(&jaw, &refs, &[], None, &start)
            .unwrap()
            .curvature
            .is_nan()
    );
}

#[test]
fn undetermined_fits_are_the_tracked_frames_far_below_the_median_curvature() {
    let frame = |c: f64, flag: Flag| JawFrame {
        curvature: c,
        ..done_frame(Pose::IDENTITY, flag, 100)
    };
    let frames = vec![
        frame(200.0, Flag::Ok),
        frame(180.0, Flag::Ok),
        frame(5.0, Flag::Ok),
        frame(1.0, Flag::Lost),
        frame(f64::NAN, Flag::Hidden),
        frame(15.0, Flag::Reinitialised),
        frame(220.0, Flag::Ok),
    ];
    // Median of the tracked curvatures 5, 15, 180, 200, 220: 180.
    assert_eq!(
        crate::tracker::undetermined_fits(&frames, 0.05),
        [false, false, true, false, false, false, false]
    );
    assert_eq!(
        crate::tracker::undetermined_fits(&frames, 0.1),
        [false, false, true, false, false, true, false]
    );
    assert!(
        crate::tracker::undetermined_fits(&frames, 0.0)
            .iter()
            .all(|w| !w)
    );
    assert!(
        crate::tracker::undetermined_fits(&frames[4..5], 0.5)
            .iter()
            .all(|w| !w)
    );
}

/// The masks at the truth with the boundary of interest's pixels cut out, as a tongue or the
/// other jaw hides the roof of the front teeth: the boundary-of-interest term drags the
/// model's roof into the mask.
fn masks_without_boi() -> Vec<Mask> {
    let mut boi = arch();
    let keep: Vec<[u32; 3]> = boi
        .triangles
        .iter()
        .zip(&boi.boi)
        .filter(|(_, b)| **b)
        .map(|(t, _)| *t)
        .collect();
    boi.boi = vec![true; keep.len()];
    boi.triangles = keep;
    let mut masks = masks_at(&truth());
    for (m, c) in masks.iter_mut().zip(cameras()) {
        let roof = render_mask(&boi, &truth(), &c.camera);
        for (p, r) in m.data.iter_mut().zip(&roof.data) {
            if *r != 0 {
                *p = 0;
            }
        }
    }
    masks
}

/// The fast optimiser's error (max vertex distance from the truth, mm) on `masks` from the
/// perturbed start, with the second pass `refine`.
fn refined_error(masks: &[Mask], refine: Option<fast::Refine>) -> f64 {
    let jaw = JawModel::new("lower", arch());
    let refs: Vec<Option<&Mask>> = masks.iter().map(Some).collect();
    let mut t = tracker(Mode::Fast);
    t.params.fast.refine = refine;
    let f = t
        .track_frame(&jaw, &refs, &[], None, &Start::initial(perturbed()))
        .unwrap();
    max_vertex_distance(&jaw.mesh, &f.pose, &truth())
}

#[test]
fn the_second_pass_without_the_boundary_of_interest_undoes_its_drag() {
    let masks = masks_without_boi();
    let one = refined_error(&masks, None);
    // Run to convergence (12 iterations, annealed), the pass undoes most of the drag; the
    // default's 3 iterations (the speed bar's budget) part of it. Measured: 0.232 mm with one
    // pass, 0.178 and 0.198 with the two kinds of second pass (the masks' staircase is the rest).
    let converged = fast::Refine {
        robust_px: (4.0, 3.0),
        anneal_iterations: 3,
        max_iterations: 12,
        ..fast::Refine::default()
    };
    let two = refined_error(&masks, Some(converged));
    assert!(two < 0.85 * one, "two passes {two:.4} mm, one {one:.4} mm");
    let default = refined_error(&masks, Some(fast::Refine::default()));
    assert!(
        default < 0.95 * one,
        "default second pass {default:.4} mm, one {one:.4} mm"
    );
}

#[test]
fn the_second_pass_runs_only_where_the_first_one_is_firm() {
    let masks = masks_without_boi();
    let never = fast::Refine {
        min_curvature: f64::INFINITY,
        ..fast::Refine::default()
    };
    assert_eq!(
        refined_error(&masks, Some(never)),
        refined_error(&masks, None)
    );
    let always = fast::Refine {
        min_curvature: 0.0,
        ..fast::Refine::default()
    };
    assert_ne!(
        refined_error(&masks, Some(always)),
        refined_error(&masks, None)
    );
}

#[test]
fn the_second_pass_leaves_the_chain_of_starts_alone() {
    let jaw = JawModel::new("lower", arch());
    let masks = masks_without_boi();
    let frames: Vec<Vec<Option<&Mask>>> =
        (0..4).map(|_| masks.iter().map(Some).collect()).collect();
    let run = |refine: Option<fast::Refine>| {
        let mut t = tracker(Mode::Fast);
        t.params.fast.refine = refine;
        t.track_sequence(&jaw, &frames, &[], perturbed()).unwrap()
    };
    let (one, two) = (run(None), run(Some(fast::Refine::default())));
    for (a, b) in one.iter().zip(&two) {
        // The same starts, fits and flags: only the reported pose moves.
        assert_eq!(a.seed, b.seed);
        assert_eq!(a.flag, b.flag);
        assert_eq!(a.pose, a.seed.pose);
        assert_ne!(b.pose, b.seed.pose);
    }
    let err = |p: &Pose| max_vertex_distance(&jaw.mesh, p, &truth());
    let last = &two[3];
    assert!(err(&last.pose) < err(&last.seed.pose), "{last:?}");
}

/// A per-frame motion of a few mm and a degree or two, about an axis off the origin.
fn motion() -> Pose {
    let centre = DVec3::new(0.0, 30.0, -40.0);
    let r = DQuat::from_rotation_x(0.03) * DQuat::from_rotation_z(-0.01);
    Pose::new(r, centre - r * centre + DVec3::new(0.5, 1.5, -1.0))
}

#[test]
fn an_exposed_camera_sees_the_world_moved_by_that_fraction_of_the_motion() {
    let m = motion();
    let p = DVec3::new(3.0, -5.0, 8.0);
    let mut cams = cameras();
    cams[0].exposure_offset = 1.0;
    cams[1].exposure_offset = -0.25;
    let exposed = exposed_cameras(&cams, &m);
    let close = |a: DVec3, b: DVec3| (a - b).length() < 1e-9;
    // A whole frame later: the point where the motion takes it.
    assert!(close(
        exposed[0].camera.world_to_camera(p),
        cams[0].camera.world_to_camera(m.transform_point(p))
    ));
    // A quarter frame earlier: the motion's inverse screw a quarter of the way, and four
    // such steps undo the whole motion.
    let quarter_back = jawkit_geometry::se3::exp(jawkit_geometry::se3::log(&m).map(|x| -0.25 * x));
    assert!(close(
        exposed[1].camera.world_to_camera(p),
        cams[1]
            .camera
            .world_to_camera(quarter_back.transform_point(p))
    ));
    let mut q = p;
    for _ in 0..4 {
        q = quarter_back.transform_point(q);
    }
    assert!(close(q, m.inverse().transform_point(p)));
    // No offset: the camera as it was.
    assert_eq!(exposed[2], cams[2]);
}

#[test]
fn the_truth_floor_moves_each_camera_towards_the_neighbour_on_its_side_of_the_frame() {
    let mut cams = cameras();
    cams[0].exposure_offset = 0.3;
    cams[1].exposure_offset = -0.3;
    // The jaw moves by `motion` into the frame and by a different motion out of it, so a
    // camera that took the wrong neighbour would see the wrong one.
    let into = Pose::new(DQuat::from_rotation_y(0.02), DVec3::new(-1.0, 0.3, 0.7));
    let at = [truth(), Pose::IDENTITY];
    let after = [motion().compose(&truth()), Pose::IDENTITY];
    let before = [into.inverse().compose(&truth()), Pose::IDENTITY];
    let e = measure::exposed_at_truth(&cams, Some(before), at, Some(after));
    let fwd = exposed_cameras(&cams[0..1], &motion());
    let back = exposed_cameras(&cams[1..2], &into);
    let p = DVec3::new(3.0, -5.0, 8.0);
    let same = |a: &TrackCamera, b: &TrackCamera| {
        (a.camera.world_to_camera(p) - b.camera.world_to_camera(p)).length() < 1e-9
    };
    assert!(same(&e[0][0], &fwd[0]) && same(&e[1][0], &back[0]));
    // The lower jaw does not move: its views stay the cameras'.
    assert!(same(&e[0][1], &cams[0]) && same(&e[1][1], &cams[1]));
    // Without the neighbour on its side a camera stays at the synchronised time.
    let none = measure::exposed_at_truth(&cams, None, at, None);
    assert_eq!((&none[0][0], &none[1][0]), (&cams[0], &cams[1]));
    let only_after = measure::exposed_at_truth(&cams, None, at, Some(after));
    assert!(same(&only_after[0][0], &fwd[0]));
    assert_eq!(only_after[1][0], cams[1]);
}

/// A jaw moving by [`motion`] per frame, filmed by camera 2 0.45 of a frame after the others:
/// the jaw, the motion, the cameras and each camera's mask at its exposure.
fn late_camera() -> (JawModel, Pose, Vec<TrackCamera>, Vec<Mask>) {
    let jaw = JawModel::new("lower", arch());
    let mut cams = cameras();
    cams[2].exposure_offset = 0.45;
    let masks = exposed_masks(&jaw, &cams, &motion());
    (jaw, motion(), cams, masks)
}

/// Each camera's mask of `jaw` at the true pose moved by its exposure offset's share of
/// `motion`, as the simulator exposes them.
fn exposed_masks(jaw: &JawModel, cams: &[TrackCamera], motion: &Pose) -> Vec<Mask> {
    let xi = jawkit_geometry::se3::log(motion);
    cams.iter()
        .map(|c| {
            let shift = jawkit_geometry::se3::exp(xi.map(|x| x * c.exposure_offset));
            render_mask(&jaw.mesh, &shift.compose(&truth()), &c.camera)
        })
        .collect()
}

#[test]
fn the_second_pass_fits_the_pose_at_the_synchronised_time_from_masks_exposed_at_other_times() {
    // Camera 2 films the jaw 0.45 of a frame later, where it has moved by about a millimetre.
    // Seen so, the fit ends 0.08 mm from the truth; seen at the synchronised time, 0.55 mm.
    let (jaw, m, cams, masks) = late_camera();
    let refs: Vec<Option<&Mask>> = masks.iter().map(Some).collect();
    let start = Start {
        motion: Some(m),
        ..Start::initial(perturbed())
    };
    let fit = |cams: Vec<TrackCamera>| {
        let t = Tracker::new(cams, Params::default(), Box::new(CpuRasteriser::new()));
        let f = t.track_frame(&jaw, &refs, &[], None, &start).unwrap();
        max_vertex_distance(&jaw.mesh, &f.pose, &truth())
    };
    let exposed = fit(cams.clone());
    let mut at_once = cams;
    at_once[2].exposure_offset = 0.0;
    let blind = fit(at_once);
    assert!(
        exposed < 0.25,
        "with the exposure {exposed:.3} mm from the truth"
    );
    assert!(
        exposed < 0.5 * blind,
        "with {exposed:.3} mm, without {blind:.3} mm"
    );
}

#[test]
fn a_pair_tracked_backwards_in_time_sees_the_exposures_the_right_way() {
    // Two arches far apart; the lower one moves by `motion` per frame, and camera 2 films
    // every frame 0.45 of a frame later. The frames are tracked from the last one back.
    let upper = JawModel::new("upper", shifted_arch(40.0));
    let lower = JawModel::new("lower", arch());
    let mut cams = cameras();
    cams[2].exposure_offset = 0.45;
    let xi = jawkit_geometry::se3::log(&motion());
    let at = |t: f64| jawkit_geometry::se3::exp(xi.map(|x| x * t)).compose(&truth());
    let n = 6;
    let masks: Vec<[Vec<Mask>; 2]> = (0..n)
        .rev()
        .map(|k| {
            let k = k as f64;
            [(&upper, false), (&lower, true)].map(|(j, moving)| {
                cams.iter()
                    .map(|c| {
                        let t = if moving { k + c.exposure_offset } else { 0.0 };
                        render_mask(&j.mesh, &at(t), &c.camera)
                    })
                    .collect()
            })
        })
        .collect();
    let frames: [Vec<Vec<Option<&Mask>>>; 2] = [0, 1].map(|j| {
        masks
            .iter()
            .map(|m| m[j].iter().map(Some).collect())
            .collect()
    });
    let worst = |backwards: bool| {
        let pair = Pair {
            jaws: [&upper, &lower],
            frames: [&frames[0], &frames[1]],
            initial: [truth(), at((n - 1) as f64)],
            backwards,
        };
        let t = Tracker::new(
            cams.clone(),
            Params::default(),
            Box::new(CpuRasteriser::new()),
        );
        let out = t.track_pair(&pair, 1).unwrap();
        // The last frames, where the chain has a motion (two tracked frames before).
        (3..n)
            .map(|i| {
                let k = (n - 1 - i) as f64;
                max_vertex_distance(&lower.mesh, &out[1][i].pose, &at(k))
            })
            .fold(0.0, f64::max)
    };
    // Measured: 0.15 mm turned round, 1.58 mm not (the cameras then see the jaw moved the
    // other way).
    let (right, wrong) = (worst(true), worst(false));
    assert!(
        right < 0.25,
        "backwards in time: {right:.3} mm from the truth"
    );
    assert!(
        right < 0.5 * wrong,
        "turned round {right:.3} mm, not {wrong:.3} mm"
    );
}

#[test]
fn a_first_pass_lost_to_the_exposures_is_rescued_by_the_second_pass() {
    // As above, camera 2 films the jaw 0.45 of a frame later. The first pass, which sees
    // every camera at the synchronised time, cannot meet all three masks; with the lost limit
    // between its area error and the second pass' it is judged lost. With the motion known
    // the second pass rescues it: flag ok, near the truth. Without the motion it stays lost.
    let (jaw, m, cams, masks) = late_camera();
    let refs: Vec<Option<&Mask>> = masks.iter().map(Some).collect();
    let track = |motion: Option<Pose>, limit: f64| {
        let mut params = Params::default();
        params.lost.max_area_error_pct = limit;
        let t = Tracker::new(cams.clone(), params, Box::new(CpuRasteriser::new()));
        let start = Start {
            motion,
            ..Start::initial(perturbed())
        };
        t.track_frame(&jaw, &refs, &[], None, &start).unwrap()
    };
    // Measured: the first pass ends at 2.55 % area error, the second at 0.21 %.
    let free = track(Some(m), 100.0);
    let limit = 1.0;
    assert!(free.seed.area_error_pct > 2.0 * limit && free.area_error_pct < 0.5 * limit);
    let rescued = track(Some(m), limit);
    assert_eq!(rescued.flag, Flag::Ok, "{rescued:?}");
    let err = max_vertex_distance(&jaw.mesh, &rescued.pose, &truth());
    assert!(err < 0.25, "rescued {err:.3} mm from the truth");
    assert_eq!(rescued.seed, free.seed, "the first pass stays the seed");
    let blind = track(None, limit);
    assert_ne!(blind.flag, Flag::Ok, "{blind:?}");
}
