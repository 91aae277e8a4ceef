//! Synchronisation on synthetic intensity series: cameras with known continuous offsets see
//! lights-off intervals through a box exposure, with sensor noise and a slowly varying scene.

use std::collections::BTreeMap;

use jawkit_sync::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One synthetic camera: starts `offset` frames (continuous) into its own clock at sync time 0.
struct Cam {
    name: &'static str,
    offset: f64,
    frames: usize,
}

/// Renders the mean intensity of each frame. Lights-off intervals are in synchronised time;
/// camera frame j is exposed over synchronised time [j - offset, j - offset + 1).
fn render(cam: &Cam, lights_off: &[(f64, f64)], noise: f64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (lit, dark) = (140.0, 35.0);
    (0..cam.frames)
        .map(|j| {
            let s = j as f64 - cam.offset;
            let e = s + 1.0;
            let off: f64 = lights_off
                .iter()
                .map(|&(a, b)| (e.min(b) - s.max(a)).max(0.0))
                .sum();
            // The scene brightens and darkens slowly (the mouth opening and closing).
            let scene = 1.0 + 0.03 * (s / 17.0).sin();
            let gauss = {
                let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
                (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            };
            (dark + (lit - dark) * (1.0 - off)) * scene + noise * gauss
        })
        .collect()
}

/// Expected result under the documented convention, relative to `reference`.
fn expected(cams: &[Cam], reference: &str) -> (BTreeMap<String, i64>, BTreeMap<String, f64>) {
    let o_ref = cams.iter().find(|c| c.name == reference).unwrap().offset;
    let rel: Vec<(String, f64)> = cams
        .iter()
        .map(|c| (c.name.to_string(), c.offset - o_ref))
        .collect();
    let whole: Vec<i64> = rel.iter().map(|(_, r)| (r + 0.5).floor() as i64).collect();
    let shift = -whole.iter().min().unwrap();
    let offsets = rel
        .iter()
        .zip(&whole)
        .map(|((c, _), k)| (c.clone(), k + shift))
        .collect();
    let sub = rel
        .iter()
        .zip(&whole)
        .map(|((c, r), k)| (c.clone(), r - *k as f64))
        .collect();
    (offsets, sub)
}

fn series(
    cams: &[Cam],
    lights_off: &[(f64, f64)],
    noise: f64,
    seed: u64,
) -> BTreeMap<String, Vec<f64>> {
    cams.iter()
        .enumerate()
        .map(|(i, c)| {
            (
                c.name.to_string(),
                render(c, lights_off, noise, seed * 31 + i as u64),
            )
        })
        .collect()
}

fn check(result: &SyncResult, cams: &[Cam], reference: &str, tol: f64) -> f64 {
    let (offsets, sub) = expected(cams, reference);
    assert_eq!(result.offsets, offsets, "integer offsets");
    let mut worst = 0.0f64;
    for (c, s) in &sub {
        let err = (result.subframe[c] - s).abs();
        worst = worst.max(err);
        assert!(
            err < tol,
            "camera {c}: subframe {} vs true {s}",
            result.subframe[c]
        );
    }
    assert_eq!(result.subframe[reference], 0.0);
    worst
}

#[test]
fn noisy_two_flashes_of_different_lengths_three_cameras() {
    let cams = [
        Cam {
            name: "cam0",
            offset: 3.3,
            frames: 200,
        },
        Cam {
            name: "cam1",
            offset: 0.0,
            frames: 200,
        },
        Cam {
            name: "cam2",
            offset: 7.7,
            frames: 200,
        },
    ];
    // Lights off for 6.4 frames, then later for 13.1 frames.
    let lights = [(40.37, 46.77), (120.81, 133.91)];
    let s = series(&cams, &lights, 1.5, 1);
    let r = offsets_with_reference(&s, "cam0", &FlashParams::default()).unwrap();
    check(&r, &cams, "cam0", 0.1);
    assert_eq!(r.offsets["cam1"], 0);
    assert_eq!(r.offsets["cam0"], 3);
    assert_eq!(r.offsets["cam2"], 7);
    for c in ["cam0", "cam1", "cam2"] {
        assert_eq!(r.flashes[c].len(), 2);
        assert_eq!(r.matched[c], 2);
        let d: Vec<f64> = r.flashes[c].iter().map(|f| f.duration()).collect();
        assert!(
            (d[0] - 6.4).abs() < 0.15 && (d[1] - 13.1).abs() < 0.15,
            "{c}: {d:?}"
        );
    }
}

#[test]
fn subframe_is_recovered_within_a_tenth_over_many_random_rigs() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut worst = 0.0f64;
    for trial in 0..25u64 {
        let names = ["a", "b", "c"];
        let cams: Vec<Cam> = names
            .iter()
            .map(|&name| {
                // Keep the relative sub-frame parts away from ±0.5, where rounding flips.
                let whole = rng.random_range(0..12) as f64;
                Cam {
                    name,
                    offset: whole + rng.random_range(-0.4..0.4),
                    frames: 180,
                }
            })
            .collect();
        let o_ref = cams[0].offset;
        let cams: Vec<Cam> = cams
            .into_iter()
            .map(|c| {
                let rel = c.offset - o_ref;
                let frac = rel - rel.round();
                let offset = if frac.abs() > 0.4 {
                    c.offset - frac.signum() * 0.2
                } else {
                    c.offset
                };
                Cam { offset, ..c }
            })
            .collect();
        let start = rng.random_range(30.0..60.0);
        let lights = [
            (start, start + rng.random_range(3.0..8.0)),
            (start + 60.0, start + 60.0 + rng.random_range(9.0..15.0)),
        ];
        let s = series(&cams, &lights, 2.0, 1000 + trial);
        let r = offsets_with_reference(&s, "a", &FlashParams::default())
            .unwrap_or_else(|e| panic!("trial {trial}: {e}"));
        worst = worst.max(check(&r, &cams, "a", 0.1));
    }
    eprintln!("worst sub-frame error over 25 random rigs: {worst:.4} frames");
    assert!(worst < 0.1, "worst sub-frame error {worst}");
}

#[test]
fn camera_that_missed_the_first_flash_is_matched_by_length() {
    let cams = [
        Cam {
            name: "cam0",
            offset: 0.0,
            frames: 200,
        },
        // Starts 60 frames late (its frame 0 is sync time 60): misses the first flash.
        Cam {
            name: "cam1",
            offset: -60.25,
            frames: 200,
        },
    ];
    let lights = [(30.2, 36.2), (100.6, 111.6)];
    let s = series(&cams, &lights, 1.0, 7);
    let r = offsets_with_reference(&s, "cam0", &FlashParams::default()).unwrap();
    assert_eq!(r.flashes["cam1"].len(), 1);
    assert_eq!(r.matched["cam1"], 1);
    check(&r, &cams, "cam0", 0.1);
    assert_eq!(r.offsets["cam0"], 60);
    assert_eq!(r.offsets["cam1"], 0);
}

#[test]
fn camera_without_flash_is_named() {
    let cams = [
        Cam {
            name: "cam0",
            offset: 0.0,
            frames: 150,
        },
        Cam {
            name: "cam1",
            offset: 2.0,
            frames: 150,
        },
        Cam {
            name: "cam2",
            offset: 1.0,
            frames: 150,
        },
    ];
    let lights = [(50.5, 58.0)];
    let mut s = series(&cams, &lights, 1.0, 3);
    s.insert("cam2".into(), render(&cams[2], &[], 1.0, 3));
    let err = offsets(&s).unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(&err, SyncError::NoFlash { cameras, .. } if cameras == &["cam2"]),
        "{text}"
    );
    assert!(text.contains("cam2") && !text.contains("`cam1`"), "{text}");
}

#[test]
fn equal_flashes_seen_once_are_ambiguous() {
    let cams = [
        Cam {
            name: "cam0",
            offset: 0.0,
            frames: 200,
        },
        Cam {
            name: "cam1",
            offset: -80.0,
            frames: 100,
        },
    ];
    // Two identical 6-frame flashes 60 frames apart; cam1 (sync 80..180) sees only the second.
    let lights = [(40.0, 46.0), (100.0, 106.0)];
    let s = series(&cams, &lights, 0.5, 5);
    let err = offsets(&s).unwrap_err();
    assert!(
        matches!(err, SyncError::Ambiguous { ref camera, .. } if camera == "cam1"),
        "{err}"
    );
    assert!(err.to_string().contains("different lengths"));
}

#[test]
fn flashes_of_different_length_do_not_match() {
    let a = [Flash {
        drop: 10.0,
        rise: 15.0,
        lit: 100.0,
        dark: 10.0,
    }];
    let b = [Flash {
        drop: 20.0,
        rise: 32.0,
        lit: 100.0,
        dark: 10.0,
    }];
    let flashes = BTreeMap::from([("x".to_string(), a.to_vec()), ("y".to_string(), b.to_vec())]);
    let err = offsets_from_flashes(&flashes, "x").unwrap_err();
    assert!(
        matches!(err, SyncError::NoMatch { ref camera, .. } if camera == "y"),
        "{err}"
    );
    assert!(
        err.to_string().contains("`y`") && err.to_string().contains("12.0"),
        "{err}"
    );
}

#[test]
fn unknown_reference_is_reported() {
    let s = BTreeMap::from([("cam0".to_string(), vec![1.0; 10])]);
    let err = offsets_with_reference(&s, "camX", &FlashParams::default()).unwrap_err();
    assert!(err.to_string().contains("camX"), "{err}");
}

#[test]
fn same_input_same_output() {
    let cams = [
        Cam {
            name: "cam0",
            offset: 1.1,
            frames: 120,
        },
        Cam {
            name: "cam1",
            offset: 4.45,
            frames: 120,
        },
    ];
    let s = series(&cams, &[(30.0, 37.0), (80.0, 90.0)], 1.0, 11);
    assert_eq!(offsets(&s).unwrap(), offsets(&s).unwrap());
}

#[test]
fn from_png_frames_through_the_parallel_loader() {
    // Frames whose mean equals the rendered intensity to 1/768 (dithered 8-bit pixels).
    let dir = tempfile::tempdir().unwrap();
    let cams = [
        Cam {
            name: "cam0",
            offset: 0.0,
            frames: 70,
        },
        Cam {
            name: "cam1",
            offset: 2.35,
            frames: 70,
        },
    ];
    let lights = [(20.6, 27.0), (45.2, 55.5)];
    let mut s = BTreeMap::new();
    for (i, cam) in cams.iter().enumerate() {
        let values = render(cam, &lights, 0.5, i as u64);
        let paths: Vec<std::path::PathBuf> = values
            .iter()
            .enumerate()
            .map(|(j, &v)| {
                let (w, h) = (32u32, 24u32);
                let base = v.floor();
                let extra = ((v - base) * (w * h) as f64).round() as u32;
                let img = image::GrayImage::from_fn(w, h, |x, y| {
                    image::Luma([(base as u32 + u32::from(y * w + x < extra)) as u8])
                });
                let p = dir.path().join(format!("{}_{j:06}.png", cam.name));
                img.save(&p).unwrap();
                p
            })
            .collect();
        s.insert(
            cam.name.to_string(),
            mean_intensities(&paths, Transfer::Linear).unwrap(),
        );
    }
    let r = offsets(&s).unwrap();
    check(&r, &cams, "cam0", 0.1);
    assert_eq!(r.offsets["cam1"], 2);
}
