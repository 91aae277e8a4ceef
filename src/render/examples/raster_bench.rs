//! Milliseconds per view of the CPU rasteriser for a ~20k-triangle closed mesh (a bumpy
//! ellipsoid standing in for a teeth arch) at 940x480, on one thread and across 3 views.
//!
//! Times are the thread's CPU time (the rayon line: the calling thread's, so read it as a
//! lower bound), so that a busy machine does not inflate them.
//!
//! `cargo run --release -p jawkit-render --example raster_bench [-- TRIANGLES WIDTH HEIGHT]`

use glam::DVec3;
use jawkit_geometry::{Camera, Mesh, Pose};
use jawkit_render::timing::Stopwatch;
use jawkit_render::{CpuRasteriser, Mask, Rasteriser, View, project_mesh};

/// A UV sphere of `rings × segments` quads (2 triangles each), stretched to 60×25×20 mm, with
/// the upper quarter of its triangles tagged boi.
fn ellipsoid(rings: usize, segments: usize) -> Mesh {
    let mut positions = Vec::new();
    for r in 0..=rings {
        let theta = std::f64::consts::PI * r as f64 / rings as f64;
        for s in 0..segments {
            let phi = std::f64::consts::TAU * s as f64 / segments as f64;
            let bump = 1.0 + 0.03 * (7.0 * phi).sin() * (5.0 * theta).sin();
            positions.push(DVec3::new(
                30.0 * bump * theta.sin() * phi.cos(),
                12.5 * bump * theta.sin() * phi.sin(),
                10.0 * bump * theta.cos(),
            ));
        }
    }
    let mut triangles = Vec::new();
    let id = |r: usize, s: usize| (r * segments + s % segments) as u32;
    for r in 0..rings {
        for s in 0..segments {
            triangles.push([id(r, s), id(r + 1, s), id(r + 1, s + 1)]);
            triangles.push([id(r, s), id(r + 1, s + 1), id(r, s + 1)]);
        }
    }
    let boi = (0..triangles.len())
        .map(|t| t < triangles.len() / 4)
        .collect();
    Mesh {
        positions,
        triangles,
        boi,
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let triangles = args.first().copied().unwrap_or(20_000);
    let (w, h) = (
        args.get(1).copied().unwrap_or(940) as u32,
        args.get(2).copied().unwrap_or(480) as u32,
    );
    let rings = ((triangles / 2) as f64 / 2.0).sqrt().round() as usize;
    let mesh = ellipsoid(rings, 2 * rings);
    let cams: Vec<Camera> = [-70.0, 0.0, 70.0]
        .map(|x| {
            let eye = DVec3::new(x, -250.0, 15.0);
            Camera::pinhole(
                w,
                h,
                1.6 * w as f64,
                1.6 * w as f64,
                (w as f64 - 1.0) / 2.0,
                (h as f64 - 1.0) / 2.0,
                Camera::look_at(eye, DVec3::ZERO, DVec3::Z),
            )
        })
        .to_vec();
    let projected: Vec<_> = cams
        .iter()
        .map(|c| project_mesh(&mesh, &Pose::IDENTITY, c))
        .collect();
    // The mask: the silhouette of a slightly shifted model, as a tracker would see near the optimum.
    let shifted = Pose::new(glam::DQuat::IDENTITY, DVec3::new(0.7, 0.0, -0.4));
    let masks: Vec<Mask> = cams
        .iter()
        .map(|c| silhouette(&project_mesh(&mesh, &shifted, c), w, h))
        .collect();
    let views: Vec<View> = projected
        .iter()
        .zip(&masks)
        .map(|(m, k)| View { mesh: m, mask: k })
        .collect();
    let one = CpuRasteriser {
        single_threaded: true,
    };
    let reps = 200;
    let ms = time(reps, || one.count(&views[..1]).map(|_| ()))?;
    let project_ms = time(reps, || {
        std::hint::black_box(project_mesh(&mesh, &Pose::IDENTITY, &cams[0]));
        Ok(())
    })?;
    let three_serial = time(reps, || one.count(&views).map(|_| ()))?;
    let wall = Stopwatch::start();
    for _ in 0..reps {
        CpuRasteriser::new().count(&views)?;
    }
    let three_par = wall.wall_seconds() * 1e3 / reps as f64;
    let c = one.count(&views[..1])?[0];
    println!(
        "mesh: {} triangles, {} vertices; buffer {w}x{h}; model covers {} px, mask {} px",
        mesh.triangles.len(),
        mesh.positions.len(),
        c.covered,
        c.mask
    );
    println!("count, 1 view, 1 thread:   {ms:.3} ms per view");
    println!("project (distortion path): {project_ms:.3} ms per view");
    println!(
        "count, 3 views, 1 thread:  {:.3} ms per view",
        three_serial / 3.0
    );
    println!(
        "count, 3 views, rayon ({} threads): {:.3} ms per view",
        rayon::current_num_threads(),
        three_par / 3.0
    );
    Ok(())
}

/// A mask from the model's own coverage.
fn silhouette(mesh: &jawkit_render::ProjectedMesh, w: u32, h: u32) -> Mask {
    let mut data = vec![0u8; (w * h) as usize];
    let rect = jawkit_render::cpu::Rect::full(w, h);
    for t in 0..mesh.triangles.len() {
        jawkit_render::cpu::triangle_spans(
            jawkit_render::cpu::triangle_vertices(mesh, t),
            rect,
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

fn time(reps: usize, mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<f64> {
    f()?;
    let t = Stopwatch::start();
    for _ in 0..reps {
        f()?;
    }
    Ok(t.cpu_seconds() * 1e3 / reps as f64)
}
