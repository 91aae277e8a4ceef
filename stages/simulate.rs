//! `simulate`: makes a synthetic actor's capture folder (issue 3), frame by frame.
//!
//! Reads: nothing. Parameters: the `simulate:` map of an actor in workflow.yaml.
//! Writes: `folder`, a capture folder exactly as capture-format.md lays down, `truth/` included.
//! Work: `jawkit_sim`. Each calibration view and each video moment is an engine item, so a killed
//! simulation resumes where it stopped. With `video: mp4` the items' JPEG frames are encoded
//! into one MP4 per camera at the end (`jawkit_sim::mp4`, the bytes `jawkit simulate --video
//! mp4` writes); the items are keyed with the parameters, `video` included, as every item is.

use anyhow::Result;
use jawkit_engine::{
    Context, Field, Item, OutputKind, OutputSpec, ParamSet, Params, Range, Stage, StageSpec,
    hash::KeyHasher,
};
use jawkit_sim::mp4::{Mp4Frames, VideoForm};
use jawkit_table::{TableBuilder, col_binary, col_str, read_parquet};
use serde::{Deserialize, Serialize};

/// The stage.
pub struct SimulateStage;

/// The parameters of `simulate`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulateParams {
    /// actor preset: actor-a, actor-b, actor-c, tiny
    pub preset: String,
    /// synchronised frames of the motion script (it always covers the whole range)
    pub frames: usize,
    /// random seed (noise, clicks, segmentation errors)
    pub seed: u64,
    /// video and mask size [width, height] in pixels
    pub size: [u32; 2],
    /// simulate sub-frame camera offsets by exposure integration of the flash
    pub subframe: bool,
    /// how each camera's video is written: `frames` (video/<cam>/NNNNNN.jpg) or `mp4` (video/<cam>.mp4, H.264 by ffmpeg)
    pub video: String,
}

impl Default for SimulateParams {
    fn default() -> Self {
        SimulateParams {
            preset: "actor-a".into(),
            frames: 833,
            seed: 1,
            size: [640, 360],
            subframe: true,
            video: "frames".into(),
        }
    }
}

impl ParamSet for SimulateParams {
    fn fields() -> Vec<Field> {
        vec![
            Field::new(
                "preset",
                Range::OneOf(jawkit_actor::preset_names()),
                "actor preset: actor-a, actor-b, actor-c, tiny",
            ),
            Field::new(
                "frames",
                Range::at_least(1.0),
                "synchronised frames of the motion script (it always covers the whole range)",
            ),
            Field::new(
                "seed",
                Range::Any,
                "random seed (noise, clicks, segmentation errors)",
            ),
            Field::new(
                "size",
                Range::each(Range::at_least(1.0)),
                "video and mask size [width, height] in pixels",
            ),
            Field::new(
                "subframe",
                Range::Any,
                "simulate sub-frame camera offsets by exposure integration of the flash",
            ),
            Field::new(
                "video",
                Range::OneOf(&["frames", "mp4"]),
                "how each camera's video is written: `frames` (video/<cam>/NNNNNN.jpg) or `mp4` (video/<cam>.mp4, H.264 by ffmpeg)",
            ),
        ]
    }
}

static SPEC: StageSpec = StageSpec {
    name: "simulate",
    version: 2,
    doc: "renders a synthetic actor through three calibrated cameras into a capture folder",
    inputs: &[],
    params: Params::of::<SimulateParams>(),
    outputs: &[OutputSpec {
        name: "folder",
        kind: OutputKind::Folder,
        doc: "the capture folder",
    }],
};

/// The simulator's options from the stage parameters.
pub fn options(cx: &Context<'_>) -> Result<(String, jawkit_sim::SimOptions)> {
    let p = cx.params::<SimulateParams>()?;
    Ok((
        p.preset,
        jawkit_sim::SimOptions {
            frames: p.frames,
            seed: p.seed,
            size: (p.size[0], p.size[1]),
            subframe: p.subframe,
        },
    ))
}

impl Stage for SimulateStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let (preset, opts) = options(cx)?;
        let sim = jawkit_sim::Simulation::new(&preset, &opts)?;
        let items: Vec<Item> = (0..sim.item_count())
            .map(|i| Item {
                id: sim.item_name(i),
                key: KeyHasher::new("simulate/item")
                    .str(&sim.item_name(i))
                    .finish(),
            })
            .collect();
        let results = cx.items(&items, |i, _| {
            let files = sim.item_files(i)?;
            let paths: Vec<&str> = files.iter().map(|(p, _)| p.as_str()).collect();
            let bytes: Vec<&[u8]> = files.iter().map(|(_, b)| b.as_slice()).collect();
            TableBuilder::new()
                .str("path", &paths)
                .binary("bytes", &bytes)
                .build()
        })?;
        let video = VideoForm::parse(&cx.params::<SimulateParams>()?.video)?;
        let w = cx.folder_writer("folder")?;
        write_folder(&w, &sim, &results, video)?;
        cx.finish_folder("folder", w)
    }
}

/// Adds the capture's files to the folder: the static ones, then every item's, and with
/// [`VideoForm::Mp4`] each camera's frames as one `video/<cam>.mp4` instead of its JPEGs.
fn write_folder(
    w: &jawkit_engine::store::TreeWriter,
    sim: &jawkit_sim::Simulation,
    results: &[std::path::PathBuf],
    video: VideoForm,
) -> Result<()> {
    let mut mp4 = match video {
        VideoForm::Mp4 => Some(Mp4Frames::new()?),
        VideoForm::Frames => None,
    };
    for (p, b) in sim.static_files()? {
        w.add(&p, &b)?;
    }
    for r in results {
        let t = read_parquet(r)?;
        for (p, b) in col_str(&t, "path")?.iter().zip(col_binary(&t, "bytes")?) {
            let taken = match mp4.as_mut() {
                Some(m) => m.take(p, &b)?,
                None => false,
            };
            if !taken {
                w.add(p, &b)?;
            }
        }
    }
    for (p, b) in mp4.map_or(Ok(vec![]), |m| m.encode(jawkit_sim::FPS))? {
        w.add(&p, &b)?;
    }
    Ok(())
}
