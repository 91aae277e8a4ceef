//! `tracking`: per synchronised frame, the upper and lower teeth poses fitted to the masks by
//! silhouette rendering (paper §4).
//!
//! Reads: `mask_files`, `meshes` and `init` (capture), `cameras` (calibration), `offsets`
//! (synchronisation) and the capture `folder` as a location. Writes `poses`
//! ([`jawkit_tables::tracking`]): one row per frame and jaw; and `frames`: per item (a frame of
//! the forward chain, or of the backward repair, `pass`), the wall
//! time of its tracking and whether this run re-tracked it and why (the engine's reason from
//! the item's named key parts: `mask cam0 lower changed`, `start pose upper changed`, a
//! parameter; the same reasons are in the run record, for `jawkit explain tracking`). Work: `jawkit_track` (both jaws
//! jointly in every frame, [`Tracker::track_frame`] in turns) counting with `jawkit_render`.
//!
//! # Frames and items
//! Synchronised frame k of camera c is that camera's frame k + offset\[c\]; a camera without a
//! mask there is left out of the frame. That frame is exposed at k − subframe\[c\] of the
//! reference camera's clock: each camera's `exposure_offset` (`crate::tracked::track_cameras`),
//! with which the second pass sees the jaw moved by its motion over that fraction of a frame
//! (the motion of the start's two previous fits, where both were `ok`: part of the start's
//! key; turned round for the backward repair, whose chain runs back in time). Frames run from `init.yaml`'s frame to the last one that
//! any camera has a mask for, in order, one engine item per frame ([`Context::item`]; the
//! backward repair below adds one per frame of its stretches). A
//! frame's item key hashes its number, its masks' content hashes in every camera (both jaws),
//! the hashes of the cameras, offsets, meshes and init tables, and its start state: the
//! [`Start`] that `jawkit_track::tracker::start_from` gives from the frames before (from
//! their seeds: the first pass' fits, which each item stores beside the pose it reports, so
//! that the fast mode's second pass, `params.tracking.refine`, changes no start), QUANTISED
//! ([`StartKey`], `jawkit_track::start_key`: rotation vector to 1e-2 rad, translation to
//! 0.5 mm, coarse so that a re-tracked frame's result usually rounds as before; the
//! reference area error and the reference mask size to quarter-octave buckets; the previous
//! frame's fit where that frame was lost, a start of the re-initialisation, on the pose
//! grid). The tracker starts from
//! exactly the quantised start, so an item's result is a function of its key: a fresh run and an
//! incremental one give the same bytes. Re-segmenting frame k reruns frame k, then frame k+1
//! only if k's quantised result changed, and so on: the cascade stops at the first re-tracked
//! frame whose quantised pose (and flag) come out as before. Where frame k lies in a stretch of
//! the backward repair, its backward item reruns too, and the backward items before it in that
//! stretch until their quantised starts meet the first run's again; a re-tracked frame whose
//! flag changes can also move, add or drop a stretch.
//!
//! # The backward repair
//! With `params.tracking.backward` (the default), after the forward chain the stretches where
//! it lost a jaw ([`jawkit_track::backward::windows`]: clusters of lost or re-initialised
//! frames, or of fits the masks hardly fixed, each up to the end of the first run of `ok`
//! frames after it, the anchor) are
//! tracked again backwards in time, both jaws together, from the anchor's fit: frame i starts
//! from the backward results of the frames after it, as a forward frame does from those
//! before. In a frame of a jaw's window, that jaw's backward fit replaces the forward one where
//! it is tracked and the forward one is not, or has the higher paper energy of its first pass
//! (both at the synchronised time). A backward item
//! is keyed as a forward one is (its masks, the shared tables, its quantised start), in its
//! own key domain, and listed in `frames` with `pass = backward`. Its chain starts at the
//! anchor's stored result, so re-tracking a frame changes the backward items of its window
//! only where their quantised starts change, and a window moves only when the flags that
//! define it do, or a fit's curvature crosses a quarter of its jaw's median (which a
//! re-tracked frame moves a little: rarely, a window elsewhere can then appear or go).
//!
//! # Hidden frames
//! A jaw hidden in every mask, or showing a sliver under a tenth of its largest recent mask
//! ([`jawkit_track::Flag::Hidden`], `LostParams::min_mask_fraction`), is not tracked: its item stores
//! the held previous pose, and later frames start from the tracked frames only, as in
//! [`Tracker::track_pair`]. After the last item, [`fill_hidden_pair`] gives each hidden frame the
//! pose interpolated (the default [`GapRule`]) between the tracked frames around it, over the whole sequence, as
//! `track_pair` does, so the table matches the library's sequence (up to the quantised
//! starts). The interpolation is applied to the table, not stored in items, so no item's key
//! depends on a later frame. Each filled row then gets the paper energy and area error at its
//! filled pose ([`rescore`]), not the held pose's that its item stores. The price is that re-tracking a tracked frame on either side of
//! a hidden run, or one of the lower jaw's velocity frames next to it
//! (`jawkit_track::gaps::VELOCITY_FRAMES`), can rewrite that run's rows (derived, not
//! re-tracked: the run's own items stay cached when their quantised starts do). Which frames
//! give a velocity depends on their mask against the jaw's median mask over the sequence
//! (`GapRule::velocity_min_weight`), so a re-segmentation that moves the median can, rarely,
//! change a fill elsewhere; the rows stay derived from cached items.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, Result, bail};
use jawkit_capture::types::{InitYaml, Jaw, from_yaml};
use jawkit_engine::hash::{Hash, KeyHasher};
use jawkit_engine::{
    Context, Field, InputSpec, Item, OutputKind, OutputSpec, ParamSet, Params, Range, Stage,
    StageSpec,
};
use jawkit_geometry::Pose;
use jawkit_render::{CpuRasteriser, Mask, Rasteriser};
use jawkit_table::{Batch, col_i64, col_str};
use jawkit_tables::tracking::{self, FrameRow, PoseRow};
use jawkit_track::backward::{self, BackwardParams, Window, prefer_backward};
use jawkit_track::gaps::GapRule;
use jawkit_track::start_key::{StartKey, quantised};
use jawkit_track::tracker::{fill_hidden_pair, start_from};
use jawkit_track::{
    InitClick, JawFrame, JawModel, Mode, Start, TrackCamera, Tracker, initial_pose,
};
use serde::{Deserialize, Serialize};

/// The stage.
pub struct TrackingStage;

/// The parameters of `tracking`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingParams {
    /// `fast` (Gauss–Newton on a smooth energy) or `paper` (the paper's optimiser)
    pub mode: String,
    /// `auto` (wgpu where a hardware adapter exists, else the CPU), `cpu` or `wgpu`
    pub backend: String,
    /// λ of E = E_SP + λ·E_BND
    pub lambda: f64,
    /// turns of upper and lower per frame, each jaw hidden by the other at its latest pose
    pub rounds: u32,
    /// fast mode: a second pass without the boundary-of-interest term where the masks fix the pose
    pub refine: bool,
    /// track the stretches where the forward chain lost a jaw again, backwards from the firm frames after them
    pub backward: bool,
}

impl Default for TrackingParams {
    fn default() -> Self {
        TrackingParams {
            mode: "fast".into(),
            backend: "auto".into(),
            lambda: 0.4,
            rounds: 1,
            refine: true,
            backward: true,
        }
    }
}

impl ParamSet for TrackingParams {
    fn fields() -> Vec<Field> {
        vec![
            Field::new(
                "mode",
                Range::OneOf(&["fast", "paper"]),
                "`fast` (Gauss–Newton on a smooth energy) or `paper` (the paper's optimiser)",
            ),
            Field::new(
                "backend",
                Range::OneOf(&["auto", "cpu", "wgpu"]),
                "`auto` (wgpu where a hardware adapter exists, else the CPU), `cpu` or `wgpu`",
            ),
            Field::new(
                "lambda",
                Range::at_least(0.0),
                "λ of E = E_SP + λ·E_BND (the paper: 0.4)",
            ),
            Field::new(
                "rounds",
                Range::between(1.0, 10.0),
                "turns of upper and lower per frame, each jaw hidden by the other at its latest pose",
            ),
            Field::new(
                "refine",
                Range::Any,
                "fast mode: a second pass without the boundary-of-interest term where the masks fix the pose (`jawkit_track::fast::Refine`)",
            ),
            Field::new(
                "backward",
                Range::Any,
                "track each stretch where the forward chain lost a jaw, or fitted it with a curvature under a quarter of the jaw's median, again, backwards from the firm frames after it, and keep per frame the fit of lower paper energy (`jawkit_track::backward`)",
            ),
        ]
    }
}

static SPEC: StageSpec = StageSpec {
    name: "tracking",
    version: 5,
    doc: "per frame, the upper and lower teeth poses fitted to the masks by silhouette rendering",
    inputs: &[
        InputSpec {
            name: "mask_files",
            doc: "capture.mask_files",
            optional: false,
        },
        InputSpec {
            name: "meshes",
            doc: "capture.meshes",
            optional: false,
        },
        InputSpec {
            name: "init",
            doc: "capture.init",
            optional: false,
        },
        InputSpec {
            name: "cameras",
            doc: "calibration.cameras",
            optional: false,
        },
        InputSpec {
            name: "offsets",
            doc: "synchronisation.offsets",
            optional: false,
        },
        InputSpec {
            name: "folder",
            doc: "the capture folder (location only)",
            optional: false,
        },
    ],
    params: Params::of::<TrackingParams>(),
    outputs: &[
        OutputSpec {
            name: "poses",
            kind: OutputKind::Table,
            doc: "per frame and jaw: T_world_from_mesh (qw..tz), energy, area error %, iterations, flag, cameras",
        },
        OutputSpec {
            name: "frames",
            kind: OutputKind::Table,
            doc: "per frame of the latest run: wall ms of its tracking, whether it was re-tracked in this run and why",
        },
    ],
};

/// One mask file of the capture.
#[derive(Clone, Debug)]
struct MaskFile {
    path: String,
    hash: String,
}

/// Everything the frames share, read from the inputs.
struct Inputs {
    root: PathBuf,
    cameras: Vec<TrackCamera>,
    /// Per camera (camera order), its offset: synchronised frame k is camera frame k + offset.
    offsets: Vec<i64>,
    jaws: [JawModel; 2],
    init: InitYaml,
    /// (camera index, jaw index, camera frame) → file.
    masks: BTreeMap<(usize, usize, i64), MaskFile>,
    /// The hashes of the cameras, offsets, meshes and init tables.
    shared: [Hash; 4],
}

impl Inputs {
    fn read(cx: &Context<'_>) -> Result<Inputs> {
        let offsets_table = cx.read_table("offsets")?;
        let cameras = crate::tracked::track_cameras(&cx.read_table("cameras")?, &offsets_table)?;
        let offsets = crate::tracked::frame_offsets(&cameras, &offsets_table)?;
        let meshes = cx.read_table("meshes")?;
        let jaws = JawModel::pair(
            jawkit_tables::meshes::read(&meshes, "upper")?,
            jawkit_tables::meshes::read(&meshes, "lower")?,
        );
        let init_text = col_str(&cx.read_table("init")?, "init_yaml")?
            .into_iter()
            .next()
            .context("the init table has no row")?;
        let init: InitYaml = from_yaml(&init_text, "init.yaml")?;
        let masks = read_masks(&cx.read_table("mask_files")?, &cameras)?;
        Ok(Inputs {
            root: cx.input_path("folder")?.to_path_buf(),
            cameras,
            offsets,
            jaws,
            init,
            masks,
            shared: [
                cx.input_hash("cameras")?,
                cx.input_hash("offsets")?,
                cx.input_hash("meshes")?,
                cx.input_hash("init")?,
            ],
        })
    }

    /// The synchronised frames to track: from init.yaml's frame to the last with any mask.
    fn frames(&self) -> Result<std::ops::RangeInclusive<i64>> {
        let first = self.init.frame;
        let last = self
            .masks
            .keys()
            .map(|&(c, _, f)| f - self.offsets[c])
            .max()
            .unwrap_or(i64::MIN);
        if last < first {
            bail!(
                "no camera has a mask at or after init.yaml's frame {first} (synchronised); check init.yaml's `frame` and the masks/ folder"
            );
        }
        Ok(first..=last)
    }

    /// The mask files of synchronised frame k: per jaw, per camera (None: no mask).
    fn frame_masks(&self, k: i64) -> [Vec<Option<&MaskFile>>; 2] {
        [0, 1].map(|j| {
            (0..self.cameras.len())
                .map(|c| self.masks.get(&(c, j, k + self.offsets[c])))
                .collect()
        })
    }

    /// The first frame's poses from the clicks, quantised.
    fn initial_poses(&self) -> Result<[Pose; 2]> {
        let clicks = [&self.init.upper, &self.init.lower];
        let mut out = [Pose::IDENTITY; 2];
        for j in 0..2 {
            let c: Vec<InitClick> = clicks[j]
                .iter()
                .map(|c| InitClick {
                    vertex: c.vertex,
                    pixels: c.pixels.iter().map(|(n, p)| (n.clone(), *p)).collect(),
                })
                .collect();
            let jaw = &self.jaws[j];
            out[j] = quantised(
                &initial_pose(&jaw.mesh, &jaw.name, &c, &self.cameras).with_context(|| {
                    format!(
                        "the initial pose of frame {} (init.yaml's frame)",
                        self.init.frame
                    )
                })?,
            );
        }
        Ok(out)
    }
}

/// The `capture.mask_files` rows by (camera index, jaw index, camera frame).
fn read_masks(
    t: &Batch,
    cameras: &[TrackCamera],
) -> Result<BTreeMap<(usize, usize, i64), MaskFile>> {
    let (cam, jaw, frame) = (
        col_str(t, "camera")?,
        col_str(t, "jaw")?,
        col_i64(t, "frame")?,
    );
    let (path, hash) = (col_str(t, "path")?, col_str(t, "hash")?);
    let mut out = BTreeMap::new();
    for i in 0..cam.len() {
        let Some(c) = cameras.iter().position(|x| x.name == cam[i]) else {
            bail!("{}: camera `{}` is not calibrated", path[i], cam[i]);
        };
        let j = match Jaw::parse(&jaw[i]) {
            Some(Jaw::Upper) => 0,
            Some(Jaw::Lower) => 1,
            None => bail!("{}: jaw {:?} is neither upper nor lower", path[i], jaw[i]),
        };
        let file = MaskFile {
            path: path[i].clone(),
            hash: hash[i].clone(),
        };
        out.insert((c, j, frame[i]), file);
    }
    Ok(out)
}

/// Which chain an item belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pass {
    /// Every frame in order, each from the frames before it.
    Forward,
    /// The backward repair ([`jawkit_track::backward`]), each frame from the frames after it.
    Backward,
}

impl Pass {
    /// The domain of the item keys: a backward item never shares a key with a forward one.
    fn key_domain(self) -> &'static str {
        match self {
            Pass::Forward => "tracking/frame/1",
            Pass::Backward => "tracking/backward/1",
        }
    }

    /// The item's id (the engine's record of why it ran names it).
    fn item_id(self, k: i64) -> String {
        match self {
            Pass::Forward => format!("frame {k:06}"),
            Pass::Backward => format!("frame {k:06} backward"),
        }
    }

    /// The start the tracker runs from: the key's, its motion turned round for a pass that
    /// runs backwards in time ([`Start::reversed_in_time`]).
    fn start(self, key: &StartKey) -> Start {
        match self {
            Pass::Forward => key.start(),
            Pass::Backward => key.start().reversed_in_time(),
        }
    }

    /// The `pass` column of `tracking.frames`.
    fn name(self) -> &'static str {
        match self {
            Pass::Forward => tracking::PASS_FORWARD,
            Pass::Backward => tracking::PASS_BACKWARD,
        }
    }
}

/// The item of synchronised frame k (see the module documentation).
fn frame_item(
    inp: &Inputs,
    pass: Pass,
    k: i64,
    masks: &[Vec<Option<&MaskFile>>; 2],
    starts: &[StartKey; 2],
) -> Item {
    let mut h = KeyHasher::new(pass.key_domain());
    h.str(&k.to_string());
    for s in &inp.shared {
        h.hash(s);
    }
    for per_jaw in masks {
        for m in per_jaw {
            h.str(m.map_or("-", |m| m.hash.as_str()));
        }
    }
    for s in starts {
        h.str(&s.key_text());
    }
    Item {
        id: pass.item_id(k),
        key: h.finish(),
    }
}

/// The named parts of frame k's item key, for the engine's record of why a frame was
/// re-tracked: the shared tables, each camera's mask of each jaw, each jaw's start.
fn frame_parts(
    inp: &Inputs,
    masks: &[Vec<Option<&MaskFile>>; 2],
    starts: &[StartKey; 2],
) -> Vec<(String, Hash)> {
    let names = ["calibration", "sync offsets", "meshes", "init.yaml"];
    let mut parts: Vec<(String, Hash)> = names
        .iter()
        .zip(&inp.shared)
        .map(|(n, h)| (n.to_string(), *h))
        .collect();
    for (jaw, per_jaw) in Jaw::BOTH.iter().zip(masks) {
        for (cam, m) in inp.cameras.iter().zip(per_jaw) {
            let h = Hash::of_bytes(m.map_or("-", |m| m.hash.as_str()).as_bytes());
            parts.push((format!("mask {} {}", cam.name, jaw.as_str()), h));
        }
    }
    for (jaw, s) in Jaw::BOTH.iter().zip(starts) {
        let h = Hash::of_bytes(s.key_text().as_bytes());
        parts.push((format!("start pose {}", jaw.as_str()), h));
    }
    parts
}

/// Loads one mask and checks its size against its camera; errors name the file and frame.
fn load_mask(root: &Path, file: &MaskFile, cam: &TrackCamera, k: i64) -> Result<Mask> {
    let p = root.join(&file.path);
    let m = jawkit_capture::images::load_mask(&p).with_context(|| {
        format!(
            "synchronised frame {k}, camera {}: the mask {} is unreadable; re-export it as a PNG",
            cam.name, file.path
        )
    })?;
    let (w, h) = (cam.camera.width, cam.camera.height);
    if (m.width, m.height) != (w, h) {
        bail!(
            "{}: the mask is {}x{} but camera {}'s images are {w}x{h} (synchronised frame {k}); re-export it at the image size",
            p.display(),
            m.width,
            m.height,
            cam.name
        );
    }
    Ok(Mask {
        width: m.width,
        height: m.height,
        data: m.to_bytes(),
    })
}

/// One jaw's masks of synchronised frame k in camera order (`None` where a camera has none).
fn load_jaw_masks(inp: &Inputs, files: &[Option<&MaskFile>], k: i64) -> Result<Vec<Option<Mask>>> {
    files
        .iter()
        .zip(&inp.cameras)
        .map(|(f, cam)| f.map(|f| load_mask(&inp.root, f, cam, k)).transpose())
        .collect()
}

/// The counter of `backend`: `auto` takes wgpu where a hardware adapter exists.
fn rasteriser(backend: &str) -> Result<Box<dyn Rasteriser>> {
    use jawkit_render::gpu::{WgpuRasteriser, hardware_adapter_available};
    Ok(match backend {
        "cpu" => Box::new(CpuRasteriser::new()),
        "wgpu" => Box::new(WgpuRasteriser::new(true)?),
        _ if hardware_adapter_available() => Box::new(WgpuRasteriser::new(true)?),
        _ => Box::new(CpuRasteriser::new()),
    })
}

/// The tracker of the parameters.
fn make_tracker(inp: &Inputs, prm: &TrackingParams) -> Result<Tracker> {
    Ok(Tracker::new(
        inp.cameras.clone(),
        tracker_params(prm),
        rasteriser(&prm.backend)?,
    ))
}

/// The library's parameters for the stage's.
fn tracker_params(prm: &TrackingParams) -> jawkit_track::Params {
    let mut params = jawkit_track::Params {
        mode: if prm.mode == "paper" {
            Mode::Paper
        } else {
            Mode::Fast
        },
        lambda: prm.lambda,
        ..jawkit_track::Params::default()
    };
    if !prm.refine {
        params.fast.refine = None;
    }
    params
}

/// The work of one item: loads the frame's masks, tracks both jaws, returns the two rows.
fn track_item(
    inp: &Inputs,
    tracker: &Tracker,
    k: i64,
    files: &[Vec<Option<&MaskFile>>; 2],
    starts: &[Start; 2],
    rounds: u32,
) -> Result<Batch> {
    let t0 = Instant::now();
    let owned = [
        load_jaw_masks(inp, &files[0], k)?,
        load_jaw_masks(inp, &files[1], k)?,
    ];
    let masks = [0, 1].map(|j| owned[j].iter().map(Option::as_ref).collect::<Vec<_>>());
    let res = tracker.track_pair_frame(
        [&inp.jaws[0], &inp.jaws[1]],
        [&masks[0][..], &masks[1][..]],
        starts,
        rounds,
    )?;
    let rows: Vec<PoseRow> = res
        .iter()
        .zip(Jaw::BOTH)
        .map(|(f, jaw)| PoseRow {
            frame: k,
            jaw,
            pose: f.pose,
            energy: f.energy,
            area_error_pct: f.area_error_pct,
            iterations: i64::from(f.iterations),
            flag: f.flag.as_str().to_string(),
            cameras: f.cameras.clone(),
            mask_px: i64::try_from(f.mask_px).unwrap_or(i64::MAX),
            curvature: f.curvature,
        })
        .collect();
    let seeds: Vec<tracking::ItemSeed> = res.iter().map(crate::tracked::item_seed).collect();
    tracking::write_item(&rows, &seeds, t0.elapsed().as_secs_f64() * 1e3)
}

/// A row whose pose the fill gave ([`fill_hidden_pair`]: a hidden or lost frame between
/// tracked ones) gets the paper energy and area error at that pose, each camera at its
/// exposure with the motion from the frame before (`before`, its pose in the table), so that
/// every row's numbers are its own pose's. The item stores the held or lost pose's, which
/// no one reads: on actor-a the hidden lower jaw-frames scored 62 % there.
fn rescore(
    inp: &Inputs,
    tracker: &Tracker,
    k: i64,
    j: usize,
    row: &mut PoseRow,
    before: Option<&Pose>,
) -> Result<()> {
    let masks = load_jaw_masks(inp, &inp.frame_masks(k)[j], k)?;
    let motion = before.map(|b| row.pose.compose(&b.inverse()));
    let scored = crate::tracked::score_pose(
        tracker,
        &inp.jaws[j],
        &masks,
        (k, &row.pose),
        motion.as_ref(),
    )?;
    if let Some(e) = scored {
        row.energy = e.energy;
        row.area_error_pct = e.area_error_pct();
    }
    Ok(())
}

/// What the frames did, for the note.
#[derive(Default)]
struct Tally {
    ran: Vec<i64>,
    /// Frames re-tracked by the backward repair (span by span, each from its anchor down).
    ran_backward: Vec<i64>,
    /// Jaw-frames whose backward fit was kept.
    backward_taken: usize,
    cached: usize,
    seconds: f64,
    backend: Option<String>,
}

impl Tally {
    /// One item of `pass` at frame k, tracked (`ran`, since `t0`) or cached.
    fn count(&mut self, pass: Pass, k: i64, ran: bool, t0: Instant) {
        if !ran {
            self.cached += 1;
            return;
        }
        match pass {
            Pass::Forward => self.ran.push(k),
            Pass::Backward => self.ran_backward.push(k),
        }
        self.seconds += t0.elapsed().as_secs_f64();
    }
}

/// `frames 3-5, 9` (sorted), or `none`.
fn frame_list(mut frames: Vec<i64>) -> String {
    if frames.is_empty() {
        return "none".to_string();
    }
    frames.sort_unstable();
    format!("frames {}", tracking::compact_ranges(&frames))
}

/// The one-line summary of the run.
fn note(rows: &[PoseRow], t: &Tally) -> String {
    let area: Vec<f64> = rows
        .iter()
        .map(|r| r.area_error_pct)
        .filter(|a| a.is_finite())
        .collect();
    let mean = area.iter().sum::<f64>() / area.len().max(1) as f64;
    let mut flags: BTreeMap<&str, usize> = BTreeMap::new();
    for r in rows {
        *flags.entry(r.flag.as_str()).or_default() += 1;
    }
    let flags: Vec<String> = flags.iter().map(|(f, n)| format!("{f} {n}")).collect();
    let retracked = frame_list(t.ran.clone());
    let items = t.ran.len() + t.ran_backward.len();
    let speed = match &t.backend {
        Some(b) => format!(
            "{:.1} ms per tracked item ({b})",
            t.seconds * 1e3 / items.max(1) as f64
        ),
        None => "nothing tracked".to_string(),
    };
    let backward = frame_list(t.ran_backward.clone());
    format!(
        "{} frames, {} items: {} tracked, {} cached; mean area error {mean:.3} %; jaw-frames {}; {speed}; backward repair: {} jaw-frames kept, re-tracked {backward}; re-tracked: {retracked}",
        rows.len() / 2,
        items + t.cached,
        items,
        t.cached,
        flags.join(", "),
        t.backward_taken
    )
}

impl Stage for TrackingStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let prm = cx.params::<TrackingParams>()?;
        let inp = Inputs::read(cx)?;
        let mut run = Run::new(&inp, &prm)?;
        run.forward(cx)?;
        if prm.backward {
            run.backward(cx)?;
        }
        let Run {
            mut history,
            mut rows,
            mut tally,
            frames,
            mut tracker,
            first,
            ..
        } = run;
        tally.backend = tracker.as_ref().map(Tracker::backend);
        let [upper, lower] = &mut history;
        fill_hidden_pair(
            [upper, lower],
            [&inp.jaws[0], &inp.jaws[1]],
            &GapRule::default(),
        );
        for (j, frames) in history.iter().enumerate() {
            for (i, f) in frames.iter().enumerate() {
                let row = &mut rows[2 * i + j];
                if row.pose != f.pose {
                    row.pose = f.pose;
                    let before = i.checked_sub(1).map(|b| &frames[b].pose);
                    let t = match &mut tracker {
                        Some(t) => t,
                        none => none.insert(make_tracker(&inp, &prm)?),
                    };
                    rescore(&inp, t, first + i as i64, j, row, before)?;
                }
            }
        }
        cx.note(&note(&rows, &tally));
        cx.write_table("frames", &tracking::write_frames(&frames)?)?;
        cx.write_table("poses", &tracking::write(&rows)?)
    }
}

/// One run of the stage: the frames tracked so far, their rows, and what the items did.
struct Run<'a> {
    inp: &'a Inputs,
    prm: &'a TrackingParams,
    initial: [Pose; 2],
    first: i64,
    /// Per jaw, the frames in order (`history[j][i]` is frame `first + i`).
    history: [Vec<JawFrame>; 2],
    /// Two rows per frame, upper then lower.
    rows: Vec<PoseRow>,
    tally: Tally,
    frames: Vec<FrameRow>,
    tracker: Option<Tracker>,
}

impl<'a> Run<'a> {
    fn new(inp: &'a Inputs, prm: &'a TrackingParams) -> Result<Run<'a>> {
        Ok(Run {
            inp,
            prm,
            initial: inp.initial_poses()?,
            first: *inp.frames()?.start(),
            history: Default::default(),
            rows: Vec::new(),
            tally: Tally::default(),
            frames: Vec::new(),
            tracker: None,
        })
    }

    /// Every frame in order, each from the frames before it.
    fn forward(&mut self, cx: &mut Context<'_>) -> Result<()> {
        let range = self.inp.frames()?;
        let bar = cx.progress("frames", (range.end() - range.start() + 1) as u64);
        for k in range {
            let starts =
                [0, 1].map(|j| StartKey::of(&start_from(&self.history[j], self.initial[j])));
            let (got, seeds, ran) = self.item(cx, Pass::Forward, k, &starts)?;
            self.frames.push(ran);
            for (j, (r, s)) in got.iter().zip(&seeds).enumerate() {
                self.history[j].push(crate::tracked::seeded_frame(r, s)?);
            }
            self.rows.extend(got);
            bar.inc(1);
        }
        bar.finish();
        Ok(())
    }

    /// The backward repair ([`jawkit_track::backward`]): each span of the jaws' windows tracked
    /// from its anchor backwards; a frame of a jaw's window takes the backward fit where it is
    /// the better one.
    fn backward(&mut self, cx: &mut Context<'_>) -> Result<()> {
        let params = BackwardParams::default();
        let windows = [0, 1].map(|j| backward::windows(&self.history[j], &params));
        for span in backward::spans(&windows) {
            self.backward_span(cx, span, &windows)?;
        }
        Ok(())
    }

    /// One span, from `span.anchor - 1` down to `span.first`. Each jaw's chain starts at the
    /// span's anchor, and again at the anchor of each of its own windows in the span
    /// ([`backward::chain_starts_at`]).
    fn backward_span(
        &mut self,
        cx: &mut Context<'_>,
        span: Window,
        windows: &[Vec<Window>; 2],
    ) -> Result<()> {
        let mut chain: [Vec<JawFrame>; 2] = Default::default();
        let mut fallback = [Pose::IDENTITY; 2];
        for i in (span.first..span.anchor).rev() {
            for j in 0..2 {
                if backward::chain_starts_at(&windows[j], &span, i + 1) {
                    chain[j] = backward::chain_seed(&self.history[j], i + 1);
                    fallback[j] = self.history[j][i + 1].seed.pose;
                }
            }
            let k = self.first + i as i64;
            let starts = [0, 1].map(|j| StartKey::of(&start_from(&chain[j], fallback[j])));
            let (got, seeds, ran) = self.item(cx, Pass::Backward, k, &starts)?;
            self.frames.push(ran);
            for j in 0..2 {
                let f = crate::tracked::seeded_frame(&got[j], &seeds[j])?;
                let mine = windows[j].iter().any(|w| w.contains(i));
                if mine && prefer_backward(&self.history[j][i], &f) {
                    self.history[j][i] = f.clone();
                    self.rows[2 * i + j] = got[j].clone();
                    self.tally.backward_taken += 1;
                }
                chain[j].push(f);
            }
        }
        Ok(())
    }

    /// Frame k's item from the given starts: its two rows, their seeds, and its `frames` row.
    fn item(
        &mut self,
        cx: &mut Context<'_>,
        pass: Pass,
        k: i64,
        starts: &[StartKey; 2],
    ) -> Result<(Vec<PoseRow>, Vec<tracking::ItemSeed>, FrameRow)> {
        let files = self.inp.frame_masks(k);
        let item = frame_item(self.inp, pass, k, &files, starts);
        let parts = frame_parts(self.inp, &files, starts);
        let t0 = Instant::now();
        let (inp, prm, tracker) = (self.inp, self.prm, &mut self.tracker);
        let (batch, why) = cx.item_with_parts(&item, &parts, || {
            if tracker.is_none() {
                *tracker = Some(make_tracker(inp, prm)?);
            }
            let t = tracker.as_ref().context("tracker made")?;
            let starts = [0, 1].map(|j| pass.start(&starts[j]));
            track_item(inp, t, k, &files, &starts, prm.rounds)
        })?;
        self.tally.count(pass, k, why.is_some(), t0);
        let got = tracking::read(&batch)?;
        let seeds = tracking::item_seeds(&batch)?;
        if got.len() != 2 || got[0].jaw != Jaw::Upper || got[1].jaw != Jaw::Lower {
            bail!("the stored result of frame {k} is not one upper and one lower row");
        }
        let row = FrameRow {
            frame: k,
            pass: pass.name().into(),
            wall_ms: tracking::item_wall_ms(&batch),
            retracked: why.is_some(),
            reason: why.unwrap_or_default(),
        };
        Ok((got, seeds, row))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use jawkit_geometry::Camera;

    #[test]
    fn the_tables_fitted_flags_are_the_trackers_tracked_ones() {
        use jawkit_track::Flag;
        for f in Flag::ALL {
            let name = f.as_str();
            assert_eq!(
                jawkit_tables::tracking::is_fitted_flag(name),
                f.is_tracked(),
                "{name}"
            );
        }
    }

    #[test]
    fn the_parameters_choose_the_mode_lambda_and_second_pass() {
        let d = tracker_params(&TrackingParams::default());
        assert_eq!(d.mode, Mode::Fast);
        assert!(d.fast.refine.is_some());
        let p = tracker_params(&TrackingParams {
            mode: "paper".into(),
            lambda: 0.7,
            refine: false,
            ..TrackingParams::default()
        });
        assert_eq!((p.mode, p.lambda), (Mode::Paper, 0.7));
        assert!(p.fast.refine.is_none());
    }

    #[test]
    fn a_mask_of_the_wrong_size_or_unreadable_is_an_error_naming_file_and_frame() {
        let dir = tempfile::tempdir().unwrap();
        image::GrayImage::new(4, 3)
            .save(dir.path().join("small.png"))
            .unwrap();
        std::fs::write(dir.path().join("bad.png"), b"not a png").unwrap();
        let cam = TrackCamera {
            name: "cam0".into(),
            camera: Camera {
                width: 8,
                height: 6,
                fx: 10.0,
                fy: 10.0,
                cx: 4.0,
                cy: 3.0,
                dist: [0.0; 5],
                extrinsic: Pose::IDENTITY,
            },
            exposure_offset: 0.0,
        };
        let file = |p: &str| MaskFile {
            path: p.into(),
            hash: String::new(),
        };
        let e = format!(
            "{:#}",
            load_mask(dir.path(), &file("small.png"), &cam, 7).unwrap_err()
        );
        assert!(
            e.contains("small.png")
                && e.contains("4x3")
                && e.contains("8x6")
                && e.contains("frame 7"),
            "{e}"
        );
        let e = format!(
            "{:#}",
            load_mask(dir.path(), &file("bad.png"), &cam, 9).unwrap_err()
        );
        assert!(e.contains("bad.png") && e.contains("frame 9"), "{e}");
    }
}
