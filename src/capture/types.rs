//! Serde types for every file of the capture folder (`capture-format.md`, version 1).
//!
//! Field names are exactly those of the contract. The contract says the project may add files
//! and keys, so the top-level `capture.yaml` type keeps unknown keys in [`CaptureYaml::extra`]
//! (they survive a read/write round trip, and `validate` warns about them so typos are seen);
//! the other types ignore unknown keys, which is what a newer writer's additions need.
//!
//! YAML is read and written with `serde_norway`; [`to_yaml`] and [`read_yaml`] wrap it so that
//! every error names the file at fault.

use std::collections::BTreeMap;
use std::path::Path;

use glam::{DMat3, DVec3};
use jawkit_geometry::Pose;
use jawkit_geometry::camera::Camera;
use serde::{Deserialize, Serialize, de::DeserializeOwned};

/// The only format version this crate reads and writes.
pub const FORMAT_VERSION: &str = "jawkit-capture/1";

/// `capture.yaml`: what was recorded and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaptureYaml {
    /// Format version; must be [`FORMAT_VERSION`].
    pub format: String,
    /// Actor name used in reports.
    pub actor: String,
    /// Length unit of meshes and board; `mm` in version 1.
    pub units: String,
    /// Video frame rate (frames per second).
    pub fps: f64,
    /// Camera names, in order; `cameras[0]` defines the world frame.
    pub cameras: Vec<String>,
    /// Width and height (pixels) of every video frame and mask.
    pub image_size: [u32; 2],
    /// The calibration board.
    pub board: Board,
    /// How the cameras are synchronised.
    pub sync: SyncSpec,
    /// Keys this version does not know, kept as they were (written back on serialisation).
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_norway::Value>,
}

/// The calibration board of `capture.yaml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Board {
    /// Board kind; `checkerboard` in version 1.
    pub kind: String,
    /// Inner corners along the two board axes (columns, rows), e.g. `[9, 6]`.
    pub inner_corners: [u32; 2],
    /// Side of one square in `units` (mm).
    pub square: f64,
}

/// The synchronisation method of `capture.yaml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SyncSpec {
    /// Method; `flash` (lights switched off and on, seen by every camera) in version 1.
    pub kind: String,
}

/// `init.yaml`: first-frame correspondences between mesh vertices and pixels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InitYaml {
    /// Synchronised frame index of the first tracked frame.
    pub frame: i64,
    /// Clicks on the upper teeth (vertex ids of `meshes/upper.obj`).
    pub upper: Vec<Click>,
    /// Clicks on the lower teeth (vertex ids of `meshes/lower.obj`).
    pub lower: Vec<Click>,
}

/// One clicked vertex and where it is seen, per camera, in distorted pixel coordinates
/// (OpenCV convention: pixel centres at integer coordinates).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Click {
    /// 0-based vertex id (position of its `v` line in the OBJ).
    pub vertex: u32,
    /// Camera name → pixel `[x, y]`.
    pub pixels: BTreeMap<String, [f64; 2]>,
}

/// `truth/cameras.yaml` (and the same layout for a ready-made `calibration/cameras.yaml`):
///
/// ```yaml
/// cameras:
///   cam0: {fx: 500.0, fy: 500.0, cx: 319.5, cy: 179.5,
///          distortion: [k1, k2, p1, p2, k3],
///          R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], t: [0, 0, 0], image_size: [640, 360]}
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthCameras {
    /// Camera name → its parameters.
    pub cameras: BTreeMap<String, CameraYaml>,
}

/// One camera's intrinsics, distortion and extrinsic (OpenCV model).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraYaml {
    /// Focal length along x (pixels).
    pub fx: f64,
    /// Focal length along y (pixels).
    pub fy: f64,
    /// Principal point x (pixels, pixel centres at integers).
    pub cx: f64,
    /// Principal point y (pixels).
    pub cy: f64,
    /// Brown–Conrady distortion `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
    /// Rotation world → camera, row-major: `R[i][j]` is row i, column j.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation world → camera (mm): `x_cam = R x_world + t`.
    pub t: [f64; 3],
    /// Width and height of the images (pixels).
    pub image_size: [u32; 2],
}

impl CameraYaml {
    /// The extrinsic as a pose `T_camera_from_world`.
    pub fn extrinsic(&self) -> Pose {
        Pose::from_rotation_matrix(mat3_from_rows(&self.r), DVec3::from_array(self.t))
    }

    /// Sets `R` and `t` from a pose `T_camera_from_world`.
    pub fn set_extrinsic(&mut self, extrinsic: &Pose) {
        self.r = rows_from_mat3(&extrinsic.rotation_matrix());
        self.t = extrinsic.translation.to_array();
    }
}

impl CameraYaml {
    /// The camera as `jawkit_geometry`'s model (same parameters, extrinsic as a pose).
    pub fn to_camera(&self) -> Camera {
        Camera {
            width: self.image_size[0],
            height: self.image_size[1],
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            dist: self.distortion,
            extrinsic: self.extrinsic(),
        }
    }

    /// The YAML form of a `jawkit_geometry` camera.
    pub fn from_camera(camera: &Camera) -> CameraYaml {
        let mut c = CameraYaml {
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
            distortion: camera.dist,
            r: [[0.0; 3]; 3],
            t: [0.0; 3],
            image_size: [camera.width, camera.height],
        };
        c.set_extrinsic(&camera.extrinsic);
        c
    }
}

impl TruthCameras {
    /// The cameras in the order of `names` (normally `capture.yaml`'s `cameras`); the error
    /// names the first camera that is missing.
    pub fn cameras_in_order(&self, names: &[String]) -> anyhow::Result<Vec<Camera>> {
        names
            .iter()
            .map(|n| {
                self.cameras
                    .get(n)
                    .map(CameraYaml::to_camera)
                    .ok_or_else(|| anyhow::anyhow!("cameras.yaml has no camera `{n}`"))
            })
            .collect()
    }

    /// The YAML form of named cameras.
    pub fn from_cameras<'a>(
        cameras: impl IntoIterator<Item = (&'a str, &'a Camera)>,
    ) -> TruthCameras {
        TruthCameras {
            cameras: cameras
                .into_iter()
                .map(|(n, c)| (n.to_string(), CameraYaml::from_camera(c)))
                .collect(),
        }
    }
}

/// A row-major nested array `[[r00, r01, r02], ...]` as a glam matrix (glam is column-major).
pub fn mat3_from_rows(r: &[[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(r).transpose()
}

/// A glam matrix as a row-major nested array `[[r00, r01, r02], ...]`.
pub fn rows_from_mat3(m: &DMat3) -> [[f64; 3]; 3] {
    m.transpose().to_cols_array_2d()
}

/// `truth/sync.yaml`: the true offset of each camera.
///
/// Layout:
///
/// ```yaml
/// offsets: {cam0: 3, cam1: 0, cam2: 7}        # integer frames
/// subframe: {cam0: 0.0, cam1: 0.31, cam2: -0.22}  # optional, only where simulated
/// ```
///
/// Convention (the same as `jawkit-sync`'s result): synchronised frame k is frame
/// `k + offsets[c]` of camera c, and the offsets are shifted by one common integer so the
/// smallest is 0. Time is measured in frames on the clock of `cameras[0]`. With sub-frame
/// timing, camera c's frame j is exposed over `[j - o_c, j - o_c + 1)` of that clock, where the
/// continuous offset is `o_c = offsets[c] + subframe[c]`; `subframe[cameras[0]]` is 0 by
/// definition, and every `subframe[c]` lies in `[-0.5, 0.5)` (so `offsets[c]` is the nearest
/// integer to `o_c`). Compare estimates through the continuous offsets `o_c` (or their
/// differences), which avoids a spurious one-frame jump when the true value is near ±0.5.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthSync {
    /// Camera name → integer offset in frames.
    pub offsets: BTreeMap<String, i64>,
    /// Camera name → sub-frame part of the offset in frames (`[-0.5, 0.5)`), if simulated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subframe: Option<BTreeMap<String, f64>>,
}

impl TruthSync {
    /// The continuous offset `offsets[c] + subframe[c]` of a camera, if the camera is listed.
    pub fn continuous_offset(&self, camera: &str) -> Option<f64> {
        let whole = *self.offsets.get(camera)? as f64;
        let frac = self
            .subframe
            .as_ref()
            .and_then(|s| s.get(camera))
            .copied()
            .unwrap_or(0.0);
        Some(whole + frac)
    }
}

/// `truth/landmarks.yaml`: points in the lower-teeth/mandible mesh frame (mm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Landmarks {
    /// The lower incisal point.
    pub incisal: [f64; 3],
    /// Centre of the left condyle (actor's left, +x in the CT frame).
    pub condyle_left: [f64; 3],
    /// Centre of the right condyle.
    pub condyle_right: [f64; 3],
}

/// `truth/generator.yaml`: how a synthetic capture was made.
///
/// `passages` is typed; every other key (the seed, preset, noise levels, ...) is kept free-form
/// in `params`, flattened into the same YAML mapping.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Generator {
    /// The frame ranges of the motion script.
    pub passages: Vec<Passage>,
    /// Every other parameter, as written by the generator.
    #[serde(flatten)]
    pub params: BTreeMap<String, serde_json::Value>,
}

/// One passage of the motion script: synchronised frames `first..=last`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Passage {
    /// What the jaw does in it.
    pub kind: PassageKind,
    /// First synchronised frame (inclusive).
    pub first: i64,
    /// Last synchronised frame (inclusive).
    pub last: i64,
}

/// The kinds of motion-script passage (`opening`, `lateral`, `protrusion`, `chewing`, `free`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PassageKind {
    /// Opening and closing.
    Opening,
    /// Side-to-side excursions.
    Lateral,
    /// Forward and back.
    Protrusion,
    /// Chewing cycles.
    Chewing,
    /// Free motion.
    Free,
}

impl PassageKind {
    /// The name as written in `generator.yaml`.
    pub fn as_str(self) -> &'static str {
        match self {
            PassageKind::Opening => "opening",
            PassageKind::Lateral => "lateral",
            PassageKind::Protrusion => "protrusion",
            PassageKind::Chewing => "chewing",
            PassageKind::Free => "free",
        }
    }
}

/// Which arch a pose, mask or mesh belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Jaw {
    /// Upper teeth (rigid with the skull).
    Upper,
    /// Lower teeth (rigid with the mandible).
    Lower,
}

impl Jaw {
    /// Both jaws, upper first.
    pub const BOTH: [Jaw; 2] = [Jaw::Upper, Jaw::Lower];

    /// The name used in paths and tables: `upper` or `lower`.
    pub fn as_str(self) -> &'static str {
        match self {
            Jaw::Upper => "upper",
            Jaw::Lower => "lower",
        }
    }

    /// Parses `upper` / `lower`.
    pub fn parse(s: &str) -> Option<Jaw> {
        match s {
            "upper" => Some(Jaw::Upper),
            "lower" => Some(Jaw::Lower),
            _ => None,
        }
    }
}

impl std::fmt::Display for Jaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Serialises any of these types to YAML text.
pub fn to_yaml<T: Serialize>(value: &T) -> anyhow::Result<String> {
    Ok(serde_norway::to_string(value)?)
}

/// Parses YAML text; `what` names the source in the error (e.g. the file path).
pub fn from_yaml<T: DeserializeOwned>(text: &str, what: &str) -> anyhow::Result<T> {
    serde_norway::from_str(text).map_err(|e| anyhow::anyhow!("{what}: {e}"))
}

/// Reads and parses a YAML file; errors name the file.
pub fn read_yaml<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    from_yaml(&text, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    const EXAMPLE: &str = "format: jawkit-capture/1
actor: actor-a            # name used in reports
units: mm
fps: 24
cameras: [cam0, cam1, cam2]
image_size: [1920, 1080]  # width, height of video frames and masks
board: {kind: checkerboard, inner_corners: [9, 6], square: 5.0}   # square in mm
sync: {kind: flash}       # lights switched off and on again, seen by every camera
";

    #[test]
    fn capture_yaml_example_from_the_contract_parses() {
        let c: CaptureYaml = from_yaml(EXAMPLE, "example").unwrap();
        assert_eq!(c.format, FORMAT_VERSION);
        assert_eq!(c.actor, "actor-a");
        assert_eq!(c.fps, 24.0);
        assert_eq!(c.cameras, ["cam0", "cam1", "cam2"]);
        assert_eq!(c.image_size, [1920, 1080]);
        assert_eq!(c.board.inner_corners, [9, 6]);
        assert_eq!(c.board.square, 5.0);
        assert_eq!(c.sync.kind, "flash");
        assert!(c.extra.is_empty());
        let back: CaptureYaml = from_yaml(&to_yaml(&c).unwrap(), "round trip").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn capture_yaml_keeps_extra_keys() {
        let text = format!("{EXAMPLE}lens: gopro-linear\nnotes: {{a: 1}}\n");
        let c: CaptureYaml = from_yaml(&text, "example").unwrap();
        assert_eq!(c.extra.len(), 2);
        assert_eq!(
            c.extra["lens"],
            serde_norway::Value::String("gopro-linear".into())
        );
        let back: CaptureYaml = from_yaml(&to_yaml(&c).unwrap(), "round trip").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn missing_key_error_names_the_source_and_key() {
        let text = EXAMPLE.replace("fps: 24\n", "");
        let err = from_yaml::<CaptureYaml>(&text, "x/capture.yaml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("x/capture.yaml") && err.contains("fps"),
            "{err}"
        );
    }

    #[test]
    fn init_yaml_example_parses() {
        let text = "frame: 0
upper:
  - {vertex: 1532, pixels: {cam0: [812.5, 455.0], cam1: [640.2, 470.1]}}
lower:
  - {vertex: 877, pixels: {cam0: [820.0, 560.3], cam2: [700.9, 548.2]}}
";
        let i: InitYaml = from_yaml(text, "init").unwrap();
        assert_eq!(i.frame, 0);
        assert_eq!(i.upper[0].vertex, 1532);
        assert_eq!(i.upper[0].pixels["cam1"], [640.2, 470.1]);
        assert_eq!(i.lower[0].pixels["cam2"], [700.9, 548.2]);
        let back: InitYaml = from_yaml(&to_yaml(&i).unwrap(), "round trip").unwrap();
        assert_eq!(back, i);
    }

    #[test]
    fn camera_yaml_extrinsic_round_trip_and_row_major_layout() {
        let pose = Pose::new(
            DQuat::from_rotation_z(0.4) * DQuat::from_rotation_x(-0.2),
            DVec3::new(1.0, 2.0, 3.0),
        );
        let mut cam = CameraYaml {
            fx: 500.0,
            fy: 501.0,
            cx: 319.5,
            cy: 179.5,
            distortion: [-0.1, 0.01, 0.0, 0.0, 0.0],
            r: [[0.0; 3]; 3],
            t: [0.0; 3],
            image_size: [640, 360],
        };
        cam.set_extrinsic(&pose);
        // Row-major: R[0] is the first row, so R[0]·x is the camera x coordinate of R x.
        let x = DVec3::new(0.3, -0.7, 2.0);
        let rx = pose.rotation * x;
        let row0 = DVec3::from_array(cam.r[0]);
        assert!((row0.dot(x) - rx.x).abs() < 1e-12);
        let back = cam.extrinsic();
        assert!((back.transform_point(x) - pose.transform_point(x)).length() < 1e-12);
        let truth = TruthCameras {
            cameras: BTreeMap::from([("cam0".to_string(), cam.clone())]),
        };
        let text = to_yaml(&truth).unwrap();
        assert!(text.contains("R:"), "{text}");
        let parsed: TruthCameras = from_yaml(&text, "cams").unwrap();
        assert_eq!(parsed, truth);
    }

    #[test]
    fn camera_conversion_round_trip_projects_alike() {
        let cam = Camera {
            width: 640,
            height: 360,
            fx: 400.0,
            fy: 401.0,
            cx: 320.5,
            cy: 180.0,
            dist: [-0.2, 0.05, 0.001, -0.002, 0.01],
            extrinsic: Pose::new(DQuat::from_rotation_y(0.3), DVec3::new(-50.0, 0.0, 10.0)),
        };
        let y = CameraYaml::from_camera(&cam);
        assert_eq!(y.image_size, [640, 360]);
        let text = to_yaml(&TruthCameras::from_cameras([("cam0", &cam)])).unwrap();
        let back: TruthCameras = from_yaml(&text, "cams").unwrap();
        let cams = back.cameras_in_order(&["cam0".to_string()]).unwrap();
        let p = DVec3::new(5.0, -3.0, 200.0);
        let (a, b) = (cam.project(p).unwrap(), cams[0].project(p).unwrap());
        assert!((a - b).length() < 1e-9, "{a} vs {b}");
        let err = back
            .cameras_in_order(&["cam1".to_string()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("cam1"), "{err}");
    }

    #[test]
    fn truth_sync_with_and_without_subframe() {
        let s: TruthSync = from_yaml("offsets: {cam0: 3, cam1: 0}\n", "sync").unwrap();
        assert!(s.subframe.is_none());
        assert_eq!(s.continuous_offset("cam0"), Some(3.0));
        assert!(!to_yaml(&s).unwrap().contains("subframe"));
        let s: TruthSync = from_yaml(
            "offsets: {cam0: 3, cam1: 0}\nsubframe: {cam0: 0.0, cam1: -0.25}\n",
            "sync",
        )
        .unwrap();
        assert_eq!(s.continuous_offset("cam1"), Some(-0.25));
        assert_eq!(s.continuous_offset("cam9"), None);
    }

    #[test]
    fn generator_keeps_free_form_params() {
        let text = "seed: 7\npreset: actor-a\nnoise: {pixel: 2.0}\npassages:\n  - {kind: opening, first: 0, last: 99}\n  - {kind: chewing, first: 100, last: 200}\n";
        let g: Generator = from_yaml(text, "gen").unwrap();
        assert_eq!(g.passages.len(), 2);
        assert_eq!(g.passages[1].kind, PassageKind::Chewing);
        assert_eq!(g.params["seed"], serde_json::json!(7));
        assert_eq!(g.params["noise"]["pixel"], serde_json::json!(2.0));
        let back: Generator = from_yaml(&to_yaml(&g).unwrap(), "round trip").unwrap();
        assert_eq!(back, g);
        assert!(
            from_yaml::<Generator>("passages: [{kind: dancing, first: 0, last: 1}]", "gen")
                .is_err()
        );
    }

    #[test]
    fn landmarks_round_trip() {
        let l = Landmarks {
            incisal: [0.0, -45.0, 1.0],
            condyle_left: [50.0, 10.0, 20.0],
            condyle_right: [-50.0, 10.0, 20.0],
        };
        let back: Landmarks = from_yaml(&to_yaml(&l).unwrap(), "lm").unwrap();
        assert_eq!(back, l);
    }
}
