//! `capture`: checks a capture folder against the contract and splits it into keyed parts.
//!
//! Reads: `folder`, a capture folder (the user's, or `simulate`'s).
//! Writes one table per part, so that each later stage is keyed only on the part it reads:
//! re-segmenting a few masks changes `files` rows of those masks and nothing that calibration or
//! synchronisation read.
//! Work: `jawkit_capture::validate` (every defect at once, each naming its file).

use anyhow::{Context as _, Result, anyhow};
use jawkit_capture::tables::{meshes, truth};
use jawkit_capture::{Capture, validate_and_open};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_table::{Batch, TableBuilder};
use std::path::Path;

/// The stage.
pub struct CaptureStage;

static SPEC: StageSpec = StageSpec {
    name: "capture",
    version: 1,
    doc: "validates a capture folder and lists its parts",
    inputs: &[InputSpec {
        name: "folder",
        doc: "the capture folder",
        optional: false,
    }],
    params: Params::NONE,
    outputs: &[
        OutputSpec {
            name: "meta",
            kind: OutputKind::Table,
            doc: "capture.yaml: actor, fps, cameras, image size, board",
        },
        OutputSpec {
            name: "calibration_files",
            kind: OutputKind::Table,
            doc: "camera, shot, path, hash of each checkerboard view",
        },
        OutputSpec {
            name: "video_files",
            kind: OutputKind::Table,
            doc: "camera, frame, path, hash of each video frame",
        },
        OutputSpec {
            name: "mask_files",
            kind: OutputKind::Table,
            doc: "camera, jaw, frame, path, hash of each mask",
        },
        OutputSpec {
            name: "meshes",
            kind: OutputKind::Table,
            doc: "name and OBJ bytes of upper, lower, mandible (or lower), skull",
        },
        OutputSpec {
            name: "init",
            kind: OutputKind::Table,
            doc: "init.yaml text",
        },
        OutputSpec {
            name: "truth_poses",
            kind: OutputKind::Table,
            doc: "true T_world_from_mesh per frame and jaw (no rows for real captures)",
        },
        OutputSpec {
            name: "truth",
            kind: OutputKind::Table,
            doc: "truth/*.yaml texts (empty strings for real captures)",
        },
    ],
};

/// The content hashes of the capture folder's files, by relative path.
struct Hashes(Vec<jawkit_engine::store::TreeEntry>);

impl Hashes {
    fn of(&self, rel: &str) -> Result<String> {
        let tree = &self.0;
        tree.binary_search_by(|e| e.path.as_str().cmp(rel))
            .map(|i| tree[i].hash.hex())
            .map_err(|_| anyhow!("{rel} is listed by the capture but was not hashed"))
    }
}

/// `meta`: capture.yaml's actor, fps, cameras and image size, and its text.
fn meta_table(cap: &Capture, root: &Path) -> Result<Batch> {
    let cfg = &cap.config;
    let yaml = std::fs::read_to_string(root.join("capture.yaml"))?;
    TableBuilder::new()
        .str("actor", &[&cfg.actor])
        .f64("fps", vec![cfg.fps])
        .str("cameras", &[cfg.cameras.join(",")])
        .u32("width", vec![cfg.image_size[0]])
        .u32("height", vec![cfg.image_size[1]])
        .str("capture_yaml", &[yaml])
        .build()
}

/// `calibration_files`: camera, shot, path, hash of each checkerboard view, and a ready-made
/// `cameras.yaml` (camera empty) where the capture has one.
fn calibration_files_table(cap: &Capture, h: &Hashes) -> Result<Batch> {
    let (mut cam, mut shot, mut path, mut hash) = (vec![], vec![], vec![], vec![]);
    for (c, shots) in &cap.calibration {
        for s in shots {
            cam.push(c.clone());
            shot.push(s.shot.clone());
            hash.push(h.of(&s.path)?);
            path.push(s.path.clone());
        }
    }
    if let Some(p) = &cap.calibration_cameras {
        cam.push(String::new());
        shot.push("cameras.yaml".into());
        hash.push(h.of(p)?);
        path.push(p.clone());
    }
    TableBuilder::new()
        .str("camera", &cam)
        .str("shot", &shot)
        .str("path", &path)
        .str("hash", &hash)
        .build()
}

/// `video_files`: camera, frame, path, hash of each video frame (for a video file, one row per
/// frame with the file's path and hash).
fn video_files_table(cap: &Capture, h: &Hashes) -> Result<Batch> {
    let (mut cam, mut frame, mut path, mut hash) = (vec![], vec![], vec![], vec![]);
    for (c, frames) in &cap.video {
        for f in frames {
            cam.push(c.clone());
            frame.push(f.frame as i64);
            hash.push(h.of(&f.path)?);
            path.push(f.path.clone());
        }
    }
    TableBuilder::new()
        .str("camera", &cam)
        .i64("frame", frame)
        .str("path", &path)
        .str("hash", &hash)
        .build()
}

/// `mask_files`: camera, jaw, frame, path, hash of each mask.
fn mask_files_table(cap: &Capture, h: &Hashes) -> Result<Batch> {
    let (mut cam, mut jaw, mut frame, mut path, mut hash) =
        (vec![], vec![], vec![], vec![], vec![]);
    for (c, jaws) in &cap.masks {
        for (j, frames) in jaws {
            for f in frames {
                cam.push(c.clone());
                jaw.push(format!("{j}"));
                frame.push(f.frame as i64);
                hash.push(h.of(&f.path)?);
                path.push(f.path.clone());
            }
        }
    }
    TableBuilder::new()
        .str("camera", &cam)
        .str("jaw", &jaw)
        .i64("frame", frame)
        .str("path", &path)
        .str("hash", &hash)
        .build()
}

/// `meshes`: upper, lower, the metric's mesh (mandible, else lower) and the skull if present,
/// as OBJ bytes (an STL or PLY scan converted, its vertex ids and boundary of interest kept).
fn meshes_table(cap: &Capture, root: &Path) -> Result<Batch> {
    let m = &cap.meshes;
    let mut names = vec!["upper", "lower", meshes::METRIC];
    let obj = |rel: &str| jawkit_capture::mesh_formats::obj_bytes(&root.join(rel));
    let mut objs = vec![obj(&m.upper)?, obj(&m.lower)?, obj(m.metric())?];
    if let Some(s) = &m.skull {
        names.push("skull");
        objs.push(obj(s)?);
    }
    meshes::write(&names, &objs)
}

/// `truth`: the texts of `truth/*.yaml` (empty for a real capture).
fn truth_table(cap: &Capture, root: &Path) -> Result<Batch> {
    let read = |p: Option<&String>| -> Result<String> {
        Ok(match p {
            Some(p) => std::fs::read_to_string(root.join(p))?,
            None => String::new(),
        })
    };
    let t = cap.truth.as_ref();
    let truth = truth::Truth {
        cameras_yaml: read(t.map(|t| &t.cameras))?,
        sync_yaml: read(t.map(|t| &t.sync))?,
        landmarks_yaml: read(t.map(|t| &t.landmarks))?,
        generator_yaml: read(t.map(|t| &t.generator))?,
    };
    truth::write(&truth)
}

impl Stage for CaptureStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let root = cx.input_path("folder")?.to_path_buf();
        let (cap, report) = validate_and_open(&root)
            .map_err(|e| anyhow!("the capture folder {} is not valid:\n{e}", root.display()))?;
        for w in &report.warnings {
            cx.warn(&format!("{}: {}", w.file, w.message));
        }
        for n in &report.notes {
            cx.note(&format!("{}: {}", n.file, n.message));
        }
        let h = Hashes(cx.input_tree("folder")?);
        cx.write_table("meta", &meta_table(&cap, &root)?)?;
        cx.write_table("calibration_files", &calibration_files_table(&cap, &h)?)?;
        cx.write_table("video_files", &video_files_table(&cap, &h)?)?;
        cx.write_table("mask_files", &mask_files_table(&cap, &h)?)?;
        cx.write_table("meshes", &meshes_table(&cap, &root)?)?;
        let init =
            std::fs::read_to_string(root.join(&cap.init)).with_context(|| cap.init.clone())?;
        cx.write_table(
            "init",
            &TableBuilder::new().str("init_yaml", &[init]).build()?,
        )?;
        let rows = match &cap.truth {
            Some(t) => jawkit_capture::read_poses_parquet(&root.join(&t.poses))?,
            None => vec![],
        };
        let bytes = jawkit_capture::poses_to_parquet_bytes(&rows)?;
        cx.write_table("truth_poses", &jawkit_table::from_parquet_bytes(&bytes)?)?;
        cx.write_table("truth", &truth_table(&cap, &root)?)
    }
}
