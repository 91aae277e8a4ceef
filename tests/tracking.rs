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
        // 20 frames of the tiny preset track too poorly (10 mm median relative error) for the
        // bounds' α = 0.23, set for actor-a's 833 poses: its alpha shape then fails, naming the
        // α it needs. This test is of the tracking workflow's plumbing, so α is widened.
        "poses: tracking\nparams:\n  bounds: {alpha: 10.0}\nactors:\n  tiny:\n    simulate: {preset: tiny, frames: 20, seed: 3}\n",
    )
    .unwrap();
    let (o, s) = run_summary(&wf, &[], "full");
    ok(&o);
    for st in ["tracking", "relative", "report"] {
        assert_eq!(stage(&s, st)["status"], "ran", "{st}: {s}");
    }
    let t = stage(&s, "tracking");
    let poses = poses_file(&wf);
    let rows = read_poses(&poses);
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
        .find(|l| l.contains("tiny/tracking:") && l.contains("ms per tracked item"))
        .unwrap_or_else(|| panic!("no tracking note in:\n{stderr}"));
    eprintln!("{note}");

    // The report: the poses for users, the figures, and summary.json's `tracking`.
    let rep = dir.path().join("reports/tiny");
    // The report's poses are the smoothed ones the model reads: the tracked rows, frame by
    // frame and jaw by jaw, with the poses smoothed and everything else as tracked.
    let smoothed = show_table(&wf, &["smoothing", "--output", "poses", "--rows", "1"]).0;
    assert_eq!(
        std::fs::read(rep.join("poses.parquet")).unwrap(),
        std::fs::read(&smoothed).unwrap()
    );
    let smooth_rows = read_poses(&smoothed);
    assert_eq!(smooth_rows.len(), rows.len());
    for (a, b) in smooth_rows.iter().zip(&rows) {
        assert_eq!((a.frame, a.jaw, a.mask_px), (b.frame, b.jaw, b.mask_px));
        // A tracked fit the masks hardly fixed is filled as hidden (`min_curvature_*`).
        let refilled = a.flag == "hidden" && (b.flag == "ok" || b.flag == "reinitialised");
        assert!(a.flag == b.flag || refilled, "{a:?} {b:?}");
    }
    assert!(smooth_rows.iter().zip(&rows).any(|(a, b)| a.pose != b.pose));
    for f in ["tracking_area.png", "tracking_error.svg"] {
        assert!(rep.join(f).exists(), "{f}");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(rep.join("summary.json")).unwrap()).unwrap();
    let tr = &summary["tracking"];
    assert_eq!(
        tr["frames"].as_u64().unwrap() as usize,
        frames.len(),
        "{tr}"
    );
    assert_eq!(tr["retracked"]["frames"], tr["frames"], "{tr}");
    assert_eq!(
        tr["retracked"]["why"][0]["reason"],
        "no earlier run of this node"
    );
    assert!(tr["ms_per_frame"].as_f64().unwrap() > 0.0, "{tr}");
    let rel = &tr["relative_mm"];
    assert!(
        rel["p95"].as_f64().unwrap() >= rel["median"].as_f64().unwrap(),
        "{tr}"
    );
    assert!(tr["floor_area_error_pct"].as_f64().unwrap() >= 0.0, "{tr}");
    // The tracked area error per subset: the mean over all frames lies between the clear
    // frames' and the occluded ones' (a subset without a mask pixel has none).
    let all = tr["area_error_pct"].as_f64().unwrap();
    let parts: Vec<f64> = ["clear", "occluded"]
        .iter()
        .filter_map(|s| tr[s]["area_error_pct"].as_f64())
        .collect();
    let (lo, hi) = parts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    assert!(lo - 1e-9 <= all && all <= hi + 1e-9, "{tr}");
    for s in ["clear", "occluded"] {
        assert!(tr[s].get("floor_area_error_pct").is_some(), "{tr}");
    }
    let occluded =
        tr["occluded"]["frames"].as_u64().unwrap() + tr["clear"]["frames"].as_u64().unwrap();
    assert_eq!(occluded as usize, frames.len(), "{tr}");
    for jaw in ["upper", "lower"] {
        assert!(
            tr["vs_truth"][jaw]["rotation_deg"]["median"]
                .as_f64()
                .is_some(),
            "{tr}"
        );
    }
    overlays_are_in_the_report_and_shown_for_any_frame(&wf, &rep, &frames);
}

/// The report's tracking overlays: linked from the page, with mask outlines and both models'
/// silhouettes in their colours; `jawkit show tracking --frame N --out DIR` writes the same
/// bytes for a frame the report shows, and any other tracked frame too.
fn overlays_are_in_the_report_and_shown_for_any_frame(
    wf: &std::path::Path,
    rep: &std::path::Path,
    frames: &[i64],
) {
    use jawkit_report::palette;
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    let mut shown: Vec<String> = std::fs::read_dir(rep)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with("tracking_frame_") && n.ends_with(".png"))
        .collect();
    shown.sort();
    assert!((2..=6).contains(&shown.len()), "{shown:?}");
    for n in &shown {
        let stem = n.trim_end_matches(".png");
        assert!(
            html.contains(&format!("href=\"#{stem}\"")),
            "no link to {stem}"
        );
        assert!(html.contains(&format!("id=\"{stem}\"")), "no figure {stem}");
    }
    let png = std::fs::read(rep.join(&shown[0])).unwrap();
    let img = image::load_from_memory(&png).unwrap().to_rgb8();
    for (what, c) in [
        ("mask outline", palette::MASK),
        ("upper silhouette outline", palette::UPPER),
        ("lower silhouette outline", palette::LOWER),
    ] {
        let n = img.pixels().filter(|p| p.0 == palette::rgb(c)).count();
        assert!(n > 20, "{}: {what} has {n} pixels", shown[0]);
    }
    let out = wf.with_file_name("shown");
    let frame: i64 = shown[0]["tracking_frame_".len()..shown[0].len() - 4]
        .parse()
        .unwrap();
    for k in [frame, frames[frames.len() / 2 + 1]] {
        let o = show_tracking(wf, &k.to_string(), None, &out);
        let written = out.join(format!("tracking_frame_{k:06}.png"));
        assert!(String::from_utf8_lossy(&o.stdout).contains("tracking_frame_"));
        assert!(written.is_file(), "{}", written.display());
    }
    assert_eq!(
        std::fs::read(out.join(&shown[0])).unwrap(),
        png,
        "the same picture as the report's"
    );
    let o = jawkit()
        .args(["show", "tracking", "--frame", "100000", "--out"])
        .arg(&out)
        .arg("--workflow")
        .arg(wf)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("frame 100000 was not tracked"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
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
    // One item per frame, and one per frame of the backward repair's stretches.
    let repaired = retracked_frames(&tracking_note(&o)).1.len();
    assert_eq!(
        stage(&s, "tracking")["items_ran"].as_u64().unwrap() as usize,
        n_frames + repaired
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
        tracking_items(&wf),
        "{t}"
    );
    let note = tracking_note(&o);
    eprintln!("{note}");
    // Why: the re-segmented frame's mask (its forward item, and its backward one where a
    // backward repair passes it), the other items their start poses.
    let reruns = t["reruns"].as_array().unwrap_or_else(|| panic!("{t}"));
    assert_eq!(reruns.len() as u64, ran, "{t}");
    assert_eq!(reruns[0]["reason"], "`mask cam0 lower` changed", "{t}");
    let changed = reruns[0]["item"].as_str().unwrap();
    for r in &reruns[1..] {
        let (item, why) = (r["item"].as_str().unwrap(), r["reason"].as_str().unwrap());
        let same_frame = item.starts_with(changed);
        assert!(
            why.contains("`start pose") || (same_frame && why.contains("`mask cam0 lower`")),
            "{t}"
        );
    }
    let o = jawkit()
        .args(["explain", "tracking", "--workflow"])
        .arg(&wf)
        .output()
        .unwrap();
    ok(&o);
    let explained = String::from_utf8_lossy(&o.stdout);
    assert!(
        explained.contains(&format!(
            "items run in it: {ran} of {}",
            ran + t["items_cached"].as_u64().unwrap()
        )) && explained.contains("`mask cam0 lower` changed"),
        "{explained}"
    );
    let after_file = poses_file(&wf);
    let after = read_poses(&after_file);
    assert_eq!(after.len(), before.len());
    // The forward chain's first re-tracked frame is the changed one; the backward repair can
    // re-track frames before it (a stretch it lies in), and every frame before the first
    // re-tracked frame of either pass is untouched.
    let (forward, backward) = retracked_frames(&note);
    let changed_frame: i64 = changed.rsplit(' ').next().unwrap().parse().unwrap();
    assert_eq!(forward.iter().min(), Some(&changed_frame), "{note}");
    let first_rerun: i64 = *forward
        .iter()
        .chain(&backward)
        .min()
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
    let repaired = retracked_frames(&tracking_note(&o)).1.len();
    assert_eq!(
        stage(&s, "tracking")["items_ran"].as_u64().unwrap() as usize,
        n_frames + repaired
    );
    assert_eq!(
        std::fs::read(poses_file(&fresh)).unwrap(),
        std::fs::read(&after_file).unwrap()
    );
}

#[test]
fn bench_tracking_runs_both_modes_on_the_stores_calibration_and_measures_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    simulate_tiny(&cap, &["--frames", "12"]);
    let wf = capture_workflow(dir.path(), "bench.yaml", "s", &cap);
    let bench = |extra: &[&str]| {
        jawkit()
            .args(["bench", "tracking", "--frames", "1"])
            .arg("--workflow")
            .arg(&wf)
            .args(extra)
            .output()
            .unwrap()
    };
    // Without a calibration in the store the error says which run builds it.
    let o = bench(&[]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("jawkit run --actor cap --until calibration"),
        "{e}"
    );

    for until in ["calibration", "synchronisation"] {
        let (o, _) = run_summary(&wf, &["--until", until], until);
        ok(&o);
    }
    let json = dir.path().join("bench.json");
    let o = bench(&["--json", json.to_str().unwrap()]);
    ok(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    eprintln!("{text}");
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(j["actor"], "cap");
    assert_eq!(j["frames"], 1);
    for mode in ["paper", "fast"] {
        let m = &j["modes"][mode];
        assert!(m["ms_per_frame"].as_f64().unwrap() > 0.0, "{j}");
        assert!(m["area_error_pct"].as_f64().unwrap() >= 0.0, "{j}");
        let (med, p95) = (
            m["relative_mm"]["median"].as_f64().unwrap(),
            m["relative_mm"]["p95"].as_f64().unwrap(),
        );
        assert!(med >= 0.0 && p95 >= med, "{j}");
        assert!(text.contains(&format!("{mode} ")), "{text}");
    }
    assert!(j["floor_area_error_pct"].as_f64().unwrap() >= 0.0, "{j}");
    assert!(j["speedup"].as_f64().unwrap() > 0.0, "{j}");
    // Fast mode's time is the median of its runs, paper mode's its one run's.
    let runs = |mode: &str| {
        j["modes"][mode]["runs_ms_per_frame"]
            .as_array()
            .unwrap()
            .clone()
    };
    assert_eq!(runs("paper").len(), 1, "{j}");
    assert_eq!(runs("fast").len(), jawkit::bench::FAST_RUNS, "{j}");
    let mut fast: Vec<f64> = runs("fast").iter().map(|v| v.as_f64().unwrap()).collect();
    fast.sort_by(f64::total_cmp);
    assert_eq!(
        j["modes"]["fast"]["ms_per_frame"],
        fast[fast.len() / 2],
        "{j}"
    );
    assert!(text.contains("median of 5 runs"), "{text}");
}
