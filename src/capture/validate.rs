//! Full validation of a capture folder: the structural scan of [`Capture::open`] plus image
//! headers, meshes, `init.yaml`, a ready-made calibration and `truth/`, every defect at once.

use std::collections::BTreeMap;
use std::path::Path;

use image::ColorType;
use rayon::prelude::*;

use crate::folder::{Capture, CaptureError, scan};
use crate::images::read_header;
use crate::issue::{Issue, Severity, ValidationErrors, ValidationReport, format_frames};
use crate::poses::{JawPoses, read_poses_parquet};
use crate::types::{Generator, InitYaml, Jaw, Landmarks, TruthCameras, TruthSync, read_yaml};

/// Checks a capture folder against the contract and reports every defect at once.
///
/// `Ok` carries the warnings and an inventory; `Err` lists every error (and the warnings).
pub fn validate(path: impl AsRef<Path>) -> Result<ValidationReport, ValidationErrors> {
    validate_and_open(path).map(|(_, report)| report)
}

/// [`validate`], also returning the opened [`Capture`] of a valid folder, so that a caller
/// who needs both scans the folder once (the scan probes every video file with ffprobe).
pub fn validate_and_open(
    path: impl AsRef<Path>,
) -> Result<(Capture, ValidationReport), ValidationErrors> {
    let root = path.as_ref();
    let root_text = root.display().to_string();
    let (capture, mut issues) = match scan(root) {
        Ok(x) => x,
        Err(e) => {
            let (file, message) = match &e {
                CaptureError::NotAFolder(_) => (root_text.clone(), e.to_string()),
                CaptureError::Invalid(v) => (root_text.clone(), v.to_string()),
            };
            return Err(ValidationErrors {
                root: root_text,
                errors: vec![Issue::error(file, message)],
                warnings: vec![],
            });
        }
    };
    let meshes = check_meshes(root, capture.as_ref(), &mut issues);
    if let Some(c) = &capture {
        check_images(c, &mut issues);
        check_init(c, &meshes, &mut issues);
        check_calibration_cameras(c, &mut issues);
        check_truth(c, &mut issues);
    }
    let (notes, issues): (Vec<Issue>, Vec<Issue>) = issues
        .into_iter()
        .partition(|i| i.severity == Severity::Note);
    let (errors, warnings): (Vec<Issue>, Vec<Issue>) = issues
        .into_iter()
        .partition(|i| i.severity == Severity::Error);
    match capture {
        Some(c) if errors.is_empty() => {
            let report = ValidationReport {
                warnings,
                notes,
                frames: c
                    .cameras()
                    .iter()
                    .map(|cam| (cam.clone(), c.frame_count(cam)))
                    .collect(),
                masks: c
                    .masks
                    .values()
                    .flat_map(|m| m.values())
                    .map(|v| v.len())
                    .sum(),
                calibration_shots: c.calibration.values().map(|v| v.len()).sum(),
                has_truth: c.truth.is_some(),
            };
            Ok((c, report))
        }
        _ => Err(ValidationErrors {
            root: root_text,
            errors,
            warnings,
        }),
    }
}

/// Vertex counts of the meshes that parsed.
#[derive(Default)]
struct MeshInfo {
    upper: Option<usize>,
    lower: Option<usize>,
}

fn check_meshes(root: &Path, capture: Option<&Capture>, issues: &mut Vec<Issue>) -> MeshInfo {
    let mut info = MeshInfo::default();
    for (name, rel) in mesh_files(root, capture) {
        let teeth = name == "upper" || name == "lower";
        let path = root.join(&rel);
        if !path.is_file() {
            continue; // reported by the scan
        }
        let Some(n) = check_mesh(&rel, &crate::mesh_formats::read_mesh(&path), teeth, issues)
        else {
            continue;
        };
        match name {
            "upper" => info.upper = Some(n),
            "lower" => info.lower = Some(n),
            _ => {}
        }
    }
    info
}

/// `(name, relative path)` of the meshes to check: the capture's, or without a capture.yaml
/// every `meshes/<name>.obj|stl|ply` present.
fn mesh_files(root: &Path, capture: Option<&Capture>) -> Vec<(&'static str, String)> {
    match capture {
        Some(c) => {
            let m = &c.meshes;
            let mut v = vec![("upper", m.upper.clone()), ("lower", m.lower.clone())];
            v.extend(m.mandible.clone().map(|p| ("mandible", p)));
            v.extend(m.skull.clone().map(|p| ("skull", p)));
            v
        }
        None => ["upper", "lower", "mandible", "skull"]
            .into_iter()
            .flat_map(|n| {
                crate::mesh_formats::MESH_EXTS
                    .iter()
                    .map(move |ext| (n, format!("meshes/{n}.{ext}")))
            })
            .filter(|(_, rel)| root.join(rel).is_file())
            .collect(),
    }
}

/// Checks one parsed (or failed) mesh: contents, units, quality, boundary of interest; its
/// vertex count where it is usable.
fn check_mesh(
    rel: &str,
    mesh: &anyhow::Result<jawkit_geometry::Mesh>,
    teeth: bool,
    issues: &mut Vec<Issue>,
) -> Option<usize> {
    let mesh = match mesh {
        Ok(m) => m,
        Err(e) => {
            issues.push(Issue::error(rel, format!("cannot parse the mesh: {e:#}")));
            return None;
        }
    };
    if mesh.positions.is_empty() || mesh.triangles.is_empty() {
        issues.push(Issue::error(
            rel,
            format!(
                "empty mesh ({} vertices, {} triangles): export the scan with its faces",
                mesh.positions.len(),
                mesh.triangles.len()
            ),
        ));
        return None;
    }
    if let Err(e) = mesh.validate() {
        issues.push(Issue::error(rel, format!("inconsistent mesh: {e}")));
        return None;
    }
    if mesh.positions.iter().any(|p| !p.is_finite()) {
        issues.push(Issue::error(rel, "a vertex has a non-finite coordinate"));
        return None;
    }
    if let Err(e) = crate::mesh_formats::check_units(mesh) {
        issues.push(Issue::error(rel, e));
        return None;
    }
    if let Some(w) = crate::mesh_formats::quality_note(mesh) {
        issues.push(Issue::note(rel, w));
    }
    if teeth && !mesh.boi.iter().any(|&b| b) {
        issues.push(Issue::warning(
            rel,
            "no boundary-of-interest faces (an OBJ `g boi` group, a PLY `boi` vertex property or a <name>.boi.txt side file): the front-teeth roof region will not be used",
        ));
    }
    Some(mesh.positions.len())
}

/// What a header check expects of one file.
struct HeaderJob<'a> {
    path: &'a str,
    folder: String,
    frame: Option<u32>,
    mask: bool,
}

fn check_images(c: &Capture, issues: &mut Vec<Issue>) {
    let mut jobs: Vec<HeaderJob> = Vec::new();
    for (cam, frames) in &c.video {
        // A video file's size was checked when it was probed (`video_file`).
        for f in frames.iter().filter(|f| !crate::is_video_file(&f.path)) {
            jobs.push(HeaderJob {
                path: &f.path,
                folder: format!("video/{cam}"),
                frame: Some(f.frame),
                mask: false,
            });
        }
    }
    for (cam, jaws) in &c.masks {
        for (jaw, frames) in jaws {
            for f in frames {
                jobs.push(HeaderJob {
                    path: &f.path,
                    folder: format!("masks/{cam}/{jaw}"),
                    frame: Some(f.frame),
                    mask: true,
                });
            }
        }
    }
    for (cam, shots) in &c.calibration {
        for s in shots {
            jobs.push(HeaderJob {
                path: &s.path,
                folder: format!("calibration/{cam}"),
                frame: None,
                mask: false,
            });
        }
    }
    let headers: Vec<_> = jobs
        .par_iter()
        .map_init(Vec::new, |buf, j| {
            checked_header(&c.path(j.path), j.mask, buf)
        })
        .collect();
    let (w, h) = c.image_size();
    // (folder, width, height) → the files of that folder with that wrong size.
    let mut wrong: BTreeMap<(String, u32, u32), Vec<&HeaderJob>> = BTreeMap::new();
    for (job, header) in jobs.iter().zip(headers) {
        let header = match header {
            Ok(h) => h,
            Err(e) => {
                issues.push(Issue::error(job.path, format!("unreadable image: {:#}", e)));
                continue;
            }
        };
        if (header.width, header.height) != (w, h) {
            wrong
                .entry((job.folder.clone(), header.width, header.height))
                .or_default()
                .push(job);
        }
        if job.mask
            && !matches!(
                header.color,
                ColorType::L8 | ColorType::La8 | ColorType::Rgba8
            )
        {
            issues.push(Issue::error(
                job.path,
                format!(
                    "mask pixel type is {:?}: save masks as 8-bit greyscale or RGBA PNG",
                    header.color
                ),
            ));
        }
    }
    for ((folder, fw, fh), files) in wrong {
        let what = if folder.starts_with("masks") {
            "mask"
        } else if folder.starts_with("video") {
            "video frame"
        } else {
            "calibration shot"
        };
        let fix = "re-export at the capture size or correct image_size in capture.yaml";
        if files.len() == 1 {
            let of_frame = files[0]
                .frame
                .map_or(String::new(), |f| format!(" (camera frame {f})"));
            issues.push(Issue::error(
                files[0].path,
                format!(
                    "{what}{of_frame} is {fw}x{fh} but capture.yaml image_size is {w}x{h}: {fix}"
                ),
            ));
        } else {
            let names = match files.iter().map(|j| j.frame).collect::<Option<Vec<u32>>>() {
                Some(frames) => format!("frames {}", format_frames(&frames, 8)),
                None => files
                    .iter()
                    .take(8)
                    .map(|j| j.path.rsplit('/').next().unwrap_or(j.path))
                    .collect::<Vec<_>>()
                    .join(", "),
            };
            issues.push(Issue::error(
                folder,
                format!("{} {what}s ({names}) are {fw}x{fh} but capture.yaml image_size is {w}x{h}: {fix}", files.len()),
            ));
        }
    }
}

/// An image's header, after the deep check: a mask decoded in full as PNG into `buf`
/// ([`crate::images::check_mask_into`]), a JPEG frame or shot checked for its end marker.
fn checked_header(
    path: &Path,
    mask: bool,
    buf: &mut Vec<u8>,
) -> anyhow::Result<crate::images::ImageHeader> {
    if mask {
        return crate::images::check_mask_into(path, buf);
    }
    let header = read_header(path)?;
    if is_jpeg(path)? && !crate::images::jpeg_is_complete(&tail(path)?) {
        anyhow::bail!(
            "the JPEG is truncated (no end-of-image marker): the file was cut short; copy or export it again"
        );
    }
    Ok(header)
}

/// The last 256 bytes of a file (all of a shorter one): where a JPEG's end marker is.
fn tail(path: &Path) -> anyhow::Result<Vec<u8>> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path)?;
    let len = f.metadata()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(256)))?;
    let mut out = Vec::new();
    f.read_to_end(&mut out)?;
    Ok(out)
}

/// Whether a file's content is JPEG (its first bytes).
fn is_jpeg(path: &Path) -> anyhow::Result<bool> {
    use std::io::Read;
    let mut head = [0u8; 3];
    let n = std::fs::File::open(path)?.read(&mut head)?;
    Ok(n == 3 && head == [0xFF, 0xD8, 0xFF])
}

fn check_init(c: &Capture, meshes: &MeshInfo, issues: &mut Vec<Issue>) {
    let f = "init.yaml";
    if !c.path(f).is_file() {
        return; // reported by the scan
    }
    let init: InitYaml = match read_yaml(&c.path(f)) {
        Ok(i) => i,
        Err(e) => {
            issues.push(Issue::error(f, format!("cannot parse: {e:#}")));
            return;
        }
    };
    let max_frames = c
        .cameras()
        .iter()
        .map(|cam| c.frame_count(cam))
        .max()
        .unwrap_or(0);
    if init.frame < 0 || init.frame as usize >= max_frames.max(1) {
        issues.push(Issue::error(
            f,
            format!("key `frame` is {}: the first tracked frame must be a synchronised frame in 0..{max_frames}", init.frame),
        ));
    }
    let (w, h) = c.image_size();
    for (jaw, clicks, nverts) in [
        (Jaw::Upper, &init.upper, meshes.upper),
        (Jaw::Lower, &init.lower, meshes.lower),
    ] {
        if clicks.len() < 4 {
            issues.push(Issue::error(
                f,
                format!("`{jaw}` has {} click(s): give at least 4 vertices, each seen in at least 2 cameras", clicks.len()),
            ));
        }
        let mut seen = BTreeMap::new();
        for (i, click) in clicks.iter().enumerate() {
            let at = format!("`{jaw}[{i}]` (vertex {})", click.vertex);
            if let Some(first) = seen.insert(click.vertex, i) {
                issues.push(Issue::warning(
                    f,
                    format!("{at} repeats `{jaw}[{first}]`: merge the two entries"),
                ));
            }
            if click.pixels.len() < 2 {
                issues.push(Issue::error(
                    f,
                    format!(
                        "{at} is seen in {} camera(s): each click needs at least 2 cameras",
                        click.pixels.len()
                    ),
                ));
            }
            if let Some(n) = nverts
                && click.vertex as usize >= n
            {
                issues.push(Issue::error(
                    f,
                    format!(
                        "{at} is out of range: {} has {n} vertices (ids 0..{})",
                        if jaw == Jaw::Upper {
                            &c.meshes.upper
                        } else {
                            &c.meshes.lower
                        },
                        n.saturating_sub(1)
                    ),
                ));
            }
            for (cam, px) in &click.pixels {
                if !c.cameras().contains(cam) {
                    issues.push(Issue::error(
                        f,
                        format!("{at} names camera `{cam}`, which capture.yaml does not list"),
                    ));
                    continue;
                }
                let inside = px.iter().all(|v| v.is_finite())
                    && px[0] >= -0.5
                    && px[1] >= -0.5
                    && px[0] <= w as f64 - 0.5
                    && px[1] <= h as f64 - 0.5;
                if !inside {
                    issues.push(Issue::error(
                        f,
                        format!("{at} in `{cam}` is at {:?}, outside the {w}x{h} image", px),
                    ));
                }
            }
        }
    }
}

fn check_cameras_yaml(c: &Capture, rel: &str, cams: &TruthCameras, issues: &mut Vec<Issue>) {
    let (w, h) = c.image_size();
    for cam in c.cameras() {
        let Some(p) = cams.cameras.get(cam) else {
            issues.push(Issue::error(
                rel,
                format!("camera `{cam}` (listed in capture.yaml) is missing"),
            ));
            continue;
        };
        if p.image_size != [w, h] {
            issues.push(Issue::error(
                rel,
                format!(
                    "camera `{cam}`: image_size {:?} differs from capture.yaml's [{w}, {h}]",
                    p.image_size
                ),
            ));
        }
        let finite = [p.fx, p.fy, p.cx, p.cy]
            .iter()
            .chain(&p.distortion)
            .chain(&p.t)
            .chain(p.r.iter().flatten())
            .all(|v| v.is_finite());
        if !finite || p.fx <= 0.0 || p.fy <= 0.0 {
            issues.push(Issue::error(
                rel,
                format!("camera `{cam}`: fx, fy must be positive and every value finite"),
            ));
            continue;
        }
        let r = crate::types::mat3_from_rows(&p.r);
        let err = (r * r.transpose() - glam::DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        if err > 1e-6 || r.determinant() < 0.0 {
            issues.push(Issue::error(
                rel,
                format!(
                    "camera `{cam}`: R is not a rotation (|R Rᵀ - I| = {err:.2e}, det {:.3})",
                    r.determinant()
                ),
            ));
        }
        if cam == &c.cameras()[0] && !is_world_frame(p) {
            issues.push(Issue::error(
                rel,
                format!("camera `{cam}` is cameras[0], which defines the world frame: its R must be the identity and its t zero (to 1e-6)"),
            ));
        }
    }
    for cam in cams.cameras.keys() {
        if !c.cameras().contains(cam) {
            issues.push(Issue::warning(
                rel,
                format!("camera `{cam}` is not listed in capture.yaml (ignored)"),
            ));
        }
    }
}

/// Whether a camera's extrinsic is the identity (to 1e-6), as `cameras[0]`'s must be.
fn is_world_frame(p: &crate::types::CameraYaml) -> bool {
    let r = crate::types::mat3_from_rows(&p.r) - glam::DMat3::IDENTITY;
    let t = glam::DVec3::from_array(p.t);
    r.to_cols_array().iter().all(|v| v.abs() <= 1e-6) && t.abs().max_element() <= 1e-6
}

fn check_calibration_cameras(c: &Capture, issues: &mut Vec<Issue>) {
    let Some(rel) = &c.calibration_cameras else {
        return;
    };
    match read_yaml::<TruthCameras>(&c.path(rel)) {
        Ok(cams) => check_cameras_yaml(c, rel, &cams, issues),
        Err(e) => issues.push(Issue::error(rel, format!("cannot parse: {e:#}"))),
    }
}

/// `truth/sync.yaml`'s offsets are shifted so the smallest is 0, and `cameras[0]`'s sub-frame
/// part is 0 by definition.
fn check_sync_origin(c: &Capture, rel: &str, s: &TruthSync, issues: &mut Vec<Issue>) {
    if let Some(min) = s.offsets.values().min()
        && *min != 0
    {
        issues.push(Issue::error(
            rel,
            format!("the smallest of `offsets` is {min}: shift them so that the smallest is 0"),
        ));
    }
    let first = &c.cameras()[0];
    if let Some(v) = s.subframe.as_ref().and_then(|m| m.get(first))
        && *v != 0.0
    {
        issues.push(Issue::error(
            rel,
            format!("`subframe.{first}` is {v}: cameras[0] defines the clock, so its sub-frame part is 0"),
        ));
    }
}

fn check_truth(c: &Capture, issues: &mut Vec<Issue>) {
    let Some(t) = &c.truth else { return };
    let present = |rel: &str| c.path(rel).is_file();
    if present(&t.cameras) {
        match read_yaml::<TruthCameras>(&c.path(&t.cameras)) {
            Ok(cams) => check_cameras_yaml(c, &t.cameras, &cams, issues),
            Err(e) => issues.push(Issue::error(&t.cameras, format!("cannot parse: {e:#}"))),
        }
    }
    if present(&t.sync) {
        match read_yaml::<TruthSync>(&c.path(&t.sync)) {
            Ok(s) => {
                check_sync_origin(c, &t.sync, &s, issues);
                for cam in c.cameras() {
                    match s.offsets.get(cam) {
                        None => issues.push(Issue::error(
                            &t.sync,
                            format!("`offsets` has no entry for camera `{cam}`"),
                        )),
                        Some(&o) if o < 0 => issues.push(Issue::error(
                            &t.sync,
                            format!("`offsets.{cam}` is {o}: offsets are >= 0"),
                        )),
                        Some(_) => {}
                    }
                    if let Some(sub) = &s.subframe {
                        match sub.get(cam) {
                            None => issues.push(Issue::error(&t.sync, format!("`subframe` has no entry for camera `{cam}`"))),
                            Some(v) if !(v.is_finite() && (-0.5..0.5).contains(v)) => issues.push(Issue::error(
                                &t.sync,
                                format!("`subframe.{cam}` is {v}: the sub-frame part lies in [-0.5, 0.5)"),
                            )),
                            Some(_) => {}
                        }
                    }
                }
            }
            Err(e) => issues.push(Issue::error(&t.sync, format!("cannot parse: {e:#}"))),
        }
    }
    let mut pose_frames = None;
    if present(&t.poses) {
        match read_poses_parquet(&c.path(&t.poses)).and_then(|rows| JawPoses::from_rows(&rows)) {
            Ok(p) if p.upper.is_empty() => issues.push(Issue::error(&t.poses, "no rows")),
            Ok(p) => pose_frames = Some((p.first_frame, p.first_frame + p.upper.len() as i64 - 1)),
            Err(e) => issues.push(Issue::error(&t.poses, format!("{e:#}"))),
        }
    }
    if present(&t.landmarks)
        && let Err(e) = read_yaml::<Landmarks>(&c.path(&t.landmarks))
    {
        issues.push(Issue::error(&t.landmarks, format!("cannot parse: {e:#}")));
    }
    if present(&t.generator) {
        match read_yaml::<Generator>(&c.path(&t.generator)) {
            Ok(g) => {
                for (i, p) in g.passages.iter().enumerate() {
                    if p.first > p.last {
                        issues.push(Issue::error(
                            &t.generator,
                            format!(
                                "`passages[{i}]` ({}) has first {} > last {}",
                                p.kind.as_str(),
                                p.first,
                                p.last
                            ),
                        ));
                    }
                    if let Some((a, b)) = pose_frames
                        && (p.first < a || p.last > b)
                    {
                        issues.push(Issue::error(
                            &t.generator,
                            format!("`passages[{i}]` ({}) spans frames {}..={}, outside the poses' frames {a}..={b}", p.kind.as_str(), p.first, p.last),
                        ));
                    }
                }
            }
            Err(e) => issues.push(Issue::error(&t.generator, format!("cannot parse: {e:#}"))),
        }
    }
}
