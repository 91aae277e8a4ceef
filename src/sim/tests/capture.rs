//! End-to-end checks of the simulated capture on the `tiny` preset.

use jawkit_geometry::{Camera, Mesh, Pose};
use jawkit_sim::{Occluders, SimOptions, Simulation};

fn sim(frames: usize, size: (u32, u32), seed: u64) -> Simulation {
    Simulation::new(
        "tiny",
        &SimOptions {
            frames,
            seed,
            size,
            subframe: true,
        },
    )
    .expect("tiny preset simulates")
}

/// Independent silhouettes: project every vertex with the tracker's camera model
/// (`jawkit_geometry::Camera::project`) and fill the projected triangles with a z-buffer.
/// Returns per pixel 0 = nothing, 1 = upper, 2 = lower.
fn rasterise(cam: &Camera, meshes: [(&Mesh, &Pose); 2]) -> Vec<u8> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut depth = vec![f64::INFINITY; w * h];
    let mut label = vec![0u8; w * h];
    for (li, (mesh, pose)) in meshes.iter().enumerate() {
        let proj: Vec<Option<(f64, f64, f64)>> = mesh
            .positions
            .iter()
            .map(|&p| {
                let pw = pose.transform_point(p);
                let z = cam.world_to_camera(pw).z;
                cam.project(pw).map(|q| (q.x, q.y, z))
            })
            .collect();
        for t in &mesh.triangles {
            let (Some(a), Some(b), Some(c)) = (
                proj[t[0] as usize],
                proj[t[1] as usize],
                proj[t[2] as usize],
            ) else {
                continue;
            };
            let area = (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1);
            if area.abs() < 1e-12 {
                continue;
            }
            let xmin = a.0.min(b.0).min(c.0).ceil().max(0.0) as usize;
            let xmax = (a.0.max(b.0).max(c.0).floor() as i64).min(w as i64 - 1);
            let ymin = a.1.min(b.1).min(c.1).ceil().max(0.0) as usize;
            let ymax = (a.1.max(b.1).max(c.1).floor() as i64).min(h as i64 - 1);
            for y in ymin as i64..=ymax {
                for x in xmin as i64..=xmax {
                    let (px, py) = (x as f64, y as f64);
                    let w0 = ((b.0 - px) * (c.1 - py) - (c.0 - px) * (b.1 - py)) / area;
                    let w1 = ((c.0 - px) * (a.1 - py) - (a.0 - px) * (c.1 - py)) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                        continue;
                    }
                    let z = w0 * a.2 + w1 * b.2 + w2 * c.2;
                    let i = y as usize * w + x as usize;
                    if z < depth[i] {
                        depth[i] = z;
                        label[i] = li as u8 + 1;
                    }
                }
            }
        }
    }
    label
}

#[test]
fn clean_masks_match_projected_triangles_of_the_true_meshes() {
    let s = sim(16, (640, 360), 3);
    let cams = s.geometry_cameras();
    let scene = s.scene();
    let mut checked = 0;
    for k in [s.preroll(), s.frame_count() - 5] {
        for (c, cam) in cams.iter().enumerate() {
            // Same moment as the render (the sub-frame offset shifts the exposure start).
            let tau = k as f64 - s.subframes()[c];
            let place = s.placement_at(tau);
            let raster = rasterise(
                cam,
                [(&scene.upper, &place.upper), (&scene.lower, &place.lower)],
            );
            let view = s.render(c, k, false, Occluders::TeethOnly);
            for (jaw, mask, id) in [("upper", &view.upper, 1u8), ("lower", &view.lower, 2u8)] {
                let a = mask.iter().filter(|&&b| b).count() as f64;
                let b = raster.iter().filter(|&&l| l == id).count() as f64;
                let inter = mask
                    .iter()
                    .zip(&raster)
                    .filter(|&(&m, &l)| m && l == id)
                    .count() as f64;
                let iou = inter / (a + b - inter);
                assert!(
                    b > 300.0,
                    "cam{c} frame {k} {jaw}: only {b} projected pixels"
                );
                eprintln!(
                    "cam{c} frame {k} {jaw}: ray-cast mask {a} px, projected triangles {b} px, IoU {iou:.4}"
                );
                assert!(
                    (a / b - 1.0).abs() < 0.03,
                    "cam{c} frame {k} {jaw}: mask area {a} vs projected {b}"
                );
                assert!(iou > 0.94, "cam{c} frame {k} {jaw}: IoU {iou}");
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 12);
}

#[test]
fn visible_vertices_project_inside_the_clean_mask() {
    let s = sim(16, (640, 360), 4);
    let cams = s.geometry_cameras();
    let scene = s.scene();
    let k = s.preroll();
    for (c, cam) in cams.iter().enumerate() {
        let place = s.placement_at(k as f64 - s.subframes()[c]);
        let raster = rasterise(
            cam,
            [(&scene.upper, &place.upper), (&scene.lower, &place.lower)],
        );
        let view = s.render(c, k, false, Occluders::TeethOnly);
        let w = cam.width as usize;
        let (mut inside, mut total) = (0, 0);
        for (mesh, pose, mask, id) in [
            (&scene.upper, place.upper, &view.upper, 1u8),
            (&scene.lower, place.lower, &view.lower, 2u8),
        ] {
            for &p in &mesh.positions {
                let Some(q) = cam.project(pose.transform_point(p)) else {
                    continue;
                };
                let (x, y) = (q.x.round() as i64, q.y.round() as i64);
                if x < 1 || y < 1 || x >= w as i64 - 1 || y >= cam.height as i64 - 1 {
                    continue;
                }
                // Only vertices in the interior of their arch's projected region (not on a
                // silhouette, not hidden by the other arch).
                let around = (-1..=1).all(|dy| {
                    (-1..=1).all(|dx| raster[((y + dy) as usize) * w + (x + dx) as usize] == id)
                });
                if !around {
                    continue;
                }
                total += 1;
                inside += mask[y as usize * w + x as usize] as usize;
            }
        }
        assert!(total > 200, "cam{c}: only {total} interior vertices");
        let frac = inside as f64 / total as f64;
        assert!(
            frac > 0.99,
            "cam{c}: {inside}/{total} interior vertices inside the clean mask"
        );
    }
}

#[test]
fn lips_and_tongue_only_remove_teeth_pixels_and_sometimes_cover_them() {
    let s = sim(40, (320, 180), 5);
    let mut covered = 0.0f64;
    for k in (s.preroll()..s.frame_count()).step_by(5) {
        for c in 0..3 {
            let clean = s.render(c, k, false, Occluders::TeethOnly);
            let seen = s.render(c, k, false, Occluders::All);
            for (m, cl) in [(&seen.upper, &clean.upper), (&seen.lower, &clean.lower)] {
                assert!(
                    m.iter().zip(cl.iter()).all(|(&a, &b)| !a || b),
                    "cam{c} frame {k}: occluded mask not inside the clean mask"
                );
                let (a, b) = (
                    m.iter().filter(|&&x| x).count() as f64,
                    cl.iter().filter(|&&x| x).count() as f64,
                );
                if b > 0.0 {
                    covered = covered.max(1.0 - a / b);
                }
            }
        }
    }
    assert!(
        covered > 0.2,
        "lips never covered much of the teeth (max covered fraction {covered})"
    );
}

#[test]
fn same_seed_same_bytes_and_different_seed_differs() {
    let a = sim(6, (192, 108), 11);
    let b = sim(6, (192, 108), 11);
    let c = sim(6, (192, 108), 12);
    assert_eq!(a.static_files().unwrap(), b.static_files().unwrap());
    assert_ne!(a.static_files().unwrap(), c.static_files().unwrap());
    let last = a.item_count() - 1;
    for i in [0, jawkit_sim::CALIBRATION_SHOTS, last] {
        assert_eq!(
            a.item_files(i).unwrap(),
            b.item_files(i).unwrap(),
            "item {}",
            a.item_name(i)
        );
    }
    assert_ne!(
        a.item_files(last).unwrap(),
        c.item_files(c.item_count() - 1).unwrap()
    );
}

#[test]
fn written_capture_passes_the_validator_and_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let s = sim(4, (160, 90), 21);
    jawkit_sim::write_capture(&s, dir.path(), &|_, _| {}).unwrap();
    let report = jawkit_capture::validate(dir.path())
        .unwrap_or_else(|e| panic!("validator rejected the simulated capture: {e}"));
    assert!(report.has_truth);
    assert_eq!(report.calibration_shots, jawkit_sim::CALIBRATION_SHOTS * 3);
    // Camera frame counts: synchronised frames plus each camera's offset.
    for c in 0..3 {
        let n = std::fs::read_dir(dir.path().join(format!("video/cam{c}")))
            .unwrap()
            .count();
        assert_eq!(n, s.camera_frames(c));
    }
    // Truth files read back with the contract's types.
    let sync: jawkit_capture::TruthSync =
        jawkit_capture::read_yaml(&dir.path().join("truth/sync.yaml")).unwrap();
    assert_eq!(sync.offsets["cam1"], s.offsets()[1]);
    let init: jawkit_capture::InitYaml =
        jawkit_capture::read_yaml(&dir.path().join("init.yaml")).unwrap();
    assert_eq!(init.frame, s.preroll() as i64);
    assert!(init.upper.len() >= 4 && init.lower.len() >= 4);
    assert!(
        init.upper
            .iter()
            .chain(&init.lower)
            .all(|c| c.pixels.len() >= 2)
    );
    let rows = jawkit_capture::read_poses_parquet(&dir.path().join("truth/poses.parquet")).unwrap();
    assert_eq!(rows.len(), 2 * s.frame_count());
    // Byte-identical rewrite.
    let dir2 = tempfile::tempdir().unwrap();
    jawkit_sim::write_capture(&sim(4, (160, 90), 21), dir2.path(), &|_, _| {}).unwrap();
    let mut files = Vec::new();
    collect(dir.path(), dir.path(), &mut files);
    assert!(files.len() > 100);
    for rel in files {
        let x = std::fs::read(dir.path().join(&rel)).unwrap();
        let y = std::fs::read(dir2.path().join(&rel))
            .unwrap_or_else(|_| panic!("{rel} missing in the second folder"));
        assert!(x == y, "{rel} differs between two runs with the same seed");
    }
}

fn collect(root: &std::path::Path, dir: &std::path::Path, out: &mut Vec<String>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            collect(root, &p, out);
        } else {
            out.push(p.strip_prefix(root).unwrap().to_string_lossy().into_owned());
        }
    }
}

#[test]
fn init_clicks_are_near_the_true_projections() {
    let s = sim(6, (640, 360), 8);
    let files = s.static_files().unwrap();
    let text = String::from_utf8(
        files
            .iter()
            .find(|(p, _)| p == "init.yaml")
            .unwrap()
            .1
            .clone(),
    )
    .unwrap();
    let init: jawkit_capture::InitYaml = jawkit_capture::from_yaml(&text, "init.yaml").unwrap();
    let cams = s.geometry_cameras();
    let k = init.frame as usize;
    let mut worst: f64 = 0.0;
    for (clicks, mesh, lower) in [
        (&init.upper, &s.scene().upper, false),
        (&init.lower, &s.scene().lower, true),
    ] {
        assert!(clicks.len() >= 4);
        for click in clicks {
            assert!(click.pixels.len() >= 2);
            for (name, px) in &click.pixels {
                let c: usize = name.trim_start_matches("cam").parse().unwrap();
                let place = s.placement_at(k as f64 - s.subframes()[c]);
                let pose = if lower { place.lower } else { place.upper };
                let q = cams[c]
                    .project(pose.transform_point(mesh.positions[click.vertex as usize]))
                    .unwrap();
                worst = worst.max((q - glam::DVec2::new(px[0], px[1])).length());
            }
        }
    }
    // Clicking noise is ~1 px at this size: never more than a few pixels off.
    assert!(
        worst < 6.0,
        "a click is {worst} px from its vertex's projection"
    );
    assert!(worst > 0.05, "clicks carry no noise at all");
}

#[test]
fn the_flash_darkens_every_camera_at_its_offset() {
    let s = sim(4, (160, 90), 9);
    // Mean intensity of each camera's frames over the pre-roll.
    let mut drops = Vec::new();
    for c in 0..3 {
        let mut means = Vec::new();
        for k in 0..s.preroll() {
            let v = s.render(c, k, true, Occluders::All);
            means.push(
                v.rgb
                    .iter()
                    .map(|p| (p[0] + p[1] + p[2]) as f64)
                    .sum::<f64>()
                    / v.rgb.len() as f64,
            );
        }
        let lit = means[0];
        let darkest = means.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(
            darkest < 0.2 * lit,
            "cam{c}: the flash barely darkens ({darkest} vs {lit})"
        );
        assert!(
            means[s.preroll() - 1] > 0.9 * lit,
            "cam{c}: lights not back on at the end of the pre-roll"
        );
        drops.push(means.iter().position(|&m| m < 0.6 * lit).unwrap());
    }
    // In synchronised frames the drop is simultaneous (within the sub-frame shift).
    assert!(
        drops.iter().all(|&d| d.abs_diff(drops[0]) <= 1),
        "{drops:?}"
    );
}

#[test]
fn lips_cover_the_incisal_edges_at_times_and_clear_them_at_others() {
    let s = sim(300, (160, 90), 13);
    let gaps: Vec<f64> = (s.preroll()..s.frame_count())
        .map(|k| {
            let t = s.placement_at(k as f64).tissue;
            t.upper_gap.min(t.lower_gap)
        })
        .collect();
    let covered = gaps.iter().filter(|&&g| g < 0.0).count();
    let open = gaps.iter().filter(|&&g| g > 3.0).count();
    assert!(
        covered > 0,
        "no frame has a lip over an incisal edge (boundary of interest)"
    );
    assert!(
        open > gaps.len() / 3,
        "lips rarely clear the teeth: {open} of {} frames",
        gaps.len()
    );
}
