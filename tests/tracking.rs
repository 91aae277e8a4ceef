//! The `tracking` stage through the real command line on the `tiny` preset: a `poses: tracking`
//! workflow runs video to report, and re-segmenting one mask re-tracks only a short cascade of
//! frames, whose result is byte for byte what a fresh store computes.

use std::path::PathBuf;

#[path = "support/cli.rs"]
mod support;
use support::*;

#[test]
fn a_tracking_workflow_runs_video_to_report_with_a_row_per_frame_and_jaw() {
    let dir = tempfile::tempdir().unwrap();
    let wf = dir.path().join("workflow.yaml");
    std::fs::write(
        &wf,
        "poses: tracking\nactors:\n  tiny:\n    simulate: {preset: tiny, frames: 20, seed: 3}\n",
    )
    .unwrap();
    let (o, s) = run_summary(&wf, &[], "full");
    ok(&o);
    for st in ["tracking", "relative", "report"] {
        assert_eq!(stage(&s, st)["status"], "ran", "{st}: {s}");
    }
    let t = stage(&s, "tracking");
    let rows = read_poses(&poses_file(&wf));
    let frames: Vec<i64> = rows.iter().step_by(2).map(|r| r.frame).collect();
    assert_eq!(rows.len(), 2 * frames.len());
    assert_eq!(
        t["items_ran"].as_u64().unwrap() as usize,
        frames.len(),
        "{t}"
    );
    assert!(frames.len() >= 10, "{frames:?}");
    assert!(frames.windows(2).all(|w| w[1] == w[0] + 1), "{frames:?}");
    for pair in rows.chunks(2) {
        assert_eq!(pair[0].jaw.as_str(), "upper");
        assert_eq!(pair[1].jaw.as_str(), "lower");
        assert_eq!(pair[0].frame, pair[1].frame);
        assert!(!pair[0].cameras.is_empty(), "{pair:?}");
    }
    let stderr = String::from_utf8_lossy(&o.stderr);
    let note = stderr
        .lines()
        .find(|l| l.contains("tiny/tracking:") && l.contains("ms per tracked frame"))
        .unwrap_or_else(|| panic!("no tracking note in:\n{stderr}"));
    eprintln!("{note}");
}

#[test]
fn re_segmenting_one_mask_retracks_a_short_cascade_and_matches_a_fresh_store() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    simulate_tiny(&cap, &["--frames", "30"]);
    let write_wf = |name: &str, store: &str| capture_workflow(dir.path(), name, store, &cap);
    let wf = write_wf("one.yaml", "s1");
    let (o, s) = run_summary(&wf, &["--until", "tracking"], "first");
    ok(&o);
    let before = read_poses(&poses_file(&wf));
    let n_frames = before.len() / 2;
    assert_eq!(
        stage(&s, "tracking")["items_ran"].as_u64().unwrap() as usize,
        n_frames
    );

    // Re-segment one middle frame of one camera.
    let mut files: Vec<PathBuf> = std::fs::read_dir(cap.join("masks/cam0/lower"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    erase_pixels(&files[files.len() / 2], 6);
    let (o, s) = run_summary(&wf, &["--until", "tracking"], "second");
    ok(&o);
    let t = stage(&s, "tracking");
    let ran = t["items_ran"].as_u64().unwrap();
    assert!((1..=4).contains(&ran), "re-tracked {ran} frames: {t}");
    assert_eq!(
        t["items_cached"].as_u64().unwrap() + ran,
        n_frames as u64,
        "{t}"
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    let note = stderr
        .lines()
        .find(|l| l.contains("re-tracked: frames"))
        .unwrap_or_else(|| panic!("no re-tracked frames in the note:\n{stderr}"));
    eprintln!("{note}");
    let after_file = poses_file(&wf);
    let after = read_poses(&after_file);
    assert_eq!(after.len(), before.len());
    // The first re-tracked frame is the changed one: every frame before it is untouched.
    let first_rerun: i64 = note
        .rsplit("re-tracked: frames ")
        .next()
        .and_then(|r| r.split([',', '-']).next())
        .and_then(|f| f.trim().parse().ok())
        .unwrap_or_else(|| panic!("{note}"));
    let mut unchanged = 0;
    for (a, b) in before.iter().zip(&after) {
        if a.frame < first_rerun {
            assert_eq!(bits(a), bits(b), "frame {} {}", a.frame, a.jaw);
            unchanged += 1;
        }
    }
    assert!(
        unchanged >= 2,
        "frames before {first_rerun}: {unchanged} rows"
    );

    // A fresh store computes the same bytes.
    let fresh = write_wf("two.yaml", "s2");
    let (o, s) = run_summary(&fresh, &["--until", "tracking"], "fresh");
    ok(&o);
    assert_eq!(
        stage(&s, "tracking")["items_ran"].as_u64().unwrap() as usize,
        n_frames
    );
    assert_eq!(
        std::fs::read(poses_file(&fresh)).unwrap(),
        std::fs::read(&after_file).unwrap()
    );
}
