//! Tracks the first frames of a synthetic capture folder with both modes, using the TRUE
//! cameras and sync offsets from `truth/` (calibration and sync are measured elsewhere; each
//! camera at its true sub-frame exposure), and
//! measures the result against the true poses.
//!
//! ```text
//! cargo run --release -p jawkit-track --example track_capture -- DIR [--frames N]
//!     [--paper-frames M] [--polish EVALS] [--rounds R] [--prior W] [--safeguard BOOL]
//!     [--min-px N] [--over W] [--lips BOOL] [--ring-scales A,B] [--attract W]
//!     [--max-jump MM] [--both-starts BOOL] [--centroid-start BOOL] [--smooth HALF_WINDOW] [--smooth-upper HALF_WINDOW] [--degree D]
//!     [--from-truth BOOL] [--tracked BOOL] [--clean BOOL] [--iterations N] [--max-area PCT]
//!     [--jump-factor F] [--min-step S] [--anneal N]
//!     [--robust FROM,TO] [--cascade BOOL] [--refine BOOL] [--lip-band PX] [--boi-weight W]
//!     [--both-ways BOOL] [--refine-robust FROM,TO] [--refine-anneal N] [--refine-iterations N]
//! ```
//!
//! `--refine false` drops the fast mode's second pass (`fast.refine`); `--refine-robust`,
//! `--refine-anneal` and `--refine-iterations` set its `robust_px`, `anneal_iterations` and
//! `max_iterations`; `--lip-band` and `--boi-weight` set the first pass' `fast.lip_band_px`
//! and `fast.boi_weight`. `--both-ways true` also tracks from the last frame backwards and
//! keeps the lower-energy fit per frame and jaw ([`backwards`]).
//!
//! `--cascade true` runs the incremental experiment instead ([`cascade`]): the frames tracked
//! chained with quantised starts as the `tracking` stage keys them, then 5 scattered frames
//! re-segmented (8 boundary pixels of cam0's lower mask) one at a time, each re-tracked with
//! the frames after it until the start keys meet the first run's again.
//!
//! `--smooth` (default 4; 0: off) also reports the tracked poses smoothed by
//! `jawkit_track::smooth` (degree `--degree`, default 2). `--clean true` replaces every mask by
//! the jaw's clean silhouette at the true poses (both jaws by depth, no noise, no lips): where
//! the optimiser does not stay at the truth on those, the smooth energy is biased.
//! `--tracked false` runs only the diagnostic from the true poses; `--from-truth false` skips
//! it. Each jaw's errors are also given about and along the first camera's axes (z: depth),
//! with their mean and lag-1 correlation (near 1: bias or drift; near 0: per-frame noise).
//!
//! `--rounds R` (default 1) tracks both jaws jointly (`Tracker::track_pair`), the other jaw
//! hiding by depth; 0 tracks each jaw on its own with the other's masks as occluders (the
//! earlier scheme). The other options set the `Params` fields of the same names
//! (`fast.prior_weight`, `fast.paper_safeguard`, `lost.min_mask_px`,
//! `fast.over_coverage_weight`, lip sides from `occlusal_axis`, `lost.ring_scales`,
//! `fast.attraction_weight`, `lost.max_jump_mm`, `fast.also_from_previous`, `lost.centroid_start`). The diagnostic run started at the true
//! poses sees the other jaw at its true pose; note that a motion prior pulls it to the truth.
//! Set `JAWKIT_TRACK_DEBUG=1` for per-frame lines (mask pixels, true motion, errors, flags).
//!
//! Prints per mode: ms per frame (thread CPU time, both jaws, all cameras, one core), mean area
//! error, the relative pose error `relative_mm` (max mandible-vertex distance between the true
//! and tracked T_upper⁻¹ T_lower) median and p95, per-jaw rotation/translation errors, the
//! flags; and the floor: the area error at the true poses. Frames where less than 80 % of a
//! jaw's projected model is mask at the true pose (lips or tongue in front) are also reported
//! on their own as "occluded".

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use glam::DMat3;
use jawkit_capture::images::load_mask;
use jawkit_capture::types::Jaw;
use jawkit_capture::{Capture, Truth};
use jawkit_geometry::se3::so3_log;
use jawkit_geometry::{Mesh, Pose, max_vertex_distance};
use jawkit_render::timing::Stopwatch;
use jawkit_render::{CpuRasteriser, Mask};
use jawkit_track::gaps::GapRule;
use jawkit_track::measure::{
    exposed_at_truth_frame, floor_frame_exposed, mean, quantile, relative_error_mm,
    rotation_error_deg, translation_error_mm,
};
use jawkit_track::smooth::{SmoothParams, smooth_frames};
use jawkit_track::start_key::StartKey;
use jawkit_track::tracker::{fill_hidden_pair, start_from};
use jawkit_track::{
    Flag, InitClick, JawFrame, JawModel, Mode, OtherJaw, Pair, Params, TrackCamera, Tracker,
    initial_pose, occlusal_axis,
};

struct Args {
    dir: String,
    frames: usize,
    paper_frames: usize,
    polish: u32,
    /// Joint rounds per frame (0: each jaw on its own, the other's masks as occluders).
    rounds: u32,
    prior: f64,
    safeguard: bool,
    min_px: u64,
    over: f64,
    lips: bool,
    ring_scales: Vec<f64>,
    attract: f64,
    max_jump: f64,
    both_starts: bool,
    /// `lost.centroid_start`.
    centroid_start: bool,
    /// Smoother half window (0: none) and degree.
    smooth: usize,
    /// The upper jaw's half window (the head moves slowly); default `smooth`.
    smooth_upper: Option<usize>,
    degree: usize,
    /// Skip the diagnostic run from the truth.
    from_truth: bool,
    /// Replace the masks by clean ones rendered at the true poses (no noise, no lips).
    clean: bool,
    /// Run the tracking from frame 0 (false: only the diagnostic from the truth).
    tracked: bool,
    /// Gauss–Newton iterations, and those of them that anneal the robust scale.
    iterations: u32,
    anneal: u32,
    /// The robust scale of over-coverage (px), first and last annealing iteration.
    robust: (f64, f64),
    /// Lost: the absolute area-error limit (%) and the jump factor.
    max_area: f64,
    jump_factor: f64,
    /// Convergence: the step (degrees and mm) below which Gauss–Newton stops.
    min_step: f64,
    /// Run the incremental-cascade experiment instead (see [`cascade`]).
    cascade: bool,
    /// `fast.refine`: the second pass (on by default).
    refine: bool,
    /// `fast.lip_band_px` and `fast.boi_weight` (of the first pass).
    lip_band: f64,
    boi_weight: f64,
    /// The second pass' robust scale, annealing iterations and iterations.
    refine_robust: (f64, f64),
    refine_anneal: u32,
    refine_iterations: u32,
    /// Also track backwards from the last frame and keep, per frame and jaw, the lower energy.
    both_ways: bool,
}

fn parse_args() -> Result<Args> {
    let mut it = std::env::args().skip(1);
    let d = Params::default();
    let mut a = Args {
        dir: it
            .next()
            .context("usage: track_capture DIR [--frames N] [--paper-frames M] [--polish EVALS]")?,
        frames: 60,
        paper_frames: 6,
        polish: 0,
        rounds: 1,
        prior: d.fast.prior_weight,
        safeguard: d.fast.paper_safeguard,
        min_px: d.lost.min_mask_px,
        over: d.fast.over_coverage_weight,
        lips: true,
        ring_scales: d.lost.ring_scales.clone(),
        attract: d.fast.attraction_weight,
        max_jump: d.lost.max_jump_mm,
        both_starts: d.fast.also_from_previous,
        centroid_start: d.lost.centroid_start,
        smooth: jawkit_track::smooth::SmoothParams::default().half_window,
        smooth_upper: None,
        degree: jawkit_track::smooth::SmoothParams::default().degree,
        from_truth: true,
        clean: false,
        tracked: true,
        iterations: d.fast.max_iterations,
        anneal: d.fast.anneal_iterations,
        robust: d.fast.robust_px,
        max_area: d.lost.max_area_error_pct,
        jump_factor: d.lost.area_jump_factor,
        min_step: d.fast.min_step_mm,
        cascade: false,
        refine: d.fast.refine.is_some(),
        lip_band: d.fast.lip_band_px,
        boi_weight: d.fast.boi_weight,
        refine_robust: d.fast.refine.unwrap_or_default().robust_px,
        refine_anneal: d.fast.refine.unwrap_or_default().anneal_iterations,
        refine_iterations: d.fast.refine.unwrap_or_default().max_iterations,
        both_ways: false,
    };
    while let Some(flag) = it.next() {
        let value = it.next().with_context(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--frames" => a.frames = value.parse()?,
            "--paper-frames" => a.paper_frames = value.parse()?,
            "--polish" => a.polish = value.parse()?,
            "--rounds" => a.rounds = value.parse()?,
            "--prior" => a.prior = value.parse()?,
            "--safeguard" => a.safeguard = value.parse()?,
            "--min-px" => a.min_px = value.parse()?,
            "--over" => a.over = value.parse()?,
            "--lips" => a.lips = value.parse()?,
            "--attract" => a.attract = value.parse()?,
            "--max-jump" => a.max_jump = value.parse()?,
            "--both-starts" => a.both_starts = value.parse()?,
            "--centroid-start" => a.centroid_start = value.parse()?,
            "--smooth" => a.smooth = value.parse()?,
            "--smooth-upper" => a.smooth_upper = Some(value.parse()?),
            "--degree" => a.degree = value.parse()?,
            "--from-truth" => a.from_truth = value.parse()?,
            "--clean" => a.clean = value.parse()?,
            "--tracked" => a.tracked = value.parse()?,
            "--iterations" => a.iterations = value.parse()?,
            "--max-area" => a.max_area = value.parse()?,
            "--jump-factor" => a.jump_factor = value.parse()?,
            "--min-step" => a.min_step = value.parse()?,
            "--anneal" => a.anneal = value.parse()?,
            "--cascade" => a.cascade = value.parse()?,
            "--refine" => a.refine = value.parse()?,
            "--lip-band" => a.lip_band = value.parse()?,
            "--boi-weight" => a.boi_weight = value.parse()?,
            "--refine-robust" => {
                let v: Vec<f64> = value.split(',').map(str::parse).collect::<Result<_, _>>()?;
                a.refine_robust = (v[0], *v.get(1).unwrap_or(&v[0]));
            }
            "--refine-anneal" => a.refine_anneal = value.parse()?,
            "--refine-iterations" => a.refine_iterations = value.parse()?,
            "--both-ways" => a.both_ways = value.parse()?,
            "--robust" => {
                let v: Vec<f64> = value.split(',').map(str::parse).collect::<Result<_, _>>()?;
                a.robust = (v[0], *v.get(1).unwrap_or(&v[0]));
            }
            "--ring-scales" => {
                a.ring_scales = value.split(',').map(str::parse).collect::<Result<_, _>>()?
            }
            _ => bail!("unknown option {flag}"),
        }
    }
    Ok(a)
}

/// Everything loaded: cameras, jaws, masks per frame (camera order), true poses.
struct Scene {
    cameras: Vec<TrackCamera>,
    jaws: [JawModel; 2],
    init: [Pose; 2],
    /// `masks[jaw][k][camera]`, frame k counted from the init frame.
    masks: [Vec<Vec<Option<Mask>>>; 2],
    truth: [Vec<Pose>; 2],
    mandible: Mesh,
}

fn load(dir: &str, frames: usize, lips: bool) -> Result<Scene> {
    let capture = Capture::open(dir)?;
    let truth: Truth = capture
        .load_truth()?
        .context("the capture has no truth/ folder")?;
    let names = capture.cameras().to_vec();
    let cams = truth.cameras.cameras_in_order(&names)?;
    let cameras: Vec<TrackCamera> = names
        .iter()
        .zip(cams)
        .map(|(name, camera)| TrackCamera {
            exposure_offset: -truth
                .sync
                .subframe
                .as_ref()
                .and_then(|s| s.get(name).copied())
                .unwrap_or(0.0),
            ..TrackCamera::new(name.clone(), camera)
        })
        .collect();
    let init = capture.load_init()?;
    let first = init.frame;
    let available =
        (truth.poses.first_frame + truth.poses.upper.len() as i64 - first).max(0) as usize;
    let frames = frames.min(available);
    let mut masks: [Vec<Vec<Option<Mask>>>; 2] = Default::default();
    let mut true_poses: [Vec<Pose>; 2] = Default::default();
    let mut jaws = Vec::new();
    let mut init_poses = Vec::new();
    for (j, jaw) in Jaw::BOTH.iter().enumerate() {
        let model = JawModel::new(jaw.as_str(), capture.load_mesh(*jaw)?);
        let clicks = match jaw {
            Jaw::Upper => &init.upper,
            Jaw::Lower => &init.lower,
        };
        let clicks: Vec<InitClick> = clicks
            .iter()
            .map(|c| InitClick {
                vertex: c.vertex,
                pixels: c.pixels.iter().map(|(n, p)| (n.clone(), *p)).collect(),
            })
            .collect();
        init_poses.push(initial_pose(&model.mesh, jaw.as_str(), &clicks, &cameras)?);
        for k in 0..frames as i64 {
            let sync = first + k;
            let mut row = Vec::new();
            for name in &names {
                let own = sync + truth.sync.offsets.get(name).copied().unwrap_or(0);
                let file = u32::try_from(own)
                    .ok()
                    .and_then(|f| capture.mask_file(name, *jaw, f));
                row.push(match file {
                    Some(rel) => Some(to_render_mask(&load_mask(&capture.path(rel))?)),
                    None => None,
                });
            }
            masks[j].push(row);
            let pose_of = |v: &Vec<Pose>| v[(sync - truth.poses.first_frame) as usize];
            true_poses[j].push(match jaw {
                Jaw::Upper => pose_of(&truth.poses.upper),
                Jaw::Lower => pose_of(&truth.poses.lower),
            });
        }
        jaws.push(model);
    }
    let [mut upper, mut lower]: [JawModel; 2] =
        jaws.try_into().map_err(|_| anyhow::anyhow!("two jaws"))?;
    if lips {
        let axis = occlusal_axis(&upper.mesh, &lower.mesh);
        upper.lip_side = axis;
        lower.lip_side = axis.map(|a| -a);
    }
    Ok(Scene {
        cameras,
        jaws: [upper, lower],
        init: [init_poses[0], init_poses[1]],
        masks,
        truth: true_poses,
        mandible: capture.load_mandible_or_lower()?,
    })
}

/// Replaces every mask that exists by the jaw's clean silhouette at the true poses: the pixels
/// whose front-most surface (both jaws, by depth) is that jaw's.
fn clean_masks(scene: &mut Scene) {
    use jawkit_render::cpu::{Rect, rasterise_ids};
    use jawkit_render::project_mesh_with_depth;
    for k in 0..scene.truth[0].len() {
        let mut both = Mesh::default();
        for j in 0..2 {
            let m = &scene.jaws[j].mesh;
            let base = both.positions.len() as u32;
            both.positions.extend(
                m.positions
                    .iter()
                    .map(|p| scene.truth[j][k].transform_point(*p)),
            );
            both.triangles
                .extend(m.triangles.iter().map(|t| t.map(|i| i + base)));
            both.boi.extend((0..m.triangles.len()).map(|t| m.is_boi(t)));
        }
        let split = scene.jaws[0].mesh.positions.len() as u32;
        for (c, cam) in scene.cameras.iter().enumerate() {
            let (pm, depth) = project_mesh_with_depth(&both, &Pose::IDENTITY, &cam.camera);
            let (w, h) = (cam.camera.width, cam.camera.height);
            let ids = rasterise_ids(&pm, &depth, Rect::full(w, h));
            for j in 0..2 {
                if scene.masks[j][k][c].is_none() {
                    continue;
                }
                let data = ids
                    .ids
                    .iter()
                    .map(|&t| {
                        let upper = t != u32::MAX && pm.triangles[t as usize][0] < split;
                        u8::from(t != u32::MAX && upper == (j == 0))
                    })
                    .collect();
                scene.masks[j][k][c] = Some(Mask {
                    width: w,
                    height: h,
                    data,
                });
            }
        }
    }
}

fn to_render_mask(m: &jawkit_capture::images::Mask) -> Mask {
    Mask {
        width: m.width,
        height: m.height,
        data: m.to_bytes(),
    }
}

fn refs(row: &[Option<Mask>]) -> Vec<Option<&Mask>> {
    row.iter().map(Option::as_ref).collect()
}

fn tracker(scene: &Scene, mode: Mode, a: &Args) -> Tracker {
    let mut params = Params {
        mode,
        ..Params::default()
    };
    params.fast.polish_evaluations = a.polish;
    params.fast.prior_weight = a.prior;
    params.fast.paper_safeguard = a.safeguard;
    params.fast.over_coverage_weight = a.over;
    params.lost.min_mask_px = a.min_px;
    params.lost.ring_scales = a.ring_scales.clone();
    params.fast.attraction_weight = a.attract;
    params.lost.max_jump_mm = a.max_jump;
    params.fast.also_from_previous = a.both_starts;
    params.lost.centroid_start = a.centroid_start;
    params.fast.max_iterations = a.iterations;
    params.fast.anneal_iterations = a.anneal;
    params.fast.robust_px = a.robust;
    params.lost.max_area_error_pct = a.max_area;
    params.lost.area_jump_factor = a.jump_factor;
    params.fast.min_step_mm = a.min_step;
    params.fast.min_step_deg = a.min_step;
    params.fast.lip_band_px = a.lip_band;
    params.fast.boi_weight = a.boi_weight;
    if let Some(r) = params.fast.refine.as_mut() {
        r.robust_px = a.refine_robust;
        r.anneal_iterations = a.refine_anneal;
        r.max_iterations = a.refine_iterations;
    }
    if !a.refine {
        params.fast.refine = None;
    }
    Tracker::new(
        scene.cameras.clone(),
        params,
        Box::new(CpuRasteriser {
            single_threaded: true,
        }),
    )
}

/// Tracks both jaws over the first `n` frames; returns the results and thread-CPU ms per frame.
fn run(
    scene: &Scene,
    t: &Tracker,
    n: usize,
    (rounds, both_ways): (u32, bool),
) -> Result<([Vec<JawFrame>; 2], f64)> {
    let sw = Stopwatch::start();
    if rounds > 0 {
        let frames: [Vec<Vec<Option<&Mask>>>; 2] =
            [0, 1].map(|j| scene.masks[j][..n].iter().map(|r| refs(r)).collect());
        let pair = Pair {
            jaws: [&scene.jaws[0], &scene.jaws[1]],
            frames: [&frames[0], &frames[1]],
            initial: scene.init,
            backwards: false,
        };
        let mut out = t.track_pair(&pair, rounds)?;
        if both_ways {
            backwards(scene, t, &frames, rounds, &mut out)?;
        }
        return Ok((out, sw.cpu_seconds() * 1e3 / n as f64));
    }
    let mut out: [Vec<JawFrame>; 2] = Default::default();
    for (j, slot) in out.iter_mut().enumerate() {
        let frames: Vec<Vec<Option<&Mask>>> = scene.masks[j][..n].iter().map(|r| refs(r)).collect();
        let others: Vec<Vec<Option<&Mask>>> =
            scene.masks[1 - j][..n].iter().map(|r| refs(r)).collect();
        *slot = t.track_sequence(&scene.jaws[j], &frames, &others, scene.init[j])?;
    }
    Ok((out, sw.cpu_seconds() * 1e3 / n as f64))
}

/// `--both-ways`: tracks the frames again from the last one backwards (starting at the forward
/// fit there) and keeps, per frame and jaw, the backward fit where only it is tracked or both
/// are and its first pass' paper energy is lower (`backward::prefer_backward`, as the stage
/// does); then fills the untracked frames again.
fn backwards(
    scene: &Scene,
    t: &Tracker,
    frames: &[Vec<Vec<Option<&Mask>>>; 2],
    rounds: u32,
    out: &mut [Vec<JawFrame>; 2],
) -> Result<()> {
    let n = out[0].len();
    let back: [Vec<Vec<Option<&Mask>>>; 2] =
        [0, 1].map(|j| frames[j].iter().rev().cloned().collect());
    let pair = Pair {
        jaws: [&scene.jaws[0], &scene.jaws[1]],
        frames: [&back[0], &back[1]],
        initial: [out[0][n - 1].pose, out[1][n - 1].pose],
        backwards: true,
    };
    let mut b = t.track_pair(&pair, rounds)?;
    for (j, bj) in b.iter_mut().enumerate() {
        bj.reverse();
        let mut took = 0;
        for (f, g) in out[j].iter_mut().zip(bj.iter()) {
            if jawkit_track::backward::prefer_backward(f, g) {
                *f = g.clone();
                took += 1;
            }
        }
        println!("both ways: jaw {j} took {took} backward frames");
    }
    let [u, l] = out;
    fill_hidden_pair(
        [u, l],
        [&scene.jaws[0], &scene.jaws[1]],
        &GapRule::default(),
    );
    Ok(())
}

/// A diagnostic: every frame started from its TRUE pose (no tracking): how far the optimiser
/// walks from the truth shows whether the energy's minimum lies at the truth.
fn run_from_truth(
    scene: &Scene,
    t: &Tracker,
    n: usize,
    rounds: u32,
) -> Result<([Vec<JawFrame>; 2], f64)> {
    let sw = Stopwatch::start();
    let mut out: [Vec<JawFrame>; 2] = Default::default();
    for (j, slot) in out.iter_mut().enumerate() {
        for k in 0..n {
            let start = jawkit_track::Start::initial(scene.truth[j][k]);
            let masks = refs(&scene.masks[j][k]);
            let f = if rounds > 0 {
                let other = OtherJaw {
                    model: &scene.jaws[1 - j],
                    pose: scene.truth[1 - j][k],
                };
                t.track_frame(&scene.jaws[j], &masks, &[], Some(&other), &start)?
            } else {
                let others = refs(&scene.masks[1 - j][k]);
                t.track_frame(&scene.jaws[j], &masks, &others, None, &start)?
            };
            slot.push(f);
        }
    }
    Ok((out, sw.cpu_seconds() * 1e3 / n as f64))
}

/// The area error at the true poses per jaw and frame, each camera at its exposure, and
/// whether the frame is occluded ([`floor_frame_exposed`]).
fn floor(scene: &Scene, t: &Tracker) -> Result<(Vec<f64>, Vec<bool>)> {
    let mut area = Vec::new();
    let mut occluded = Vec::new();
    for k in 0..scene.truth[0].len() {
        let masks = [refs(&scene.masks[0][k]), refs(&scene.masks[1][k])];
        let cams = exposed_at_truth_frame(&t.cameras, [&scene.truth[0], &scene.truth[1]], k);
        let f = floor_frame_exposed(
            t,
            [&scene.jaws[0], &scene.jaws[1]],
            [&masks[0], &masks[1]],
            [scene.truth[0][k], scene.truth[1][k]],
            &cams,
        )?;
        area.extend(f.area_error_pct.iter().filter(|a| a.is_finite()));
        occluded.push(f.occluded);
    }
    Ok((area, occluded))
}

fn report(scene: &Scene, name: &str, res: &[Vec<JawFrame>; 2], ms: f64, occluded: &[bool]) {
    let n = res[0].len();
    let rel: Vec<f64> = (0..n)
        .map(|k| {
            let truth = [scene.truth[0][k], scene.truth[1][k]];
            relative_error_mm(&scene.mandible, truth, [res[0][k].pose, res[1][k].pose])
        })
        .collect();
    let area: Vec<f64> = res.iter().flatten().map(|f| f.area_error_pct).collect();
    let evals: u64 = res.iter().flatten().map(|f| f.evaluations).sum();
    println!(
        "{name}: {n} frames, {ms:.1} ms per frame, {:.1} paper-energy evaluations per frame and jaw",
        evals as f64 / (2 * n) as f64
    );
    println!("  area_error_pct mean {:.3}", mean(&area));
    println!(
        "  relative_mm median {:.3} p95 {:.3} max {:.3}",
        quantile(&rel, 0.5),
        quantile(&rel, 0.95),
        quantile(&rel, 1.0)
    );
    let split = |want: bool| -> Vec<f64> {
        rel.iter()
            .zip(occluded)
            .filter(|(_, o)| **o == want)
            .map(|(r, _)| *r)
            .collect()
    };
    let (occ, clear) = (split(true), split(false));
    println!(
        "  relative_mm occluded ({} frames) median {:.3} p95 {:.3}; clear ({} frames) median {:.3} p95 {:.3}",
        occ.len(),
        quantile(&occ, 0.5),
        quantile(&occ, 0.95),
        clear.len(),
        quantile(&clear, 0.5),
        quantile(&clear, 0.95)
    );
    for (j, jaw) in ["upper", "lower"].iter().enumerate() {
        let (rot, trans): (Vec<f64>, Vec<f64>) = (0..n)
            .map(|k| {
                let (t, got) = (&scene.truth[j][k], &res[j][k].pose);
                (rotation_error_deg(t, got), translation_error_mm(t, got))
            })
            .unzip();
        let mut flags: BTreeMap<&str, usize> = BTreeMap::new();
        res[j]
            .iter()
            .for_each(|f| *flags.entry(f.flag.as_str()).or_default() += 1);
        println!(
            "  {jaw}: rotation deg median {:.3} p95 {:.3}; translation mm median {:.3} p95 {:.3}; flags {flags:?}",
            quantile(&rot, 0.5),
            quantile(&rot, 0.95),
            quantile(&trans, 0.5),
            quantile(&trans, 0.95)
        );
    }
    if std::env::var("JAWKIT_TRACK_DEBUG").is_ok() {
        for k in 0..n {
            let et: Vec<f64> = (0..2)
                .map(|j| {
                    let t = tracker(scene, Mode::Fast, &parse_args().unwrap());
                    let ev = t
                        .evaluator(&scene.jaws[j], &refs(&scene.masks[j][k]))
                        .unwrap();
                    ev.energy(&scene.truth[j][k]).unwrap().energy
                })
                .collect();
            println!(
                "    frame {k}: energy at truth {:.1} / {:.1}, tracked {:.1} / {:.1}",
                et[0], et[1], res[0][k].energy, res[1][k].energy
            );
            let err: Vec<f64> = (0..2)
                .map(|j| {
                    max_vertex_distance(&scene.jaws[j].mesh, &scene.truth[j][k], &res[j][k].pose)
                })
                .collect();
            let px: Vec<u64> = (0..2)
                .map(|j| scene.masks[j][k].iter().flatten().map(Mask::count).sum())
                .collect();
            let moved: Vec<f64> = (0..2)
                .map(|j| {
                    let prev = scene.truth[j][k.saturating_sub(1)];
                    max_vertex_distance(&scene.jaws[j].mesh, &prev, &scene.truth[j][k])
                })
                .collect();
            println!(
                "    frame {k}: mask px {px:?}, true motion {:.2} / {:.2} mm, jaw error {:.2} / {:.2} mm",
                moved[0], moved[1], err[0], err[1]
            );
            println!(
                "    frame {k}: rel {:.3} mm, area {:.2} / {:.2} %, flags {} / {}",
                rel[k],
                res[0][k].area_error_pct,
                res[1][k].area_error_pct,
                res[0][k].flag.as_str(),
                res[1][k].flag.as_str()
            );
        }
    }
    axes(scene, res);
    let worst = (0..n)
        .max_by(|&a, &b| rel[a].total_cmp(&rel[b]))
        .unwrap_or(0);
    let lost = res
        .iter()
        .flatten()
        .filter(|f| f.flag == Flag::Lost)
        .count();
    println!(
        "  worst frame {worst} ({:.3} mm); lost jaw-frames {lost}",
        rel[worst]
    );
}

/// Per jaw, the median absolute rotation error (deg) about, and centroid translation error
/// (mm) along, the first camera's axes (x right, y down, z along its rays: depth), and the
/// frame-to-frame correlation of the errors (near 1: a slow bias or drift; near 0: noise).
fn axes(scene: &Scene, res: &[Vec<JawFrame>; 2]) {
    let r = DMat3::from_quat(scene.cameras[0].camera.extrinsic.rotation);
    for (j, jaw) in ["upper", "lower"].iter().enumerate() {
        let c = scene.jaws[j].centroid;
        let errs: Vec<[f64; 6]> = (0..res[j].len())
            .map(|k| {
                let (t, g) = (scene.truth[j][k], res[j][k].pose);
                let w = r * so3_log(g.rotation * t.rotation.inverse());
                let d = r * (g.transform_point(c) - t.transform_point(c));
                [
                    w.x.to_degrees(),
                    w.y.to_degrees(),
                    w.z.to_degrees(),
                    d.x,
                    d.y,
                    d.z,
                ]
            })
            .collect();
        let med: Vec<String> = (0..6)
            .map(|i| {
                let v: Vec<f64> = errs.iter().map(|e| e[i].abs()).collect();
                let m: Vec<f64> = errs.iter().map(|e| e[i]).collect();
                let mean_signed = mean(&m);
                let lag: f64 = errs.windows(2).map(|w| w[0][i] * w[1][i]).sum::<f64>()
                    / errs.iter().map(|e| e[i] * e[i]).sum::<f64>().max(1e-300);
                format!(
                    "{:.3} (mean {:+.3}, lag-1 corr {:.2})",
                    quantile(&v, 0.5),
                    mean_signed,
                    lag
                )
            })
            .collect();
        println!(
            "  {jaw} in cam0 axes: rot deg x {} y {} z {}; centroid mm x {} y {} z(depth) {}",
            med[0], med[1], med[2], med[3], med[4], med[5]
        );
    }
}

/// The results with every jaw's tracked poses smoothed (`jawkit_track::smooth`).
fn smoothed(scene: &Scene, res: &[Vec<JawFrame>; 2], a: &Args) -> [Vec<JawFrame>; 2] {
    let mut out = res.clone();
    for (j, frames) in out.iter_mut().enumerate() {
        let half_window = match j {
            0 => a.smooth_upper.unwrap_or(a.smooth),
            _ => a.smooth,
        };
        let p = SmoothParams {
            half_window,
            degree: a.degree,
        };
        smooth_frames(frames, &scene.jaws[j], &p);
    }
    out
}

fn main() -> Result<()> {
    let args = parse_args()?;
    let mut scene = load(&args.dir, args.frames, args.lips)?;
    if args.clean {
        clean_masks(&mut scene);
        println!("masks replaced by clean renders at the true poses (no noise, no lips)");
    }
    let n = scene.truth[0].len();
    for (j, jaw) in ["upper", "lower"].iter().enumerate() {
        let e = max_vertex_distance(&scene.jaws[j].mesh, &scene.init[j], &scene.truth[j][0]);
        println!("{jaw}: the clicked initial pose is {e:.3} mm (max vertex) from the truth");
    }
    let fast = tracker(&scene, Mode::Fast, &args);
    if args.cascade {
        return cascade(&scene, &fast, &args);
    }
    let (floor_area, occluded) = floor(&scene, &fast)?;
    println!(
        "{} frames from the init frame; {} cameras; floor (area error at the true poses): mean {:.3} %, median {:.3} %",
        n,
        scene.cameras.len(),
        mean(&floor_area),
        quantile(&floor_area, 0.5)
    );
    let (res, ms) = if args.tracked {
        run(&scene, &fast, n, (args.rounds, args.both_ways))?
    } else {
        run_from_truth(&scene, &fast, n, args.rounds)?
    };
    report(
        &scene,
        if args.tracked {
            "fast"
        } else {
            "fast from the truth"
        },
        &res,
        ms,
        &occluded,
    );
    if args.smooth > 0 {
        let s = smoothed(&scene, &res, &args);
        report(
            &scene,
            &format!(
                "fast smoothed (half window {}, degree {})",
                args.smooth, args.degree
            ),
            &s,
            ms,
            &occluded,
        );
    }
    if args.from_truth && args.tracked {
        let (res, ms) = run_from_truth(&scene, &fast, n, args.rounds)?;
        report(
            &scene,
            "fast, every frame started at its true pose (diagnostic)",
            &res,
            ms,
            &occluded,
        );
    }
    let m = args.paper_frames.min(n);
    if m > 0 {
        let (fast_m, fast_ms) = run(&scene, &fast, m, (args.rounds, false))?;
        let paper = tracker(&scene, Mode::Paper, &args);
        let (res, ms) = run(&scene, &paper, m, (args.rounds.min(1), false))?;
        report(&scene, "paper", &res, ms, &occluded[..m]);
        report(
            &scene,
            "fast (same frames as paper)",
            &fast_m,
            fast_ms,
            &occluded[..m],
        );
        println!(
            "speed-up fast vs paper on the same {m} frames: {:.0}x",
            ms / fast_ms
        );
    }
    Ok(())
}

/// One chained frame as the stage tracks it: keys of both jaws' starts, and the result.
fn keyed_frame(
    scene: &Scene,
    t: &Tracker,
    masks: &[Vec<Vec<Option<Mask>>>; 2],
    hist: &[Vec<JawFrame>; 2],
    k: usize,
    a: &Args,
) -> Result<([StartKey; 2], [JawFrame; 2])> {
    let ks = [0, 1].map(|j| StartKey::of(&start_from(&hist[j], scene.init[j])));
    let starts = [ks[0].start(), ks[1].start()];
    let m = [refs(&masks[0][k]), refs(&masks[1][k])];
    let f = t.track_pair_frame(
        [&scene.jaws[0], &scene.jaws[1]],
        [&m[0], &m[1]],
        &starts,
        a.rounds,
    )?;
    Ok((ks, f))
}

/// Flips `n` boundary teeth pixels (a teeth pixel with a background 4-neighbour) to background,
/// evenly spaced: the small re-segmentation of `tests/tracking_rerun.rs`.
fn flip_boundary(m: &mut Mask, n: usize) {
    let (w, h) = (m.width as usize, m.height as usize);
    let on = |d: &[u8], x: usize, y: usize| d[y * w + x] != 0;
    let mut boundary = Vec::new();
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let d = &m.data;
            if on(d, x, y)
                && !(on(d, x - 1, y) && on(d, x + 1, y) && on(d, x, y - 1) && on(d, x, y + 1))
            {
                boundary.push(y * w + x);
            }
        }
    }
    let step = (boundary.len() / n).max(1);
    for &i in boundary.iter().step_by(step).take(n) {
        m.data[i] = 0;
    }
}

/// The longest cascade [`cascade`] follows (a longer one is reported as this long).
const CASCADE_CAP: usize = 60;

/// The incremental experiment: tracks the frames chained with keyed starts (as the stage),
/// then for each of 5 scattered frames flips 8 boundary pixels of cam0's lower mask and
/// re-tracks from there until both jaws' start keys equal the first run's: prints how many
/// frames each re-segmentation re-tracks, and the accuracy of the keyed chain.
fn cascade(scene: &Scene, t: &Tracker, a: &Args) -> Result<()> {
    let n = scene.truth[0].len();
    let sw = Stopwatch::start();
    let mut hist: [Vec<JawFrame>; 2] = Default::default();
    let mut keys = Vec::new();
    for k in 0..n {
        let (key, f) = keyed_frame(scene, t, &scene.masks, &hist, k, a)?;
        keys.push(key);
        for (j, f) in f.into_iter().enumerate() {
            hist[j].push(f);
        }
    }
    let ms = sw.cpu_seconds() * 1e3 / n as f64;
    let mut filled = hist.clone();
    let [upper, lower] = &mut filled;
    let jaws = [&scene.jaws[0], &scene.jaws[1]];
    fill_hidden_pair([upper, lower], jaws, &GapRule::default());
    let (_, occluded) = floor(scene, t)?;
    report(scene, "keyed chain", &filled, ms, &occluded);
    if a.smooth > 0 {
        report(
            scene,
            "keyed chain smoothed",
            &smoothed(scene, &filled, a),
            ms,
            &occluded,
        );
    }
    let mut total = 0;
    for frac in [0.15, 0.33, 0.5, 0.68, 0.86] {
        let p = (frac * n as f64) as usize;
        let mut masks = scene.masks.clone();
        if let Some(m) = masks[1][p][0].as_mut() {
            flip_boundary(m, 8);
        }
        let mut h2 = [hist[0][..p].to_vec(), hist[1][..p].to_vec()];
        let mut k = p;
        while k < n {
            let (key, f) = keyed_frame(scene, t, &masks, &h2, k, a)?;
            if k > p && key == keys[k] || k - p >= CASCADE_CAP {
                break;
            }
            for (j, f) in f.into_iter().enumerate() {
                h2[j].push(f);
            }
            k += 1;
        }
        println!(
            "re-segmented frame {p}: re-tracked {} frames ({p}..{})",
            k - p,
            k - 1
        );
        total += k - p;
    }
    println!("cascade total: {total} frames of {n} re-tracked");
    Ok(())
}
