//! The wgpu counter against a reference CPU counter written for these tests: a plain per-pixel
//! point-in-triangle loop in exact integer arithmetic on the 1/256 px grid, with the top-left
//! rule of RENDER-API.md.
//!
//! Tolerance: the backends may disagree only on pixels whose centre lies exactly on an edge of a
//! snapped triangle (a "tie"), because Vulkan and GL leave the tie-breaking rule to the
//! implementation (D3D mandates top-left, which lavapipe and desktop GPUs follow). So every count
//! may differ from the reference by at most the number of tie pixels of the view, which the
//! reference counts exactly. Off ties the counts must agree exactly. The hand-made scenes also pin
//! the top-left rule on hand-computed numbers, so a device that breaks ties otherwise is named.
//!
//! A test FAILS (never skips) when no adapter exists: CI installs lavapipe
//! (`mesa-vulkan-drivers`), so one always does.

use std::sync::OnceLock;

use jawkit_render::gpu::{WgpuRasteriser, hardware_adapter_available};
use jawkit_render::{Counts, Mask, ProjectedMesh, Rasteriser, View};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One device for every test (each call locks it, so parallel tests are fine).
fn gpu() -> &'static WgpuRasteriser {
    static GPU: OnceLock<WgpuRasteriser> = OnceLock::new();
    GPU.get_or_init(|| {
        WgpuRasteriser::new(true).unwrap_or_else(|e| {
            panic!(
                "no wgpu adapter: {e:#}\nThe GPU tests need one; on Debian install lavapipe with \
                 `apt-get install mesa-vulkan-drivers libvulkan1` (.ci/run does)."
            )
        })
    })
}

/// A vertex on the 1/256 px grid, in 1/256 px units.
fn fixed(p: [f32; 2]) -> [i64; 2] {
    [(p[0] * 256.0).round() as i64, (p[1] * 256.0).round() as i64]
}

/// The edge function: twice the signed area of (a, b, p), > 0 left of a->b in y-down pixels.
fn edge(a: [i64; 2], b: [i64; 2], p: [i64; 2]) -> i64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Whether edge a->b of a triangle with positive edge functions inside (y down) is a top edge
/// (horizontal, interior below) or a left edge (interior to its right).
fn top_left(a: [i64; 2], b: [i64; 2]) -> bool {
    let d = [b[0] - a[0], b[1] - a[1]];
    (d[1] == 0 && d[0] > 0) || d[1] < 0
}

/// The reference counts of a view, and its number of tie pixels.
fn reference(view: &View<'_>) -> (Counts, u64) {
    let (w, h) = (view.mask.width as i64, view.mask.height as i64);
    let n = (w * h) as usize;
    let (mut cov, mut boi, mut tie) = (vec![false; n], vec![false; n], vec![false; n]);
    let mesh = view.mesh;
    for (t, &is_boi) in mesh.triangles.iter().zip(&mesh.boi) {
        let [a, mut b, mut c] = t.map(|i| fixed(mesh.vertices[i as usize]));
        let area = edge(a, b, c);
        if area == 0 {
            continue;
        }
        if area < 0 {
            std::mem::swap(&mut b, &mut c);
        }
        let lo = |k: usize| (a[k].min(b[k]).min(c[k])).div_euclid(256);
        let hi = |k: usize| (a[k].max(b[k]).max(c[k])).div_euclid(256) + 1;
        for j in lo(1).max(0)..hi(1).min(h) {
            for i in lo(0).max(0)..hi(0).min(w) {
                let p = [i * 256, j * 256];
                let edges = [(a, b), (b, c), (c, a)];
                let e = edges.map(|(u, v)| edge(u, v, p));
                if e.iter().any(|&x| x < 0) {
                    continue;
                }
                let at = (j * w + i) as usize;
                tie[at] |= e.contains(&0);
                let inside = e
                    .iter()
                    .zip(edges)
                    .all(|(&x, (u, v))| x > 0 || top_left(u, v));
                if inside {
                    cov[at] = true;
                    boi[at] |= is_boi;
                }
            }
        }
    }
    let mut counts = Counts::default();
    for (at, &m) in view.mask.data.iter().enumerate() {
        let m = m != 0;
        counts.mask += u64::from(m);
        counts.uncovered += u64::from(m && !cov[at]);
        counts.boi_outside += u64::from(boi[at] && !m);
        counts.covered += u64::from(cov[at]);
    }
    (counts, tie.iter().filter(|&&t| t).count() as u64)
}

/// Asserts that every count is within the view's tie pixels of the reference; returns the
/// reference counts, the largest difference and the number of tie pixels.
fn assert_close(what: &str, got: Counts, view: &View<'_>) -> (Counts, u64, u64) {
    let (want, ties) = reference(view);
    let diff = [
        got.mask.abs_diff(want.mask),
        got.uncovered.abs_diff(want.uncovered),
        got.boi_outside.abs_diff(want.boi_outside),
        got.covered.abs_diff(want.covered),
    ];
    let worst = *diff.iter().max().unwrap();
    assert_eq!(
        got.mask, want.mask,
        "{what}: mask pixels are not a matter of ties"
    );
    assert!(
        worst <= ties,
        "{what} on {}: {got:?} vs reference {want:?}, differences {diff:?} > {ties} tie pixels",
        gpu().name()
    );
    (want, worst, ties)
}

/// A mesh from triangles given by their corners, the ones listed in `boi` tagged boi.
fn soup(tris: &[[[f32; 2]; 3]], boi: &[usize]) -> ProjectedMesh {
    ProjectedMesh {
        vertices: tris.iter().flatten().copied().collect(),
        triangles: (0..tris.len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect(),
        boi: (0..tris.len()).map(|t| boi.contains(&t)).collect(),
    }
}

/// A mask that is teeth where `f(i, j)`.
fn mask(width: u32, height: u32, f: impl Fn(u32, u32) -> bool) -> Mask {
    let data = (0..height)
        .flat_map(|j| (0..width).map(move |i| (j, i)))
        .map(|(j, i)| u8::from(f(i, j)))
        .collect();
    Mask {
        width,
        height,
        data,
    }
}

/// An axis-aligned rectangle as two triangles split along its diagonal.
fn rect(x0: f32, y0: f32, x1: f32, y1: f32) -> [[[f32; 2]; 3]; 2] {
    [
        [[x0, y0], [x1, y0], [x1, y1]],
        [[x0, y0], [x1, y1], [x0, y1]],
    ]
}

fn count_one(mesh: &ProjectedMesh, mask: &Mask) -> Counts {
    gpu().count(&[View { mesh, mask }]).expect("wgpu count")[0]
}

#[test]
fn squares_on_pixel_centres_cover_their_top_left_pixels() {
    // [2,6]x[3,7] has all four edges through pixel centres: the top and left rows count, the
    // bottom and right ones do not, so 4x4 pixels; the diagonal is shared by the two triangles.
    let mesh = soup(&rect(2.0, 3.0, 6.0, 7.0), &[]);
    let m = mask(16, 12, |_, _| false);
    let got = count_one(&mesh, &m);
    assert_eq!(got.covered, 16, "{}", gpu().name());
    assert_eq!(
        reference(&View {
            mesh: &mesh,
            mask: &m
        })
        .0,
        got
    );
}

#[test]
fn squares_off_pixel_centres_match_the_reference() {
    let mut tris = Vec::new();
    tris.extend(rect(0.3, 0.3, 5.7, 4.2));
    tris.extend(rect(10.5, 1.5, 13.5, 9.5));
    tris.extend(rect(-3.2, 8.1, 2.6, 14.9)); // crosses the left border
    tris.extend(rect(14.25, 10.5, 19.0, 13.75)); // crosses the right and bottom borders
    let mesh = soup(&tris, &[0, 1, 6]);
    let m = mask(16, 12, |i, j| (i + 2 * j) % 3 != 0);
    let (want, ties) = reference(&View {
        mesh: &mesh,
        mask: &m,
    });
    assert_eq!(ties, 0, "no pixel centre lies on an edge here");
    assert!(
        want.covered > 50 && want.boi_outside > 0,
        "{want:?}: the scene tests nothing"
    );
    assert_eq!(count_one(&mesh, &m), want, "{}", gpu().name());
}

#[test]
fn a_shared_diagonal_through_pixel_centres_is_covered_once_by_the_top_left_rule() {
    // Triangle (0,0),(8,0),(0,8) covers i+j<8 (36 pixels: its hypotenuse is a bottom-right
    // edge); the other half (8,0),(8,8),(0,8) covers i+j>=8 within [0,8)^2 (28 pixels), so
    // tagging one half boi shows which triangle owns the diagonal.
    let tris = [
        [[0.0, 0.0], [8.0, 0.0], [0.0, 8.0]],
        [[8.0, 0.0], [8.0, 8.0], [0.0, 8.0]],
    ];
    let empty = mask(12, 12, |_, _| false);
    for (boi, want) in [(0, 36), (1, 28)] {
        let mesh = soup(&tris, &[boi]);
        let got = count_one(&mesh, &empty);
        assert_eq!(got.covered, 64, "the union is the square, gap-free");
        assert_eq!(got.boi_outside, want, "boi half {boi} on {}", gpu().name());
        assert_eq!(
            reference(&View {
                mesh: &mesh,
                mask: &empty
            })
            .0,
            got
        );
    }
}

#[test]
fn a_fan_around_a_pixel_centre_matches_the_reference() {
    // Eight triangles around the pixel centre (10, 10), their edges through pixel centres.
    let c = [10.0f32, 10.0];
    let ring = [
        [16., 10.],
        [16., 16.],
        [10., 16.],
        [4., 16.],
        [4., 10.],
        [4., 4.],
        [10., 4.],
        [16., 4.],
    ];
    let tris: Vec<_> = (0..8).map(|k| [c, ring[k], ring[(k + 1) % 8]]).collect();
    let mesh = soup(&tris, &[1, 2, 5]);
    let m = mask(20, 20, |i, j| i < 11 && j > 6);
    let view = View {
        mesh: &mesh,
        mask: &m,
    };
    let got = count_one(&mesh, &m);
    assert_eq!(got.covered, 144, "the 12x12 square [4,16)^2");
    let (want, _, _) = assert_close("fan", got, &view);
    assert_eq!(
        got,
        want,
        "{}: ties broken otherwise than top-left",
        gpu().name()
    );
}

#[test]
fn thin_slivers_and_degenerate_triangles_match_the_reference() {
    let tris = [
        [[0.7, 1.0], [1.3, 1.0], [1.0, 30.0]], // vertical needle over the centres x = 1
        [[0.0, 4.8], [39.0, 5.1], [39.0, 5.3]], // long sliver crossing the row y = 5
        [[2.0, 2.0], [38.0, 27.0], [38.4, 27.0]], // diagonal sliver
        [[5.0, 5.0], [20.0, 20.0], [35.0, 35.0]], // collinear: covers nothing
        [[7.0, 7.0], [7.0, 7.0], [30.0, 2.0]], // repeated vertex: covers nothing
        [[20.0, 10.0], [20.001, 10.0], [20.0, 10.001]], // below the snapping grid
    ];
    let mesh = soup(&tris, &[1, 3]);
    let m = mask(40, 32, |i, j| (i * 7 + j * 3) % 5 < 2);
    let view = View {
        mesh: &mesh,
        mask: &m,
    };
    let (want, _, _) = assert_close("slivers", count_one(&mesh, &m), &view);
    assert!(
        want.covered > 40,
        "{want:?}: the slivers cover too little to test anything"
    );
    let degenerate = soup(&tris[3..], &[0]);
    let got = count_one(&degenerate, &m);
    assert_eq!(
        (got.covered, got.boi_outside),
        (0, 0),
        "zero-area triangles cover nothing"
    );
}

/// A jittered grid mesh of about `2 * cols * rows` triangles over most of a `w`x`h` buffer
/// (so most edges are shared), a third of its triangles boi, and a random blob mask.
fn random_scene(seed: u64, w: u32, h: u32, cols: u32, rows: u32) -> (ProjectedMesh, Mask) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (sx, sy) = (w as f32 * 0.9 / cols as f32, h as f32 * 0.9 / rows as f32);
    let mut vertices = Vec::new();
    for r in 0..=rows {
        for c in 0..=cols {
            let jitter = [rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)];
            let x = w as f32 * 0.02 + (c as f32 + jitter[0]) * sx;
            let y = h as f32 * 0.05 + (r as f32 + jitter[1]) * sy;
            vertices.push([x, y]);
        }
    }
    let at = |c: u32, r: u32| r * (cols + 1) + c;
    let mut triangles = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            // Skip a few cells so the silhouette has holes.
            if rng.random_range(0..40) == 0 {
                continue;
            }
            triangles.push([at(c, r), at(c + 1, r), at(c + 1, r + 1)]);
            triangles.push([at(c, r), at(c + 1, r + 1), at(c, r + 1)]);
        }
    }
    let boi = (0..triangles.len())
        .map(|_| rng.random_range(0..3) == 0)
        .collect();
    let blobs: Vec<[f32; 3]> = (0..12)
        .map(|_| {
            let r = rng.random_range(1.0..(w.min(h) as f32 / 3.0).max(2.0));
            [
                rng.random_range(0.0..w as f32),
                rng.random_range(0.0..h as f32),
                r,
            ]
        })
        .collect();
    let inside = |i: u32, j: u32| {
        let (x, y) = (i as f32, j as f32);
        blobs
            .iter()
            .any(|b| (x - b[0]).powi(2) + (y - b[1]).powi(2) < b[2] * b[2])
    };
    let mut m = mask(w, h, inside);
    for v in m.data.iter_mut() {
        if rng.random_range(0..50) == 0 {
            *v ^= 1; // salt and pepper
        }
    }
    (
        ProjectedMesh {
            vertices,
            triangles,
            boi,
        },
        m,
    )
}

#[test]
fn a_random_20k_triangle_mesh_at_940x480_matches_the_reference() {
    let (mesh, m) = random_scene(7, 940, 480, 100, 100);
    assert!(
        mesh.triangles.len() > 19_000,
        "{} triangles",
        mesh.triangles.len()
    );
    let view = View {
        mesh: &mesh,
        mask: &m,
    };
    let got = count_one(&mesh, &m);
    let (want, worst, ties) = assert_close("random 940x480", got, &view);
    assert!(want.uncovered > 1000 && want.boi_outside > 1000, "{want:?}");
    eprintln!(
        "random 940x480 on {}: {got:?}, largest difference {worst} px ({ties} tie pixels)",
        gpu().name()
    );
}

#[test]
fn several_views_in_one_call_match_the_same_views_one_by_one() {
    let scenes: Vec<_> = (0..3)
        .map(|s| random_scene(100 + s, 940, 480, 60, 50))
        .collect();
    let views: Vec<View<'_>> = scenes
        .iter()
        .map(|(mesh, mask)| View { mesh, mask })
        .collect();
    let together = gpu().count(&views).expect("wgpu count");
    assert_eq!(together.len(), 3);
    for (k, view) in views.iter().enumerate() {
        assert_eq!(together[k], count_one(view.mesh, view.mask), "view {k}");
        assert_close(&format!("view {k} of 3"), together[k], view);
    }
    assert_ne!(
        together[0], together[1],
        "the scenes differ, so must their counts"
    );
}

#[test]
fn views_of_different_sizes_in_one_call_match_the_reference() {
    let sizes = [
        (940, 480),
        (320, 240),
        (17, 5),
        (940, 480),
        (1, 1),
        (333, 777),
    ];
    let scenes: Vec<_> = sizes
        .iter()
        .enumerate()
        .map(|(k, &(w, h))| random_scene(200 + k as u64, w, h, 20, 15))
        .collect();
    let views: Vec<View<'_>> = scenes
        .iter()
        .map(|(mesh, mask)| View { mesh, mask })
        .collect();
    let first = gpu().count(&views).expect("wgpu count");
    for (k, view) in views.iter().enumerate() {
        assert_close(&format!("view {k} {:?}", sizes[k]), first[k], view);
    }
    // The cached textures are reused, in another order, and give the same counts.
    let reversed: Vec<View<'_>> = views
        .iter()
        .rev()
        .map(|v| View {
            mesh: v.mesh,
            mask: v.mask,
        })
        .collect();
    let again = gpu().count(&reversed).expect("wgpu count");
    let again: Vec<Counts> = again.into_iter().rev().collect();
    assert_eq!(first, again);
    assert!(gpu().count(&[]).expect("no views").is_empty());
}

#[test]
fn more_sizes_than_the_texture_cache_keeps_still_count_right() {
    // 12 sizes, one call each, evict the first sizes from the cache (it keeps 8); counting the
    // first again recreates its textures.
    let scenes: Vec<_> = (0..12u32)
        .map(|k| random_scene(300 + u64::from(k), 40 + 7 * k, 30 + 3 * k, 6, 5))
        .collect();
    let first: Vec<Counts> = scenes.iter().map(|(mesh, m)| count_one(mesh, m)).collect();
    for (k, (mesh, m)) in scenes.iter().enumerate() {
        assert_close(&format!("size {k}"), first[k], &View { mesh, mask: m });
    }
    assert_eq!(count_one(&scenes[0].0, &scenes[0].1), first[0]);
}

#[test]
fn calls_from_several_threads_agree_with_one_thread() {
    let scenes: Vec<_> = (0..4)
        .map(|s| random_scene(400 + s, 200, 150, 20, 20))
        .collect();
    let alone: Vec<Counts> = scenes.iter().map(|(mesh, m)| count_one(mesh, m)).collect();
    let threaded: Vec<Counts> = std::thread::scope(|scope| {
        let handles: Vec<_> = scenes
            .iter()
            .map(|(mesh, m)| scope.spawn(move || count_one(mesh, m)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("thread"))
            .collect()
    });
    assert_eq!(alone, threaded);
}

#[test]
fn a_view_without_triangles_leaves_the_whole_mask_uncovered() {
    let empty = ProjectedMesh {
        vertices: Vec::new(),
        triangles: Vec::new(),
        boi: Vec::new(),
    };
    let m = mask(30, 20, |i, j| i > j);
    let square = soup(&rect(1.0, 1.0, 3.0, 3.0), &[0, 1]);
    let got = gpu()
        .count(&[
            View {
                mesh: &empty,
                mask: &m,
            },
            View {
                mesh: &square,
                mask: &m,
            },
        ])
        .expect("wgpu count");
    let inside = m.data.iter().filter(|&&v| v != 0).count() as u64;
    let want = Counts {
        mask: inside,
        uncovered: inside,
        boi_outside: 0,
        covered: 0,
    };
    assert_eq!(got[0], want);
    // The square covers (1..3)^2, of which (2, 1) alone is in the mask.
    assert_eq!(
        got[1],
        Counts {
            uncovered: inside - 1,
            boi_outside: 3,
            covered: 4,
            ..want
        }
    );
}

#[test]
fn bad_views_are_refused_naming_the_view() {
    let mesh = soup(&rect(1.0, 1.0, 3.0, 3.0), &[]);
    let good = mask(8, 8, |_, _| true);
    let short = Mask {
        width: 8,
        height: 8,
        data: vec![1; 63],
    };
    let err = gpu()
        .count(&[
            View {
                mesh: &mesh,
                mask: &good,
            },
            View {
                mesh: &mesh,
                mask: &short,
            },
        ])
        .unwrap_err();
    assert!(format!("{err:#}").contains("view 1"), "{err:#}");
    assert!(format!("{err:#}").contains("63 bytes"), "{err:#}");
    let mut broken = soup(&rect(1.0, 1.0, 3.0, 3.0), &[]);
    broken.triangles[1][2] = 99;
    let err = gpu()
        .count(&[View {
            mesh: &broken,
            mask: &good,
        }])
        .unwrap_err();
    assert!(format!("{err:#}").contains("triangle 1"), "{err:#}");
    // The device is still usable after a refused call.
    assert_eq!(count_one(&mesh, &good).covered, 4);
}

#[test]
fn the_hardware_probe_agrees_with_the_chosen_adapter() {
    // With prefer_hardware the chosen adapter is a GPU exactly when one exists.
    assert_eq!(
        hardware_adapter_available(),
        gpu().is_hardware(),
        "{}",
        gpu().name()
    );
    assert!(gpu().name().starts_with("wgpu ("), "{}", gpu().name());
}

#[test]
fn the_cpu_and_wgpu_backends_give_the_same_counts() {
    let scenes = [
        random_scene(11, 940, 480, 100, 100),
        random_scene(12, 640, 360, 40, 30),
        random_scene(13, 97, 61, 9, 7),
    ];
    let views: Vec<View<'_>> = scenes
        .iter()
        .map(|(mesh, mask)| View { mesh, mask })
        .collect();
    let cpu = jawkit_render::cpu::CpuRasteriser::new()
        .count(&views)
        .unwrap();
    let wgpu = gpu().count(&views).unwrap();
    for (i, view) in views.iter().enumerate() {
        let (_, ties) = reference(view);
        assert_close(&format!("scene {i}, cpu backend"), cpu[i], view);
        assert_close(&format!("scene {i}, wgpu backend"), wgpu[i], view);
        let diff = [
            cpu[i].uncovered.abs_diff(wgpu[i].uncovered),
            cpu[i].boi_outside.abs_diff(wgpu[i].boi_outside),
            cpu[i].covered.abs_diff(wgpu[i].covered),
        ];
        assert!(
            diff.iter().all(|&d| d <= ties),
            "scene {i}: cpu {:?} vs wgpu {:?} differ by {diff:?} > {ties} tie pixels",
            cpu[i],
            wgpu[i]
        );
    }
}
