//! The command line: parses, then calls one function per command.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use jawkit_engine::lock::WhenBusy;
use jawkit_engine::{
    Engine, Graph, NodeStatus, OutputKind, Reporter, RunOptions, RunSummary, Staleness,
};

use crate::pipeline;
use crate::workflow::Workflow;

/// jawkit: a jaw kinematics model from a multi-camera recording of the teeth.
#[derive(Parser, Debug)]
#[command(name = "jawkit", version, about, long_about = None)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Runs every stale stage of the workflow, in dependency order.
    Run(RunArgs),
    /// Shows each actor's stages as up to date or stale, and why.
    Status {
        #[command(flatten)]
        wf: WorkflowArgs,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Explains in detail why a stage is stale or up to date.
    Explain {
        /// The stage (e.g. `pca`).
        stage: String,
        /// The actor, if the workflow has several.
        #[arg(long)]
        actor: Option<String>,
        #[command(flatten)]
        wf: WorkflowArgs,
    },
    /// Validates a capture folder (no workflow needed) and lists every defect, each with its
    /// file and what to fix; exits 0 when clean, 1 with errors, 3 with warnings only.
    Check {
        /// The capture folder.
        capture: PathBuf,
    },
    /// Writes a synthetic actor's capture folder.
    Simulate(SimulateArgs),
    /// Calibrates one camera (or a stereo pair) from checkerboard images.
    Calibrate(CalibrateArgs),
    /// Prints a stage's output table (the latest run's), or where its folder is; `jawkit show
    /// tracking --frame N --out DIR` writes the overlay of tracked frame N instead.
    Show {
        /// The stage (e.g. `synchronisation`).
        stage: String,
        /// The output to show (default: the first).
        #[arg(long)]
        output: Option<String>,
        /// The actor, if the workflow has several.
        #[arg(long)]
        actor: Option<String>,
        /// How many rows.
        #[arg(long, default_value_t = 20)]
        rows: usize,
        /// `show tracking` only: the synchronised frame whose overlay to write.
        #[arg(long)]
        frame: Option<i64>,
        /// With `--frame`: the folder the overlay PNG is written to.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        #[command(flatten)]
        wf: WorkflowArgs,
    },
    /// Lists the stages with their inputs, parameters and outputs.
    Stages {
        /// Print the README's Markdown tables.
        #[arg(long)]
        markdown: bool,
    },
    /// Benchmarks (see the README's performance table).
    Bench {
        /// What to benchmark.
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Removes artefacts that no node's latest run references.
    Gc {
        #[command(flatten)]
        wf: WorkflowArgs,
    },
    /// The learned rig in use: pose, IK, validation, keyframe animation, export.
    Rig(RigArgs),
}

/// `jawkit bench WHAT`.
#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Paper mode and fast mode on the same first frames of an actor's capture, with the
    /// store's calibration and synchronisation; against the truth where the capture has it.
    Tracking(BenchTrackingArgs),
}

/// `jawkit bench tracking`.
#[derive(Args, Debug)]
pub struct BenchTrackingArgs {
    #[command(flatten)]
    pub wf: WorkflowArgs,
    /// The actor (default: the workflow's first, by name).
    #[arg(long)]
    pub actor: Option<String>,
    /// Frames from init.yaml's frame on (paper mode takes seconds per frame).
    #[arg(long, default_value_t = 10)]
    pub frames: usize,
    /// Also write the result as JSON.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
}

/// Which workflow, with overrides.
#[derive(Args, Debug, Clone)]
pub struct WorkflowArgs {
    /// The workflow file.
    #[arg(long, default_value = "workflow.yaml")]
    pub workflow: PathBuf,
    /// Overrides a workflow value by its dotted path, e.g. `params.bounds.alpha=0.2`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// `jawkit run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub wf: WorkflowArgs,
    /// Run only these actors (repeatable).
    #[arg(long = "actor", value_name = "NAME")]
    pub actors: Vec<String>,
    /// Stop after this stage (and what it needs).
    #[arg(long, value_name = "STAGE")]
    pub until: Option<String>,
    /// Write a JSON summary of what ran and what was cached.
    #[arg(long, value_name = "PATH")]
    pub summary_json: Option<PathBuf>,
    /// No progress bars or notes; warnings and errors only.
    #[arg(long)]
    pub quiet: bool,
}

/// `jawkit simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Actor preset (actor-a, actor-b, actor-c, tiny).
    #[arg(long)]
    pub preset: String,
    /// Output folder (created; must be empty or absent).
    #[arg(long)]
    pub out: PathBuf,
    /// Synchronised frames of the motion script.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Simulate sub-frame camera offsets (exposure integration of the flash).
    #[arg(long)]
    pub subframe: bool,
    /// How the videos are written: `frames` (video/<cam>/NNNNNN.jpg) or `mp4` (video/<cam>.mp4,
    /// encoded from those frames by ffmpeg).
    #[arg(long, value_enum, default_value_t = VideoOut::Frames)]
    pub video: VideoOut,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `jawkit simulate --video`: how a simulated camera's video is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum VideoOut {
    /// A folder of numbered JPEG frames per camera.
    Frames,
    /// One MP4 file per camera (H.264, encoded by ffmpeg).
    Mp4,
}

/// `jawkit calibrate`.
#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// Inner corners of the board, COLSxROWS (e.g. 9x6).
    #[arg(long, value_parser = parse_size)]
    pub board: (u32, u32),
    /// Square size (the unit of the extrinsics).
    #[arg(long, allow_negative_numbers = true)]
    pub square: f64,
    /// Write the result as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// The first camera's images.
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// A second camera's images, paired with the first by order.
    #[arg(long, num_args = 1..)]
    pub stereo: Vec<PathBuf>,
}

fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let (a, b) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{s}` is not WIDTHxHEIGHT"))
    };
    Ok((p(a)?, p(b)?))
}

/// A usage error: reported with exit code 2.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

fn usage(msg: String) -> anyhow::Error {
    anyhow::Error::new(UsageError(msg))
}

/// Runs a parsed command; returns the process exit code.
pub fn main(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Run(a) => run(a),
        Command::Status { wf, json } => status(&wf, json),
        Command::Explain { stage, actor, wf } => explain(&wf, &stage, actor.as_deref()),
        Command::Check { capture } => {
            let c = jawkit_capture::check::check(&capture);
            print!("{c}");
            Ok(c.exit_code())
        }
        Command::Simulate(a) => simulate(a),
        Command::Calibrate(a) => calibrate(a),
        Command::Gc { wf } => gc(&wf),
        Command::Bench {
            what: BenchCommand::Tracking(a),
        } => bench_tracking(&a),
        Command::Rig(a) => rig(a),
        Command::Show {
            stage,
            output,
            actor,
            rows,
            frame,
            out,
            wf,
        } => match (frame, out) {
            (None, None) => show(&wf, &stage, output.as_deref(), actor.as_deref(), rows),
            (Some(k), Some(dir)) if stage == "tracking" => {
                show_tracking_frame(&wf, actor.as_deref(), k, &dir)
            }
            (Some(_), Some(_)) => Err(usage(format!(
                "--frame and --out are for `jawkit show tracking`, not `{stage}`"
            ))),
            _ => Err(usage(
                "`jawkit show tracking` needs both --frame N and --out DIR".into(),
            )),
        },
        Command::Stages { markdown } => {
            print!(
                "{}",
                if markdown {
                    stages_markdown()
                } else {
                    stages_text()
                }
            );
            Ok(0)
        }
    }
}

/// Reads the workflow file with its `--set` overrides; any defect in them is a usage error
/// (exit code 2).
fn load_workflow(wf: &WorkflowArgs) -> Result<Workflow> {
    Workflow::load(&wf.workflow, &wf.sets).map_err(|e| usage(format!("{e:#}")))
}

fn load(wf: &WorkflowArgs) -> Result<(Workflow, Graph)> {
    let w = load_workflow(wf)?;
    let g = pipeline::build(&w)?;
    pipeline::check_params(&w, &g).map_err(|e| usage(format!("{e:#}")))?;
    Ok((w, g))
}

fn select(
    w: &Workflow,
    g: &Graph,
    actors: &[String],
    until: Option<&str>,
) -> Result<Option<BTreeSet<String>>> {
    for a in actors {
        if !w.actors.contains_key(a) {
            let known: Vec<&String> = w.actors.keys().collect();
            return Err(usage(format!(
                "--actor {a}: no such actor in {} (actors: {known:?})",
                w.path.display()
            )));
        }
    }
    if actors.is_empty() && until.is_none() {
        return Ok(None);
    }
    let groups: Vec<String> = if actors.is_empty() {
        w.actors.keys().cloned().collect()
    } else {
        actors.to_vec()
    };
    let mut set = BTreeSet::new();
    for grp in &groups {
        match until {
            Some(st) => {
                let id = format!("{grp}/{st}");
                if g.node(&id).is_none() {
                    return Err(usage(format!(
                        "--until {st}: actor `{grp}` has no stage `{st}` (its stages: {})",
                        stages_of(g, grp)
                    )));
                }
                set.extend(g.upstream(&id));
            }
            None => set.extend(
                g.nodes()
                    .iter()
                    .filter(|n| &n.group == grp)
                    .map(|n| n.id.clone()),
            ),
        }
    }
    Ok(Some(set))
}

/// The stages of one actor's graph, comma-separated, for error messages.
fn stages_of(g: &Graph, actor: &str) -> String {
    let names: Vec<&str> = g
        .nodes()
        .iter()
        .filter(|n| n.group == actor)
        .map(|n| n.stage_name())
        .collect();
    names.join(", ")
}

fn run(a: RunArgs) -> Result<i32> {
    let (w, g) = load(&a.wf)?;
    let only = select(&w, &g, &a.actors, a.until.as_deref())?;
    let engine = Engine::open(&w.store, Reporter::new(a.quiet), WhenBusy::Wait)?;
    let summary = engine.run(&g, &RunOptions { only })?;
    publish(&engine, &w, &g, &summary)?;
    if let Some(p) = &a.summary_json {
        write_summary(p, &summary)?;
    }
    if !a.quiet {
        print_summary(&summary);
    }
    let failed: Vec<&RunSummary> = summary
        .iter()
        .filter(|s| s.status == NodeStatus::Failed)
        .collect();
    if !failed.is_empty() {
        let names: Vec<&str> = failed.iter().map(|f| f.node.as_str()).collect();
        eprintln!(
            "error: {} stage(s) failed: {} (the reasons are above)",
            failed.len(),
            names.join(", ")
        );
    }
    Ok(if failed.is_empty() { 0 } else { 1 })
}

fn print_summary(s: &[RunSummary]) {
    for r in s {
        let status = match r.status {
            NodeStatus::Ran => "ran",
            NodeStatus::Cached => "cached",
            NodeStatus::Failed => "FAILED",
            NodeStatus::Skipped => "skipped",
        };
        let items = if r.items_ran + r.items_cached > 0 {
            format!("  items: {} ran, {} cached", r.items_ran, r.items_cached)
        } else {
            String::new()
        };
        eprintln!(
            "{:<10} {:<16} {:<8} {:>8.2} s{items}",
            r.group, r.stage, status, r.seconds
        );
    }
}

fn write_summary(p: &Path, s: &[RunSummary]) -> Result<()> {
    let runs: Vec<serde_json::Value> = s
        .iter()
        .map(|r| {
            serde_json::json!({
                "actor": r.group,
                "stage": r.stage,
                "status": r.status,
                "items_ran": r.items_ran,
                "items_cached": r.items_cached,
                "seconds": r.seconds,
                "reruns": r.reruns,
                "warnings": r.warnings,
                "error": r.error,
            })
        })
        .collect();
    let text = serde_json::to_string_pretty(&serde_json::json!({ "runs": runs }))?;
    jawkit_table::write_output(p, text.as_bytes())
}

/// Copies every report folder that this run produced or reused to `reports/`.
fn publish(engine: &Engine, w: &Workflow, g: &Graph, s: &[RunSummary]) -> Result<()> {
    for r in s
        .iter()
        .filter(|r| matches!(r.status, NodeStatus::Ran | NodeStatus::Cached))
    {
        let Some(node) = g.node(&r.node) else {
            continue;
        };
        let has_report = node
            .stage
            .spec()
            .outputs
            .iter()
            .any(|o| o.name == "report" && o.kind == OutputKind::Folder);
        if !has_report {
            continue;
        }
        let Some(rec) = engine.store.latest(&r.node) else {
            continue;
        };
        let art = rec.outputs["report"];
        let src = engine.store.artefact_path(&art);
        let dest = pipeline::publish_dir(w, &r.group);
        for e in engine.store.tree_manifest(&art.hash)? {
            let bytes = std::fs::read(src.join(&e.path))?;
            let to = dest.join(&e.path);
            if std::fs::read(&to).ok().as_deref() != Some(bytes.as_slice()) {
                jawkit_table::write_atomic(&to, &bytes)?;
            }
        }
    }
    Ok(())
}

fn status(wf: &WorkflowArgs, json: bool) -> Result<i32> {
    let (w, g) = load(wf)?;
    let engine = Engine::open_read_only(&w.store, Reporter::silent())?;
    let st = jawkit_engine::status(&engine.store, &g)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&st)?);
        return Ok(0);
    }
    for s in &st {
        match &s.state {
            Staleness::UpToDate => println!("{:<10} {:<16} up to date", s.group, s.stage),
            Staleness::Stale(r) => {
                println!("{:<10} {:<16} stale: {}", s.group, s.stage, r.join("; "))
            }
        }
    }
    Ok(0)
}

fn node_id(w: &Workflow, g: &Graph, stage: &str, actor: Option<&str>) -> Result<String> {
    let actor = match actor {
        Some(a) => a.to_string(),
        None if w.actors.len() == 1 => w.actors.keys().next().unwrap().clone(),
        None => {
            let known: Vec<&String> = w.actors.keys().collect();
            return Err(usage(format!(
                "the workflow has several actors; say which with --actor (one of {known:?})"
            )));
        }
    };
    let id = format!("{actor}/{stage}");
    if g.node(&id).is_none() {
        return Err(usage(format!(
            "actor `{actor}` has no stage `{stage}` (its stages: {})",
            stages_of(g, &actor)
        )));
    }
    Ok(id)
}

fn explain(wf: &WorkflowArgs, stage: &str, actor: Option<&str>) -> Result<i32> {
    let (w, g) = load(wf)?;
    let id = node_id(&w, &g, stage, actor)?;
    let engine = Engine::open_read_only(&w.store, Reporter::silent())?;
    for l in jawkit_engine::explain(&engine.store, &g, &id)? {
        println!("{l}");
    }
    Ok(0)
}

fn show(
    wf: &WorkflowArgs,
    stage: &str,
    output: Option<&str>,
    actor: Option<&str>,
    rows: usize,
) -> Result<i32> {
    let (w, g) = load(wf)?;
    let id = node_id(&w, &g, stage, actor)?;
    let engine = Engine::open_read_only(&w.store, Reporter::silent())?;
    let Some(rec) = engine.store.latest(&id) else {
        anyhow::bail!(
            "`{id}` has not run in {} yet; run `jawkit run --until {stage}`",
            w.store.display()
        );
    };
    let name = match output {
        Some(o) => o.to_string(),
        None => g.node(&id).unwrap().stage.spec().outputs[0]
            .name
            .to_string(),
    };
    let Some(a) = rec.outputs.get(&name) else {
        let have: Vec<&String> = rec.outputs.keys().collect();
        return Err(usage(format!(
            "`{id}` has no output `{name}` (outputs: {have:?})"
        )));
    };
    let p = engine.store.artefact_path(a);
    if a.kind == OutputKind::Folder {
        println!("{}", p.display());
        return Ok(0);
    }
    let t = jawkit_table::read_parquet(&p)?;
    let text = jawkit_table::to_text(&t, rows);
    println!("{} ({} rows)\n{text}", p.display(), t.num_rows());
    Ok(0)
}

/// `jawkit show tracking --frame N --out DIR`: the overlay of one tracked frame, from the
/// store's latest tracking, calibration, synchronisation and capture runs and the capture
/// folder, written to `DIR/tracking_frame_NNNNNN.png`.
fn show_tracking_frame(
    wf: &WorkflowArgs,
    actor: Option<&str>,
    frame: i64,
    out: &Path,
) -> Result<i32> {
    use crate::overlays::{Scene, SceneTables};
    let (w, g) = load(wf)?;
    let id = node_id(&w, &g, "tracking", actor)?;
    let actor = id.split('/').next().unwrap_or_default().to_string();
    let engine = Engine::open_read_only(&w.store, Reporter::silent())?;
    let store = &engine.store;
    if store.latest(&id).is_none() {
        anyhow::bail!(
            "`{id}` has not run in {} yet; run `jawkit run --until tracking` (with `poses: tracking`)",
            w.store.display()
        );
    }
    let table =
        |stage: &str, output: &str| crate::bench::latest_table(store, &actor, stage, output);
    let poses = jawkit_tables::tracking::read(&table("smoothing", "poses")?)?;
    let (cameras, offsets) = (
        table("calibration", "cameras")?,
        table("synchronisation", "offsets")?,
    );
    let (meshes, video_files) = (
        table("capture", "meshes")?,
        table("capture", "video_files")?,
    );
    let mask_files = table("capture", "mask_files")?;
    let tables = SceneTables {
        cameras: &cameras,
        offsets: &offsets,
        meshes: &meshes,
        video_files: &video_files,
        mask_files: &mask_files,
    };
    let root = crate::bench::capture_folder(&w, store, &actor)?;
    let f = Scene::read(&root, &tables, &poses)?.overlay(frame)?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("--out {}: cannot create the folder", out.display()))?;
    let p = out.join(format!("{}.png", f.name));
    jawkit_table::write_atomic(&p, &f.png)?;
    println!("{}", p.display());
    Ok(0)
}

fn bench_tracking(a: &BenchTrackingArgs) -> Result<i32> {
    let (w, _) = load(&a.wf)?;
    let actor = match &a.actor {
        Some(x) if w.actors.contains_key(x) => x.clone(),
        Some(x) => {
            let known: Vec<&String> = w.actors.keys().collect();
            return Err(usage(format!(
                "--actor {x}: no such actor (actors: {known:?})"
            )));
        }
        None => w
            .actors
            .keys()
            .next()
            .cloned()
            .context("the workflow has no actor")?,
    };
    if a.frames == 0 {
        return Err(usage("--frames must be at least 1".into()));
    }
    let engine = Engine::open_read_only(&w.store, Reporter::silent())?;
    let scene = crate::bench::load(&w, &engine.store, &actor, a.frames)?;
    let b = crate::bench::run(&scene)?;
    print!("{}", b.text());
    if let Some(p) = &a.json {
        let text = serde_json::to_string_pretty(&b.json())?;
        jawkit_table::write_output(p, text.as_bytes())?;
    }
    Ok(0)
}

fn simulate(a: SimulateArgs) -> Result<i32> {
    if a.out.exists() && !a.out.is_dir() {
        return Err(usage(format!(
            "--out {}: this is a file, not a folder; give a new or empty folder",
            a.out.display()
        )));
    }
    let listing = a.out.is_dir().then(|| std::fs::read_dir(&a.out));
    if let Some(l) = listing {
        let mut l =
            l.with_context(|| format!("--out {}: cannot list the folder", a.out.display()))?;
        if l.next().is_some() {
            return Err(usage(format!(
                "--out {}: the folder is not empty; give a new or empty folder",
                a.out.display()
            )));
        }
    }
    let mut opts = jawkit_sim::SimOptions {
        seed: a.seed,
        subframe: a.subframe,
        ..Default::default()
    };
    if let Some(f) = a.frames {
        opts.frames = f;
    }
    if let Some(s) = a.size {
        opts.size = s;
    }
    let t0 = std::time::Instant::now();
    let sim = jawkit_sim::Simulation::new(&a.preset, &opts)?;
    let reporter = Reporter::new(a.quiet);
    let bar = reporter.bar("simulate", sim.item_count() as u64);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let video = match a.video {
        VideoOut::Frames => jawkit_sim::mp4::VideoForm::Frames,
        VideoOut::Mp4 => jawkit_sim::mp4::VideoForm::Mp4,
    };
    jawkit_sim::write_capture_atomically(&sim, &a.out, video, &|d, _total| {
        let before = done.swap(d, std::sync::atomic::Ordering::Relaxed);
        bar.inc(d.saturating_sub(before) as u64);
    })
    .with_context(|| format!("writing the capture folder {}", a.out.display()))?;
    bar.finish();
    if !a.quiet {
        eprintln!(
            "wrote {} in {:.1} s",
            a.out.display(),
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(0)
}

/// The image files of the arguments: a file as given, a folder as its `.png`/`.jpg`/`.jpeg`
/// files sorted by name (a usage error when it has none).
fn image_args(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if !p.is_dir() {
            out.push(p.clone());
            continue;
        }
        let mut files: Vec<PathBuf> = std::fs::read_dir(p)
            .with_context(|| format!("cannot list the folder {}", p.display()))?
            .flatten()
            .map(|e| e.path())
            .filter(|f| {
                f.is_file()
                    && f.extension().is_some_and(|e| {
                        ["png", "jpg", "jpeg"]
                            .contains(&e.to_string_lossy().to_ascii_lowercase().as_str())
                    })
            })
            .collect();
        if files.is_empty() {
            return Err(usage(format!(
                "{} is a folder with no .png or .jpg images: give the checkerboard images (files, or a folder of them)",
                p.display()
            )));
        }
        files.sort();
        out.extend(files);
    }
    Ok(out)
}

/// Reads checkerboard images as grey views named by their paths (in parallel, in order); a
/// folder stands for its images.
fn read_views(paths: &[PathBuf]) -> Result<Vec<(String, image::GrayImage)>> {
    use rayon::prelude::*;
    image_args(paths)?
        .par_iter()
        .map(|p| Ok((p.display().to_string(), jawkit_capture::load_gray8(p)?)))
        .collect()
}

fn calibrate(a: CalibrateArgs) -> Result<i32> {
    let (cols, rows) = a.board;
    if !(a.square.is_finite() && a.square > 0.0) {
        return Err(usage(format!(
            "--square {}: give the side of one board square as a positive number (its unit is the unit of the extrinsics, e.g. mm)",
            a.square
        )));
    }
    let t0 = std::time::Instant::now();
    let mut defects: Vec<String> = Vec::new();
    let json = if a.stereo.is_empty() {
        let r = jawkit_calib::calibrate_images(&read_views(&a.images)?, cols, rows, a.square)?;
        eprintln!(
            "RMS {:.4} px over {} views; fx {:.3} fy {:.3} cx {:.3} cy {:.3}; dist {:?}",
            r.rms, r.views_used, r.fx, r.fy, r.cx, r.cy, r.dist
        );
        for o in &r.outliers {
            eprintln!("warning: view {o} is an outlier (RMS well above the others)");
        }
        for v in &r.rejected {
            eprintln!("warning: {}: {}", v.view, v.reason);
        }
        defects.extend(r.views_defect.clone());
        serde_json::to_value(&r)?
    } else {
        let (first, second) = (read_views(&a.images)?, read_views(&a.stereo)?);
        let r = jawkit_calib::calibrate_stereo(&first, &second, cols, rows, a.square)?;
        let t = r.stereo.t;
        eprintln!(
            "first RMS {:.4} px, second RMS {:.4} px; baseline T = [{:.4}, {:.4}, {:.4}] (|T| = {:.4})",
            r.first.rms,
            r.second.rms,
            t[0],
            t[1],
            t[2],
            (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt()
        );
        for (which, c) in [("first", &r.first), ("second (--stereo)", &r.second)] {
            defects.extend(
                c.views_defect
                    .as_ref()
                    .map(|d| format!("{which} camera: {d}")),
            );
        }
        serde_json::to_value(&r)?
    };
    eprintln!("calibrated in {:.3} s", t0.elapsed().as_secs_f64());
    let text = serde_json::to_string_pretty(&json)?;
    match &a.json {
        Some(p) => jawkit_table::write_output(p, text.as_bytes())?,
        None => println!("{text}"),
    }
    // A degenerate view set fits any focal length: the result is written (as
    // `views_defect`), but the command fails so that no one takes it for a calibration.
    for d in &defects {
        eprintln!("error: the intrinsics are not trustworthy: {d}");
    }
    Ok(if defects.is_empty() { 0 } else { 1 })
}

fn gc(wf: &WorkflowArgs) -> Result<i32> {
    let w = load_workflow(wf)?;
    let engine = Engine::open(&w.store, Reporter::new(false), WhenBusy::Wait)?;
    let r = engine.store.gc()?;
    println!(
        "removed {} run records, {} item records, {} tables and {} folders ({:.1} MB of tables)",
        r.runs,
        r.items,
        r.objects,
        r.trees,
        r.bytes as f64 / 1e6
    );
    Ok(0)
}

/// The stage reference as Markdown (the README embeds it; a test keeps the two equal).
pub fn stages_markdown() -> String {
    let mut s = String::new();
    s.push_str("| stage | what it does | reads | writes |\n|---|---|---|---|\n");
    for st in crate::stages::all() {
        let sp = st.spec();
        let ins: Vec<String> = sp.inputs.iter().map(|i| format!("`{}`", i.name)).collect();
        let outs: Vec<String> = sp.outputs.iter().map(|o| format!("`{}`", o.name)).collect();
        s.push_str(&format!(
            "| `{}` | {} | {} | {} |\n",
            sp.name,
            sp.doc,
            ins.join(", "),
            outs.join(", ")
        ));
    }
    s.push_str("\n| parameter | default | valid | meaning |\n|---|---|---|---|\n");
    for st in crate::stages::all() {
        let sp = st.spec();
        for p in sp.declared_params() {
            s.push_str(&format!(
                "| `params.{}.{}` | `{}` | {} | {} |\n",
                sp.name,
                p.name,
                json_text(&p.default),
                p.range,
                p.doc
            ));
        }
    }
    s
}

/// A parameter's default as the README shows it: JSON, with `, ` between list elements.
fn json_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(json_text).collect();
            format!("[{}]", items.join(", "))
        }
        v => v.to_string(),
    }
}

fn stages_text() -> String {
    let mut s = String::new();
    for st in crate::stages::all() {
        let sp = st.spec();
        s.push_str(&format!("{} (v{}): {}\n", sp.name, sp.version, sp.doc));
        for i in sp.inputs {
            s.push_str(&format!(
                "  reads  {:<18} {}{}\n",
                i.name,
                i.doc,
                if i.optional { " (optional)" } else { "" }
            ));
        }
        for p in sp.declared_params() {
            s.push_str(&format!(
                "  param  {:<18} = {:<10} ({}) {}\n",
                p.name,
                json_text(&p.default),
                p.range,
                p.doc
            ));
        }
        for o in sp.outputs {
            s.push_str(&format!("  writes {:<18} {}\n", o.name, o.doc));
        }
    }
    s
}

// ---- `jawkit rig` (issue 11): argument parsing, then calls into jawkit-rig. ----

/// `jawkit rig`.
#[derive(Args, Debug)]
pub struct RigArgs {
    /// The rig command.
    #[command(subcommand)]
    pub command: RigCommand,
}

/// Which actor's rig, from which workflow, with which decoder.
#[derive(Args, Debug)]
pub struct RigCommon {
    #[command(flatten)]
    pub wf: WorkflowArgs,
    /// The actor (needed when the workflow has several).
    #[arg(long)]
    pub actor: Option<String>,
    /// The decoder: `refined` (Eq. 5 plus the residual decoder) or `eq5` (the paper's).
    #[arg(long, default_value = "refined")]
    pub model: jawkit_rig::Decoder,
}

/// The `jawkit rig` commands.
#[derive(Subcommand, Debug)]
pub enum RigCommand {
    /// The relative pose T(d) as a 4x4 matrix, quaternion and translation.
    Pose {
        #[command(flatten)]
        rig: RigCommon,
        /// The rig parameters D1,D2,D3.
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
        d: [f64; 3],
        /// Move a d outside the bounds onto them instead of failing.
        #[arg(long)]
        clamp: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Inverse kinematics (Eq. 10): the valid d that moves a mandible point to a target.
    Ik {
        #[command(flatten)]
        rig: RigCommon,
        /// A vertex id of the mandible mesh.
        #[arg(long, conflicts_with = "point", required_unless_present = "point")]
        vertex: Option<usize>,
        /// A point X,Y,Z in the mandible mesh's frame (mm).
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
        point: Option<[f64; 3]>,
        /// The target X,Y,Z in the upper-teeth frame (mm).
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
        target: [f64; 3],
        /// The current pose D1,D2,D3 to start from (default 0,0,0, moved onto the bounds).
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
        from: Option<[f64; 3]>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Checks relative poses (or upper/lower pairs) against the model.
    Validate {
        #[command(flatten)]
        rig: RigCommon,
        /// A Parquet file: frame, qw, qx, qy, qz, tx, ty, tz (and jaw for upper/lower pairs).
        poses: PathBuf,
        /// The verdict's threshold on the distance to the model (mm).
        #[arg(long, default_value_t = jawkit_rig::validate::DEFAULT_THRESHOLD_MM)]
        threshold: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Interpolates keyframes to per-frame poses: `.parquet` or `.glb`.
    Animate {
        #[command(flatten)]
        rig: RigCommon,
        /// KEYS.yaml: `keys: [{t: 0.0, d: [d1, d2, d3]}, ...]`.
        keys: PathBuf,
        /// The output file, `.parquet` or `.glb`.
        #[arg(long)]
        out: PathBuf,
        /// Frames per second.
        #[arg(long, default_value_t = 30.0)]
        fps: f64,
        /// Cubic (Catmull-Rom) interpolation instead of linear.
        #[arg(long)]
        smooth: bool,
        /// Move keys outside the bounds onto them instead of failing.
        #[arg(long)]
        clamp: bool,
    },
    /// The interactive viewer: three sliders, drag IK and keyframes on a local web page.
    Serve {
        #[command(flatten)]
        rig: RigCommon,
        /// The port on 127.0.0.1 (0: any free port); the address is printed as the first line.
        #[arg(long, default_value_t = 8765)]
        port: u16,
    },
    /// Writes the rig (decoders, bounds, metadata) as JSON (docs/rig-export.md).
    Export {
        #[command(flatten)]
        rig: RigCommon,
        /// The output JSON file.
        #[arg(long)]
        out: PathBuf,
    },
}

fn parse_vec3(s: &str) -> std::result::Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| format!("`{s}` is not three numbers A,B,C"))?;
    v.try_into()
        .map_err(|_| format!("`{s}` is not three numbers A,B,C"))
}

fn rig_model(c: &RigCommon) -> Result<jawkit_rig::RigModel> {
    let (w, g) = load(&c.wf)?;
    let actor = match &c.actor {
        Some(a) => a.clone(),
        None => node_id(&w, &g, "reduction", None)?
            .split('/')
            .next()
            .unwrap_or_default()
            .to_string(),
    };
    let engine = Engine::open_read_only(&w.store, Reporter::silent())?;
    let origin = jawkit_rig::store::Origin {
        workflow: &c.wf.workflow,
        sets: &c.wf.sets,
        actor: &actor,
    };
    jawkit_rig::store::load(&engine.store, &g, &origin, c.model)
}

fn print_answer(
    v: &serde_json::Value,
    json: bool,
    text: fn(&serde_json::Value) -> String,
) -> Result<i32> {
    if json {
        println!("{}", serde_json::to_string_pretty(v)?);
    } else {
        print!("{}", text(v));
    }
    Ok(0)
}

fn rig(a: RigArgs) -> Result<i32> {
    use jawkit_rig::cmd;
    match a.command {
        RigCommand::Pose {
            rig,
            d,
            clamp,
            json,
        } => {
            let v = cmd::pose(&rig_model(&rig)?, d, clamp)?;
            print_answer(&v, json, cmd::pose_text)
        }
        RigCommand::Ik {
            rig,
            vertex,
            point,
            target,
            from,
            json,
        } => {
            let h = match (vertex, point) {
                (Some(i), _) => cmd::Handle::Vertex(i),
                (None, Some(p)) => cmd::Handle::Point(glam::DVec3::from_array(p)),
                (None, None) => return Err(usage("give --vertex ID or --point X,Y,Z".into())),
            };
            let v = cmd::ik(&rig_model(&rig)?, h, glam::DVec3::from_array(target), from)?;
            print_answer(&v, json, cmd::ik_text)
        }
        RigCommand::Validate {
            rig,
            poses,
            threshold,
            json,
        } => {
            let v = cmd::validate_file(&rig_model(&rig)?, &poses, threshold)?;
            print_answer(&v, json, cmd::validate_text)
        }
        RigCommand::Animate {
            rig,
            keys,
            out,
            fps,
            smooth,
            clamp,
        } => {
            let how = if smooth {
                jawkit_rig::animate::Interpolation::Smooth
            } else {
                jawkit_rig::animate::Interpolation::Linear
            };
            eprintln!(
                "{}",
                cmd::animate(&rig_model(&rig)?, &keys, &out, fps, how, clamp)?
            );
            Ok(0)
        }
        RigCommand::Serve { rig, port } => serve(&rig, port),
        RigCommand::Export { rig, out } => {
            eprintln!("{}", cmd::export(&rig_model(&rig)?, &out)?);
            Ok(0)
        }
    }
}

/// `rig serve`: loads the rig, binds, prints the address as the first line of stdout, serves.
fn serve(rig: &RigCommon, port: u16) -> Result<i32> {
    use std::io::Write;
    let s = jawkit_rig::serve::Serve::bind(rig_model(rig)?, port)?;
    println!("{}", s.url());
    std::io::stdout().flush()?;
    eprintln!("serving the rig viewer; stop with Ctrl-C");
    s.run()?;
    Ok(0)
}
