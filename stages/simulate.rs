//! `simulate`: makes a synthetic actor's capture folder (issue 3), frame by frame.
//!
//! Reads: nothing. Parameters: the `simulate:` map of an actor in workflow.yaml.
//! Writes: `folder`, a capture folder exactly as capture-format.md lays down, `truth/` included.
//! Work: `jawkit_sim`. Each calibration view and each video moment is an engine item, so a killed
//! simulation resumes where it stopped.

use anyhow::Result;
use jawkit_engine::{
    Context, Item, OutputKind, OutputSpec, ParamSpec, Stage, StageSpec, hash::KeyHasher,
};
use jawkit_table::{TableBuilder, col_binary, col_str, read_parquet};

/// The stage.
pub struct Simulate;

static SPEC: StageSpec = StageSpec {
    name: "simulate",
    version: 2,
    doc: "renders a synthetic actor through three calibrated cameras into a capture folder",
    inputs: &[],
    params: &[
        ParamSpec {
            name: "preset",
            default: "\"actor-a\"",
            doc: "actor preset: actor-a, actor-b, actor-c, tiny",
        },
        ParamSpec {
            name: "frames",
            default: "833",
            doc: "synchronised frames of the motion script (it always covers the whole range)",
        },
        ParamSpec {
            name: "seed",
            default: "1",
            doc: "random seed (noise, clicks, segmentation errors)",
        },
        ParamSpec {
            name: "size",
            default: "[640, 360]",
            doc: "video and mask size [width, height] in pixels",
        },
        ParamSpec {
            name: "subframe",
            default: "true",
            doc: "simulate sub-frame camera offsets by exposure integration of the flash",
        },
    ],
    outputs: &[OutputSpec {
        name: "folder",
        kind: OutputKind::Folder,
        doc: "the capture folder",
    }],
};

/// The simulator's options from the stage parameters.
pub fn options(cx: &Context<'_>) -> Result<(String, jawkit_sim::SimOptions)> {
    let size: [u32; 2] = cx.param("size")?;
    Ok((
        cx.param("preset")?,
        jawkit_sim::SimOptions {
            frames: cx.param("frames")?,
            seed: cx.param("seed")?,
            size: (size[0], size[1]),
            subframe: cx.param("subframe")?,
        },
    ))
}

impl Stage for Simulate {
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
        let w = cx.folder_writer("folder")?;
        for (p, b) in sim.static_files()? {
            w.add(&p, &b)?;
        }
        for r in results {
            let t = read_parquet(&r)?;
            for (p, b) in col_str(&t, "path")?.iter().zip(col_binary(&t, "bytes")?) {
                w.add(p, &b)?;
            }
        }
        cx.finish_folder("folder", w)
    }
}
