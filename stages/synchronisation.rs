//! `synchronisation`: each camera's frame offset from the flash (paper §5), with the sub-frame
//! part estimated from the partial exposure of the transition frames.
//!
//! Reads: `video_files` (capture), `meta` (the camera order), and the capture `folder` as a
//! location. Writes: `offsets` (camera, offset, subframe, flashes, matched, residual) and
//! `intensity` (camera, frame, mean intensity: the series the offsets come from).
//! Work: `jawkit_sync`. Frame means are engine items in chunks of fixed frame ranges keyed by the
//! files' hashes, so adding frames or re-encoding a few rereads only those chunks. A camera
//! whose video is one file (`video/<cam>.mp4`) has one `video_files` row per frame, each with
//! the file's path and hash: its chunk is keyed by the file's hash and the frame range, and
//! decoded from that file by `ffmpeg` ([`jawkit_capture::video_file`]) into memory only, so the
//! frames are never stored twice and a rerun decodes nothing.

use std::collections::BTreeMap;

use anyhow::{Context as _, Result, anyhow};
use jawkit_capture::tables::truth;
use jawkit_capture::tables::vs_truth::{SynchronisationRow, write_synchronisation};
use jawkit_engine::hash::KeyHasher;
use jawkit_engine::{
    Context, Field, InputSpec, Item, OutputKind, OutputSpec, ParamSet, Params, Range, Stage,
    StageSpec,
};
use jawkit_table::{TableBuilder, col_f64, col_i64, col_str, read_parquet};
use serde::{Deserialize, Serialize};

/// The stage.
pub struct SynchronisationStage;

/// The parameters of `synchronisation`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SynchronisationParams {
    /// frames per cached chunk of intensity reads
    pub chunk: usize,
    /// the cameras' transfer curve (light = value^gamma); means are taken in linear light
    pub gamma: f64,
}

impl Default for SynchronisationParams {
    fn default() -> Self {
        SynchronisationParams {
            chunk: 64,
            gamma: 2.2,
        }
    }
}

impl ParamSet for SynchronisationParams {
    fn fields() -> Vec<Field> {
        vec![
            Field::new(
                "chunk",
                Range::at_least(1.0),
                "frames per cached chunk of intensity reads",
            ),
            Field::new(
                "gamma",
                Range::positive(),
                "the cameras' transfer curve (light = value^gamma); means are taken in linear light",
            ),
        ]
    }
}

static SPEC: StageSpec = StageSpec {
    name: "synchronisation",
    version: 1,
    doc: "integer and sub-frame offsets of every camera from the flash",
    inputs: &[
        InputSpec {
            name: "video_files",
            doc: "the video frames (capture.video_files)",
            optional: false,
        },
        InputSpec {
            name: "meta",
            doc: "capture.meta (camera order)",
            optional: false,
        },
        InputSpec {
            name: "folder",
            doc: "the capture folder (location only)",
            optional: false,
        },
        InputSpec {
            name: "truth",
            doc: "capture.truth, to compare against (synthetic actors)",
            optional: true,
        },
    ],
    params: Params::of::<SynchronisationParams>(),
    outputs: &[
        OutputSpec {
            name: "offsets",
            kind: OutputKind::Table,
            doc: "per camera: offset (frames), subframe, flashes seen, matched, residual",
        },
        OutputSpec {
            name: "intensity",
            kind: OutputKind::Table,
            doc: "per camera and frame: mean intensity (0..1)",
        },
        OutputSpec {
            name: "vs_truth",
            kind: OutputKind::Table,
            doc: "per camera: true and found offset, exact (bool), sub-frame error (frames)",
        },
    ],
};

impl Stage for SynchronisationStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let prm = cx.params::<SynchronisationParams>()?;
        let transfer = jawkit_sync::intensity::Transfer::Gamma(prm.gamma);
        let root = cx.input_path("folder")?.to_path_buf();
        let cameras: Vec<String> = col_str(&cx.read_table("meta")?, "cameras")?[0]
            .split(',')
            .map(str::to_string)
            .collect();
        let files = cx.read_table("video_files")?;
        let (cam, frame, path, hash) = (
            col_str(&files, "camera")?,
            col_i64(&files, "frame")?,
            col_str(&files, "path")?,
            col_str(&files, "hash")?,
        );
        let chunks = chunks(&cameras, &cam, prm.chunk, &root)?;
        let items = chunk_items(&chunks, &frame, &hash);
        let streams = Streams::default();
        let results = cx.items(&items, |i, _| {
            let (_, rows) = &chunks[i];
            let frames: Vec<i64> = rows.iter().map(|&i| frame[i]).collect();
            let means = match &path[rows[0]] {
                p if jawkit_capture::is_video_file(p) => {
                    decoded_means(&root, p, &frames, transfer, &streams)?
                }
                _ => rows
                    .iter()
                    .map(|&i| {
                        jawkit_sync::mean_intensity(&root.join(&path[i]), transfer)
                            .with_context(|| path[i].clone())
                    })
                    .collect::<Result<_>>()?,
            };
            TableBuilder::new()
                .i64("frame", rows.iter().map(|&i| frame[i]).collect())
                .f64("mean", means)
                .build()
        })?;
        let mut series: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        let (mut ic, mut ifr, mut im) = (vec![], vec![], vec![]);
        for ((c, _), r) in chunks.iter().zip(&results) {
            let t = read_parquet(r)?;
            for (f, m) in col_i64(&t, "frame")?.into_iter().zip(col_f64(&t, "mean")?) {
                series.entry(c.clone()).or_default().push(m);
                ic.push(c.clone());
                ifr.push(f);
                im.push(m);
            }
        }
        let r = jawkit_sync::offsets_with_reference(
            &series,
            &cameras[0],
            &jawkit_sync::FlashParams::default(),
        )
        .map_err(|e| anyhow!("synchronising {}: {e}", root.display()))?;
        cx.write_table("offsets", &offsets_table(&cameras, &r)?)?;
        cx.write_table(
            "intensity",
            &TableBuilder::new()
                .str("camera", &ic)
                .i64("frame", ifr)
                .f64("mean", im)
                .build()?,
        )?;

        let truth = truth::read_optional(cx.read_optional_table("truth")?.as_ref())?;
        cx.write_table("vs_truth", &vs_truth(&cameras, &r, &truth.sync_yaml)?)
    }
}

/// The video files probed in this run, each once (a rerun whose chunks are all cached probes
/// none).
type Streams = std::sync::Mutex<BTreeMap<String, jawkit_capture::VideoStream>>;

/// The mean intensities of `frames` (consecutive) of a video file, decoded in one pass from
/// the first: the frames are decoded into memory, measured and dropped, never stored.
fn decoded_means(
    root: &std::path::Path,
    rel: &str,
    frames: &[i64],
    transfer: jawkit_sync::intensity::Transfer,
    streams: &Streams,
) -> Result<Vec<f64>> {
    use jawkit_capture::video_file;
    let path = root.join(rel);
    let cached = streams.lock().unwrap().get(rel).copied();
    let stream = match cached {
        Some(s) => s,
        None => {
            let s = video_file::probe(&path)?;
            streams.lock().unwrap().insert(rel.to_string(), s);
            s
        }
    };
    let mut means = Vec::with_capacity(frames.len());
    video_file::decode_frames(
        &path,
        &stream,
        frames[0] as u32,
        frames.len() as u32,
        |_, img| {
            means.push(jawkit_sync::mean_intensity_of_dynamic(&img, transfer));
            Ok(())
        },
    )?;
    Ok(means)
}

/// Chunks of `chunk` consecutive video frames of one camera (row indices of `video_files`).
type Chunks = Vec<(String, Vec<usize>)>;

fn chunks(
    cameras: &[String],
    cam: &[String],
    chunk: usize,
    root: &std::path::Path,
) -> Result<Chunks> {
    let mut chunks: Chunks = Vec::new();
    for c in cameras {
        let rows: Vec<usize> = (0..cam.len()).filter(|&i| &cam[i] == c).collect();
        if rows.is_empty() {
            return Err(anyhow!(
                "camera `{c}` has no video frames in {}",
                root.join("video").join(c).display()
            ));
        }
        for part in rows.chunks(chunk.max(1)) {
            chunks.push((c.clone(), part.to_vec()));
        }
    }
    Ok(chunks)
}

/// One item per chunk, keyed by its camera and its frames' numbers and content hashes.
fn chunk_items(chunks: &Chunks, frame: &[i64], hash: &[String]) -> Vec<Item> {
    chunks
        .iter()
        .map(|(c, rows)| {
            let mut k = KeyHasher::new("synchronisation/chunk");
            k.str(c);
            for &i in rows {
                k.str(&frame[i].to_string()).str(&hash[i]);
            }
            Item {
                id: format!(
                    "{c} frames {}..{}",
                    frame[rows[0]],
                    frame[*rows.last().unwrap()]
                ),
                key: k.finish(),
            }
        })
        .collect()
}

/// The `offsets` table: each camera's offset and how it was found.
fn offsets_table(cameras: &[String], r: &jawkit_sync::SyncResult) -> Result<jawkit_table::Batch> {
    let g = |m: &BTreeMap<String, f64>, c: &String| m.get(c).copied().unwrap_or(0.0);
    TableBuilder::new()
        .str("camera", cameras)
        .i64("offset", cameras.iter().map(|c| r.offsets[c]).collect())
        .f64(
            "subframe",
            cameras.iter().map(|c| g(&r.subframe, c)).collect(),
        )
        .i64(
            "flashes",
            cameras
                .iter()
                .map(|c| r.flashes.get(c).map_or(0, |f| f.len() as i64))
                .collect(),
        )
        .i64(
            "matched",
            cameras
                .iter()
                .map(|c| r.matched.get(c).copied().unwrap_or(0) as i64)
                .collect(),
        )
        .f64(
            "residual",
            cameras.iter().map(|c| g(&r.residual, c)).collect(),
        )
        .meta(
            "convention",
            "synchronised frame k = camera frame k + offset; continuous offset = offset + subframe",
        )
        .build()
}

/// Each camera's offset against the truth (`truth/sync.yaml`; no rows for a real capture).
fn vs_truth(
    cameras: &[String],
    r: &jawkit_sync::SyncResult,
    truth_yaml: &str,
) -> Result<jawkit_table::Batch> {
    let mut rows = Vec::new();
    if !truth_yaml.is_empty() {
        let t: jawkit_capture::TruthSync = serde_norway::from_str(truth_yaml)?;
        // Offsets are defined up to a common shift; compare relative to the first camera.
        let (r0, t0) = (
            r.offsets[&cameras[0]],
            t.offsets.get(&cameras[0]).copied().unwrap_or(0),
        );
        let (rc0, tc0) = (
            r.continuous_offset(&cameras[0]).unwrap_or(0.0),
            t.continuous_offset(&cameras[0]).unwrap_or(0.0),
        );
        for c in cameras {
            let Some(&to) = t.offsets.get(c) else {
                continue;
            };
            let sub = t.subframe.is_some().then(|| {
                let found = r.continuous_offset(c).unwrap_or(0.0) - rc0;
                let truth = t.continuous_offset(c).unwrap_or(0.0) - tc0;
                (found - truth).abs()
            });
            rows.push(SynchronisationRow {
                camera: c.clone(),
                true_offset: to,
                offset: r.offsets[c],
                exact: r.offsets[c] - r0 == to - t0,
                subframe_err: sub.unwrap_or(f64::NAN),
            });
        }
    }
    write_synchronisation(&rows)
}
