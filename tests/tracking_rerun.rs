//! The `tracking` stage's bad input and incremental promises (issue 10), through the real
//! command line on the `tiny` preset:
//! - a mask of the wrong size, an unreadable mask and `init.yaml` clicks that do not
//!   triangulate each stop the run with an error naming the file and the frame, the frames
//!   tracked before it are kept, and a rerun after the fix re-tracks only from there;
//! - re-segmenting 5 scattered frames of 240 re-tracks at most 20 frames, and the rows of every
//!   frame that was not re-tracked stay byte-identical.

use std::path::Path;

use jawkit_capture::types::{InitYaml, from_yaml, to_yaml};

#[path = "support/cli.rs"]
mod support;
use support::*;

/// The tracking stage's `(items_ran, items_cached)` in a run's summary.
fn items(summary: &serde_json::Value) -> (u64, u64) {
    let t = stage(summary, "tracking");
    (
        t["items_ran"].as_u64().unwrap(),
        t["items_cached"].as_u64().unwrap(),
    )
}

/// Cuts a PNG short after its header: the capture's header check passes, decoding fails.
fn truncate_png(p: &Path) {
    let bytes = std::fs::read(p).unwrap();
    assert!(bytes.len() > 120, "{}", p.display());
    std::fs::write(p, &bytes[..bytes.len() / 2]).unwrap();
}

/// Writes a copy of the mask at half its width: a valid PNG of the wrong size.
fn shrink_png(p: &Path) {
    let img = image::open(p).unwrap().into_luma8();
    image::imageops::crop_imm(&img, 0, 0, img.width() / 2, img.height())
        .to_image()
        .save(p)
        .unwrap();
}

#[test]
fn a_mask_unreadable_or_of_the_wrong_size_is_named_and_the_frames_before_it_are_kept() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    simulate_tiny(&cap, &["--frames", "8", "--seed", "3"]);
    let wf = capture_workflow(dir.path(), "wf.yaml", "store", &cap);
    let files = mask_files(&cap, "cam1", "upper");
    // Camera frame k of cam1 is some synchronised frame: the error gives both.
    let k = files.len() - 4;
    let broken = &files[k];
    let name = format!(
        "masks/cam1/upper/{}",
        broken.file_name().unwrap().to_str().unwrap()
    );
    let original = std::fs::read(broken).unwrap();

    // Unreadable (cut short) before the first run: the capture's validation decodes every
    // mask and names it before anything is tracked.
    truncate_png(broken);
    let (o, _) = run_summary(&wf, &["--until", "tracking"], "broken");
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&name) && err.contains("unreadable"), "{err}");
    std::fs::write(broken, &original).unwrap();
    erase_pixels(broken, 4); // re-segmented while fixing it
    let (o, s) = run_summary(&wf, &["--until", "tracking"], "fixed");
    ok(&o);
    let rows = read_poses(&poses_file(&wf));
    let (ran, cached) = items(&s);
    // One item per frame, and one per frame of the backward repair's stretches.
    assert!(ran + cached >= rows.len() as u64 / 2, "{s}");
    assert_eq!(ran + cached, tracking_items(&wf), "{s}");

    // The wrong size after a good run: the capture's check names it, nothing is lost.
    shrink_png(broken);
    let (o, _) = run_summary(&wf, &["--until", "tracking"], "small");
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&name) && err.contains("320x360") && err.contains("frame"),
        "{err}"
    );
    std::fs::write(broken, &original).unwrap();
    let (o, s) = run_summary(&wf, &["--until", "tracking"], "restored");
    ok(&o);
    let (ran, cached) = items(&s);
    assert!(
        cached > 0 && ran > 0,
        "the frames tracked before are kept: {s}"
    );
}

#[test]
fn init_clicks_that_do_not_triangulate_are_named_and_a_fix_finds_the_frames_cached() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    simulate_tiny(&cap, &["--frames", "4", "--seed", "3"]);
    let wf = capture_workflow(dir.path(), "wf.yaml", "store", &cap);
    let (o, s) = run_summary(&wf, &["--until", "tracking"], "first");
    ok(&o);
    let n = items(&s).0;

    let path = cap.join("init.yaml");
    let original = std::fs::read_to_string(&path).unwrap();
    let mut init: InitYaml = from_yaml(&original, "init.yaml").unwrap();
    // Move one camera's click of the first upper point 60 px up or down: the rays of the
    // cameras (side by side) then pass far from each other.
    let px = init.upper[0].pixels.values_mut().next().unwrap();
    px[1] += if px[1] > 180.0 { -60.0 } else { 60.0 };
    std::fs::write(&path, to_yaml(&init).unwrap()).unwrap();
    let (o, _) = run_summary(&wf, &["--until", "tracking"], "bad");
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("init.yaml")
            && err.contains("does not triangulate")
            && err.contains(&format!("frame {}", init.frame)),
        "{err}"
    );

    std::fs::write(&path, &original).unwrap();
    let (o, s) = run_summary(&wf, &["--until", "tracking"], "fixed");
    ok(&o);
    assert_eq!(stage(&s, "tracking")["status"], "cached", "{s}");
    assert!(n > 0);
}

/// Flips `n` teeth pixels on the mask's boundary (teeth pixels with a background neighbour) to
/// background: a small re-segmentation.
fn flip_boundary(p: &Path, n: usize) {
    let mut img = image::open(p).unwrap().into_luma8();
    let (w, h) = img.dimensions();
    let mut boundary = Vec::new();
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let on = |x: u32, y: u32| img.get_pixel(x, y).0[0] != 0;
            if on(x, y) && !(on(x - 1, y) && on(x + 1, y) && on(x, y - 1) && on(x, y + 1)) {
                boundary.push((x, y));
            }
        }
    }
    assert!(
        boundary.len() >= n,
        "{}: {} boundary px",
        p.display(),
        boundary.len()
    );
    let step = boundary.len() / n;
    for &(x, y) in boundary.iter().step_by(step).take(n) {
        img.put_pixel(x, y, image::Luma([0]));
    }
    img.save(p).unwrap();
}

/// The target, measured: 240 frames tracked, 5 scattered frames re-segmented (a few
/// boundary pixels of one camera's mask), rerun; prints the numbers (`--nocapture`). About
/// 90 s on 2 cores. On the `tiny` preset (640×360, which tracks worse than actor-a: 7 % area
/// error, 55 lost jaw-frames of 480) this re-tracks 6 frames (41, 86–87, 129, 174, 219) since
/// session 9's start-key grid (`jawkit_track::start_key`: 1e-2 rad, 0.5 mm); on the grid
/// before it (1e-3 rad, 0.05 mm) 169, the cascade from frame 86 running to the end through
/// the lost frames, where the result is chaotic in its start. Every other frame's rows stay
/// byte-identical but for untracked runs interpolated from a re-tracked neighbour
/// (stages/tracking.rs, "Hidden frames"; here frame 223).
#[test]
fn re_segmenting_5_scattered_frames_of_240_retracks_at_most_20() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    simulate_tiny(&cap, &["--frames", "240", "--seed", "3"]);
    let wf = capture_workflow(dir.path(), "wf.yaml", "store", &cap);
    let (o, s) = run_summary(&wf, &["--until", "tracking"], "first");
    ok(&o);
    let before = read_poses(&poses_file(&wf));
    let n = before.len() / 2;
    assert!(n >= 240, "{n} frames");
    let first_note = tracking_note(&o);
    let (forward, backward) = retracked_frames(&first_note);
    assert_eq!(forward.len(), n, "{first_note}");
    assert_eq!(items(&s).0 as usize, n + backward.len(), "{first_note}");

    let files = mask_files(&cap, "cam0", "lower");
    let picked: Vec<usize> = [0.15, 0.33, 0.5, 0.68, 0.86]
        .iter()
        .map(|f| (f * files.len() as f64) as usize)
        .collect();
    for &i in &picked {
        flip_boundary(&files[i], 8);
    }
    let (o, s) = run_summary(&wf, &["--until", "tracking"], "second");
    ok(&o);
    let (ran, cached) = items(&s);
    let note = tracking_note(&o);
    let (forward, backward) = retracked_frames(&note);
    let mut retracked: Vec<i64> = forward.iter().chain(&backward).copied().collect();
    retracked.sort_unstable();
    retracked.dedup();
    let after = read_poses(&poses_file(&wf));
    assert_eq!(after.len(), before.len());
    let changed: Vec<i64> = before
        .chunks(2)
        .zip(after.chunks(2))
        .filter(|(a, b)| a.iter().zip(b.iter()).any(|(a, b)| row(a) != row(b)))
        .map(|(a, _)| a[0].frame)
        .collect();
    eprintln!(
        "240-frame target: {n} frames; re-segmented cam0 lower masks {picked:?}; re-tracked {ran}, cached {cached}; rows changed in {} frames {changed:?}\n{note}",
        changed.len()
    );
    assert_eq!((forward.len() + backward.len()) as u64, ran, "{note}");
    assert_eq!(ran + cached, tracking_items(&wf), "{note}");
    let derived = reinterpolated(&after, &retracked);
    let kept: Vec<&i64> = changed
        .iter()
        .filter(|f| !retracked.contains(f) && !derived.contains(f))
        .collect();
    assert!(
        kept.is_empty(),
        "frames changed without re-tracking: {kept:?}; {note}"
    );
    let frames = retracked.len();
    assert!(
        (5..=20).contains(&frames),
        "re-tracked {frames} frames: {note}"
    );
}

/// The untracked frames (hidden, lost, skipped) whose interpolated pose may change without
/// re-tracking: those with a re-tracked frame among the tracked frames that fill them (the
/// stage fills an untracked run from the nearest tracked frames before and after it, and the
/// lower jaw's Hermite fill also from the velocity frames next to those,
/// `jawkit_track::gaps::VELOCITY_FRAMES`).
fn reinterpolated(rows: &[jawkit_tables::tracking::PoseRow], retracked: &[i64]) -> Vec<i64> {
    let reach = jawkit_track::gaps::VELOCITY_FRAMES;
    let mut out = Vec::new();
    for jaw in ["upper", "lower"] {
        let of_jaw: Vec<_> = rows.iter().filter(|r| r.jaw.as_str() == jaw).collect();
        for (i, r) in of_jaw.iter().enumerate() {
            if is_tracked(r) {
                continue;
            }
            let before = of_jaw[..i].iter().rev().skip_while(|r| !is_tracked(r));
            let after = of_jaw[i + 1..].iter().skip_while(|r| !is_tracked(r));
            let filling = before
                .take_while(|r| is_tracked(r))
                .take(reach + 1)
                .chain(after.take_while(|r| is_tracked(r)).take(reach + 1));
            if filling.map(|r| r.frame).any(|f| retracked.contains(&f)) {
                out.push(r.frame);
            }
        }
    }
    out
}

/// Whether a row's pose was tracked (flags `ok` and `reinitialised`).
fn is_tracked(r: &jawkit_tables::tracking::PoseRow) -> bool {
    r.flag == "ok" || r.flag == "reinitialised"
}

/// Everything a pose row holds, NaN equal to itself.
fn row(r: &jawkit_tables::tracking::PoseRow) -> (Vec<u64>, String, i64, Vec<String>) {
    (bits(r), r.flag.clone(), r.iterations, r.cameras.clone())
}
