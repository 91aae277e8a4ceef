//! `jawkit bench tracking`: paper mode and fast mode side by side on the same first frames of
//! an actor's capture, measured against the capture's `truth/` where it has one.
//!
//! The cameras and offsets are the store's: the latest run of the actor's `calibration`
//! (`cameras`) and `synchronisation` (`offsets`), as the tracking stage reads them; a store
//! without them is an error that names the `jawkit run`s which build them. The capture folder
//! is the actor's `capture:` path, or the latest `simulate` output of a `simulate:` actor.
//!
//! Both modes run the library's default parameters ([`jawkit_track::Params`]) from the clicked
//! initial poses, counting with the single-threaded CPU rasteriser, timed in thread CPU time
//! (one core). Fast mode tracks both jaws jointly in [`FAST_ROUNDS`] turns per frame, as the
//! tracking stage does by default; paper mode in [`PAPER_ROUNDS`] (the paper's: each jaw once
//! per frame), as the `track_capture` example does. The two modes take turns frame by
//! frame, so that both are timed under the same load, and fast mode tracks each frame
//! [`FAST_RUNS`] times: its time is the median run's (paper mode runs once). Per mode: ms per frame (both
//! jaws, every camera), the mean area error, and where truth exists the relative pose error
//! ([`jawkit_track::measure::relative_error_mm`]) median and p95; plus the floor, the mean area
//! error at the true poses.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use jawkit_capture::Capture;
use jawkit_capture::images::load_mask;
use jawkit_capture::types::Jaw;
use jawkit_engine::store::{RunRecord, Store};
use jawkit_geometry::{Mesh, Pose};
use jawkit_render::timing::Stopwatch;
use jawkit_render::{CpuRasteriser, Mask};
use jawkit_track::measure::{
    Spread, exposed_at_truth_frame, floor_frame_exposed, mean, quantile, relative_error_mm,
};
use jawkit_track::{
    InitClick, JawFrame, JawModel, Mode, Pair, Params, TrackCamera, Tracker, initial_pose,
};
use serde_json::{Value, json};

use crate::workflow::{Actor, Workflow};

/// Joint turns of both jaws per frame in fast mode (the tracking stage's default).
pub const FAST_ROUNDS: u32 = 1;
/// Runs of fast mode: each frame is tracked this many times (the same fit each time), and
/// its time is the median run's. A frame takes fast mode some 60 ms, so on a shared machine
/// (this one shows a third of its CPU time stolen) a burst of load moves one run's time by a
/// fifth: the four single-run benches of session 14 gave 91–117×. The two modes also take
/// turns frame by frame ([`Scene::run_modes`]), so that both are timed under the same load.
pub const FAST_RUNS: usize = 5;

/// Turns per frame in paper mode: each jaw once.
pub const PAPER_ROUNDS: u32 = 1;

/// What to run when the store lacks the calibration or the offsets (`{actor}`: the actor).
const TO_RUN: &str = "run `jawkit run --actor {actor} --until calibration` and `jawkit run --actor {actor} --until synchronisation` first (a whole `jawkit run` builds both)";

/// The first frames of one actor, loaded.
pub struct Scene {
    /// The actor.
    pub actor: String,
    /// The calibrated cameras (the store's `calibration.cameras`).
    pub cameras: Vec<TrackCamera>,
    /// Upper and lower models, lip sides set.
    pub jaws: [JawModel; 2],
    /// The clicked initial poses.
    pub initial: [Pose; 2],
    /// `masks[jaw][k][camera]`, frame k counted from init.yaml's frame.
    pub masks: [Vec<Vec<Option<Mask>>>; 2],
    /// The true poses per jaw and frame, and the mesh of the relative error, where the capture
    /// has a `truth/` folder.
    pub truth: Option<([Vec<Pose>; 2], Mesh)>,
}

/// One mode's numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeResult {
    /// `paper` or `fast`.
    pub name: &'static str,
    /// Thread CPU time per frame (both jaws, every camera), ms: the median of `runs_ms`.
    pub ms_per_frame: f64,
    /// Each run's thread CPU time per frame, ms, in order ([`FAST_RUNS`] for fast mode, one
    /// for paper mode).
    pub runs_ms: Vec<f64>,
    /// Mean area error over the jaw-frames, %.
    pub area_error_pct: f64,
    /// The relative pose error, where truth exists, mm.
    pub relative_mm: Option<Spread>,
    /// Turns of upper and lower per frame ([`FAST_ROUNDS`], [`PAPER_ROUNDS`]).
    pub rounds: u32,
}

/// The benchmark's result.
#[derive(Clone, Debug, PartialEq)]
pub struct Bench {
    /// The actor.
    pub actor: String,
    /// Frames tracked by each mode.
    pub frames: usize,
    /// Cameras.
    pub cameras: usize,
    /// The mean area error at the true poses, where truth exists, %.
    pub floor_area_error_pct: Option<f64>,
    /// Paper mode, then fast mode.
    pub modes: Vec<ModeResult>,
}

/// The capture folder of an actor: its `capture:` path or its latest simulated folder.
pub fn capture_folder(w: &Workflow, store: &Store, actor: &str) -> Result<PathBuf> {
    match w.actors.get(actor) {
        Some(Actor::Capture { path }) => Ok(path.clone()),
        Some(Actor::Simulate { .. }) => {
            let rec = latest_run(store, actor, "simulate")?;
            Ok(store.artefact_path(&rec.outputs["folder"]))
        }
        Some(Actor::Poses { .. }) => {
            bail!("actor `{actor}` is a pose-only actor: it has no masks to track")
        }
        None => bail!("no actor `{actor}` in {}", w.path.display()),
    }
}

/// The latest run of an actor's stage; missing: an error naming the run to do.
fn latest_run(store: &Store, actor: &str, stage: &str) -> Result<RunRecord> {
    let id = format!("{actor}/{stage}");
    store.latest(&id).with_context(|| {
        format!(
            "`{id}` has not run in {}; {}",
            store.root().display(),
            TO_RUN.replace("{actor}", actor)
        )
    })
}

/// A table output of an actor's stage's latest run; missing: an error naming the run to do.
pub fn latest_table(
    store: &Store,
    actor: &str,
    stage: &str,
    output: &str,
) -> Result<jawkit_table::Batch> {
    let id = format!("{actor}/{stage}");
    let rec = latest_run(store, actor, stage)?;
    let a = rec
        .outputs
        .get(output)
        .with_context(|| format!("`{id}`'s latest run has no output `{output}`"))?;
    jawkit_table::read_parquet(&store.artefact_path(a))
}

/// Loads the first `frames` frames of `actor` from init.yaml's frame on (fewer where the
/// truth or the masks end sooner).
pub fn load(w: &Workflow, store: &Store, actor: &str, frames: usize) -> Result<Scene> {
    let dir = capture_folder(w, store, actor)?;
    let capture = Capture::open(&dir)?;
    let offsets_table = latest_table(store, actor, "synchronisation", "offsets")?;
    let cameras = crate::tracked::track_cameras(
        &latest_table(store, actor, "calibration", "cameras")?,
        &offsets_table,
    )?;
    let names: Vec<&str> = cameras.iter().map(|c| c.name.as_str()).collect();
    let offsets = crate::tracked::frame_offsets(&cameras, &offsets_table)?;
    let init = capture.load_init()?;
    let jaws = JawModel::pair(
        capture.load_mesh(Jaw::Upper)?,
        capture.load_mesh(Jaw::Lower)?,
    );
    let truth = capture.load_truth()?;
    let mut n = frames;
    if let Some(t) = &truth {
        let available = t.poses.first_frame + t.poses.upper.len() as i64 - init.frame;
        n = n.min(available.max(0) as usize);
    }
    let masks = load_masks(&capture, &names, &offsets, init.frame, n)?;
    let initial = initial_poses(&capture, &jaws, &cameras)?;
    let truth = match truth {
        Some(t) => {
            let at = |v: &[Pose], k: usize| v[(init.frame - t.poses.first_frame) as usize + k];
            let per_jaw =
                [&t.poses.upper, &t.poses.lower].map(|v| (0..n).map(|k| at(v, k)).collect());
            Some((per_jaw, capture.load_mandible_or_lower()?))
        }
        None => None,
    };
    Ok(Scene {
        actor: actor.to_string(),
        cameras,
        jaws,
        initial,
        masks,
        truth,
    })
}

/// The masks of `n` synchronised frames from `first` on: `[jaw][k][camera]` (cameras in the
/// order of `names`, each camera's frame k + its offset; `None` where it has no mask).
pub fn load_masks(
    capture: &Capture,
    names: &[&str],
    offsets: &[i64],
    first: i64,
    n: usize,
) -> Result<[Vec<Vec<Option<Mask>>>; 2]> {
    let mut masks: [Vec<Vec<Option<Mask>>>; 2] = Default::default();
    for (j, jaw) in Jaw::BOTH.iter().enumerate() {
        for k in 0..n as i64 {
            let mut row = Vec::new();
            for (c, name) in names.iter().enumerate() {
                let own = u32::try_from(first + k + offsets[c]).ok();
                row.push(match own.and_then(|f| capture.mask_file(name, *jaw, f)) {
                    Some(rel) => Some(render_mask(capture, rel)?),
                    None => None,
                });
            }
            masks[j].push(row);
        }
    }
    Ok(masks)
}

fn render_mask(capture: &Capture, rel: &str) -> Result<Mask> {
    let m = load_mask(&capture.path(rel))?;
    Ok(Mask {
        width: m.width,
        height: m.height,
        data: m.to_bytes(),
    })
}

/// Both jaws' poses from init.yaml's clicks.
fn initial_poses(
    capture: &Capture,
    jaws: &[JawModel; 2],
    cameras: &[TrackCamera],
) -> Result<[Pose; 2]> {
    let init = capture.load_init()?;
    let mut out = [Pose::IDENTITY; 2];
    for (j, clicks) in [&init.upper, &init.lower].into_iter().enumerate() {
        let clicks: Vec<InitClick> = clicks
            .iter()
            .map(|c| InitClick {
                vertex: c.vertex,
                pixels: c.pixels.iter().map(|(n, p)| (n.clone(), *p)).collect(),
            })
            .collect();
        out[j] = initial_pose(&jaws[j].mesh, &jaws[j].name, &clicks, cameras)?;
    }
    Ok(out)
}

impl Scene {
    /// Frames loaded.
    pub fn frames(&self) -> usize {
        self.masks[0].len()
    }

    fn masks(&self, j: usize, k: usize) -> Vec<Option<&Mask>> {
        self.masks[j][k].iter().map(Option::as_ref).collect()
    }

    fn tracker(&self, mode: Mode) -> Tracker {
        let params = Params {
            mode,
            ..Params::default()
        };
        let counter = CpuRasteriser {
            single_threaded: true,
        };
        Tracker::new(self.cameras.clone(), params, Box::new(counter))
    }

    /// Tracks every frame in every mode of `chains`, frame by frame in turn (frame k in
    /// each mode, then frame k + 1), so that the modes are timed under the same load; a
    /// mode with several runs tracks each frame that many times (the same fit each time).
    pub fn run_modes(&self, chains: &mut [Chain]) -> Result<Vec<ModeResult>> {
        let n = self.frames();
        let frames: [Vec<Vec<Option<&Mask>>>; 2] =
            [0, 1].map(|j| (0..n).map(|k| self.masks(j, k)).collect());
        let pair = Pair {
            jaws: [&self.jaws[0], &self.jaws[1]],
            frames: [&frames[0], &frames[1]],
            initial: self.initial,
            backwards: false,
        };
        for k in 0..n {
            for c in chains.iter_mut() {
                c.step(&pair, k).with_context(|| {
                    format!("{} mode on actor `{}`, frame {k}", c.name, self.actor)
                })?;
            }
        }
        Ok(chains.iter_mut().map(|c| c.result(self, &pair)).collect())
    }

    /// The mean area error at the true poses, each camera at its exposure (None without
    /// truth).
    pub fn floor(&self) -> Result<Option<f64>> {
        let Some((truth, _)) = &self.truth else {
            return Ok(None);
        };
        let t = self.tracker(Mode::Fast);
        let mut area = Vec::new();
        for (k, (&upper, &lower)) in truth[0].iter().zip(&truth[1]).enumerate() {
            let m = [self.masks(0, k), self.masks(1, k)];
            let jaws = [&self.jaws[0], &self.jaws[1]];
            let cams = exposed_at_truth_frame(&self.cameras, [&truth[0], &truth[1]], k);
            let f = floor_frame_exposed(&t, jaws, [&m[0], &m[1]], [upper, lower], &cams)?;
            area.extend(f.area_error_pct);
        }
        Ok(Some(mean(&area)))
    }
}

/// One mode's chain of frames in [`Scene::run_modes`]: its tracker, what it has tracked
/// so far and the CPU time of each run.
pub struct Chain {
    /// `paper` or `fast`.
    pub name: &'static str,
    tracker: Tracker,
    rounds: u32,
    /// Per run, the thread CPU seconds over the frames so far.
    seconds: Vec<f64>,
    /// The tracked frames, upper and lower.
    done: [Vec<JawFrame>; 2],
}

impl Chain {
    /// A chain of `mode` with `rounds` turns per frame, each frame tracked `runs` times (at
    /// least once).
    pub fn new(scene: &Scene, name: &'static str, mode: Mode, rounds: u32, runs: usize) -> Chain {
        Chain {
            name,
            tracker: scene.tracker(mode),
            rounds,
            seconds: vec![0.0; runs.max(1)],
            done: [Vec::new(), Vec::new()],
        }
    }

    /// Tracks frame `k` of `pair` from the frames before it, as [`Tracker::track_pair`]
    /// does, once per run, keeping the first run's fit.
    fn step(&mut self, pair: &Pair<'_, '_>, k: usize) -> Result<()> {
        let starts = pair.starts(&self.done);
        let mut first = None;
        for s in &mut self.seconds {
            let sw = Stopwatch::start();
            let f =
                self.tracker
                    .track_pair_frame(pair.jaws, pair.masks(k), &starts, self.rounds)?;
            *s += sw.cpu_seconds();
            first.get_or_insert(f);
        }
        for (j, f) in first.expect("at least one run").into_iter().enumerate() {
            self.done[j].push(f);
        }
        Ok(())
    }

    /// The chain's numbers once every frame is tracked: the gaps filled as
    /// [`Tracker::track_pair`] fills them, the median run's time.
    fn result(&mut self, scene: &Scene, pair: &Pair<'_, '_>) -> ModeResult {
        let n = self.done[0].len();
        pair.fill(&mut self.done);
        let runs_ms: Vec<f64> = self
            .seconds
            .iter()
            .map(|s| s * 1e3 / n.max(1) as f64)
            .collect();
        let area: Vec<f64> = self
            .done
            .iter()
            .flatten()
            .map(|f| f.area_error_pct)
            .collect();
        let relative_mm = scene.truth.as_ref().map(|(truth, mandible)| {
            let rel: Vec<f64> = (0..n)
                .map(|k| {
                    let got = [self.done[0][k].pose, self.done[1][k].pose];
                    relative_error_mm(mandible, [truth[0][k], truth[1][k]], got)
                })
                .collect();
            Spread::of(&rel)
        });
        ModeResult {
            name: self.name,
            ms_per_frame: quantile(&runs_ms, 0.5),
            runs_ms,
            area_error_pct: mean(&area),
            relative_mm,
            rounds: self.rounds,
        }
    }
}

/// Runs both modes on the scene.
pub fn run(scene: &Scene) -> Result<Bench> {
    if scene.frames() == 0 {
        bail!(
            "actor `{}` has no frame to track from init.yaml's frame on",
            scene.actor
        );
    }
    Ok(Bench {
        actor: scene.actor.clone(),
        frames: scene.frames(),
        cameras: scene.cameras.len(),
        floor_area_error_pct: scene.floor()?,
        modes: scene.run_modes(&mut [
            Chain::new(scene, "paper", Mode::Paper, PAPER_ROUNDS, 1),
            Chain::new(scene, "fast", Mode::Fast, FAST_ROUNDS, FAST_RUNS),
        ])?,
    })
}

/// ` (median of N runs: a, b, ...)` where a mode ran more than once.
fn runs_text(runs: &[f64]) -> String {
    if runs.len() < 2 {
        return String::new();
    }
    let each: Vec<String> = runs.iter().map(|v| format!("{v:.1}")).collect();
    format!(" (median of {} runs: {})", runs.len(), each.join(", "))
}

/// A number for JSON: null where it is not finite.
fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

impl Bench {
    /// Paper mode's CPU time over fast mode's.
    pub fn speedup(&self) -> f64 {
        let ms = |n: &str| {
            self.modes
                .iter()
                .find(|m| m.name == n)
                .map(|m| m.ms_per_frame)
        };
        match (ms("paper"), ms("fast")) {
            (Some(p), Some(f)) if f > 0.0 => p / f,
            _ => f64::NAN,
        }
    }

    /// `{"actor", "frames", "cameras", "floor_area_error_pct", "speedup", "modes": {"paper":
    /// {"ms_per_frame", "runs_ms_per_frame", "area_error_pct", "relative_mm": {"median",
    /// "p95"}, "rounds"}, "fast": {...}}}`; `relative_mm` and the floor are null without truth.
    pub fn json(&self) -> Value {
        let modes: serde_json::Map<String, Value> = self
            .modes
            .iter()
            .map(|m| {
                let rel = m.relative_mm.map_or(
                    Value::Null,
                    |s| json!({"median": num(s.median), "p95": num(s.p95)}),
                );
                let v = json!({
                    "ms_per_frame": num(m.ms_per_frame),
                    "runs_ms_per_frame": m.runs_ms.iter().map(|v| num(*v)).collect::<Vec<_>>(),
                    "area_error_pct": num(m.area_error_pct),
                    "relative_mm": rel,
                    "rounds": m.rounds,
                });
                (m.name.to_string(), v)
            })
            .collect();
        json!({
            "actor": self.actor,
            "frames": self.frames,
            "cameras": self.cameras,
            "floor_area_error_pct": self.floor_area_error_pct.map_or(Value::Null, num),
            "speedup": num(self.speedup()),
            "modes": modes,
        })
    }

    /// The printed report: one line per mode.
    pub fn text(&self) -> String {
        let mut out = format!(
            "actor `{}`: {} frames, {} cameras, one core (thread CPU time)\n",
            self.actor, self.frames, self.cameras
        );
        if let Some(f) = self.floor_area_error_pct {
            out.push_str(&format!("floor (area error at the true poses): {f:.3} %\n"));
        }
        for m in &self.modes {
            let rel = m.relative_mm.map_or("no truth".to_string(), |s| {
                format!("relative_mm median {:.3} p95 {:.3}", s.median, s.p95)
            });
            out.push_str(&format!(
                "{:<5}  {:>9.1} ms per frame{}  area error {:.3} %  {rel}\n",
                m.name,
                m.ms_per_frame,
                runs_text(&m.runs_ms),
                m.area_error_pct
            ));
        }
        out.push_str(&format!(
            "fast is {:.0}x faster than paper\n",
            self.speedup()
        ));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_json_has_every_mode_and_nulls_where_nothing_was_measured() {
        let b = Bench {
            actor: "a".into(),
            frames: 3,
            cameras: 2,
            floor_area_error_pct: None,
            modes: vec![
                ModeResult {
                    name: "paper",
                    ms_per_frame: 600.0,
                    runs_ms: vec![600.0],
                    area_error_pct: 1.5,
                    relative_mm: None,
                    rounds: 1,
                },
                ModeResult {
                    name: "fast",
                    ms_per_frame: 6.0,
                    runs_ms: vec![7.0, 5.0, 6.0],
                    area_error_pct: f64::NAN,
                    relative_mm: Some(Spread {
                        median: 0.2,
                        p95: 0.9,
                    }),
                    rounds: 3,
                },
            ],
        };
        let j = b.json();
        assert_eq!(j["speedup"], 100.0);
        assert_eq!(j["modes"]["paper"]["ms_per_frame"], 600.0);
        assert!(j["modes"]["paper"]["relative_mm"].is_null());
        assert!(j["modes"]["fast"]["area_error_pct"].is_null());
        assert_eq!(j["modes"]["fast"]["relative_mm"]["p95"], 0.9);
        assert!(j["floor_area_error_pct"].is_null());
        // Each mode's own turns, not a constant looked up by its name.
        assert_eq!(j["modes"]["fast"]["rounds"], 3);
        assert_eq!(j["modes"]["paper"]["rounds"], 1);
        assert_eq!(
            j["modes"]["fast"]["runs_ms_per_frame"],
            json!([7.0, 5.0, 6.0])
        );
        assert!(b.text().contains("100x"), "{}", b.text());
        assert!(
            b.text()
                .contains("6.0 ms per frame (median of 3 runs: 7.0, 5.0, 6.0)"),
            "{}",
            b.text()
        );
    }
}
