//! Opening a capture folder: `capture.yaml` and the inventory of every file the pipeline reads.
//!
//! [`Capture::open`] checks the structure (names, numbering, which folders exist) but reads no
//! image and no mesh, so it is fast on thousands of frames; [`crate::validate`] adds the deep
//! checks (image headers, meshes, `init.yaml`, `truth/`). Paths are kept relative to the
//! capture folder, `/`-separated, so the engine can hash them and name them in messages.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::Context;
use jawkit_geometry::Mesh;

use crate::issue::{Issue, Severity, ValidationErrors, format_frames};
use crate::poses::{JawPoses, read_poses_parquet};
use crate::types::{
    CaptureYaml, FORMAT_VERSION, Generator, InitYaml, Jaw, Landmarks, TruthCameras, TruthSync,
    read_yaml,
};

/// Why a capture folder could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The path is not a folder.
    #[error("{0}: not a folder (expected a capture folder with capture.yaml inside)")]
    NotAFolder(String),
    /// The folder breaks the contract; every defect is listed.
    #[error("{0}")]
    Invalid(ValidationErrors),
}

/// One numbered image: a video frame or a mask.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameFile {
    /// Frame number in the camera's own numbering (from the 6-digit file name).
    pub frame: u32,
    /// Path relative to the capture folder (for a frame of a video file, the file's path).
    pub path: String,
}

/// One calibration shot of one camera.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ShotFile {
    /// Shot name (file stem); shots sharing a name across cameras were taken together.
    pub shot: String,
    /// Path relative to the capture folder.
    pub path: String,
}

/// The mesh files of a capture (relative paths); each is `.obj`, `.stl` or `.ply`
/// (`crate::mesh_formats`), named here by its OBJ name for short.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MeshFiles {
    /// `meshes/upper.obj`.
    pub upper: String,
    /// `meshes/lower.obj`.
    pub lower: String,
    /// `meshes/mandible.obj`, if present.
    pub mandible: Option<String>,
    /// `meshes/skull.obj`, if present.
    pub skull: Option<String>,
    /// The side files `meshes/<name>.boi.txt` of boundary-of-interest vertex ids present.
    pub boi_files: Vec<String>,
}

impl MeshFiles {
    /// The mesh of the error metric: `mandible.obj`, or `lower.obj` where it is absent (the
    /// lower teeth are rigid with the mandible). The one place that makes this choice.
    pub fn metric(&self) -> &str {
        self.mandible.as_deref().unwrap_or(&self.lower)
    }
}

/// The files of `truth/` (relative paths), present only in synthetic captures.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TruthFiles {
    /// `truth/cameras.yaml`.
    pub cameras: String,
    /// `truth/sync.yaml`.
    pub sync: String,
    /// `truth/poses.parquet`.
    pub poses: String,
    /// `truth/landmarks.yaml`.
    pub landmarks: String,
    /// `truth/generator.yaml`.
    pub generator: String,
}

/// Everything `truth/` says, loaded.
#[derive(Clone, Debug, PartialEq)]
pub struct Truth {
    /// True cameras.
    pub cameras: TruthCameras,
    /// True offsets.
    pub sync: TruthSync,
    /// True `T_world_from_mesh` per synchronised frame.
    pub poses: JawPoses,
    /// True landmarks in the lower-teeth frame.
    pub landmarks: Landmarks,
    /// Generator parameters and passages.
    pub generator: Generator,
}

/// What kind of input a file is, for hashing inputs by category.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FileCategory {
    /// `capture.yaml`.
    Config,
    /// `meshes/*.obj|stl|ply` and their `*.boi.txt` side files.
    Mesh,
    /// `calibration/<cam>/<shot>` and `calibration/cameras.yaml`.
    Calibration,
    /// `video/<cam>/<NNNNNN>`, or `video/<cam>.mp4|mov|mkv`.
    Video,
    /// `masks/<cam>/<jaw>/<NNNNNN>.png`.
    Mask,
    /// `init.yaml`.
    Init,
    /// `truth/*`.
    Truth,
}

/// An opened capture folder: its configuration and the inventory of its files.
#[derive(Clone, Debug, PartialEq)]
pub struct Capture {
    /// The folder.
    pub root: PathBuf,
    /// `capture.yaml`.
    pub config: CaptureYaml,
    /// Camera → video frames, sorted by frame number, numbered 0, 1, ... without gaps. For a
    /// video file (`video/<cam>.mp4`) every frame's path is the file's
    /// ([`crate::video_file::is_video_file`]).
    pub video: BTreeMap<String, Vec<FrameFile>>,
    /// Camera → jaw → mask files, sorted by frame number (frames may be missing).
    pub masks: BTreeMap<String, BTreeMap<Jaw, Vec<FrameFile>>>,
    /// Camera → calibration shots, sorted by shot name.
    pub calibration: BTreeMap<String, Vec<ShotFile>>,
    /// `calibration/cameras.yaml`, a ready-made calibration, if present.
    pub calibration_cameras: Option<String>,
    /// Mesh files.
    pub meshes: MeshFiles,
    /// `init.yaml`.
    pub init: String,
    /// `truth/` files, in synthetic captures.
    pub truth: Option<TruthFiles>,
}

const VIDEO_EXTS: &[&str] = &["png", "jpg", "jpeg"];
const MASK_EXTS: &[&str] = &["png"];

impl Capture {
    /// Opens a capture folder: parses `capture.yaml` and lists every file, checking names,
    /// numbering and folder structure (not image contents). Fails listing every structural
    /// error at once.
    pub fn open(path: impl AsRef<Path>) -> Result<Capture, CaptureError> {
        let (capture, issues) = scan(path.as_ref())?;
        let (errors, warnings): (Vec<Issue>, Vec<Issue>) = issues
            .into_iter()
            .filter(|i| i.severity != Severity::Note)
            .partition(|i| i.severity == Severity::Error);
        match capture {
            Some(c) if errors.is_empty() => Ok(c),
            _ => Err(CaptureError::Invalid(ValidationErrors {
                root: path.as_ref().display().to_string(),
                errors,
                warnings,
            })),
        }
    }

    /// The camera names, in `capture.yaml` order (`cameras[0]` defines the world frame).
    pub fn cameras(&self) -> &[String] {
        &self.config.cameras
    }

    /// `(width, height)` of video frames and masks.
    pub fn image_size(&self) -> (u32, u32) {
        (self.config.image_size[0], self.config.image_size[1])
    }

    /// The absolute path of a relative path of this capture.
    pub fn path(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }

    /// Number of video frames of a camera (0 for an unknown camera).
    pub fn frame_count(&self, camera: &str) -> usize {
        self.video.get(camera).map_or(0, |v| v.len())
    }

    /// The video frames of a camera, in order.
    pub fn video_files(&self, camera: &str) -> &[FrameFile] {
        self.video.get(camera).map_or(&[], |v| v.as_slice())
    }

    /// The mask files of a camera and jaw, in frame order.
    pub fn mask_files(&self, camera: &str, jaw: Jaw) -> &[FrameFile] {
        self.masks
            .get(camera)
            .and_then(|m| m.get(&jaw))
            .map_or(&[], |v| v.as_slice())
    }

    /// The relative path of the mask of a camera frame, if that frame was segmented.
    pub fn mask_file(&self, camera: &str, jaw: Jaw, frame: u32) -> Option<&str> {
        let files = self.mask_files(camera, jaw);
        files
            .binary_search_by_key(&frame, |f| f.frame)
            .ok()
            .map(|i| files[i].path.as_str())
    }

    /// The calibration shots of a camera, sorted by name.
    pub fn calibration_files(&self, camera: &str) -> &[ShotFile] {
        self.calibration.get(camera).map_or(&[], |v| v.as_slice())
    }

    /// Every input file with its category, sorted by category then path.
    pub fn files(&self) -> Vec<(FileCategory, String)> {
        let mut out = vec![(FileCategory::Config, "capture.yaml".to_string())];
        let m = &self.meshes;
        for p in [
            Some(&m.upper),
            Some(&m.lower),
            m.mandible.as_ref(),
            m.skull.as_ref(),
        ]
        .into_iter()
        .flatten()
        .chain(&m.boi_files)
        {
            out.push((FileCategory::Mesh, p.clone()));
        }
        out.extend(
            self.calibration_cameras
                .iter()
                .map(|p| (FileCategory::Calibration, p.clone())),
        );
        for shots in self.calibration.values() {
            out.extend(
                shots
                    .iter()
                    .map(|s| (FileCategory::Calibration, s.path.clone())),
            );
        }
        for frames in self.video.values() {
            out.extend(frames.iter().map(|f| (FileCategory::Video, f.path.clone())));
        }
        for jaws in self.masks.values() {
            for frames in jaws.values() {
                out.extend(frames.iter().map(|f| (FileCategory::Mask, f.path.clone())));
            }
        }
        out.push((FileCategory::Init, self.init.clone()));
        if let Some(t) = &self.truth {
            for p in [&t.cameras, &t.sync, &t.poses, &t.landmarks, &t.generator] {
                out.push((FileCategory::Truth, p.clone()));
            }
        }
        out.sort();
        out.dedup(); // a video file is every frame of its camera: listed once
        out
    }

    /// The files of one category, sorted.
    pub fn files_of(&self, category: FileCategory) -> Vec<String> {
        self.files()
            .into_iter()
            .filter(|(c, _)| *c == category)
            .map(|(_, p)| p)
            .collect()
    }

    /// Parses `init.yaml`.
    pub fn load_init(&self) -> anyhow::Result<InitYaml> {
        read_yaml(&self.path(&self.init))
    }

    /// Loads the upper or lower teeth mesh (OBJ, STL or PLY, with its boi side file).
    pub fn load_mesh(&self, jaw: Jaw) -> anyhow::Result<Mesh> {
        let rel = match jaw {
            Jaw::Upper => &self.meshes.upper,
            Jaw::Lower => &self.meshes.lower,
        };
        crate::mesh_formats::read_mesh(&self.path(rel))
    }

    /// Loads the mesh for the error metric: `mandible.obj`, or `lower.obj` where it is absent.
    pub fn load_mandible_or_lower(&self) -> anyhow::Result<Mesh> {
        crate::mesh_formats::read_mesh(&self.path(self.meshes.metric()))
    }

    /// Parses a ready-made `calibration/cameras.yaml`, if the capture has one.
    pub fn load_calibration_cameras(&self) -> anyhow::Result<Option<TruthCameras>> {
        self.calibration_cameras
            .as_ref()
            .map(|p| read_yaml(&self.path(p)))
            .transpose()
    }

    /// Loads every file of `truth/`; `Ok(None)` for a real capture.
    pub fn load_truth(&self) -> anyhow::Result<Option<Truth>> {
        let Some(t) = &self.truth else {
            return Ok(None);
        };
        let poses_path = self.path(&t.poses);
        let rows = read_poses_parquet(&poses_path)?;
        let poses = JawPoses::from_rows(&rows).with_context(|| poses_path.display().to_string())?;
        Ok(Some(Truth {
            cameras: read_yaml(&self.path(&t.cameras))?,
            sync: read_yaml(&self.path(&t.sync))?,
            poses,
            landmarks: read_yaml(&self.path(&t.landmarks))?,
            generator: read_yaml(&self.path(&t.generator))?,
        }))
    }
}

/// A directory entry: name and whether it is a folder.
struct Entry {
    name: String,
    is_dir: bool,
}

/// Lists a folder (sorted, hidden entries skipped); `None` if it does not exist.
fn list(root: &Path, rel: &str, issues: &mut Vec<Issue>) -> Option<Vec<Entry>> {
    let dir = root.join(rel);
    if !dir.is_dir() {
        if dir.exists() {
            issues.push(Issue::error(rel, "expected a folder, found a file"));
        }
        return None;
    }
    let rd = match std::fs::read_dir(&dir) {
        Ok(rd) => rd,
        Err(e) => {
            issues.push(Issue::error(rel, format!("cannot list folder: {e}")));
            return None;
        }
    };
    let mut out = Vec::new();
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue;
        }
        if let (Ok(to), false) = (std::fs::read_link(e.path()), e.path().exists()) {
            issues.push(Issue::error(
                format!("{rel}/{name}"),
                format!(
                    "a symbolic link to {}, which does not exist: restore the file or remove the link",
                    to.display()
                ),
            ));
            continue;
        }
        out.push(Entry {
            is_dir: e.path().is_dir(),
            name,
        });
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Some(out)
}

/// Splits `stem.ext` with a lower-cased extension.
fn split_ext(name: &str) -> Option<(&str, String)> {
    let (stem, ext) = name.rsplit_once('.')?;
    Some((stem, ext.to_ascii_lowercase()))
}

/// Lists numbered images `NNNNNN.<ext>` of a folder, reporting bad names and duplicates.
fn numbered_files(
    root: &Path,
    rel: &str,
    exts: &[&str],
    issues: &mut Vec<Issue>,
) -> Option<Vec<FrameFile>> {
    let entries = list(root, rel, issues)?;
    let mut frames: BTreeMap<u32, String> = BTreeMap::new();
    let want = exts.join(" or .");
    for e in entries {
        let path = format!("{rel}/{}", e.name);
        if e.is_dir {
            issues.push(Issue::error(
                &path,
                "unexpected folder here: expected only numbered images",
            ));
            continue;
        }
        let parsed = split_ext(&e.name).and_then(|(stem, ext)| {
            let ok = stem.len() == 6
                && stem.bytes().all(|b| b.is_ascii_digit())
                && exts.contains(&ext.as_str());
            ok.then(|| stem.parse::<u32>().ok()).flatten()
        });
        let Some(frame) = parsed else {
            issues.push(Issue::error(
                &path,
                format!(
                    "bad file name: expected a 6-digit frame number and .{want}, like 000042.{}",
                    exts[0]
                ),
            ));
            continue;
        };
        if let Some(first) = frames.get(&frame) {
            issues.push(Issue::error(
                &path,
                format!("frame {frame:06} appears twice (also {first}): keep one of the two files"),
            ));
            continue;
        }
        frames.insert(frame, path);
    }
    Some(
        frames
            .into_iter()
            .map(|(frame, path)| FrameFile { frame, path })
            .collect(),
    )
}

/// Checks `capture.yaml` values beyond what serde checks.
fn check_config(c: &CaptureYaml, issues: &mut Vec<Issue>) {
    let f = "capture.yaml";
    for k in c.extra.keys() {
        issues.push(Issue::warning(
            f,
            format!("unknown key `{k}` (ignored by jawkit-capture/1; check its spelling)"),
        ));
    }
    if c.units != "mm" {
        issues.push(Issue::error(
            f,
            format!("key `units` is `{}`: version 1 requires `mm`", c.units),
        ));
    }
    if !(c.fps.is_finite() && c.fps > 0.0) {
        issues.push(Issue::error(
            f,
            format!("key `fps` is {}: give the positive video frame rate", c.fps),
        ));
    }
    if c.cameras.is_empty() {
        issues.push(Issue::error(
            f,
            "key `cameras` is empty: list the camera folder names, e.g. [cam0, cam1, cam2]",
        ));
    }
    let mut seen = BTreeSet::new();
    for cam in &c.cameras {
        if !seen.insert(cam) {
            issues.push(Issue::error(
                f,
                format!("key `cameras` lists `{cam}` twice"),
            ));
        }
        if cam.is_empty() || cam.starts_with('.') || cam.contains(['/', '\\']) {
            issues.push(Issue::error(
                f,
                format!("key `cameras`: `{cam}` is not a valid folder name"),
            ));
        }
    }
    if c.image_size[0] == 0 || c.image_size[1] == 0 {
        issues.push(Issue::error(
            f,
            format!(
                "key `image_size` is {:?}: give [width, height] in pixels",
                c.image_size
            ),
        ));
    }
    let b = &c.board;
    if b.kind != "checkerboard" {
        issues.push(Issue::error(
            f,
            format!(
                "key `board.kind` is `{}`: version 1 supports `checkerboard`",
                b.kind
            ),
        ));
    }
    if b.inner_corners[0] < 2 || b.inner_corners[1] < 2 {
        issues.push(Issue::error(
            f,
            format!("key `board.inner_corners` is {:?}: a checkerboard needs at least 2x2 inner corners", b.inner_corners),
        ));
    } else if b.inner_corners[0] == b.inner_corners[1] {
        issues.push(Issue::warning(
            f,
            format!(
                "key `board.inner_corners` is {:?}: a square board's orientation is ambiguous; prefer e.g. 9x6",
                b.inner_corners
            ),
        ));
    }
    if !(b.square.is_finite() && b.square > 0.0) {
        issues.push(Issue::error(
            f,
            format!(
                "key `board.square` is {}: give the square side in mm",
                b.square
            ),
        ));
    }
    if c.sync.kind != "flash" {
        issues.push(Issue::error(
            f,
            format!(
                "key `sync.kind` is `{}`: version 1 supports `flash`",
                c.sync.kind
            ),
        ));
    }
}

/// Reads `capture.yaml`: format version first (so an unknown version is reported as such, not
/// as some missing key), then the strict parse.
fn read_config(root: &Path, issues: &mut Vec<Issue>) -> Option<CaptureYaml> {
    let f = "capture.yaml";
    let path = root.join(f);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            issues.push(Issue::error(
                f,
                "missing: every capture folder needs capture.yaml (format, actor, units, fps, cameras, image_size, board, sync)",
            ));
            return None;
        }
        Err(e) => {
            issues.push(Issue::error(f, format!("cannot read: {e}")));
            return None;
        }
    };
    let value: serde_norway::Value = match serde_norway::from_str(&text) {
        Ok(v) => v,
        Err(e) => {
            issues.push(Issue::error(f, format!("not valid YAML: {e}")));
            return None;
        }
    };
    match value.get("format").and_then(|v| v.as_str()) {
        Some(FORMAT_VERSION) => {}
        Some(other) => {
            issues.push(Issue::error(
                f,
                format!("unknown format version `{other}`: this jawkit reads `{FORMAT_VERSION}`"),
            ));
            return None;
        }
        None => {
            issues.push(Issue::error(
                f,
                format!("key `format` is missing: add `format: {FORMAT_VERSION}`"),
            ));
            return None;
        }
    }
    match serde_norway::from_value::<CaptureYaml>(value) {
        Ok(c) => {
            check_config(&c, issues);
            Some(c)
        }
        Err(e) => {
            let keyed = key_errors(&text);
            if keyed.is_empty() {
                issues.push(Issue::error(f, format!("bad keys: {e}")));
            }
            for (key, err) in keyed {
                issues.push(Issue::error(f, format!("key `{key}`: {err}")));
            }
            None
        }
    }
}

/// Which top-level keys of `capture.yaml` fail to parse, and why (serde's own error for a whole
/// struct names the expected type but not the key).
fn key_errors(text: &str) -> Vec<(&'static str, String)> {
    use crate::types::{Board, SyncSpec};
    fn check<T: serde::de::DeserializeOwned>(v: &serde_norway::Value) -> Option<String> {
        serde_norway::from_value::<T>(v.clone())
            .err()
            .map(|e| e.to_string())
    }
    let Ok(value) = serde_norway::from_str::<serde_norway::Value>(text) else {
        return vec![];
    };
    let mut out = Vec::new();
    type Check = fn(&serde_norway::Value) -> Option<String>;
    let keys: [(&str, Check); 8] = [
        ("format", check::<String>),
        ("actor", check::<String>),
        ("units", check::<String>),
        ("fps", check::<f64>),
        ("cameras", check::<Vec<String>>),
        ("image_size", check::<[u32; 2]>),
        ("board", check::<Board>),
        ("sync", check::<SyncSpec>),
    ];
    for (key, f) in keys {
        match value.get(key) {
            None => out.push((key, "missing: add it (see capture-format.md)".to_string())),
            Some(v) => {
                if let Some(e) = f(v) {
                    out.push((key, e));
                }
            }
        }
    }
    out
}

/// Gathers the inventory and every structural issue.
pub(crate) fn scan(root: &Path) -> Result<(Option<Capture>, Vec<Issue>), CaptureError> {
    if !root.is_dir() {
        return Err(CaptureError::NotAFolder(root.display().to_string()));
    }
    let mut issues = Vec::new();
    let config = read_config(root, &mut issues);
    // Without a usable capture.yaml, still check the camera folders that exist.
    let cameras = Cameras(match &config {
        Some(c) => c.cameras.clone(),
        None => list(root, "video", &mut Vec::new())
            .unwrap_or_default()
            .into_iter()
            .filter(|e| e.is_dir)
            .map(|e| e.name)
            .collect(),
    });
    let video = scan_video(root, &cameras, config.as_ref(), &mut issues);
    let masks = scan_masks(root, &cameras, &video, &mut issues);
    let (calibration, calibration_cameras) = scan_calibration(root, &cameras, &mut issues);
    let meshes = scan_meshes(root, &mut issues);
    if !root.join("init.yaml").is_file() {
        issues.push(Issue::error(
            "init.yaml",
            "missing: first-frame correspondences (>= 4 clicked vertices per jaw) are required",
        ));
    }
    let truth = scan_truth(root, &mut issues);
    let capture = config.map(|config| Capture {
        root: root.to_path_buf(),
        config,
        video,
        masks,
        calibration,
        calibration_cameras,
        meshes,
        init: "init.yaml".into(),
        truth,
    });
    Ok((capture, issues))
}

/// The cameras the folder is checked against: capture.yaml's, or without one the folders of
/// `video/`.
struct Cameras(Vec<String>);

impl Cameras {
    /// Whether `name` is one of them.
    fn listed(&self, name: &str) -> bool {
        self.0.iter().any(|c| c == name)
    }

    /// `[cam0, cam1, ...]` for messages.
    fn text(&self) -> String {
        format!("[{}]", self.0.join(", "))
    }

    /// The error for a camera folder at `rel` whose camera `capture.yaml` does not list.
    fn unlisted_folder(&self, rel: &str) -> Issue {
        Issue::error(
            rel,
            format!(
                "camera folder not listed in capture.yaml cameras {}",
                self.text()
            ),
        )
    }
}

/// `video/`: per listed camera a folder of frames numbered from 000000 without gaps, or one
/// video file `video/<cam>.mp4|mov|mkv` ([`crate::video_file`]).
fn scan_video(
    root: &Path,
    cameras: &Cameras,
    config: Option<&CaptureYaml>,
    issues: &mut Vec<Issue>,
) -> BTreeMap<String, Vec<FrameFile>> {
    let entries = list(root, "video", issues);
    match &entries {
        None => issues.push(Issue::error(
            "video",
            "missing: expected video/<cam>/<NNNNNN>.png|jpg or video/<cam>.mp4|mov|mkv for every camera",
        )),
        Some(entries) => video_entries(entries, cameras, issues),
    }
    let entries = entries.unwrap_or_default();
    let mut video = BTreeMap::new();
    for cam in &cameras.0 {
        let files: Vec<String> = entries
            .iter()
            .filter(|e| !e.is_dir && video_file_of(&e.name) == Some(cam.as_str()))
            .map(|e| format!("video/{}", e.name))
            .collect();
        let has_folder = entries.iter().any(|e| e.is_dir && &e.name == cam);
        let frames = match (has_folder, files.as_slice()) {
            (true, []) => frame_folder(root, cam, issues),
            (false, [file]) => crate::video_file::scan_camera_file(root, file, config, issues),
            (false, []) => {
                issues.push(Issue::error(
                    format!("video/{cam}"),
                    format!("missing: capture.yaml lists camera `{cam}` but there is neither a frame folder video/{cam}/ nor a video file video/{cam}.mp4 (.mov, .mkv)"),
                ));
                None
            }
            _ => {
                let mut all = files.clone();
                if has_folder {
                    all.insert(0, format!("video/{cam}/"));
                }
                issues.push(Issue::error(
                    format!("video/{cam}"),
                    format!(
                        "camera `{cam}` has {} videos ({}): keep one",
                        all.len(),
                        all.join(", ")
                    ),
                ));
                None
            }
        };
        if let Some(frames) = frames {
            video.insert(cam.clone(), frames);
        }
    }
    video
}

/// The camera a `video/` file name is the video file of (`cam0.mp4` → `cam0`), if any.
fn video_file_of(name: &str) -> Option<&str> {
    let (stem, ext) = split_ext(name)?;
    crate::video_file::EXTS
        .contains(&ext.as_str())
        .then_some(stem)
}

/// Errors for the entries of `video/` that are no listed camera's folder or video file.
fn video_entries(entries: &[Entry], cameras: &Cameras, issues: &mut Vec<Issue>) {
    let cams_text = cameras.text();
    for e in entries {
        let rel = format!("video/{}", e.name);
        let cam = if e.is_dir {
            Some(e.name.as_str())
        } else {
            video_file_of(&e.name)
        };
        match cam {
            None => issues.push(Issue::error(
                &rel,
                "unexpected file: video/ holds one folder of frames or one video file (.mp4, .mov, .mkv) per camera",
            )),
            Some(c) if !cameras.listed(c) => issues.push(Issue::error(
                &rel,
                format!("camera `{c}` is not listed in capture.yaml cameras {cams_text}: add `{c}` there or remove {rel}"),
            )),
            Some(_) => {}
        }
    }
}

/// `video/<cam>/`: frames numbered from 000000 without gaps.
fn frame_folder(root: &Path, cam: &str, issues: &mut Vec<Issue>) -> Option<Vec<FrameFile>> {
    let rel = format!("video/{cam}");
    let frames = numbered_files(root, &rel, VIDEO_EXTS, issues)?;
    if frames.is_empty() {
        issues.push(Issue::error(
            &rel,
            "no video frames: expected 000000.png (or .jpg), 000001.png, ...",
        ));
    } else {
        let have: BTreeSet<u32> = frames.iter().map(|f| f.frame).collect();
        let last = frames.last().map_or(0, |f| f.frame);
        let gaps: Vec<u32> = (0..=last).filter(|i| !have.contains(i)).collect();
        if !gaps.is_empty() {
            issues.push(Issue::error(
                &rel,
                format!(
                    "frame numbering has gaps: {} missing (frames run from 000000 to {last:06} without gaps)",
                    format_frames(&gaps, 8)
                ),
            ));
        }
    }
    Some(frames)
}

/// `masks/`: per listed camera the folders upper/ and lower/, a mask per video frame at most.
fn scan_masks(
    root: &Path,
    cameras: &Cameras,
    video: &BTreeMap<String, Vec<FrameFile>>,
    issues: &mut Vec<Issue>,
) -> BTreeMap<String, BTreeMap<Jaw, Vec<FrameFile>>> {
    let mut masks = BTreeMap::new();
    let Some(entries) = list(root, "masks", issues) else {
        issues.push(Issue::error(
            "masks",
            "missing: tracking needs teeth masks masks/<cam>/upper|lower/<NNNNNN>.png",
        ));
        return masks;
    };
    for e in &entries {
        let rel = format!("masks/{}", e.name);
        if !e.is_dir {
            issues.push(Issue::error(
                &rel,
                "unexpected file: masks/ holds one folder per camera",
            ));
        } else if !cameras.listed(&e.name) {
            issues.push(cameras.unlisted_folder(&rel));
        }
    }
    for cam in &cameras.0 {
        let frames = video.get(cam).map_or(&[][..], |v| v.as_slice());
        let video_name = match frames.first() {
            Some(f) if crate::video_file::is_video_file(&f.path) => f.path.clone(),
            _ => format!("video/{cam}"),
        };
        let jaws = camera_masks(root, cam, (frames.len() as u32, &video_name), issues);
        if !jaws.is_empty() {
            masks.insert(cam.clone(), jaws);
        }
    }
    masks
}

/// `masks/<cam>/upper|lower`: the mask files of one camera's jaws that have a folder; `video`
/// is the camera's frame count and the name of its video (folder or file).
fn camera_masks(
    root: &Path,
    cam: &str,
    video: (u32, &str),
    issues: &mut Vec<Issue>,
) -> BTreeMap<Jaw, Vec<FrameFile>> {
    let (n_video, video_name) = video;
    let mut jaws = BTreeMap::new();
    let rel = format!("masks/{cam}");
    let Some(sub) = list(root, &rel, issues) else {
        issues.push(Issue::warning(
            &rel,
            format!("missing: camera `{cam}` has no masks, so it is not used for tracking"),
        ));
        return jaws;
    };
    for e in &sub {
        if Jaw::parse(&e.name).is_none() || !e.is_dir {
            issues.push(Issue::error(
                format!("{rel}/{}", e.name),
                "unexpected entry: masks/<cam>/ holds the folders upper/ and lower/",
            ));
        }
    }
    for jaw in Jaw::BOTH {
        let jrel = format!("{rel}/{jaw}");
        let Some(files) = numbered_files(root, &jrel, MASK_EXTS, issues) else {
            issues.push(Issue::warning(
                &jrel,
                format!("missing: no {jaw} masks for camera `{cam}`"),
            ));
            continue;
        };
        let have: BTreeSet<u32> = files.iter().map(|f| f.frame).collect();
        let missing: Vec<u32> = (0..n_video).filter(|i| !have.contains(i)).collect();
        for f in files.iter().filter(|f| f.frame >= n_video) {
            issues.push(Issue::error(
                &f.path,
                format!(
                    "mask for frame {:06} but {video_name} has no such frame ({n_video} frames): remove the mask or add the frame",
                    f.frame
                ),
            ));
        }
        if !missing.is_empty() && n_video > 0 {
            issues.push(Issue::warning(
                &jrel,
                format!(
                    "{} of {n_video} frames have no mask ({}): those frames count as not segmented in `{cam}`",
                    missing.len(),
                    format_frames(&missing, 8)
                ),
            ));
        }
        jaws.insert(jaw, files);
    }
    jaws
}

/// `calibration/`: per listed camera its checkerboard shots (at least 3, sharing names with
/// another camera's), or `calibration/cameras.yaml`; returns the shots and that file.
fn scan_calibration(
    root: &Path,
    cameras: &Cameras,
    issues: &mut Vec<Issue>,
) -> (BTreeMap<String, Vec<ShotFile>>, Option<String>) {
    let mut calibration: BTreeMap<String, Vec<ShotFile>> = BTreeMap::new();
    let mut calibration_cameras = None;
    let Some(entries) = list(root, "calibration", issues) else {
        issues.push(Issue::error(
            "calibration",
            "missing: expected calibration/<cam>/<shot>.png|jpg checkerboard views (or calibration/cameras.yaml)",
        ));
        return (calibration, calibration_cameras);
    };
    for e in &entries {
        let rel = format!("calibration/{}", e.name);
        if !e.is_dir {
            if e.name == "cameras.yaml" {
                calibration_cameras = Some(rel);
            } else {
                issues.push(Issue::error(
                    &rel,
                    "unexpected file: calibration/ holds one folder per camera and optionally cameras.yaml",
                ));
            }
        } else if !cameras.listed(&e.name) {
            issues.push(cameras.unlisted_folder(&rel));
        }
    }
    for cam in &cameras.0 {
        let rel = format!("calibration/{cam}");
        let shots = camera_shots(root, &rel, issues);
        if calibration_cameras.is_none() && shots.len() < 3 {
            issues.push(Issue::error(
                &rel,
                format!(
                    "{} checkerboard shot(s) for camera `{cam}`: calibration needs at least 3 (15-25 recommended)",
                    shots.len()
                ),
            ));
        }
        calibration.insert(cam.clone(), shots);
    }
    if calibration_cameras.is_none() && cameras.0.len() > 1 {
        unshared_shots(&cameras.0, &calibration, issues);
    }
    (calibration, calibration_cameras)
}

/// The shot files of one camera folder `rel` (`<shot>.png` or `<shot>.jpg`, each shot once).
fn camera_shots(root: &Path, rel: &str, issues: &mut Vec<Issue>) -> Vec<ShotFile> {
    let mut shots = Vec::new();
    let Some(files) = list(root, rel, issues) else {
        return shots;
    };
    let mut stems = BTreeSet::new();
    for e in files {
        let path = format!("{rel}/{}", e.name);
        match split_ext(&e.name) {
            Some((stem, ext))
                if !e.is_dir && VIDEO_EXTS.contains(&ext.as_str()) && !stem.is_empty() =>
            {
                if !stems.insert(stem.to_string()) {
                    issues.push(Issue::error(
                        &path,
                        format!("shot `{stem}` appears twice: keep one file"),
                    ));
                    continue;
                }
                shots.push(ShotFile {
                    shot: stem.to_string(),
                    path,
                });
            }
            _ => issues.push(Issue::error(
                &path,
                "unexpected entry: expected <shot>.png or <shot>.jpg",
            )),
        }
    }
    shots
}

/// An error for every camera none of whose shots shares its name with another camera's shot.
fn unshared_shots(
    cameras: &[String],
    calibration: &BTreeMap<String, Vec<ShotFile>>,
    issues: &mut Vec<Issue>,
) {
    for cam in cameras {
        let mine: BTreeSet<&str> = calibration[cam].iter().map(|s| s.shot.as_str()).collect();
        if mine.is_empty() {
            continue;
        }
        let shared = cameras.iter().filter(|o| *o != cam).any(|o| {
            calibration[o]
                .iter()
                .any(|s| mine.contains(s.shot.as_str()))
        });
        if !shared {
            issues.push(Issue::error(
                format!("calibration/{cam}"),
                format!("no shot of camera `{cam}` shares its name with another camera's shot: extrinsics need views taken together, named alike"),
            ));
        }
    }
}

/// `meshes/`: the upper and lower scans are required, mandible and skull optional; each may
/// be `.obj`, `.stl` or `.ply` (one of them), with an optional `<name>.boi.txt` side file.
fn scan_meshes(root: &Path, issues: &mut Vec<Issue>) -> MeshFiles {
    let mut found = |name: &str| mesh_file(root, name, issues);
    let (upper, lower) = (found("upper"), found("lower"));
    let (mandible, skull) = (found("mandible"), found("skull"));
    for (name, m) in [("upper", &upper), ("lower", &lower)] {
        if m.is_none() {
            issues.push(Issue::error(
                format!("meshes/{name}.obj"),
                format!("missing: the {name} teeth scan (meshes/{name}.obj, .stl or .ply, in mm) is required"),
            ));
        }
    }
    let boi_files = [&upper, &lower, &mandible, &skull]
        .into_iter()
        .flatten()
        .map(|m| format!("meshes/{}.boi.txt", mesh_name(m)))
        .filter(|rel| root.join(rel).is_file())
        .collect();
    MeshFiles {
        upper: upper.unwrap_or_else(|| "meshes/upper.obj".into()),
        lower: lower.unwrap_or_else(|| "meshes/lower.obj".into()),
        mandible,
        skull,
        boi_files,
    }
}

/// `upper` of `meshes/upper.stl`.
fn mesh_name(rel: &str) -> &str {
    let file = rel.rsplit('/').next().unwrap_or(rel);
    file.split('.').next().unwrap_or(file)
}

/// The one file `meshes/<name>.obj|stl|ply` (an error where there are several).
fn mesh_file(root: &Path, name: &str, issues: &mut Vec<Issue>) -> Option<String> {
    let present: Vec<String> = crate::mesh_formats::MESH_EXTS
        .iter()
        .map(|ext| format!("meshes/{name}.{ext}"))
        .filter(|rel| root.join(rel).is_file())
        .collect();
    if present.len() > 1 {
        issues.push(Issue::error(
            &present[0],
            format!(
                "several {name} meshes ({}): keep one of them",
                present.join(", ")
            ),
        ));
    }
    present.into_iter().next()
}

/// `truth/` of a synthetic capture: every truth file is required when the folder exists.
fn scan_truth(root: &Path, issues: &mut Vec<Issue>) -> Option<TruthFiles> {
    if root.join("truth").is_dir() {
        let names = [
            "cameras.yaml",
            "sync.yaml",
            "poses.parquet",
            "landmarks.yaml",
            "generator.yaml",
        ];
        for n in names {
            if !root.join("truth").join(n).is_file() {
                issues.push(Issue::error(format!("truth/{n}"), "missing: a synthetic capture's truth/ must have cameras.yaml, sync.yaml, poses.parquet, landmarks.yaml and generator.yaml"));
            }
        }
        let [cameras, sync, poses, landmarks, generator] = names.map(|n| format!("truth/{n}"));
        Some(TruthFiles {
            cameras,
            sync,
            poses,
            landmarks,
            generator,
        })
    } else {
        None
    }
}
