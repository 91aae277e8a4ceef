//! Speed of the se(3) log map on a pose set the size of the paper's data (833 poses).
//!
//! Issue 4 asks for the log map of 833 poses in under 1 ms (the paper: 4.6 s). Plain
//! `std::time::Instant`, the median of many repeats; run with
//! `cargo bench -p jawkit-geometry --bench log_map`.

use std::hint::black_box;
use std::time::Instant;

use glam::DVec3;
use jawkit_geometry::{Mesh, Pose, VertexDistance, max_vertex_distance, se3};

/// Deterministic jaw-like twists: angles up to 0.6 rad, translations up to 20 mm.
fn poses(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|i| {
            let s = i as f64 / n as f64;
            let a = 0.6 * (7.0 * s).sin();
            let w = DVec3::new(a, 0.1 * (13.0 * s).cos(), 0.05 * (3.0 * s).sin());
            let v = DVec3::new(2.0 * (5.0 * s).sin(), 20.0 * s, -10.0 * (11.0 * s).cos());
            se3::exp([w.x, w.y, w.z, v.x, v.y, v.z])
        })
        .collect()
}

fn median_us(repeats: usize, mut f: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn main() {
    let poses = poses(833);
    let us = median_us(2001, || {
        black_box(se3::log_many(black_box(&poses)));
    });
    println!("log map of 833 poses: {us:.1} µs");

    let xis = se3::log_many(&poses);
    let us = median_us(2001, || {
        black_box(se3::exp_many(black_box(&xis)));
    });
    println!("exp map of 833 twists: {us:.1} µs");

    // The error metric on a mandible-sized vertex set: 6,775 points on a horseshoe-shaped
    // tube (the dental arch and body, about 100 mm across) with two rami rising to condyles.
    // Set JAWKIT_BENCH_MESH to an OBJ (e.g. the CT mandible) to measure on a real mesh.
    let mesh = match std::env::var("JAWKIT_BENCH_MESH") {
        Ok(path) => {
            let text =
                std::fs::read_to_string(&path).expect("JAWKIT_BENCH_MESH must name a readable OBJ");
            Mesh::parse_obj_named(&text, &path).expect("JAWKIT_BENCH_MESH must name a valid OBJ")
        }
        Err(_) => mandible_like(6775),
    };
    let n = mesh.positions.len();
    let pairs: Vec<(Pose, Pose)> = (0..64)
        .map(|k| (poses[(k * 13) % 833], poses[(k * 29 + 400) % 833]))
        .collect();
    let us = median_us(201, || {
        for (a, b) in &pairs {
            black_box(max_vertex_distance(black_box(&mesh), a, b));
        }
    }) / pairs.len() as f64;
    println!("max vertex distance over {n} vertices (plain loop): {us:.2} µs");
    let t0 = Instant::now();
    let prepared = VertexDistance::new(&mesh.positions);
    let build_us = t0.elapsed().as_secs_f64() * 1e6;
    let us_fast = median_us(201, || {
        for (a, b) in &pairs {
            black_box(prepared.max_distance(a, b));
        }
    }) / pairs.len() as f64;
    println!(
        "max vertex distance over {n} vertices (VertexDistance, built in {build_us:.0} µs): {us_fast:.2} µs"
    );
}

fn mandible_like(n: usize) -> Mesh {
    let body = n * 3 / 4;
    let mut positions = Vec::with_capacity(n);
    for i in 0..body {
        // Arch angle from the left ramus round the incisors to the right one; 15 rings around.
        let u = (i / 15) as f64 / (body / 15) as f64;
        let ring = (i % 15) as f64 / 15.0 * std::f64::consts::TAU;
        let phi = std::f64::consts::PI * (u - 0.5) * 1.1;
        let axis = DVec3::new(48.0 * phi.sin(), -45.0 * phi.cos(), -10.0);
        let out = DVec3::new(phi.sin(), -phi.cos(), 0.0);
        positions.push(axis + out * (5.0 * ring.cos()) + DVec3::Z * (12.0 * ring.sin()));
    }
    for i in body..n {
        let k = i - body;
        let side = if k.is_multiple_of(2) { 1.0 } else { -1.0 };
        let h = (k / 2) as f64 / ((n - body) / 2) as f64;
        let ring = (k % 24) as f64 / 24.0 * std::f64::consts::TAU;
        positions.push(DVec3::new(
            side * 50.0 + 4.0 * ring.cos(),
            8.0 + 6.0 * ring.sin(),
            -10.0 + 55.0 * h,
        ));
    }
    Mesh {
        positions,
        triangles: Vec::new(),
        boi: Vec::new(),
    }
}
