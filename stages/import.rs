//! `import`: the poses and mesh of a pose-only actor (`{poses: FILE, mesh: FILE}` in
//! workflow.yaml), so that the model stages run without a capture.
//!
//! Reads: `poses`, a Parquet table of relative poses (frame, qw qx qy qz, tx ty tz) or a
//! whitespace-separated text file of se(3) vectors (ωx ωy ωz in rad, vx vy vz in mm, one pose a
//! line, as the authors' `JawPose.txt`); `mesh`, an OBJ, STL or PLY (read as a capture's scans
//! are, `jawkit_capture::mesh_formats`: STL welded, vertex ids kept) in the lower-teeth frame
//! for the error metric. Bad rows fail with the line or row number and what is wrong.
//! Writes: `relative` (as the `relative` stage does; text vectors go through exp, and `log`
//! gives them back to rounding) and `meshes` (name `mandible`, OBJ bytes).

use anyhow::{Context as _, Result, bail};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_geometry::{Mesh, se3};
use jawkit_model::poses::parse_se3_text;

/// The stage.
pub struct ImportStage;

static SPEC: StageSpec = StageSpec {
    name: "import",
    version: 1,
    doc: "reads a pose-only actor's pose file (Parquet relative poses or se(3) text) and mesh",
    inputs: &[
        InputSpec {
            name: "poses",
            doc: "Parquet of relative poses, or text of se(3) vectors",
            optional: false,
        },
        InputSpec {
            name: "mesh",
            doc: "OBJ, STL or PLY mesh for the error metric, lower-teeth frame (mm)",
            optional: false,
        },
    ],
    params: Params::NONE,
    outputs: &[
        OutputSpec {
            name: "relative",
            kind: OutputKind::Table,
            doc: "frame, qw..tz of the relative pose",
        },
        OutputSpec {
            name: "meshes",
            kind: OutputKind::Table,
            doc: "name (mandible) and OBJ bytes",
        },
    ],
};

/// The fewest poses the model stages can learn from: PCA of the 6-dimensional se(3) vectors,
/// five NLPCA components with every 5th pose held out, and alpha shapes over the rig's
/// parameters all need far more poses than dimensions (a capture has hundreds).
pub const MIN_POSES: usize = 20;

/// Refuses a pose file with fewer than [`MIN_POSES`] poses, saying how many are needed.
fn check_pose_count(n: usize, path: &std::path::Path) -> Result<()> {
    if n < MIN_POSES {
        bail!(
            "pose file {}: {n} pose(s), but the model needs at least {MIN_POSES} (hundreds over the jaw's whole range of motion are typical): give one pose per captured frame",
            path.display()
        );
    }
    Ok(())
}

impl Stage for ImportStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let path = cx.input_path("poses")?.to_path_buf();
        let bytes = std::fs::read(&path)
            .with_context(|| format!("reading the pose file {}", path.display()))?;
        let rel = if bytes.starts_with(b"PAR1") {
            let t = jawkit_table::from_parquet_bytes(&bytes)
                .with_context(|| format!("{}", path.display()))?;
            jawkit_tables::relative::read(&t)
                .with_context(|| format!("pose file {}", path.display()))?
        } else {
            let text = String::from_utf8(bytes).with_context(|| {
                format!(
                    "{} is neither Parquet nor UTF-8 text of se(3) vectors",
                    path.display()
                )
            })?;
            let xs = parse_se3_text(&text, &path.display().to_string())?;
            xs.iter()
                .enumerate()
                .map(|(i, x)| (i as i64, se3::exp(*x)))
                .collect()
        };
        check_pose_count(rel.len(), &path)?;
        let mpath = cx.input_path("mesh")?.to_path_buf();
        let obj = jawkit_capture::mesh_formats::geometry_obj_bytes(&mpath)
            .with_context(|| format!("reading the mesh {}", mpath.display()))?;
        let obj = String::from_utf8(obj)
            .with_context(|| format!("mesh {}: an OBJ is UTF-8 text", mpath.display()))?;
        let mesh =
            Mesh::parse_obj(&obj).map_err(|e| anyhow::anyhow!("mesh {}: {e}", mpath.display()))?;
        if mesh.positions.is_empty() {
            bail!(
                "mesh {}: no vertices (no `v` lines): the error metric needs the mandible's (or lower teeth's) vertices in the lower-teeth frame, mm",
                mpath.display()
            );
        }
        jawkit_capture::mesh_formats::check_units(&mesh)
            .map_err(|e| anyhow::anyhow!("mesh {}: {e}", mpath.display()))?;
        cx.note(&format!(
            "{} poses, mesh of {} vertices",
            rel.len(),
            mesh.positions.len()
        ));
        cx.write_table("relative", &jawkit_tables::relative::write(&rel)?)?;
        cx.write_table(
            "meshes",
            &jawkit_tables::meshes::write(&[jawkit_tables::meshes::METRIC], &[obj.as_bytes()])?,
        )
    }
}
