//! The capture-folder writer: the cheap files (capture.yaml, meshes, init.yaml, `truth/`),
//! then the expensive items — each calibration shot in every camera, then every moment of the
//! video timeline — each written file by file with `jawkit_table::write_atomic`.

use crate::mp4::VideoForm;
use crate::simulation::Simulation;
use crate::streams::{self, rng_for};
use crate::{BOARD, CALIBRATION_SHOTS, FPS, JPEG_QUALITY, image_ops, masks, render, video};
use anyhow::{Context, Result, bail};
use jawkit_actor::NoiseLevels;
use jawkit_capture as cap;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// Files as (path relative to the capture folder, bytes).
type Files = Vec<(String, Vec<u8>)>;

impl Simulation {
    /// Cheap files: capture.yaml, meshes, init.yaml and truth/* as (relative path, bytes).
    pub fn static_files(&self) -> Result<Vec<(String, Vec<u8>)>> {
        let mut files = vec![("capture.yaml".into(), self.capture_yaml()?)];
        for (name, mesh) in [
            ("upper", &self.actor.upper),
            ("lower", &self.actor.lower),
            ("mandible", &self.actor.mandible),
            ("skull", &self.actor.skull),
        ] {
            files.push((
                format!("meshes/{name}.obj"),
                mesh.to_obj_string().into_bytes(),
            ));
        }
        files.push(("init.yaml".into(), yaml(&self.init)?));
        files.push(("truth/cameras.yaml".into(), self.truth_cameras()?));
        files.push(("truth/sync.yaml".into(), self.truth_sync()?));
        files.push(("truth/poses.parquet".into(), self.truth_poses()?));
        let l = &self.actor.landmarks;
        let landmarks = cap::Landmarks {
            incisal: l.incisal.to_array(),
            condyle_left: l.condyle_left.to_array(),
            condyle_right: l.condyle_right.to_array(),
        };
        files.push(("truth/landmarks.yaml".into(), yaml(&landmarks)?));
        files.push(("truth/generator.yaml".into(), self.truth_generator()?));
        Ok(files)
    }

    /// Number of expensive items: calibration shots, then every moment of the video timeline.
    pub fn item_count(&self) -> usize {
        CALIBRATION_SHOTS + self.frame_count() + self.timeline.max_offset() as usize
    }

    /// Stable name of item `i` (`calibration/shot07`, `video/t000123`).
    pub fn item_name(&self, i: usize) -> String {
        if i < CALIBRATION_SHOTS {
            format!("calibration/shot{i:02}")
        } else {
            format!("video/t{:06}", i - CALIBRATION_SHOTS)
        }
    }

    /// Files of item `i`: one calibration shot in every camera, or every camera's video frame
    /// (and masks) at one moment.
    pub fn item_files(&self, i: usize) -> Result<Vec<(String, Vec<u8>)>> {
        if i >= self.item_count() {
            bail!(
                "item {i} out of range: this simulation has {} items",
                self.item_count()
            );
        }
        if i < CALIBRATION_SHOTS {
            self.calibration_files(i)
        } else {
            self.moment_files(i - CALIBRATION_SHOTS)
        }
    }

    /// capture.yaml.
    fn capture_yaml(&self) -> Result<Vec<u8>> {
        let (w, h) = self.opts.size;
        yaml(&cap::CaptureYaml {
            format: cap::FORMAT_VERSION.to_string(),
            actor: self.name.clone(),
            units: "mm".into(),
            fps: FPS,
            cameras: self.cams.iter().map(|c| c.name.clone()).collect(),
            image_size: [w, h],
            board: cap::Board {
                kind: "checkerboard".into(),
                inner_corners: [BOARD.cols, BOARD.rows],
                square: BOARD.square,
            },
            sync: cap::SyncSpec {
                kind: "flash".into(),
            },
            extra: BTreeMap::new(),
        })
    }

    /// truth/cameras.yaml: every camera's intrinsics and extrinsic.
    fn truth_cameras(&self) -> Result<Vec<u8>> {
        let mut cameras = BTreeMap::new();
        for sc in &self.cams {
            cameras.insert(sc.name.clone(), cap::CameraYaml::from_camera(&sc.camera));
        }
        yaml(&cap::TruthCameras { cameras })
    }

    /// truth/sync.yaml: integer offsets, and the sub-frame parts with `subframe`.
    fn truth_sync(&self) -> Result<Vec<u8>> {
        let per_camera = |v: &[f64]| -> BTreeMap<String, f64> {
            self.cams
                .iter()
                .zip(v)
                .map(|(c, &s)| (c.name.clone(), s))
                .collect()
        };
        yaml(&cap::TruthSync {
            offsets: self
                .cams
                .iter()
                .zip(&self.timeline.offsets)
                .map(|(c, &o)| (c.name.clone(), o))
                .collect(),
            subframe: self
                .opts
                .subframe
                .then(|| per_camera(&self.timeline.subframe)),
        })
    }

    /// truth/poses.parquet: both jaws' world poses per synchronised frame.
    fn truth_poses(&self) -> Result<Vec<u8>> {
        let mut rows = Vec::new();
        for k in 0..self.frame_count() {
            for (jaw, poses) in [
                (cap::Jaw::Upper, &self.world_upper),
                (cap::Jaw::Lower, &self.world_lower),
            ] {
                rows.push(cap::PoseRow {
                    frame: k as i64,
                    jaw,
                    pose: poses[k],
                });
            }
        }
        cap::poses_to_parquet_bytes(&rows)
    }

    /// truth/generator.yaml: the passages in synchronised frames and every parameter.
    fn truth_generator(&self) -> Result<Vec<u8>> {
        let p = self.timeline.preroll as i64;
        let passages = self
            .actor
            .passages
            .iter()
            .map(|ps| cap::Passage {
                kind: passage_kind(ps.kind),
                first: ps.first as i64 + p,
                last: ps.last as i64 + p,
            })
            .collect();
        let mut params = BTreeMap::new();
        params.insert("seed".into(), serde_json::json!(self.opts.seed));
        params.insert("actor".into(), self.actor.generator.clone());
        params.insert("sim".into(), self.sim_params());
        yaml(&cap::Generator { passages, params })
    }

    /// The `sim` entry of truth/generator.yaml.
    fn sim_params(&self) -> serde_json::Value {
        let (w, h) = self.opts.size;
        let t = &self.timeline;
        let q = self.world_from_head.rotation;
        let tis = &self.scene.tissue;
        serde_json::json!({
            "crate": "jawkit-sim",
            "frames": self.opts.frames,
            "size": [w, h],
            "subframe": self.opts.subframe,
            "preroll_frames": t.preroll,
            "script_first_frame": t.preroll,
            "flash_dark_interval": [t.flash.0, t.flash.1],
            "flash_clock": "cameras[0], frames; lights off over [first, second)",
            "calibration_shots": CALIBRATION_SHOTS,
            "board": {"inner_corners": [BOARD.cols, BOARD.rows], "square": BOARD.square},
            "jpeg_quality": JPEG_QUALITY,
            "camera_gains": self.gains,
            "world_from_head": {"q": [q.w, q.x, q.y, q.z], "t": self.world_from_head.translation.to_array()},
            "noise": noise_entry(&self.actor.noise),
            "tissue": {"ellipse_centre": [tis.xc, tis.yc], "semi_axes": [tis.a, tis.b], "corner_angle_deg": tis.corner_angle.to_degrees(),
                       "upper_gap_mm": "7 - 4 occlusion + 4 w1(t) - 10 episode(w3(t)), >= 4.5 near the init frame", "lower_gap_mm": "7 - 4 occlusion + 4 w2(t) - 10 episode(w4(t))",
                       "episode": "clamp((sin(2 pi t / T + phase) - (0.6 - 0.4 occlusion)) / (0.4 + 0.4 occlusion), 0, 1), T in 30..90 frames",
                       "gap_meaning": "lip line distance beyond the incisal edge; negative covers the incisal edge (boundary of interest)"},
        })
    }

    /// Calibration shot `i` in every camera.
    fn calibration_files(&self, i: usize) -> Result<Files> {
        let (w, h) = self.opts.size;
        let mut files = Vec::new();
        for (c, cam) in self.cams.iter().enumerate() {
            let px = self.calibration_view(i, &self.board_poses[i], c);
            files.push((
                format!("calibration/{}/shot{i:02}.png", cam.name),
                image_ops::png_grey(&px, w, h)?,
            ));
        }
        Ok(files)
    }

    /// Every camera's video frame and masks at moment `m` of the timeline (moment 0 is the
    /// first frame of the camera that started first).
    fn moment_files(&self, m: usize) -> Result<Files> {
        let m = m as i64;
        let k = m - self.timeline.max_offset(); // synchronised frame of this moment
        let mut files = Vec::new();
        for (c, cam) in self.cams.iter().enumerate() {
            let j = k + self.timeline.offsets[c];
            if j < 0 {
                continue;
            }
            let mut rng = rng_for(self.opts.seed, streams::VIDEO, (m as u64) * 16 + c as u64);
            let tau = self.timeline.exposure_start(c, k);
            let lights = self.lights(tau, self.gains[c] * rng.random_range(0.99..1.01));
            let place = self.placement_at(tau);
            let view = render::render_view(
                &self.scene,
                cam,
                &place,
                &lights,
                true,
                crate::Occluders::All,
            );
            files.push((
                format!("video/{}/{j:06}.jpg", cam.name),
                video::encode_video(&view, self.actor.noise.sensor_noise, &mut rng)?,
            ));
            // Masks: for every synchronised frame with truth, unless the frame is too dark to
            // segment or was (randomly) left unsegmented. The init frame is always segmented.
            let segmentable = lights.level > 0.25;
            let missing = rng.random::<f64>() < self.actor.noise.missing_mask_rate
                && k != self.timeline.preroll as i64;
            if (0..self.frame_count() as i64).contains(&k) && segmentable && !missing {
                for (jaw, mask) in [("upper", &view.upper), ("lower", &view.lower)] {
                    files.push((
                        format!("masks/{}/{jaw}/{j:06}.png", cam.name),
                        self.noisy_mask(mask, &mut rng)?,
                    ));
                }
            }
        }
        Ok(files)
    }

    /// A clean mask with a wavy boundary and, at `segmentation_error_rate`, a blob added or
    /// cut away, as a PNG.
    fn noisy_mask(&self, mask: &[bool], rng: &mut ChaCha8Rng) -> Result<Vec<u8>> {
        let (w, h) = self.opts.size;
        let noise = &self.actor.noise;
        let scale = (w as f64 / 640.0).max(0.25);
        let amp = (noise.mask_boundary_px * w as f64 / 1920.0).max(1.0);
        let mut noisy = masks::wobble(mask, w as usize, h as usize, amp, scale, rng);
        if rng.random::<f64>() < noise.segmentation_error_rate {
            let add = rng.random::<bool>();
            masks::blob(&mut noisy, w as usize, h as usize, add, scale, rng);
        }
        let px: Vec<u8> = noisy.iter().map(|&b| if b { 255 } else { 0 }).collect();
        image_ops::png_grey(&px, w, h)
    }
}

/// The `sim.noise` entry of truth/generator.yaml. Its keys are the capture folder's since
/// format 1 (the same values appear under `actor.noise` with the actor crate's names).
fn noise_entry(n: &NoiseLevels) -> serde_json::Value {
    serde_json::json!({
        "mask_boundary_px": n.mask_boundary_px,
        "mask_error_rate": n.segmentation_error_rate,
        "mask_missing_rate": n.missing_mask_rate,
        "click_px": n.click_noise_px,
        "sensor": n.sensor_noise,
        "occlusion": n.occlusion,
    })
}

/// The capture format's name of an actor passage kind (the actor crate does not know the
/// format, so the two enums are kept apart and matched here, checked by the compiler).
fn passage_kind(k: jawkit_actor::PassageKind) -> cap::PassageKind {
    use jawkit_actor::PassageKind as A;
    match k {
        A::Opening => cap::PassageKind::Opening,
        A::Lateral => cap::PassageKind::Lateral,
        A::Protrusion => cap::PassageKind::Protrusion,
        A::Chewing => cap::PassageKind::Chewing,
        A::Free => cap::PassageKind::Free,
    }
}

/// A value as YAML bytes.
fn yaml<T: serde::Serialize>(v: &T) -> Result<Vec<u8>> {
    Ok(cap::to_yaml(v)?.into_bytes())
}

/// Writes a whole capture folder: the static files, then every item in parallel (each file
/// atomically, with `jawkit_table::write_atomic`). `progress(done, total)` is called after
/// each item.
pub fn write_capture(
    sim: &Simulation,
    out: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("creating capture folder {}", out.display()))?;
    for (rel, bytes) in sim.static_files()? {
        jawkit_table::write_atomic(&out.join(rel), &bytes)?;
    }
    let total = sim.item_count();
    let done = std::sync::atomic::AtomicUsize::new(0);
    (0..total).into_par_iter().try_for_each(|i| -> Result<()> {
        let files = sim
            .item_files(i)
            .with_context(|| format!("simulating {}", sim.item_name(i)))?;
        for (rel, bytes) in files {
            jawkit_table::write_atomic(&out.join(rel), &bytes)?;
        }
        let d = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
        progress(d, total);
        Ok(())
    })
}

/// Writes a whole capture folder so that `out` appears only when it is complete: everything
/// goes to a hidden sibling `.<name>.partial-<pid>` first, renamed to `out` at the end. A
/// killed run leaves `out` absent (never a folder missing its last frames that would
/// validate); a second run that finishes later into the same `out` fails, naming the folder
/// it left its own complete copy in, so nothing is lost. Partial folders of runs no longer
/// alive are removed first. `out` must be absent or an empty folder.
/// With [`VideoForm::Mp4`] each camera's frames are encoded into `video/<cam>.mp4` inside the
/// partial folder, so the published folder has its videos in their final form.
pub fn write_capture_atomically(
    sim: &Simulation,
    out: &Path,
    video: VideoForm,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<()> {
    let partial = partial_folder(out)?;
    remove_dead_partials(out);
    write_capture(sim, &partial, progress)?;
    if video == VideoForm::Mp4 {
        let cameras: Vec<String> = sim.cameras().iter().map(|c| c.name.clone()).collect();
        crate::mp4::encode_videos(&partial, &cameras, FPS)?;
    }
    publish_folder(&partial, out)
}

/// `<parent>/.<name>.partial-<pid>` for `out`.
fn partial_folder(out: &Path) -> Result<std::path::PathBuf> {
    let name = out
        .file_name()
        .with_context(|| format!("{}: give a folder name to write", out.display()))?;
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
    let prefix = format!(".{}.partial-", name.to_string_lossy());
    Ok(parent
        .unwrap_or(Path::new("."))
        .join(format!("{prefix}{}", std::process::id())))
}

/// Removes the partial folders of `out` whose writing process has exited (Linux `/proc`).
fn remove_dead_partials(out: &Path) {
    let Ok(mine) = partial_folder(out) else {
        return;
    };
    let mine_name = mine
        .file_name()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned();
    let prefix = mine_name
        .rsplit_once('-')
        .map_or("", |(p, _)| p)
        .to_string()
        + "-";
    let dir = mine.parent().unwrap_or(Path::new("."));
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let pid = name
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = pid
            && !Path::new(&format!("/proc/{pid}")).exists()
        {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// Renames the finished `partial` folder to `out` (which may be an empty folder).
fn publish_folder(partial: &Path, out: &Path) -> Result<()> {
    if out.is_dir() && std::fs::read_dir(out)?.next().is_none() {
        std::fs::remove_dir(out)
            .with_context(|| format!("replacing the empty folder {}", out.display()))?;
    }
    if out.exists() {
        bail!(
            "{} was written by another run while this one worked; this run's complete capture is kept in {} (remove one of the two)",
            out.display(),
            partial.display()
        );
    }
    std::fs::rename(partial, out).with_context(|| {
        format!(
            "moving the finished capture {} to {}; it is kept in {}",
            partial.display(),
            out.display(),
            partial.display()
        )
    })
}
