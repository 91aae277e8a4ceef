//! The "Done when" of issue 3 for the actor: ranges in their bands, condyles that never sink,
//! presets that differ, determinism, identity in occlusion.

use super::*;

/// Frames enough to sample every passage's extremes closely.
const FRAMES: usize = 400;

fn truth(name: &str) -> ActorTruth {
    truth_seed(name, 7)
}

fn truth_seed(name: &str, seed: u64) -> ActorTruth {
    generate(&preset(name).unwrap(), FRAMES, seed).unwrap()
}

fn in_band(what: &str, name: &str, v: f64, lo: f64, hi: f64) {
    assert!(
        (lo..=hi).contains(&v),
        "{name}: {what} = {v:.2} outside {lo}..{hi}"
    );
}

fn check_bands(name: &str) {
    // The bands hold whatever the seed (it moves the head, the free passage and the small
    // freedoms).
    for seed in [7, 2024] {
        check_bands_seed(name, seed);
    }
}

fn check_bands_seed(name: &str, seed: u64) {
    let r = measure(&truth_seed(name, seed));
    eprintln!("{name} seed {seed}: {r:?}");
    // Posselt 1952; Okeson: maximum opening 44-52 mm.
    in_band(
        "incisal opening (mm)",
        name,
        r.incisal_opening_mm,
        44.0,
        52.0,
    );
    // About 9-10 mm each side; we accept 8-11 for the per-actor variation.
    in_band("lateral left (mm)", name, r.lateral_left_mm, 8.0, 11.0);
    in_band("lateral right (mm)", name, r.lateral_right_mm, 8.0, 11.0);
    // About 8 mm of protrusion, 1-2 mm of retrusion.
    in_band("protrusion (mm)", name, r.protrusion_mm, 7.0, 9.5);
    in_band("retrusion (mm)", name, r.retrusion_mm, 1.0, 2.0);
    // Condylar travel up to 15-20 mm; opening rotation up to about 35-40 degrees (the
    // smaller rotations belong to the larger actors, whose longer lever reaches the same
    // opening with less of it).
    in_band(
        "condylar travel (mm)",
        name,
        r.condylar_travel_mm,
        14.0,
        20.0,
    );
    in_band(
        "opening rotation (deg)",
        name,
        r.opening_rotation_deg,
        32.5,
        40.0,
    );
    in_band("Bennett angle (deg)", name, r.bennett_deg, 7.0, 15.0);
    in_band(
        "condylar inclination (deg)",
        name,
        r.inclination_deg,
        30.0,
        45.0,
    );
    assert!(
        r.min_clearance_mm >= -1e-6,
        "{name}: a condyle sank {:.2e} mm into its eminence",
        r.min_clearance_mm
    );
}

#[test]
fn actor_a_ranges_in_bands() {
    check_bands("actor-a");
}

#[test]
fn actor_b_ranges_in_bands() {
    check_bands("actor-b");
}

#[test]
fn actor_c_ranges_in_bands() {
    check_bands("actor-c");
}

#[test]
fn presets_differ_measurably() {
    let rs: Vec<(&str, Ranges)> = ["actor-a", "actor-b", "actor-c"]
        .iter()
        .map(|n| (*n, measure(&truth(n))))
        .collect();
    for i in 0..rs.len() {
        for j in i + 1..rs.len() {
            let (a, b) = (&rs[i].1, &rs[j].1);
            let differences = [
                (a.intercondylar_mm - b.intercondylar_mm).abs() > 1.0,
                (a.inclination_deg - b.inclination_deg).abs() > 1.0,
                (a.bennett_deg - b.bennett_deg).abs() > 0.5,
                (a.incisal_opening_mm - b.incisal_opening_mm).abs() > 0.5,
            ];
            assert!(
                differences.iter().filter(|&&d| d).count() >= 2,
                "{} and {} are too alike: {a:?} {b:?}",
                rs[i].0,
                rs[j].0
            );
        }
    }
    // actor-b has other teeth.
    let a = generate(&preset("actor-a").unwrap(), 2, 1).unwrap();
    let b = generate(&preset("actor-b").unwrap(), 2, 1).unwrap();
    assert_ne!(a.upper.positions.len(), b.upper.positions.len());
}

#[test]
fn same_seed_same_truth_other_seed_other_motion() {
    let p = preset("tiny").unwrap();
    let a = generate(&p, 30, 42).unwrap();
    let b = generate(&p, 30, 42).unwrap();
    assert_eq!(a.upper_poses, b.upper_poses);
    assert_eq!(a.lower_poses, b.lower_poses);
    assert_eq!(a.upper, b.upper);
    assert_eq!(a.lower, b.lower);
    assert_eq!(a.generator.to_string(), b.generator.to_string());
    let c = generate(&p, 30, 43).unwrap();
    assert_ne!(a.upper_poses, c.upper_poses);
}

#[test]
fn occlusion_at_the_start_of_every_passage() {
    let t = truth("tiny");
    let rel = t.relative_poses();
    for p in &t.passages {
        let q = rel[p.first];
        assert!(q.translation.length() < 1e-9, "{p:?}: {:?}", q.translation);
        assert!(q.rotation.angle_between(glam::DQuat::IDENTITY) < 1e-9);
    }
    // The head moves all the time, so the upper pose is not constant.
    let spread = t
        .upper_poses
        .iter()
        .map(|u| (u.translation - t.upper_poses[0].translation).length())
        .fold(0.0, f64::max);
    assert!(spread > 0.5, "head moved only {spread} mm");
}

#[test]
fn landmarks_ride_with_the_mandible() {
    let t = generate(&preset("tiny").unwrap(), 24, 3).unwrap();
    assert_eq!(t.upper_poses.len(), 24);
    assert_eq!(t.lower_poses.len(), 24);
    for (i, rel) in t.relative_poses().iter().enumerate() {
        let cl = rel.transform_point(t.landmarks.condyle_left);
        let cr = rel.transform_point(t.landmarks.condyle_right);
        assert!(t.joint.left.clearance(cl) >= -1e-6, "frame {i}");
        assert!(t.joint.right.clearance(cr) >= -1e-6, "frame {i}");
    }
    let kinds: Vec<&str> = t.generator["passages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["kind"].as_str().unwrap())
        .collect();
    assert!(kinds.contains(&"opening"));
    assert_eq!(t.generator["seed"], 3);
    assert_eq!(t.generator["preset"]["name"], "tiny");
}

#[test]
fn unknown_preset_lists_valid_names() {
    let e = preset("actor-z").unwrap_err().to_string();
    for n in preset_names() {
        assert!(e.contains(n), "{e}");
    }
    assert!(generate(&preset("tiny").unwrap(), 0, 1).is_err());
}

/// Linear PCA of the relative poses' se(3) logs (rotation scaled by 100 mm so both parts are
/// in mm at the teeth): the spectrum shows several components carry the motion, not three.
#[test]
fn motion_is_not_three_linear_components() {
    let t = truth("actor-a");
    let logs: Vec<[f64; 6]> = t
        .relative_poses()
        .iter()
        .map(jawkit_geometry::se3::log)
        .collect();
    let n = logs.len() as f64;
    let mut mean = [0.0; 6];
    for l in &logs {
        for k in 0..6 {
            mean[k] += l[k] / n;
        }
    }
    let scale = [100.0, 100.0, 100.0, 1.0, 1.0, 1.0];
    let mut cov = nalgebra::Matrix6::<f64>::zeros();
    for l in &logs {
        let v = nalgebra::Vector6::from_fn(|k, _| (l[k] - mean[k]) * scale[k]);
        cov += v * v.transpose() / n;
    }
    let mut ev: Vec<f64> = cov.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    let total: f64 = ev.iter().sum();
    let explained: Vec<f64> = ev
        .iter()
        .scan(0.0, |acc, e| {
            *acc += e / total;
            Some(*acc)
        })
        .collect();
    eprintln!("actor-a cumulative explained variance of linear PCA: {explained:.5?}");
    // Three linear components leave a visible residual; the fourth and fifth still matter.
    assert!(explained[2] < 0.9995, "{explained:?}");
    assert!(ev[4] > 0.0);
}

/// Writes a mesh as OBJ (this crate's meshes are made in memory; only this dump writes files).
fn save(mesh: &jawkit_geometry::Mesh, path: std::path::PathBuf) {
    std::fs::write(path, mesh.to_obj_string()).unwrap();
}

#[test]
#[ignore = "writes the anatomy to $JAWKIT_ACTOR_DUMP for looking at"]
fn dump_anatomy() {
    let dir = std::path::PathBuf::from(std::env::var("JAWKIT_ACTOR_DUMP").unwrap());
    for name in ["actor-a", "actor-b"] {
        let t = generate(&preset(name).unwrap(), 2, 1).unwrap();
        save(&t.upper, dir.join(format!("{name}-upper.obj")));
        save(&t.lower, dir.join(format!("{name}-lower.obj")));
        save(&t.mandible, dir.join(format!("{name}-mandible.obj")));
        // The most open and the most lateral frame of a longer recording.
        let long = generate(&preset(name).unwrap(), 200, 1).unwrap();
        let rel = long.relative_poses();
        let open = (0..rel.len())
            .max_by(|&a, &b| {
                long.controls[a]
                    .opening
                    .total_cmp(&long.controls[b].opening)
            })
            .unwrap();
        let side = (0..rel.len())
            .max_by(|&a, &b| {
                long.controls[a]
                    .lateral
                    .total_cmp(&long.controls[b].lateral)
            })
            .unwrap();
        let open_mesh = long.mandible.transformed(&rel[open]);
        save(&open_mesh, dir.join(format!("{name}-open.obj")));
        let side_mesh = long.lower.transformed(&rel[side]);
        save(&side_mesh, dir.join(format!("{name}-lateral.obj")));
    }
}

#[test]
#[ignore = "timing: cargo test -p jawkit-actor --release time_generate -- --ignored --nocapture"]
fn time_generate() {
    for name in ["actor-a", "actor-b"] {
        let p = preset(name).unwrap();
        let t0 = std::time::Instant::now();
        let _ = generate(&p, 2, 1).unwrap();
        let first = t0.elapsed();
        let t1 = std::time::Instant::now();
        let t = generate(&p, 833, 1).unwrap();
        eprintln!(
            "{name}: first call (builds the anatomy) {first:?}, then 833 frames {:?}",
            t1.elapsed()
        );
        let t2 = std::time::Instant::now();
        let r = measure(&t);
        eprintln!("{name}: measure 833 frames {:?}: {r:?}", t2.elapsed());
    }
}

#[test]
fn sjtu_crowns_fit_the_ct_dentition() {
    let t = generate(&preset("actor-b").unwrap(), 1, 1).unwrap();
    let a = &t.generator["anatomy"];
    eprintln!("actor-b anatomy: {a}");
    for arch in ["icp_upper", "icp_lower"] {
        let rms = a[arch]["rms_mm"].as_f64().unwrap();
        let scale = a[arch]["scale"].as_f64().unwrap();
        assert!(rms < 1.0, "{arch}: rms {rms}");
        assert!((0.9..1.1).contains(&scale), "{arch}: scale {scale}");
    }
    // Hinged into contact by a small angle, not thrown far.
    assert!(a["closing_hinge_deg"].as_f64().unwrap().abs() < 4.0);
}
