//! A tiny hand-made capture folder, written into a temporary directory: it validates, and each
//! defect planted in it is reported naming the file at fault.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use glam::{DQuat, DVec3};
use image::{GrayImage, Luma};
use jawkit_capture::*;
use jawkit_geometry::Pose;

const W: u32 = 32;
const H: u32 = 24;
const FRAMES: u32 = 5;
const CAMS: [&str; 2] = ["cam0", "cam1"];

const CAPTURE_YAML: &str = "format: jawkit-capture/1
actor: tiny
units: mm
fps: 24
cameras: [cam0, cam1]
image_size: [32, 24]
board: {kind: checkerboard, inner_corners: [9, 6], square: 5.0}
sync: {kind: flash}
";

/// A tetrahedron; its last face is the boundary of interest.
const TETRA: &str =
    "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\ng teeth\nf 1 3 2\nf 1 2 4\nf 1 4 3\ng boi\nf 2 3 4\n";

fn png(path: &Path, w: u32, h: u32, value: u8) {
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut img = GrayImage::from_pixel(w, h, Luma([value]));
    img.put_pixel(w / 2, h / 2, Luma([255]));
    img.save(path).unwrap();
}

fn write(path: &Path, text: &str) {
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    fs::write(path, text).unwrap();
}

fn init_yaml() -> InitYaml {
    let click = |v: u32| Click {
        vertex: v,
        pixels: BTreeMap::from([
            ("cam0".into(), [3.0 + v as f64, 4.0]),
            ("cam1".into(), [5.0, 6.0 + v as f64]),
        ]),
    };
    InitYaml {
        frame: 0,
        upper: (0..4).map(click).collect(),
        lower: (0..4).map(click).collect(),
    }
}

fn valid_folder() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    write(&r.join("capture.yaml"), CAPTURE_YAML);
    for m in ["upper", "lower", "mandible"] {
        write(&r.join(format!("meshes/{m}.obj")), TETRA);
    }
    for cam in CAMS {
        for shot in ["s01", "s02", "s03"] {
            png(&r.join(format!("calibration/{cam}/{shot}.png")), W, H, 128);
        }
        for f in 0..FRAMES {
            png(&r.join(format!("video/{cam}/{f:06}.png")), W, H, 100);
            for jaw in ["upper", "lower"] {
                png(&r.join(format!("masks/{cam}/{jaw}/{f:06}.png")), W, H, 0);
            }
        }
    }
    write(&r.join("init.yaml"), &to_yaml(&init_yaml()).unwrap());
    // truth/
    let cam = |tx: f64| CameraYaml {
        fx: 30.0,
        fy: 30.0,
        cx: 15.5,
        cy: 11.5,
        distortion: [0.0; 5],
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [tx, 0.0, 0.0],
        image_size: [W, H],
    };
    let cams = TruthCameras {
        cameras: BTreeMap::from([("cam0".into(), cam(0.0)), ("cam1".into(), cam(-20.0))]),
    };
    write(&r.join("truth/cameras.yaml"), &to_yaml(&cams).unwrap());
    let sync = TruthSync {
        offsets: BTreeMap::from([("cam0".into(), 1), ("cam1".into(), 0)]),
        subframe: Some(BTreeMap::from([
            ("cam0".into(), 0.0),
            ("cam1".into(), 0.25),
        ])),
    };
    write(&r.join("truth/sync.yaml"), &to_yaml(&sync).unwrap());
    let poses = JawPoses {
        first_frame: 0,
        upper: vec![Pose::new(DQuat::IDENTITY, DVec3::new(0.0, 0.0, 200.0)); 4],
        lower: vec![Pose::new(DQuat::from_rotation_x(0.1), DVec3::new(0.0, 0.0, 200.0)); 4],
    };
    write_poses_parquet(&r.join("truth/poses.parquet"), &poses.to_rows()).unwrap();
    let lm = Landmarks {
        incisal: [0.0, -45.0, 0.0],
        condyle_left: [50.0, 0.0, 20.0],
        condyle_right: [-50.0, 0.0, 20.0],
    };
    write(&r.join("truth/landmarks.yaml"), &to_yaml(&lm).unwrap());
    write(
        &r.join("truth/generator.yaml"),
        "seed: 1\npreset: tiny\npassages:\n  - {kind: opening, first: 0, last: 3}\n",
    );
    dir
}

/// Validation must fail; returns the errors.
fn errors(dir: &Path) -> ValidationErrors {
    match validate(dir) {
        Ok(r) => panic!("expected errors, got a valid report:\n{r}"),
        Err(e) => e,
    }
}

/// Asserts that some error names `file` and says `text`.
fn assert_error(e: &ValidationErrors, file: &str, text: &str) {
    assert!(
        e.errors
            .iter()
            .any(|i| i.file == file && i.message.contains(text)),
        "no error on `{file}` containing `{text}` in:\n{e}"
    );
}

fn assert_warning(warnings: &[Issue], file: &str, text: &str) {
    assert!(
        warnings
            .iter()
            .any(|i| i.file == file && i.message.contains(text) && i.severity == Severity::Warning),
        "no warning on `{file}` containing `{text}` in: {warnings:#?}"
    );
}

#[test]
fn valid_folder_validates_and_opens() {
    let dir = valid_folder();
    let report = validate(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    assert!(report.warnings.is_empty(), "{report}");
    assert_eq!(
        report.frames,
        vec![("cam0".to_string(), 5), ("cam1".to_string(), 5)]
    );
    assert_eq!(report.masks, 20);
    assert_eq!(report.calibration_shots, 6);
    assert!(report.has_truth);

    let c = Capture::open(dir.path()).unwrap();
    assert_eq!(c.cameras(), ["cam0", "cam1"]);
    assert_eq!(c.image_size(), (W, H));
    assert_eq!(c.frame_count("cam1"), 5);
    assert_eq!(c.video_files("cam0")[3].path, "video/cam0/000003.png");
    assert_eq!(
        c.mask_file("cam1", Jaw::Lower, 2),
        Some("masks/cam1/lower/000002.png")
    );
    assert_eq!(
        c.calibration_files("cam1")
            .iter()
            .map(|s| s.shot.as_str())
            .collect::<Vec<_>>(),
        ["s01", "s02", "s03"]
    );
    assert_eq!(c.files_of(FileCategory::Video).len(), 10);
    assert_eq!(c.files_of(FileCategory::Mask).len(), 20);
    assert_eq!(c.files_of(FileCategory::Calibration).len(), 6);
    assert_eq!(
        c.files_of(FileCategory::Mesh),
        [
            "meshes/lower.obj",
            "meshes/mandible.obj",
            "meshes/upper.obj"
        ]
    );
    assert_eq!(c.files_of(FileCategory::Truth).len(), 5);
    assert_eq!(c.load_init().unwrap(), init_yaml());
    assert_eq!(
        c.load_mesh(Jaw::Upper).unwrap().boi,
        vec![false, false, false, true]
    );
    let truth = c.load_truth().unwrap().unwrap();
    assert_eq!(truth.poses.upper.len(), 4);
    assert_eq!(truth.sync.continuous_offset("cam1"), Some(0.25));
    assert_eq!(truth.generator.passages[0].kind, PassageKind::Opening);
    let mask = load_mask(&c.path(c.mask_file("cam0", Jaw::Upper, 0).unwrap())).unwrap();
    assert_eq!((mask.width, mask.height, mask.count()), (W, H, 1));
    let grey = load_gray_f32(&c.path(&c.video_files("cam0")[0].path)).unwrap();
    assert!((grey.get_pixel(0, 0).0[0] - 100.0 / 255.0).abs() < 1e-6);
}

#[test]
fn jpeg_video_frames_are_accepted() {
    let dir = valid_folder();
    let p = dir.path().join("video/cam1/000004.png");
    let img = image::open(&p).unwrap();
    fs::remove_file(&p).unwrap();
    img.to_rgb8()
        .save(dir.path().join("video/cam1/000004.jpg"))
        .unwrap();
    validate(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    let c = Capture::open(dir.path()).unwrap();
    assert_eq!(c.video_files("cam1")[4].path, "video/cam1/000004.jpg");
}

#[test]
fn not_a_folder() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope");
    assert!(matches!(
        Capture::open(&missing),
        Err(CaptureError::NotAFolder(_))
    ));
    assert!(errors(&missing).to_string().contains("not a folder"));
}

#[test]
fn missing_capture_yaml() {
    let dir = valid_folder();
    fs::remove_file(dir.path().join("capture.yaml")).unwrap();
    let e = errors(dir.path());
    assert_error(&e, "capture.yaml", "missing");
    assert!(matches!(
        Capture::open(dir.path()),
        Err(CaptureError::Invalid(_))
    ));
}

#[test]
fn bad_key_in_capture_yaml() {
    let dir = valid_folder();
    write(
        &dir.path().join("capture.yaml"),
        &CAPTURE_YAML.replace("fps: 24\n", ""),
    );
    assert_error(&errors(dir.path()), "capture.yaml", "fps");
    write(
        &dir.path().join("capture.yaml"),
        &CAPTURE_YAML.replace("fps: 24", "fps: fast"),
    );
    assert_error(&errors(dir.path()), "capture.yaml", "fps");
}

#[test]
fn unknown_format_version() {
    let dir = valid_folder();
    write(
        &dir.path().join("capture.yaml"),
        &CAPTURE_YAML.replace("jawkit-capture/1", "jawkit-capture/2"),
    );
    assert_error(
        &errors(dir.path()),
        "capture.yaml",
        "unknown format version `jawkit-capture/2`",
    );
}

#[test]
fn unknown_key_is_a_warning() {
    let dir = valid_folder();
    write(
        &dir.path().join("capture.yaml"),
        &format!("{CAPTURE_YAML}lense: gopro\n"),
    );
    let report = validate(dir.path()).unwrap();
    assert_warning(&report.warnings, "capture.yaml", "unknown key `lense`");
}

#[test]
fn invalid_board() {
    let dir = valid_folder();
    let text = CAPTURE_YAML.replace(
        "inner_corners: [9, 6], square: 5.0",
        "inner_corners: [1, 6], square: -5.0",
    );
    write(&dir.path().join("capture.yaml"), &text);
    let e = errors(dir.path());
    assert_error(&e, "capture.yaml", "board.inner_corners");
    assert_error(&e, "capture.yaml", "board.square");
    write(
        &dir.path().join("capture.yaml"),
        &CAPTURE_YAML.replace("kind: checkerboard", "kind: charuco"),
    );
    assert_error(&errors(dir.path()), "capture.yaml", "board.kind");
}

#[test]
fn camera_folder_missing_or_not_listed() {
    let dir = valid_folder();
    fs::remove_dir_all(dir.path().join("video/cam1")).unwrap();
    png(&dir.path().join("video/cam9/000000.png"), W, H, 1);
    let e = errors(dir.path());
    assert_error(&e, "video/cam1", "missing");
    assert_error(
        &e,
        "video/cam9",
        "not listed in capture.yaml cameras [cam0, cam1]",
    );
}

#[test]
fn frame_gap_and_bad_names() {
    let dir = valid_folder();
    fs::remove_file(dir.path().join("video/cam0/000002.png")).unwrap();
    png(&dir.path().join("video/cam0/frame7.png"), W, H, 1);
    write(&dir.path().join("video/cam0/000008.bmp"), "BM");
    let e = errors(dir.path());
    assert_error(&e, "video/cam0", "gaps: 000002");
    assert_error(&e, "video/cam0/frame7.png", "bad file name");
    assert_error(&e, "video/cam0/000008.bmp", "bad file name");
}

#[test]
fn duplicate_frame_png_and_jpg() {
    let dir = valid_folder();
    image::open(dir.path().join("video/cam0/000001.png"))
        .unwrap()
        .to_rgb8()
        .save(dir.path().join("video/cam0/000001.jpg"))
        .unwrap();
    assert_error(
        &errors(dir.path()),
        "video/cam0/000001.png",
        "appears twice",
    );
}

#[test]
fn video_and_mask_sizes_must_match_image_size() {
    let dir = valid_folder();
    png(&dir.path().join("video/cam0/000003.png"), 40, 30, 1);
    png(&dir.path().join("masks/cam1/lower/000001.png"), W + 1, H, 0);
    let e = errors(dir.path());
    assert_error(
        &e,
        "video/cam0/000003.png",
        "40x30 but capture.yaml image_size is 32x24",
    );
    assert_error(
        &e,
        "masks/cam1/lower/000001.png",
        "mask (camera frame 1) is 33x24",
    );
}

#[test]
fn whole_camera_of_wrong_size_is_one_error() {
    let dir = valid_folder();
    for f in 0..FRAMES {
        png(
            &dir.path().join(format!("video/cam1/{f:06}.png")),
            64,
            48,
            1,
        );
    }
    let e = errors(dir.path());
    assert_error(
        &e,
        "video/cam1",
        "5 video frames (frames 000000-000004) are 64x48",
    );
}

#[test]
fn unreadable_image() {
    let dir = valid_folder();
    write(&dir.path().join("video/cam1/000002.png"), "garbage");
    assert_error(
        &errors(dir.path()),
        "video/cam1/000002.png",
        "unreadable image",
    );
}

#[test]
fn mask_pixel_type() {
    let dir = valid_folder();
    image::RgbImage::new(W, H)
        .save(dir.path().join("masks/cam0/upper/000000.png"))
        .unwrap();
    assert_error(
        &errors(dir.path()),
        "masks/cam0/upper/000000.png",
        "8-bit greyscale or RGBA",
    );
}

#[test]
fn mask_without_video_frame() {
    let dir = valid_folder();
    png(&dir.path().join("masks/cam0/upper/000009.png"), W, H, 0);
    assert_error(
        &errors(dir.path()),
        "masks/cam0/upper/000009.png",
        "no such frame",
    );
}

#[test]
fn missing_masks_are_warnings() {
    let dir = valid_folder();
    fs::remove_file(dir.path().join("masks/cam1/upper/000003.png")).unwrap();
    fs::remove_file(dir.path().join("masks/cam1/upper/000004.png")).unwrap();
    let report = validate(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    assert_warning(
        &report.warnings,
        "masks/cam1/upper",
        "2 of 5 frames have no mask (000003-000004)",
    );
    let c = Capture::open(dir.path()).unwrap();
    assert_eq!(c.mask_file("cam1", Jaw::Upper, 3), None);
}

#[test]
fn meshes_missing_or_unparsable() {
    let dir = valid_folder();
    fs::remove_file(dir.path().join("meshes/lower.obj")).unwrap();
    write(
        &dir.path().join("meshes/upper.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n",
    );
    let e = errors(dir.path());
    assert_error(&e, "meshes/lower.obj", "missing");
    assert_error(&e, "meshes/upper.obj", "cannot parse");
    assert!(
        e.errors.iter().any(|i| i.message.contains("upper.obj:4")),
        "line number: {e}"
    );
}

#[test]
fn boi_absent_is_a_warning() {
    let dir = valid_folder();
    write(
        &dir.path().join("meshes/lower.obj"),
        &TETRA.replace("g boi\n", ""),
    );
    let report = validate(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    assert_warning(&report.warnings, "meshes/lower.obj", "g boi");
}

#[test]
fn init_yaml_defects() {
    let dir = valid_folder();
    let mut init = init_yaml();
    init.upper.pop(); // 3 clicks
    init.lower[0].pixels.remove("cam1"); // 1 camera
    init.lower[1].vertex = 99; // out of range
    init.lower[2].pixels.insert("cam0".into(), [100.0, 5.0]); // outside
    init.lower[3].pixels.insert("cam7".into(), [1.0, 1.0]); // unknown camera
    write(&dir.path().join("init.yaml"), &to_yaml(&init).unwrap());
    let e = errors(dir.path());
    assert_error(&e, "init.yaml", "`upper` has 3 click(s)");
    assert_error(
        &e,
        "init.yaml",
        "`lower[0]` (vertex 0) is seen in 1 camera(s)",
    );
    assert_error(
        &e,
        "init.yaml",
        "`lower[1]` (vertex 99) is out of range: meshes/lower.obj has 4 vertices",
    );
    assert_error(
        &e,
        "init.yaml",
        "`lower[2]` (vertex 2) in `cam0` is at [100.0, 5.0], outside the 32x24 image",
    );
    assert_error(&e, "init.yaml", "camera `cam7`");
    assert_eq!(e.errors.len(), 5, "{e}");
}

#[test]
fn init_yaml_missing() {
    let dir = valid_folder();
    fs::remove_file(dir.path().join("init.yaml")).unwrap();
    assert_error(&errors(dir.path()), "init.yaml", "missing");
}

#[test]
fn too_few_calibration_shots() {
    let dir = valid_folder();
    fs::remove_file(dir.path().join("calibration/cam1/s02.png")).unwrap();
    assert_error(
        &errors(dir.path()),
        "calibration/cam1",
        "2 checkerboard shot(s)",
    );
}

#[test]
fn ready_made_calibration_must_list_every_camera() {
    let dir = valid_folder();
    let text = fs::read_to_string(dir.path().join("truth/cameras.yaml")).unwrap();
    let mut cams: TruthCameras = from_yaml(&text, "t").unwrap();
    cams.cameras.remove("cam1");
    write(
        &dir.path().join("calibration/cameras.yaml"),
        &to_yaml(&cams).unwrap(),
    );
    assert_error(
        &errors(dir.path()),
        "calibration/cameras.yaml",
        "camera `cam1` (listed in capture.yaml) is missing",
    );
}

#[test]
fn truth_files_required_and_checked() {
    let dir = valid_folder();
    fs::remove_file(dir.path().join("truth/sync.yaml")).unwrap();
    write(
        &dir.path().join("truth/generator.yaml"),
        "passages:\n  - {kind: opening, first: 0, last: 9}\n",
    );
    let e = errors(dir.path());
    assert_error(&e, "truth/sync.yaml", "missing");
    assert_error(
        &e,
        "truth/generator.yaml",
        "outside the poses' frames 0..=3",
    );
}

#[test]
fn every_defect_is_reported_at_once() {
    let dir = valid_folder();
    fs::remove_file(dir.path().join("video/cam0/000001.png")).unwrap();
    fs::remove_file(dir.path().join("meshes/upper.obj")).unwrap();
    fs::remove_file(dir.path().join("truth/landmarks.yaml")).unwrap();
    png(&dir.path().join("masks/cam1/lower/000007.png"), W, H, 0);
    let e = errors(dir.path());
    assert_error(&e, "video/cam0", "gaps");
    assert_error(&e, "meshes/upper.obj", "missing");
    assert_error(&e, "truth/landmarks.yaml", "missing");
    assert_error(&e, "masks/cam1/lower/000007.png", "no such frame");
    let text = e.to_string();
    assert!(
        text.contains("error(s)") && text.contains("meshes/upper.obj"),
        "{text}"
    );
    // open reports the structural ones too
    let CaptureError::Invalid(open) = Capture::open(dir.path()).unwrap_err() else {
        panic!()
    };
    assert!(open.errors.len() >= 4, "{open}");
}

#[path = "support/meshes.rs"]
mod meshes;

#[test]
fn check_exits_0_clean_3_with_warnings_only_1_with_errors() {
    let dir = valid_folder();
    let c = jawkit_capture::check::check(dir.path());
    assert_eq!(c.exit_code(), 0, "{c}");
    assert!(c.to_string().contains("clean"), "{c}");
    fs::remove_file(dir.path().join("masks/cam0/upper/000002.png")).unwrap();
    let c = jawkit_capture::check::check(dir.path());
    assert_eq!(c.exit_code(), 3, "{c}");
    assert!(
        c.to_string()
            .contains("warning: masks/cam0/upper: 1 of 5 frames have no mask (000002)"),
        "{c}"
    );
    fs::remove_file(dir.path().join("init.yaml")).unwrap();
    fs::write(
        dir.path().join("masks/cam1/lower/000001.png"),
        b"\x89PNG\r\n",
    )
    .unwrap();
    let c = jawkit_capture::check::check(dir.path());
    assert_eq!(c.exit_code(), 1, "{c}");
    let text = c.to_string();
    for want in [
        "error: init.yaml: missing",
        "error: masks/cam1/lower/000001.png",
        "warning: masks/cam0/upper",
    ] {
        assert!(
            text.contains(want),
            "every defect at once: no `{want}` in\n{text}"
        );
    }
}

#[test]
fn stl_and_ply_meshes_validate_with_the_boi_from_a_side_file_or_a_ply_property() {
    let dir = valid_folder();
    let r = dir.path();
    fs::remove_file(r.join("meshes/upper.obj")).unwrap();
    fs::remove_file(r.join("meshes/lower.obj")).unwrap();
    fs::write(
        r.join("meshes/upper.stl"),
        meshes::binary_stl(b"", &meshes::tetra_facets()),
    )
    .unwrap();
    // Welded ids of the tetrahedron facets: facet 3 = original (1, 2, 3) = welded (2, 1, 3).
    fs::write(r.join("meshes/upper.boi.txt"), "1 2 3\n").unwrap();
    fs::write(r.join("meshes/lower.ply"), meshes::ascii_ply()).unwrap();
    let report = validate(r).unwrap_or_else(|e| panic!("{e}"));
    assert!(report.warnings.is_empty(), "{report}");
    let c = Capture::open(r).unwrap();
    assert_eq!(c.meshes.upper, "meshes/upper.stl");
    assert_eq!(c.meshes.lower, "meshes/lower.ply");
    assert!(
        c.files_of(FileCategory::Mesh)
            .contains(&"meshes/upper.boi.txt".to_string())
    );
    assert_eq!(
        c.load_mesh(Jaw::Upper).unwrap().boi,
        vec![false, false, false, true]
    );
    assert_eq!(
        c.load_mesh(Jaw::Lower).unwrap().boi,
        vec![false, false, false, true]
    );
    // The table form keeps the ids and the boundary of interest.
    let obj = jawkit_capture::mesh_formats::obj_bytes(&r.join("meshes/upper.stl")).unwrap();
    let back = jawkit_geometry::Mesh::parse_obj(std::str::from_utf8(&obj).unwrap()).unwrap();
    assert_eq!(back.positions, c.load_mesh(Jaw::Upper).unwrap().positions);
    assert_eq!(back.boi.iter().filter(|&&b| b).count(), 1);
}

#[test]
fn a_scan_in_metres_two_formats_of_one_mesh_and_an_open_mesh_are_reported() {
    let dir = valid_folder();
    let r = dir.path();
    let metres: Vec<[[f32; 3]; 3]> = meshes::tetra_facets()
        .iter()
        .map(|f| f.map(|v| v.map(|x| x * 0.001)))
        .collect();
    fs::remove_file(r.join("meshes/upper.obj")).unwrap();
    fs::write(r.join("meshes/upper.stl"), meshes::binary_stl(b"", &metres)).unwrap();
    fs::write(r.join("meshes/lower.ply"), meshes::binary_ply_quad()).unwrap();
    let e = validate(r).unwrap_err();
    assert_error(&e, "meshes/upper.stl", "looks like it is in metres");
    assert_error(
        &e,
        "meshes/lower.obj",
        "several lower meshes (meshes/lower.obj, meshes/lower.ply)",
    );
    fs::remove_file(r.join("meshes/lower.obj")).unwrap();
    fs::write(
        r.join("meshes/upper.stl"),
        meshes::binary_stl(b"", &meshes::tetra_facets()),
    )
    .unwrap();
    let report = validate(r).unwrap_or_else(|e| panic!("{e}"));
    // Noted once for the file (a note, not a warning: the silhouettes do not see it), and
    // the capture still validates.
    let open: Vec<_> = report
        .notes
        .iter()
        .filter(|w| w.message.contains("not watertight"))
        .collect();
    assert_eq!(open.len(), 1, "{report}");
    assert_eq!(open[0].file, "meshes/lower.ply");
    assert_eq!(open[0].severity, Severity::Note);
    assert!(
        !report
            .warnings
            .iter()
            .any(|w| w.message.contains("watertight")),
        "{report}"
    );
}

#[test]
fn a_dangling_link_in_a_video_folder_is_named() {
    let dir = valid_folder();
    let link = dir.path().join("video/cam0/000005.png");
    std::os::unix::fs::symlink("/nonexistent/frame.png", &link).unwrap();
    let e = validate(dir.path()).unwrap_err();
    assert_error(
        &e,
        "video/cam0/000005.png",
        "symbolic link to /nonexistent/frame.png, which does not exist",
    );
}
