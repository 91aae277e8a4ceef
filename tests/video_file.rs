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
