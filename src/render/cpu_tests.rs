//! Known counts on hand-made triangles, and properties of the coverage rule.

use std::collections::BTreeSet;

use super::*;
use crate::Mask;

fn pixels(v: [[f32; 2]; 3], rect: Rect) -> BTreeSet<(u32, u32)> {
    let mut out = BTreeSet::new();
    triangle_spans(v, rect, |row, x0, x1| {
        for x in x0..=x1 {
            assert!(out.insert((x, row)), "pixel ({x}, {row}) in two spans");
        }
    });
    out
}

/// The coverage rule evaluated pixel by pixel, straight from its definition.
fn brute_force(v: [[f32; 2]; 3], w: u32, h: u32) -> BTreeSet<(u32, u32)> {
    let s = |p: [f32; 2]| [(p[0] * 256.0).round() as i64, (p[1] * 256.0).round() as i64];
    let (a, mut b, mut c) = (s(v[0]), s(v[1]), s(v[2]));
    let cross = |a: [i64; 2], b: [i64; 2], p: [i64; 2]| {
        (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
    };
    let area = cross(a, b, c);
    if area < 0 {
        std::mem::swap(&mut b, &mut c);
    }
    let mut out = BTreeSet::new();
    if area == 0 {
        return out;
    }
    for y in 0..h {
        for x in 0..w {
            let p = [i64::from(x) * 256, i64::from(y) * 256];
            let inside = [(a, b), (b, c), (c, a)].iter().all(|&(e0, e1)| {
                let e = cross(e0, e1, p);
                let (dx, dy) = (e1[0] - e0[0], e1[1] - e0[1]);
                let top_left = dy < 0 || (dy == 0 && dx > 0);
                e > 0 || (e == 0 && top_left)
            });
            if inside {
                out.insert((x, y));
            }
        }
    }
    out
}

fn mesh(vertices: Vec<[f32; 2]>, triangles: Vec<[u32; 3]>, boi: Vec<bool>) -> ProjectedMesh {
    ProjectedMesh {
        vertices,
        triangles,
        boi,
    }
}

fn empty_mask(w: u32, h: u32) -> Mask {
    Mask {
        width: w,
        height: h,
        data: vec![0; (w * h) as usize],
    }
}

/// A tiny deterministic generator, so that the tests need no rand dependency.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
}

#[test]
fn square_on_pixel_centres_covers_its_area() {
    // Corners on centres: top row and left column in, bottom row and right column out.
    let r = Rect::full(12, 10);
    let a = pixels([[2.0, 1.0], [7.0, 1.0], [7.0, 5.0]], r);
    let b = pixels([[2.0, 1.0], [7.0, 5.0], [2.0, 5.0]], r);
    assert!(a.is_disjoint(&b), "the shared diagonal is counted once");
    let all: BTreeSet<_> = a.union(&b).copied().collect();
    let want: BTreeSet<_> = (1..5).flat_map(|y| (2..7).map(move |x| (x, y))).collect();
    assert_eq!(all, want);
}

#[test]
fn centre_on_an_edge_follows_the_top_left_rule() {
    let r = Rect::full(10, 10);
    // Horizontal top edge y = 2 (in), horizontal bottom edge y = 6 of the flipped triangle (out).
    let top = pixels([[1.0, 2.0], [8.0, 2.0], [1.0, 9.0]], r);
    assert!(top.contains(&(3, 2)));
    let bottom = pixels([[1.0, 6.0], [8.0, 6.0], [8.0, 0.0]], r);
    assert!(!bottom.contains(&(5, 6)));
    assert!(bottom.contains(&(7, 5)));
    // Vertical left edge x = 3 (in); the same edge as a right edge (out).
    let left = pixels([[3.0, 0.5], [3.0, 8.5], [9.0, 4.5]], r);
    assert!(left.contains(&(3, 4)));
    let right = pixels([[3.0, 0.5], [3.0, 8.5], [0.0, 4.5]], r);
    assert!(!right.contains(&(3, 4)));
    assert!(right.contains(&(2, 4)));
    // A centre on a sloped left edge (through (2,2) and (4,6)) is in, on a right edge out.
    let sloped_left = pixels([[2.0, 2.0], [4.0, 6.0], [9.0, 2.0]], r);
    assert!(sloped_left.contains(&(3, 4)));
    let sloped_right = pixels([[2.0, 2.0], [4.0, 6.0], [0.0, 6.0]], r);
    assert!(!sloped_right.contains(&(3, 4)));
}

#[test]
fn degenerate_and_unsnappable_triangles_cover_nothing() {
    let r = Rect::full(10, 10);
    assert!(pixels([[1.0, 1.0], [5.0, 5.0], [3.0, 3.0]], r).is_empty());
    assert!(pixels([[1.0, 1.0], [f32::NAN, 5.0], [3.0, 7.0]], r).is_empty());
    assert!(pixels([[1.0, 1.0], [1e9, 5.0], [3.0, 7.0]], r).is_empty());
}

#[test]
fn spans_equal_the_rule_pixel_by_pixel() {
    let mut rng = Lcg(7);
    for _ in 0..400 {
        let mut v = [[0f32; 2]; 3];
        for p in &mut v {
            // Some vertices on the 1/256 grid near centres, some anywhere, some off the buffer.
            *p = [rng.next() * 30.0 - 5.0, rng.next() * 24.0 - 4.0];
            if rng.next() < 0.3 {
                *p = [p[0].round(), p[1].round()];
            }
        }
        assert_eq!(
            pixels(v, Rect::full(20, 16)),
            brute_force(v, 20, 16),
            "{v:?}"
        );
    }
}

#[test]
fn small_triangles_equal_the_rule_pixel_by_pixel() {
    // A scan's triangles are mostly a pixel or smaller: the bounding-box rejection and the
    // stepped narrow scan must agree with the rule there too.
    let mut rng = Lcg(11);
    for _ in 0..3000 {
        let c = [rng.next() * 8.0 + 1.0, rng.next() * 8.0 + 1.0];
        let size = 0.2 + rng.next() * 3.0;
        let v = [0, 1, 2].map(|_| {
            [
                c[0] + (rng.next() - 0.5) * size,
                c[1] + (rng.next() - 0.5) * size,
            ]
        });
        assert_eq!(
            pixels(v, Rect::full(10, 10)),
            brute_force(v, 10, 10),
            "{v:?}"
        );
    }
}

#[test]
fn mesh_spans_are_each_triangles_spans_in_order() {
    let m = random_mesh(5, 80);
    let n = m.triangles.len();
    let rect = INNER;
    let mut expect = Vec::new();
    for t in 0..n {
        triangle_spans(triangle_vertices(&m, t), rect, |row, x0, x1| {
            expect.push((t, row, x0, x1));
        });
    }
    let mut got = Vec::new();
    mesh_spans(&m, rect, |t, row, x0, x1| got.push((t, row, x0, x1)));
    assert!(!expect.is_empty());
    assert_eq!(got, expect);
}

/// A region inside the random meshes' image.
const INNER: Rect = Rect {
    x0: 2,
    y0: 1,
    x1: 11,
    y1: 9,
};

/// Random triangles over a 14 × 12 image, some partly outside, many overlapping.
fn random_mesh(seed: u64, triangles: usize) -> ProjectedMesh {
    let mut rng = Lcg(seed);
    let vertices: Vec<[f32; 2]> = (0..60)
        .map(|_| [rng.next() * 14.0 - 1.0, rng.next() * 12.0 - 1.0])
        .collect();
    let triangles: Vec<[u32; 3]> = (0..triangles)
        .map(|_| [0, 1, 2].map(|_| (rng.next() * 59.99) as u32))
        .collect();
    let n = triangles.len();
    mesh(vertices, triangles, vec![false; n])
}

#[test]
fn reversed_mesh_spans_are_the_spans_backwards_when_nothing_is_done() {
    let m = random_mesh(7, 80);
    let rect = INNER;
    let mut expect = Vec::new();
    mesh_spans(&m, rect, |t, row, x0, x1| expect.push((t, row, x0, x1)));
    // Reverse by triangle, keeping each triangle's rows in order.
    expect.sort_by_key(|&(t, row, _, _)| (std::cmp::Reverse(t), row));
    let mut got = Vec::new();
    mesh_spans_reversed(
        &m,
        rect,
        &mut got,
        |_, _| false,
        |got, t, row, x0, x1| got.push((t, row, x0, x1)),
    );
    assert!(!expect.is_empty());
    assert_eq!(got, expect);
}

#[test]
fn a_union_drawn_backwards_skipping_full_boxes_keeps_the_last_triangle_per_pixel() {
    let (w, h) = (14u32, 12u32);
    let rect = Rect::full(w, h);
    for seed in 1..6 {
        let m = random_mesh(seed, 120);
        let mut forward = vec![u32::MAX; (w * h) as usize];
        mesh_spans(&m, rect, |t, row, x0, x1| {
            let base = (row * w) as usize;
            forward[base + x0 as usize..=base + x1 as usize].fill(t as u32);
        });
        let mut ids = vec![u32::MAX; (w * h) as usize];
        let mut skipped = 0;
        let full = |ids: &Vec<u32>, b: Rect| {
            (b.y0..b.y1).all(|y| (b.x0..b.x1).all(|x| ids[(y * w + x) as usize] != u32::MAX))
        };
        mesh_spans_reversed(
            &m,
            rect,
            &mut ids,
            |ids, b| {
                let f = full(ids, b);
                skipped += usize::from(f);
                f
            },
            |ids, t, row, x0, x1| {
                let base = (row * w) as usize;
                for id in &mut ids[base + x0 as usize..=base + x1 as usize] {
                    if *id == u32::MAX {
                        *id = t as u32;
                    }
                }
            },
        );
        assert_eq!(ids, forward, "seed {seed}");
        assert!(
            skipped > 0,
            "seed {seed}: the test should skip some triangles"
        );
    }
}

#[test]
fn first_and_last_centres_are_ceiling_and_floor_in_pixels() {
    for v in [-513, -512, -511, -1, 0, 1, 255, 256, 257, 1000] {
        assert_eq!(first_centre(v), ceil_div(v, ONE), "{v}");
        assert_eq!(last_centre(v), v.div_euclid(ONE), "{v}");
    }
    assert_eq!((first_centre(1), last_centre(1)), (1, 0)); // no centre in [1/256, 1/256]
}

#[test]
fn a_fan_tiles_without_gaps_or_double_counts() {
    // Triangles around a shared centre tile the polygon: per-triangle sets are disjoint.
    let mut rng = Lcg(11);
    let c = [20.3f32, 15.7];
    let n = 13;
    let ring: Vec<[f32; 2]> = (0..n)
        .map(|k| {
            let a = k as f32 / n as f32 * std::f32::consts::TAU;
            let r = 8.0 + 6.0 * rng.next();
            [c[0] + r * a.cos(), c[1] + r * a.sin()]
        })
        .collect();
    let rect = Rect::full(40, 32);
    let mut union = BTreeSet::new();
    let mut total = 0;
    for k in 0..n {
        let s = pixels([c, ring[k], ring[(k + 1) % n]], rect);
        total += s.len();
        union.extend(s);
    }
    assert_eq!(total, union.len());
}

#[test]
fn whole_pixel_translation_shifts_coverage_exactly() {
    let mut rng = Lcg(3);
    for _ in 0..100 {
        let v: [[f32; 2]; 3] =
            std::array::from_fn(|_| [5.0 + rng.next() * 20.0, 5.0 + rng.next() * 20.0]);
        let moved = v.map(|p| [p[0] + 3.0, p[1] - 2.0]);
        let a: BTreeSet<_> = pixels(v, Rect::full(40, 40))
            .into_iter()
            .map(|(x, y)| (x + 3, y - 2))
            .collect();
        assert_eq!(a, pixels(moved, Rect::full(40, 40)));
    }
}

#[test]
fn counts_against_the_mask() {
    // Model: the rectangle [2, 7) x [1, 5) (20 px); its lower triangle is boi.
    let m = mesh(
        vec![[2.0, 1.0], [7.0, 1.0], [7.0, 5.0], [2.0, 5.0]],
        vec![[0, 1, 2], [0, 2, 3]],
        vec![false, true],
    );
    let mut mask = empty_mask(12, 10);
    // Mask: columns 4..10 of rows 0..6 (36 px).
    for y in 0..6 {
        for x in 4..10 {
            mask.data[y * 12 + x] = 255;
        }
    }
    let counts = CpuRasteriser::new()
        .count(&[View {
            mesh: &m,
            mask: &mask,
        }])
        .unwrap()[0];
    let cov = pixels(triangle_vertices(&m, 0), Rect::full(12, 10));
    let boi = pixels(triangle_vertices(&m, 1), Rect::full(12, 10));
    let covered: BTreeSet<_> = cov.union(&boi).copied().collect();
    let in_mask = |&(x, y): &(u32, u32)| (4..10).contains(&x) && y < 6;
    assert_eq!(counts.covered, 20);
    assert_eq!(counts.mask, 36);
    assert_eq!(
        counts.uncovered,
        36 - covered.iter().filter(|p| in_mask(p)).count() as u64
    );
    assert_eq!(
        counts.boi_outside,
        boi.iter().filter(|p| !in_mask(p)).count() as u64
    );
    assert!(counts.boi_outside > 0 && counts.uncovered > 0);
}

#[test]
fn overlapping_triangles_count_once_and_parallel_equals_serial() {
    let mut rng = Lcg(5);
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for t in 0..3000u32 {
        for _ in 0..3 {
            vertices.push([100.0 + rng.next() * 60.0, 50.0 + rng.next() * 40.0]);
        }
        triangles.push([3 * t, 3 * t + 1, 3 * t + 2]);
    }
    let boi = (0..3000).map(|t| t % 3 == 0).collect();
    let m = mesh(vertices, triangles, boi);
    let mut mask = empty_mask(320, 180);
    for (i, d) in mask.data.iter_mut().enumerate() {
        *d = u8::from((i % 320) > 120 && (i / 320) < 70);
    }
    let views = vec![
        View {
            mesh: &m,
            mask: &mask
        };
        3
    ];
    let par = CpuRasteriser::new().count(&views).unwrap();
    let ser = CpuRasteriser {
        single_threaded: true,
    }
    .count(&views)
    .unwrap();
    assert_eq!(par, ser);
    let mut union = BTreeSet::new();
    for t in 0..m.triangles.len() {
        union.extend(pixels(triangle_vertices(&m, t), Rect::full(320, 180)));
    }
    assert_eq!(par[0].covered, union.len() as u64);
}

#[test]
fn a_mask_of_the_wrong_size_is_an_error() {
    let m = mesh(vec![[0.0, 0.0]; 3], vec![[0, 1, 2]], vec![false]);
    let mask = Mask {
        width: 4,
        height: 4,
        data: vec![0; 15],
    };
    let err = count_view(&View {
        mesh: &m,
        mask: &mask,
    })
    .unwrap_err();
    assert!(err.to_string().contains("4x4"), "{err}");
    let bad = mesh(vec![[0.0, 0.0]; 3], vec![[0, 1, 3]], vec![false]);
    let mask = empty_mask(4, 4);
    assert!(
        count_view(&View {
            mesh: &bad,
            mask: &mask
        })
        .is_err()
    );
}

#[test]
fn id_buffer_keeps_the_front_triangle() {
    // Two overlapping squares' worth of triangles: the nearer (depth 1) wins where they overlap.
    let m = mesh(
        vec![
            [1.0, 1.0],
            [9.0, 1.0],
            [1.0, 9.0],
            [3.0, 3.0],
            [12.0, 3.0],
            [3.0, 12.0],
        ],
        vec![[0, 1, 2], [3, 4, 5]],
        vec![false, false],
    );
    let depth = [5.0, 5.0, 5.0, 1.0, 1.0, 1.0];
    let rect = Rect {
        x0: 0,
        y0: 0,
        x1: 14,
        y1: 14,
    };
    let ids = rasterise_ids(&m, &depth, rect);
    assert_eq!(ids.get(4, 4), Some(1));
    assert_eq!(ids.get(1, 1), Some(0));
    assert_eq!(ids.get(13, 13), None);
    let sub = rasterise_ids(
        &m,
        &depth,
        Rect {
            x0: 2,
            y0: 2,
            x1: 6,
            y1: 6,
        },
    );
    assert_eq!(sub.ids.len(), 16);
    assert_eq!(sub.get(4, 4), Some(1));
    assert_eq!(sub.get(1, 1), None);
}

#[test]
fn round_half_away_is_f32_round() {
    let mut values = vec![
        0.0f32,
        -0.0,
        0.5,
        -0.5,
        1.5,
        -1.5,
        2.5,
        -2.5,
        0.49999997,
        -0.49999997,
    ];
    values.extend([
        8_388_607.5f32,
        -8_388_607.5,
        16_777_216.0,
        -536_870_912.0,
        536_870_912.0,
    ]);
    // A deterministic sweep over the snapped range (xorshift bits as coordinates).
    let mut x: u32 = 0x9e37_79b9;
    for _ in 0..100_000 {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        let v = (x as f32 / u32::MAX as f32 - 0.5) * 2.0 * MAX_COORD_PX * ONE as f32;
        values.push(v);
        values.push((v / 256.0).floor() + 0.5);
    }
    for v in values {
        assert_eq!(round_half_away(v), v.round() as i64, "{v}");
    }
}
