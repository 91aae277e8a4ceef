//! The area error at the true poses per camera of a built actor's capture, each camera seeing
//! the jaws moved by s × its exposure offset (minus the synchronisation's sub-frame offset) of
//! their true motion over the frame, for s = −1, 0 and 1: the masks are met best at s = 1 if
//! the tracker's exposure model (`jawkit_track::exposed_cameras`) has the offsets' sign and
//! size right. Jaw-frames with at least 2,000 mask pixels in a camera count for that camera.
//!
//! `cargo run --release --example exposure_check -- [WORKFLOW] [ACTOR]` (after `jawkit run`;
//! defaults `workflow.yaml`, `actor-a`).
use anyhow::{Context, Result};
use jawkit::bench::Scene;
use jawkit_engine::{Engine, Reporter};
use jawkit_geometry::Pose;
use jawkit_render::CpuRasteriser;
use jawkit_track::{Params, Tracker, exposed_cameras};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let wf = args.first().map_or("workflow.yaml", String::as_str);
    let actor = args.get(1).map_or("actor-a", String::as_str);
    let w = jawkit::workflow::Workflow::load(std::path::Path::new(wf), &[])?;
    let engine = Engine::open_read_only(&w.store, Reporter::silent())?;
    let scene = jawkit::bench::load(&w, &engine.store, actor, usize::MAX)?;
    let (truth, _) = scene
        .truth
        .as_ref()
        .context("the actor's capture has no truth/ folder")?;
    for s in [-1.0, 0.0, 1.0] {
        let per_cam = mean_per_camera(&scene, truth, s)?;
        let v: Vec<String> = per_cam
            .iter()
            .zip(&scene.cameras)
            .map(|(a, c)| format!("{} (δ {:.3}): {a:.3} %", c.name, c.exposure_offset))
            .collect();
        println!("s = {s}: {}", v.join(", "));
    }
    Ok(())
}

/// Per camera, the mean area error (%) at the true poses, the cameras exposed at s × their
/// offsets.
fn mean_per_camera(scene: &Scene, truth: &[Vec<Pose>; 2], s: f64) -> Result<Vec<f64>> {
    let mut sums = vec![(0.0, 0.0); scene.cameras.len()];
    for k in 0..truth[0].len() - 1 {
        for (j, poses) in truth.iter().enumerate() {
            let motion = poses[k + 1].compose(&poses[k].inverse());
            for (c, e) in jaw_frame_errors(scene, j, k, &poses[k], &motion, s)? {
                sums[c].0 += e;
                sums[c].1 += 1.0;
            }
        }
    }
    Ok(sums.iter().map(|(a, n)| a / n).collect())
}

/// (camera, area error %) of jaw j in frame k at `pose`, each camera with at least 2,000
/// mask pixels seeing the jaw moved by s × its exposure offset of `motion`.
fn jaw_frame_errors(
    scene: &Scene,
    j: usize,
    k: usize,
    pose: &Pose,
    motion: &Pose,
    s: f64,
) -> Result<Vec<(usize, f64)>> {
    let mut cams = scene.cameras.clone();
    for c in &mut cams {
        c.exposure_offset *= s;
    }
    let counter = Tracker::new(
        Vec::new(),
        Params::default(),
        Box::new(CpuRasteriser {
            single_threaded: true,
        }),
    );
    let mut out = Vec::new();
    for (c, cam) in exposed_cameras(&cams, motion).iter().enumerate() {
        let Some(m) = scene.masks[j][k][c].as_ref().filter(|m| m.count() > 2000) else {
            continue;
        };
        let e = counter
            .evaluator_with(&scene.jaws[j], std::slice::from_ref(cam), &[Some(m)])?
            .energy(pose)?;
        out.push((c, e.area_error_pct()));
    }
    Ok(out)
}
