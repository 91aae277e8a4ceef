//! Video files end to end (issue 12): `jawkit simulate --video mp4` writes one MP4 per camera;
//! the same capture as frames and as MP4 gives the same sync offsets and the same calibration;
//! a rerun decodes nothing; and a capture whose video is missing, doubled or broken is refused
//! naming the file. These tests need the `ffmpeg` program (`scripts/test` installs it); without
//! it they fail saying what to install.

use std::path::{Path, PathBuf};
use std::process::Output;

use jawkit_table::{col_bool, col_f64, col_i64, col_str, read_parquet};

#[path = "support/cli.rs"]
mod support;
use support::*;
#[path = "support/capture.rs"]
mod capture;
#[path = "support/scans.rs"]
mod scans;

/// The simulated capture: tiny, 16 frames, sub-frame offsets.
const SIM: &[&str] = &[
    "--frames",
    "16",
    "--seed",
    "5",
    "--size",
    "320x180",
    "--subframe",
];

/// `jawkit run --quiet --workflow WF EXTRA`.
fn run(wf: &Path, extra: &[&str]) -> Output {
    jawkit()
        .args(["run", "--quiet", "--workflow"])
        .arg(wf)
        .args(extra)
        .output()
        .unwrap()
}

/// A workflow with one `capture:` actor per (name, folder), its store in `dir/store`.
fn workflow(dir: &Path, actors: &[(&str, &Path)]) -> PathBuf {
    let mut text = "poses: truth\nstore: store\nactors:\n".to_string();
    for (name, cap) in actors {
        text += &format!("  {name}:\n    capture: {}\n", cap.display());
    }
    let p = dir.join("workflow.yaml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A stored table of an actor, by `jawkit show`.
fn table(wf: &Path, actor: &str, stage: &str, output: &str) -> (PathBuf, jawkit_table::Batch) {
    let args = [stage, "--output", output, "--rows", "0", "--actor", actor];
    let (p, _) = show_table(wf, &args);
    let t = read_parquet(&p).unwrap();
    (p, t)
}

/// Every file under `root`, relative, sorted.
fn files(root: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut dirs = vec![root.to_path_buf()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                dirs.push(p);
            } else {
                out.push(p.strip_prefix(root).unwrap().display().to_string());
            }
        }
    }
    out.sort();
    out
}

#[test]
fn the_same_capture_as_frames_and_as_mp4_synchronises_and_calibrates_alike() {
    let dir = tempfile::tempdir().unwrap();
    let (frames, mp4) = (dir.path().join("frames"), dir.path().join("mp4"));
    simulate_tiny(&frames, SIM);
    simulate_tiny(&mp4, &[SIM, &["--video", "mp4"]].concat());
    let listed = files(&mp4);
    for cam in ["cam0", "cam1", "cam2"] {
        assert!(listed.contains(&format!("video/{cam}.mp4")), "{listed:?}");
    }
    assert!(!listed.iter().any(|f| f.ends_with(".jpg")), "{listed:?}");
    // Everything but the videos is the same file in both.
    for f in listed.iter().filter(|f| !f.starts_with("video/")) {
        let same = std::fs::read(frames.join(f)).unwrap() == std::fs::read(mp4.join(f)).unwrap();
        assert!(same, "{f} differs");
    }
    let wf = workflow(dir.path(), &[("frames", &frames), ("mp4", &mp4)]);
    ok(&run(&wf, &["--until", "calibration"]));
    ok(&run(&wf, &["--until", "synchronisation"]));
    let (_, a) = table(&wf, "frames", "synchronisation", "offsets");
    let (_, b) = table(&wf, "mp4", "synchronisation", "offsets");
    assert_eq!(
        col_str(&a, "camera").unwrap(),
        col_str(&b, "camera").unwrap()
    );
    assert_eq!(
        col_i64(&a, "offset").unwrap(),
        col_i64(&b, "offset").unwrap()
    );
    let (sa, sb) = (
        col_f64(&a, "subframe").unwrap(),
        col_f64(&b, "subframe").unwrap(),
    );
    eprintln!("sub-frame offsets: frames {sa:.4?}, mp4 {sb:.4?}");
    for (x, y) in sa.iter().zip(&sb) {
        assert!(
            (x - y).abs() < 0.02,
            "sub-frame offsets {sa:?} (frames) vs {sb:?} (mp4)"
        );
    }
    let (_, t) = table(&wf, "mp4", "synchronisation", "vs_truth");
    let exact = col_bool(&t, "exact").unwrap();
    assert!(
        exact.len() == 3 && exact.iter().all(|&e| e),
        "mp4 offsets {exact:?}"
    );
    // Calibration reads the checkerboard shots, which both captures share.
    let (ca, _) = table(&wf, "frames", "calibration", "cameras");
    let (cb, _) = table(&wf, "mp4", "calibration", "cameras");
    assert_eq!(std::fs::read(ca).unwrap(), std::fs::read(cb).unwrap());
    rerun_decodes_nothing(&wf, &mp4);
}

/// After a change that reruns synchronisation (capture.yaml's text is in `meta`), every
/// chunk of frame means is cached: no frame is decoded again.
fn rerun_decodes_nothing(wf: &Path, mp4: &Path) {
    let yaml = mp4.join("capture.yaml");
    let text = std::fs::read_to_string(&yaml).unwrap();
    std::fs::write(
        &yaml,
        text + "# a note that changes the file, not the capture\n",
    )
    .unwrap();
    let (o, s) = run_summary(
        wf,
        &["--until", "synchronisation", "--actor", "mp4"],
        "rerun",
    );
    ok(&o);
    let sync = stage(&s, "synchronisation");
    assert_eq!(sync["status"], "ran", "{sync}");
    assert_eq!(sync["items_ran"], 0, "{sync}");
    assert!(sync["items_cached"].as_u64().unwrap() >= 3, "{sync}");
}

/// A small MP4 capture shared by the error tests (each works on its own copy).
fn base() -> &'static Path {
    static BASE: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
    BASE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let args = [
            "--frames", "4", "--seed", "2", "--size", "160x90", "--video", "mp4",
        ];
        simulate_tiny(&dir.path().join("cap"), &args);
        dir
    })
    .path()
}

/// A copy of the shared capture in `dir/cap`, and a workflow reading it.
fn copy_of_base(dir: &Path) -> (PathBuf, PathBuf) {
    let from = base().join("cap");
    let to = dir.join("cap");
    for f in files(&from) {
        std::fs::create_dir_all(to.join(&f).parent().unwrap()).unwrap();
        std::fs::copy(from.join(&f), to.join(&f)).unwrap();
    }
    let wf = workflow(dir, &[("cap", &to)]);
    (to, wf)
}

/// `jawkit run --until capture` must fail (exit 1) with every `texts` in its message.
fn refused(wf: &Path, texts: &[&str]) {
    let o = run(wf, &["--until", "capture"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    for t in texts {
        assert!(err.contains(t), "no `{t}` in:\n{err}");
    }
}

/// Runs ffmpeg (which must be installed: `scripts/test` installs it) with `args`.
fn ffmpeg(args: &[&str]) {
    let o = std::process::Command::new("ffmpeg")
        .args(["-hide_banner", "-v", "error", "-y"])
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!("this test needs the ffmpeg program ({e}): apt-get install ffmpeg")
        });
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn the_mp4_capture_validates_and_a_camera_without_video_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let (cap, wf) = copy_of_base(dir.path());
    ok(&run(&wf, &["--until", "capture"]));
    std::fs::remove_file(cap.join("video/cam1.mp4")).unwrap();
    refused(
        &wf,
        &[
            "video/cam1",
            "neither a frame folder video/cam1/ nor a video file video/cam1.mp4",
        ],
    );
}

#[test]
fn a_camera_with_a_frame_folder_and_a_video_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (cap, wf) = copy_of_base(dir.path());
    let frame = image::RgbImage::new(160, 90);
    std::fs::create_dir_all(cap.join("video/cam2")).unwrap();
    frame.save(cap.join("video/cam2/000000.png")).unwrap();
    refused(
        &wf,
        &["camera `cam2` has 2 videos", "video/cam2/, video/cam2.mp4"],
    );
}

#[test]
fn variable_frame_rate_in_a_capture_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let (cap, wf) = copy_of_base(dir.path());
    let (src, vfr) = (cap.join("video/cam0.mp4"), dir.path().join("vfr.mp4"));
    let (src, out) = (src.to_str().unwrap(), vfr.to_str().unwrap());
    let pts = "setpts='if(lt(N,6),N,N+3)/24/TB'";
    ffmpeg(&["-i", src, "-vf", pts, "-fps_mode", "passthrough", out]);
    std::fs::rename(&vfr, cap.join("video/cam0.mp4")).unwrap();
    refused(
        &wf,
        &["video/cam0.mp4", "variable frame rate", "frame 6 comes"],
    );
}

#[test]
fn a_stream_shorter_than_its_masks_is_refused_naming_the_file_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let (cap, wf) = copy_of_base(dir.path());
    let (src, short) = (cap.join("video/cam2.mp4"), dir.path().join("short.mp4"));
    let n = jawkit_capture::video_file::probe(&src).unwrap().frames;
    let keep = (n - 3).to_string();
    ffmpeg(&[
        "-i",
        src.to_str().unwrap(),
        "-frames:v",
        &keep,
        short.to_str().unwrap(),
    ]);
    std::fs::rename(&short, &src).unwrap();
    let want = format!("but video/cam2.mp4 has no such frame ({} frames)", n - 3);
    refused(&wf, &["masks/cam2/", &want]);
}

#[test]
fn a_video_file_that_is_not_a_video_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let (cap, wf) = copy_of_base(dir.path());
    std::fs::write(
        cap.join("video/cam1.mp4"),
        b"\x00\x00\x00\x18ftypisom not really",
    )
    .unwrap();
    refused(&wf, &["video/cam1.mp4", "not a video ffprobe can read"]);
}

/// A `poses: tracking` workflow with one `capture:` actor per (name, folder), its store in
/// `dir/store`, its reports in `dir/reports`, and model stages cut short (a few dozen poses
/// need no more; the model is not what these tests measure).
fn tracking_workflow(dir: &Path, actors: &[(&str, &Path)]) -> PathBuf {
    let mut text = "poses: tracking\nstore: store\nreports: reports\nactors:\n".to_string();
    for (name, cap) in actors {
        text += &format!("  {name}:\n    capture: {}\n", cap.display());
    }
    text += "params:\n  nlpca: {iterations: 150, seeds: [1], nu_candidates: [0.001]}\n\
             \x20 reduction: {part_iterations: 150, refine_iterations: 150}\n\
             \x20 evaluation: {synthesis_poses: 60}\n";
    let p = dir.join("workflow.yaml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The rotation angle (degrees) and translation distance (mm) between two poses.
fn pose_gap(a: &jawkit_geometry::Pose, b: &jawkit_geometry::Pose) -> (f64, f64) {
    (
        a.rotation.angle_between(b.rotation).to_degrees(),
        (a.translation - b.translation).length(),
    )
}

/// An actor's `summary.json`.
fn summary(dir: &Path, actor: &str) -> serde_json::Value {
    let p = dir.join("reports").join(actor).join("summary.json");
    serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap()
}

/// Largest rotation (degrees) and translation (mm) by which the MP4 + scanner-mesh capture's
/// tracked poses may differ from the frames + OBJ capture's. Tracking reads masks, meshes,
/// calibration and the sync offsets; both captures share the masks and the calibration shots,
/// and the OBJs are given the boundary of interest by vertices as the STL and PLY are
/// (`scans::boi_by_vertices`: by vertices it holds 401 upper and 708 lower triangles of the
/// tiny preset, against the OBJ groups' 372 and 637, enough to turn frame 24's upper fit from
/// reinitialised to lost). The sub-frame offsets come from the videos' pixels (the flash),
/// which the MP4's compression moves by up to 0.02 frame (the test above), and the fast mode's
/// second pass sees each camera at its exposure, so the fits differ by that much of a frame's
/// motion. What is left besides is the STL's f32 corners (within 4e-6 mm of the OBJ's at
/// these sizes) and its welded vertex order; the PLY's doubles are exact. Measured: 8.9e-3
/// degrees and 6.6e-3 mm at worst (3.8e-6 and 3.1e-6 before the second pass saw the
/// exposures). 0.05 is over 5 times that, and 6 times below a pixel at the teeth (about
/// 0.3 mm).
const SAME_FIT: (f64, f64) = (0.05, 0.05);

#[test]
fn an_mp4_capture_with_stl_and_ply_scans_tracks_to_the_report_as_frames_and_obj_do() {
    let dir = tempfile::tempdir().unwrap();
    let (frames, mp4) = (dir.path().join("frames"), dir.path().join("mp4"));
    let sim = ["--frames", "20", "--seed", "3"];
    simulate_tiny(&frames, &sim);
    // What `--video mp4` writes: the same folder, each camera's frames encoded by the same
    // function (the first test compares the two forms' synchronisation and calibration).
    capture::copy_tree(&frames, &mp4);
    let cams = ["cam0", "cam1", "cam2"].map(String::from);
    jawkit_sim::mp4::encode_videos(&mp4, &cams, jawkit_sim::FPS).unwrap();
    scans::convert_meshes(&mp4, scans::Ply::Binary);
    scans::boi_by_vertices(&frames);
    // Usable; the scans' open rims (the gum line) are notes, not warnings (the simulated
    // masks' gaps in the flash are the only warnings).
    let (code, text) = capture::check(&mp4);
    assert_ne!(code, 1, "{text}");
    assert!(!text.contains("warning: meshes/"), "{text}");
    assert!(
        text.contains("note: meshes/upper.stl: not watertight"),
        "{text}"
    );
    let wf = tracking_workflow(dir.path(), &[("frames", &frames), ("mp4", &mp4)]);
    ok(&run(&wf, &[]));
    let poses = |actor: &str| {
        let args = [
            "tracking", "--output", "poses", "--rows", "1", "--actor", actor,
        ];
        read_poses(&show_table(&wf, &args).0)
    };
    let (a, b) = (poses("frames"), poses("mp4"));
    assert_eq!(a.len(), b.len());
    assert!(a.len() >= 20, "{} rows", a.len());
    let mut worst = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((x.frame, x.jaw, &x.flag), (y.frame, y.jaw, &y.flag));
        let (r, t) = pose_gap(&x.pose, &y.pose);
        worst = (worst.0.max(r), worst.1.max(t));
    }
    eprintln!(
        "mp4 + STL/PLY against frames + OBJ: worst {:.2e} deg, {:.2e} mm",
        worst.0, worst.1
    );
    assert!(worst.0 <= SAME_FIT.0 && worst.1 <= SAME_FIT.1, "{worst:?}");
    // Against the truth: both fits are equally far from it.
    let (sa, sb) = (summary(dir.path(), "frames"), summary(dir.path(), "mp4"));
    let rel = |s: &serde_json::Value, q: &str| s["tracking"]["relative_mm"][q].as_f64().unwrap();
    eprintln!(
        "relative_mm median: frames {}, mp4 {}",
        rel(&sa, "median"),
        rel(&sb, "median")
    );
    for q in ["median", "p95"] {
        assert!(
            (rel(&sa, q) - rel(&sb, q)).abs() <= SAME_FIT.1,
            "{q}: {sa} / {sb}"
        );
    }
    mp4_overlays_show_the_decoded_frame(&wf, dir.path());
}

/// The MP4 actor's tracking overlays: the report's pictures, and `jawkit show tracking` for a
/// frame, decode the frame from `video/<cam>.mp4`; the picture is the frames actor's, but for
/// the video's compression (a mean difference of a few grey levels; a wrong frame or a failed
/// decode would differ in the teeth's place, the flash's brightness or everywhere).
fn mp4_overlays_show_the_decoded_frame(wf: &Path, dir: &Path) {
    let shown: Vec<String> = std::fs::read_dir(dir.join("reports/mp4"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("tracking_frame_") && n.ends_with(".png"))
        .collect();
    assert!(!shown.is_empty(), "no overlays in the mp4 report");
    let name = &shown[0];
    let k = &name["tracking_frame_".len()..name.len() - 4];
    let show = |actor: &str| {
        let out = dir.join(format!("shown-{actor}"));
        show_tracking(wf, k, Some(actor), &out);
        std::fs::read(out.join(name)).unwrap()
    };
    let shown_png = show("mp4");
    assert_eq!(
        shown_png,
        std::fs::read(dir.join("reports/mp4").join(name)).unwrap()
    );
    let img = |p: &[u8]| image::load_from_memory(p).unwrap().to_rgb8();
    let (m, f) = (img(&shown_png), img(&show("frames")));
    assert_eq!(m.dimensions(), f.dimensions(), "{name}");
    let diff = m
        .as_raw()
        .iter()
        .zip(f.as_raw())
        .map(|(&p, &q)| (p as f64 - q as f64).abs())
        .sum::<f64>()
        / m.as_raw().len() as f64;
    eprintln!("{name}: mp4 against frames, mean difference {diff:.2} levels");
    assert!(diff < 3.0, "{name}: mean difference {diff}");
}

/// The stored folder of the `simulate` stage of a workflow's only actor (`jawkit show`).
fn simulated_folder(wf: &Path) -> PathBuf {
    let o = jawkit()
        .args(["show", "simulate", "--workflow"])
        .arg(wf)
        .output()
        .unwrap();
    ok(&o);
    PathBuf::from(String::from_utf8(o.stdout).unwrap().trim())
}

#[test]
fn the_simulate_stage_writes_mp4_with_video_mp4_as_jawkit_simulate_does_and_caches_it() {
    let dir = tempfile::tempdir().unwrap();
    let wf = dir.path().join("workflow.yaml");
    let write = |video: &str| {
        let actor =
            format!("{{preset: tiny, frames: 4, seed: 2, size: [160, 90], video: {video}}}");
        std::fs::write(
            &wf,
            format!("store: store\nactors:\n  s:\n    simulate: {actor}\n"),
        )
        .unwrap();
    };
    write("mp4");
    let (o, s) = run_summary(&wf, &["--until", "capture", "--quiet"], "mp4");
    ok(&o);
    assert_eq!(stage(&s, "capture")["status"], "ran", "{s}");
    let folder = simulated_folder(&wf);
    let cli = dir.path().join("cli");
    let args = [
        "--frames",
        "4",
        "--seed",
        "2",
        "--size",
        "160x90",
        "--subframe",
    ];
    simulate_tiny(&cli, &[&args[..], &["--video", "mp4"]].concat());
    assert_eq!(files(&folder), files(&cli));
    for cam in ["cam0", "cam1", "cam2"] {
        let f = format!("video/{cam}.mp4");
        let same = std::fs::read(folder.join(&f)).unwrap() == std::fs::read(cli.join(&f)).unwrap();
        assert!(same, "{f}: the stage's bytes are not jawkit simulate's");
    }
    // Cached as it is; `video: frames` is another capture, JPEG folders again.
    let (o, s) = run_summary(&wf, &["--until", "simulate", "--quiet"], "again");
    ok(&o);
    assert_eq!(stage(&s, "simulate")["status"], "cached", "{s}");
    write("frames");
    let (o, s) = run_summary(&wf, &["--until", "simulate", "--quiet"], "frames");
    ok(&o);
    assert_eq!(stage(&s, "simulate")["status"], "ran", "{s}");
    let listed = files(&simulated_folder(&wf));
    assert!(
        listed.contains(&"video/cam0/000000.jpg".to_string()),
        "{listed:?}"
    );
    assert!(!listed.iter().any(|f| f.ends_with(".mp4")), "{listed:?}");
    write("avi");
    let o = run(&wf, &["--until", "simulate"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("video"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
