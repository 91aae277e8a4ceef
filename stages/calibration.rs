//! `calibration`: every camera's intrinsics, distortion and extrinsic from the checkerboard views
//! (paper §5), or a capture's ready-made `calibration/cameras.yaml`, checked.
//!
//! Reads: `calibration_files` and `meta` (capture), the capture `folder` as a location, and, for
//! synthetic actors, `truth` (to measure the calibration against). Writes: `cameras` (one row per
//! camera: intrinsics, distortion, R, t, RMS, standard deviations), `views` (per view RMS,
//! outliers, rejected views with the reason), `vs_truth` (errors against the truth; no rows for
//! real captures). Work: `jawkit_calib` (corners, Zhang, Levenberg–Marquardt, rig adjustment).

use std::collections::BTreeMap;

use anyhow::{Context as _, Result, anyhow, bail};
use jawkit_capture::{CameraYaml, CaptureYaml, TruthCameras};
use jawkit_engine::{Context, InputSpec, OutputKind, OutputSpec, Stage, StageSpec};
use jawkit_geometry::Pose;
use jawkit_table::{TableBuilder, col_str};
use rayon::prelude::*;

/// The stage.
pub struct Calibration;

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
    params: &[],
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

impl Stage for Calibration {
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
        let (mut vc, mut vs, mut vr, mut vo, mut vreason) =
            (vec![], vec![], vec![], vec![], vec![]);
        let cams: Vec<Cam> = if let Some(i) = shot.iter().position(|s| s == "cameras.yaml") {
            let p = root.join(&path[i]);
            let text = std::fs::read_to_string(&p).with_context(|| p.display().to_string())?;
            let t: TruthCameras = serde_norway::from_str(&text).map_err(|e| {
                anyhow!(
                    "{}: {e}; see docs/capture-format.md for the layout",
                    p.display()
                )
            })?;
            check_ready_made(&t, &cfg, &p.display().to_string())?;
            cx.note(&format!("using the ready-made calibration {}", p.display()));
            cfg.cameras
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
                .collect()
        } else {
            let [cols, rows] = cfg.board.inner_corners;
            let bar = cx.progress("reading views", path.len() as u64);
            let images: Vec<(String, String, image::GrayImage)> = (0..path.len())
                .into_par_iter()
                .map(|i| {
                    let p = root.join(&path[i]);
                    bar.inc(1);
                    Ok((
                        cam[i].clone(),
                        shot[i].clone(),
                        jawkit_calib::read_gray(&p)?,
                    ))
                })
                .collect::<Result<_>>()?;
            bar.finish();
            let mut views: BTreeMap<String, Vec<(String, image::GrayImage)>> = BTreeMap::new();
            for (c, s, img) in images {
                views.entry(c).or_default().push((s, img));
            }
            for c in &cfg.cameras {
                if !views.contains_key(c) {
                    bail!(
                        "camera `{c}` has no checkerboard views in {}",
                        root.join("calibration").join(c).display()
                    );
                }
            }
            let rig = jawkit_calib::calibrate_camera_set(
                &views,
                &cfg.cameras[0],
                cols,
                rows,
                cfg.board.square,
            )
            .map_err(|e| anyhow!("calibrating the cameras of {}: {e}", root.display()))?;
            if !rig.seen_by_one_camera.is_empty() {
                // One line, not one per shot: close-ups that one camera sees whole are normal;
                // why the other cameras missed the board is in the `views` table.
                let shots: Vec<&str> = rig
                    .seen_by_one_camera
                    .iter()
                    .map(|w| w.view.as_str())
                    .collect();
                cx.note(&format!(
                    "{} of {} shots had the whole board in one camera only and serve that camera's intrinsics, not the extrinsics: {} (reasons: `jawkit show calibration --output views`)",
                    shots.len(),
                    rig.shots_used.len(),
                    shots.join(", ")
                ));
            }
            rig.cameras
                .iter()
                .map(|rc| {
                    let c = &rc.calibration;
                    for v in &c.views {
                        vc.push(rc.name.clone());
                        vs.push(v.view.clone());
                        vr.push(v.rms);
                        vo.push(v.outlier);
                        vreason.push(String::new());
                    }
                    for v in &c.rejected {
                        vc.push(rc.name.clone());
                        vs.push(v.view.clone());
                        vr.push(f64::NAN);
                        vo.push(true);
                        vreason.push(v.reason.clone());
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
                })
                .collect()
        };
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
        for (k, name) in ["k1", "k2", "p1", "p2", "k3"].iter().enumerate() {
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
        for (k, name) in ["k1", "k2", "p1", "p2", "k3"].iter().enumerate() {
            t = t.f64(&format!("{name}_std"), col(&|c| c.dist_std[k]));
        }
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            t = t.f64(&format!("r{axis}_std_deg"), col(&|c| c.rot_std_deg[i]));
        }
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            t = t.f64(&format!("t{axis}_std"), col(&|c| c.t_std[i]));
        }
        t = t
            .meta("units", "pixels; t in mm (the board square's unit); x_cam = R x_world + t; world = first camera");
        cx.write_table("cameras", &t.build()?)?;
        let mut yaml = String::from(
            "# jawkit calibration: OpenCV camera model, pixels; t in mm; x_cam = R x_world + t; world = first camera.\n\
             # Usable as a capture's ready-made calibration/cameras.yaml.\n",
        );
        for c in &cams {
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
        let w = cx.folder_writer("cameras_yaml")?;
        w.add("cameras.yaml", yaml.as_bytes())?;
        cx.finish_folder("cameras_yaml", w)?;
        cx.write_table(
            "views",
            &TableBuilder::new()
                .str("camera", &vc)
                .str("view", &vs)
                .f64("rms_px", vr)
                .bool("outlier", vo)
                .str("rejected", &vreason)
                .build()?,
        )?;

        // Against the truth, where there is one.
        let truth_yaml = super::truth_text(cx, "cameras_yaml")?;
        let (mut tc, mut ti, mut tr, mut tcen) = (vec![], vec![], vec![], vec![]);
        if !truth_yaml.is_empty() {
            let truth: TruthCameras = serde_norway::from_str(&truth_yaml)?;
            for c in &cams {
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
                let rot = a.rotation.angle_between(b.rotation).to_degrees();
                let centre = (a.inverse().translation - b.inverse().translation).length();
                tc.push(c.name.clone());
                ti.push(rel);
                tr.push(rot);
                tcen.push(centre);
            }
        }
        cx.write_table(
            "vs_truth",
            &TableBuilder::new()
                .str("camera", &tc)
                .f64("intrinsics_rel_err", ti)
                .f64("rotation_deg", tr)
                .f64("centre_mm", tcen)
                .build()?,
        )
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
