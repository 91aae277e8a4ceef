//! `calibration`: every camera's intrinsics, distortion and extrinsic from the checkerboard views
//! (paper §5), or a capture's ready-made `calibration/cameras.yaml`, checked.
//!
//! Reads: `calibration_files` and `meta` (capture), the capture `folder` as a location, and, for
//! synthetic actors, `truth` (to measure the calibration against). Writes: `cameras` (one row per
//! camera: intrinsics, distortion, R, t, RMS, standard deviations), `views` (per view RMS,
//! outliers, rejected views with the reason), `vs_truth` (errors against the truth; no rows for
//! real captures). Work: `jawkit_calib` (corners, Zhang, Levenberg–Marquardt, camera-set adjustment).

use std::collections::BTreeMap;

use anyhow::{Context as _, Result, anyhow, bail};
use jawkit_capture::tables::truth;
use jawkit_capture::tables::vs_truth::{CalibrationRow, write_calibration};
use jawkit_capture::{CameraYaml, CaptureYaml, TruthCameras};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Params, Stage, StageSpec};
use jawkit_geometry::Pose;
use jawkit_table::{TableBuilder, col_str};
use rayon::prelude::*;

/// The stage.
pub struct CalibrationStage;

static SPEC: StageSpec = StageSpec {
    name: "calibration",
    version: 3,
    doc: "intrinsics, distortion and extrinsics of every camera from the checkerboard views",
    inputs: &[
        InputSpec {
            name: "calibration_files",
            doc: "the checkerboard views (capture.calibration_files)",
            optional: false,
        },
        InputSpec {
            name: "meta",
            doc: "capture.meta (cameras, board)",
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
    params: Params::NONE,
    outputs: &[
        OutputSpec {
            name: "cameras",
            kind: OutputKind::Table,
            doc: "per camera: fx, fy, cx, cy, k1..k3, R, t (mm), RMS (px), and the solver's standard deviations of the intrinsics, distortion, rotation (deg) and translation (mm)",
        },
        OutputSpec {
            name: "views",
            kind: OutputKind::Table,
            doc: "per camera and view: RMS (px), outlier flag, or the reason it was rejected",
        },
        OutputSpec {
            name: "cameras_yaml",
            kind: OutputKind::Folder,
            doc: "cameras.yaml: the calibration in the layout of a ready-made calibration/cameras.yaml, with per-camera RMS and standard deviations as comments",
        },
        OutputSpec {
            name: "vs_truth",
            kind: OutputKind::Table,
            doc: "per camera: intrinsics relative error, rotation error (deg), centre error (mm)",
        },
    ],
};

/// A calibrated camera as the stage stores it.
struct Cam {
    name: String,
    y: CameraYaml,
    rms: f64,
    /// σ of fx, fy, cx, cy (px).
    std: [f64; 4],
    /// σ of k1, k2, p1, p2, k3.
    dist_std: [f64; 5],
    /// σ of the extrinsic rotation (rotation vector, degrees, camera frame) and translation (mm).
    rot_std_deg: [f64; 3],
    t_std: [f64; 3],
}

/// The rows of the `views` table.
#[derive(Default)]
struct Views {
    camera: Vec<String>,
    view: Vec<String>,
    rms: Vec<f64>,
    outlier: Vec<bool>,
    rejected: Vec<String>,
}

impl Views {
    fn write(self) -> Result<jawkit_table::Batch> {
        TableBuilder::new()
            .str("camera", &self.camera)
            .str("view", &self.view)
            .f64("rms_px", self.rms)
            .bool("outlier", self.outlier)
            .str("rejected", &self.rejected)
            .build()
    }
}

/// The cameras of a ready-made `calibration/cameras.yaml` (at `path`), checked against
/// capture.yaml; no RMS or standard deviations.
fn ready_made(cx: &Context<'_>, p: &std::path::Path, cfg: &CaptureYaml) -> Result<Vec<Cam>> {
    let text = std::fs::read_to_string(p).with_context(|| p.display().to_string())?;
    let t: TruthCameras = serde_norway::from_str(&text).map_err(|e| {
        anyhow!(
            "{}: {e}; see docs/capture-format.md for the layout",
            p.display()
        )
    })?;
    check_ready_made(&t, cfg, &p.display().to_string())?;
    cx.note(&format!("using the ready-made calibration {}", p.display()));
    Ok(cfg
        .cameras
        .iter()
        .map(|c| Cam {
            name: c.clone(),
            y: t.cameras[c].clone(),
            rms: f64::NAN,
            std: [f64::NAN; 4],
            dist_std: [f64::NAN; 5],
            rot_std_deg: [f64::NAN; 3],
            t_std: [f64::NAN; 3],
        })
        .collect())
}

/// The checkerboard views of every camera (camera, shot, path rows), read in parallel.
type ViewImages = BTreeMap<String, Vec<(String, image::GrayImage)>>;

fn read_views(
    cx: &Context<'_>,
    root: &std::path::Path,
    files: [&[String]; 3],
) -> Result<ViewImages> {
    let [cam, shot, path] = files;
    let bar = cx.progress("reading views", path.len() as u64);
    let images: Vec<(String, String, image::GrayImage)> = (0..path.len())
        .into_par_iter()
        .map(|i| {
            let p = root.join(&path[i]);
            bar.inc(1);
            Ok((
                cam[i].clone(),
                shot[i].clone(),
                jawkit_capture::load_gray8(&p)?,
            ))
        })
        .collect::<Result<_>>()?;
    bar.finish();
    let mut views: ViewImages = BTreeMap::new();
    for (c, s, img) in images {
        views.entry(c).or_default().push((s, img));
    }
    Ok(views)
}

/// Calibrates every camera from its checkerboard views; also lists each view's RMS, outlier
/// flag or the reason it was rejected.
fn calibrate(
    cx: &mut Context<'_>,
    root: &std::path::Path,
    cfg: &CaptureYaml,
    views: &ViewImages,
    out: &mut Views,
) -> Result<Vec<Cam>> {
    for c in &cfg.cameras {
        if !views.contains_key(c) {
            bail!(
                "camera `{c}` has no checkerboard views in {}",
                root.join("calibration").join(c).display()
            );
        }
    }
    let [cols, rows] = cfg.board.inner_corners;
    let set =
        jawkit_calib::calibrate_camera_set(views, &cfg.cameras[0], cols, rows, cfg.board.square)
            .map_err(|e| anyhow!("calibrating the cameras of {}: {e}", root.display()))?;
    if !set.seen_by_one_camera.is_empty() {
        let shots: Vec<&str> = set
            .seen_by_one_camera
            .iter()
            .map(|w| w.view.as_str())
            .collect();
        cx.note(&format!(
            "{} of {} shots had the whole board in one camera only and serve that camera's intrinsics, not the extrinsics: {} (reasons: `jawkit show calibration --output views`)",
            shots.len(),
            set.shots_used.len(),
            shots.join(", ")
        ));
    }
    for rc in &set.cameras {
        if let Some(d) = &rc.calibration.views_defect {
            cx.warn(&format!("calibration/{}: {d}", rc.name));
        }
    }
    Ok(set.cameras.iter().map(|rc| camera(rc, out)).collect())
}

/// One calibrated camera, with its views added to `out`.
fn camera(rc: &jawkit_calib::CalibratedCamera, out: &mut Views) -> Cam {
    let c = &rc.calibration;
    for v in &c.views {
        out.camera.push(rc.name.clone());
        out.view.push(v.view.clone());
        out.rms.push(v.rms);
        out.outlier.push(v.outlier);
        out.rejected.push(String::new());
    }
    for v in &c.rejected {
        out.camera.push(rc.name.clone());
        out.view.push(v.view.clone());
        out.rms.push(f64::NAN);
        out.outlier.push(true);
        out.rejected.push(v.reason.clone());
    }
    Cam {
        name: rc.name.clone(),
        y: CameraYaml {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            distortion: c.dist,
            r: rc.r,
            t: rc.t,
            image_size: [c.width, c.height],
        },
        rms: c.rms,
        std: [c.std.fx, c.std.fy, c.std.cx, c.std.cy],
        dist_std: c.std.dist,
        rot_std_deg: rc.rotation_std_deg,
        t_std: rc.translation_std,
    }
}

/// The `cameras` table.
fn cameras_table(cams: &[Cam]) -> Result<jawkit_table::Batch> {
    let col = |f: &dyn Fn(&Cam) -> f64| cams.iter().map(f).collect::<Vec<f64>>();
    let mut t = TableBuilder::new().str(
        "camera",
        &cams.iter().map(|c| c.name.clone()).collect::<Vec<_>>(),
    );
    t = t
        .f64("fx", col(&|c| c.y.fx))
        .f64("fy", col(&|c| c.y.fy))
        .f64("cx", col(&|c| c.y.cx))
        .f64("cy", col(&|c| c.y.cy));
    for (k, name) in DISTORTION.iter().enumerate() {
        t = t.f64(name, col(&|c| c.y.distortion[k]));
    }
    for i in 0..3 {
        for j in 0..3 {
            t = t.f64(&format!("r{i}{j}"), col(&|c| c.y.r[i][j]));
        }
    }
    for (i, name) in ["tx", "ty", "tz"].iter().enumerate() {
        t = t.f64(name, col(&|c| c.y.t[i]));
    }
    t = t
        .u32("width", cams.iter().map(|c| c.y.image_size[0]).collect())
        .u32("height", cams.iter().map(|c| c.y.image_size[1]).collect())
        .f64("rms_px", col(&|c| c.rms))
        .f64("fx_std", col(&|c| c.std[0]))
        .f64("fy_std", col(&|c| c.std[1]))
        .f64("cx_std", col(&|c| c.std[2]))
        .f64("cy_std", col(&|c| c.std[3]));
    for (k, name) in DISTORTION.iter().enumerate() {
        t = t.f64(&format!("{name}_std"), col(&|c| c.dist_std[k]));
    }
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        t = t.f64(&format!("r{axis}_std_deg"), col(&|c| c.rot_std_deg[i]));
    }
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        t = t.f64(&format!("t{axis}_std"), col(&|c| c.t_std[i]));
    }
    t.meta(
        "units",
        "pixels; t in mm (the board square's unit); x_cam = R x_world + t; world = first camera",
    )
    .build()
}

/// The OpenCV distortion coefficients, in order.
const DISTORTION: [&str; 5] = ["k1", "k2", "p1", "p2", "k3"];

/// `cameras.yaml`: the calibration in the layout of a ready-made one, with each camera's RMS
/// and standard deviations as comments.
fn cameras_yaml(cams: &[Cam]) -> Result<String> {
    let mut yaml = String::from(
        "# jawkit calibration: OpenCV camera model, pixels; t in mm; x_cam = R x_world + t; world = first camera.\n\
         # Usable as a capture's ready-made calibration/cameras.yaml.\n",
    );
    for c in cams {
        yaml.push_str(&if c.rms.is_finite() {
            let rot = c.rot_std_deg.iter().map(|v| v * v).sum::<f64>().sqrt();
            let tr = c.t_std.iter().map(|v| v * v).sum::<f64>().sqrt();
            format!(
                "# {}: RMS {:.4} px; std fx {:.3}, fy {:.3}, cx {:.3}, cy {:.3} px; rotation {rot:.4} deg, translation {tr:.3} mm\n",
                c.name, c.rms, c.std[0], c.std[1], c.std[2], c.std[3]
            )
        } else {
            format!("# {}: from the capture's ready-made cameras.yaml\n", c.name)
        });
    }
    yaml.push_str(&jawkit_capture::types::to_yaml(&TruthCameras {
        cameras: cams.iter().map(|c| (c.name.clone(), c.y.clone())).collect(),
    })?);
    Ok(yaml)
}

/// Each camera's errors against the truth (`truth/cameras.yaml`; none for a real capture).
fn vs_truth(cams: &[Cam], truth_yaml: &str) -> Result<Vec<CalibrationRow>> {
    if truth_yaml.is_empty() {
        return Ok(Vec::new());
    }
    let truth: TruthCameras = serde_norway::from_str(truth_yaml)?;
    let mut rows = Vec::new();
    for c in cams {
        let Some(t) = truth.cameras.get(&c.name) else {
            continue;
        };
        let rel = [
            (c.y.fx, t.fx),
            (c.y.fy, t.fy),
            (c.y.cx, t.cx),
            (c.y.cy, t.cy),
        ]
        .iter()
        .map(|(a, b)| ((a - b) / b).abs())
        .fold(0.0, f64::max);
        let (a, b): (Pose, Pose) = (c.y.extrinsic(), t.extrinsic());
        rows.push(CalibrationRow {
            camera: c.name.clone(),
            intrinsics_rel_err: rel,
            rotation_deg: a.rotation.angle_between(b.rotation).to_degrees(),
            centre_mm: (a.inverse().translation - b.inverse().translation).length(),
        });
    }
    Ok(rows)
}

impl Stage for CalibrationStage {
    fn spec(&self) -> &'static StageSpec {
        &SPEC
    }

    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let root = cx.input_path("folder")?.to_path_buf();
        let meta = cx.read_table("meta")?;
        let cfg: CaptureYaml = serde_norway::from_str(&col_str(&meta, "capture_yaml")?[0])?;
        let files = cx.read_table("calibration_files")?;
        let (cam, shot, path) = (
            col_str(&files, "camera")?,
            col_str(&files, "shot")?,
            col_str(&files, "path")?,
        );
        let mut views = Views::default();
        let cams = match shot.iter().position(|s| s == "cameras.yaml") {
            Some(i) => ready_made(cx, &root.join(&path[i]), &cfg)?,
            None => {
                let images = read_views(cx, &root, [&cam, &shot, &path])?;
                calibrate(cx, &root, &cfg, &images, &mut views)?
            }
        };
        cx.write_table("cameras", &cameras_table(&cams)?)?;
        let w = cx.folder_writer("cameras_yaml")?;
        w.add("cameras.yaml", cameras_yaml(&cams)?.as_bytes())?;
        cx.finish_folder("cameras_yaml", w)?;
        cx.write_table("views", &views.write()?)?;
        let truth = truth::read_optional(cx.read_optional_table("truth")?.as_ref())?;
        let rows = vs_truth(&cams, &truth.cameras_yaml)?;
        cx.write_table("vs_truth", &write_calibration(&rows)?)
    }
}

fn check_ready_made(t: &TruthCameras, cfg: &CaptureYaml, file: &str) -> Result<()> {
    for c in &cfg.cameras {
        let Some(y) = t.cameras.get(c) else {
            bail!("{file}: camera `{c}` of capture.yaml is missing; add it");
        };
        if y.image_size != cfg.image_size {
            bail!(
                "{file}: camera `{c}` has image_size {:?} but capture.yaml says {:?}",
                y.image_size,
                cfg.image_size
            );
        }
        if !(y.fx > 0.0 && y.fy > 0.0) || y.distortion.iter().chain(&y.t).any(|v| !v.is_finite()) {
            bail!("{file}: camera `{c}` has non-positive focal lengths or non-finite values");
        }
        let r = jawkit_capture::mat3_from_rows(&y.r);
        let err = (r.transpose() * r - glam::DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .map(|v| v.abs())
            .fold(0.0, f64::max);
        if err > 1e-6 || r.determinant() < 0.0 {
            bail!(
                "{file}: camera `{c}`: R is not a rotation (|RᵀR − I| = {err:.2e}); give an orthonormal R with det +1"
            );
        }
    }
    Ok(())
}
