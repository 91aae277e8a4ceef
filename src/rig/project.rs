//! Moving a rig parameter onto the bounds (`--clamp`, and the projection step of the IK).
//!
//! The valid set is {d : (d1, d2) in the lateral alpha shape and (d1, d3) in the protrusive
//! one}; at a fixed d1 it is a product of intervals of d2 and of d3 ([`Region::d2_range`],
//! [`Region::d3_range`]). [`project`] keeps a valid d as it is; otherwise it clamps d1 into the
//! d1 range and moves d2 and d3 to the nearest point of their intervals at that d1, a little
//! inside (a millionth of the interval's width, so that the alpha shapes' own test agrees).
//! Where that d1 has no valid d2 or d3 (a gap in a non-convex shape), the nearest d1 that has
//! them is used, searched in steps of 1/400 of the d1 range. This is the exact Euclidean
//! projection whenever d1 is within range (the set at that d1 is a box of intervals), and it
//! keeps the opening the user asked for wherever it can, which is what a slider or a drag needs.

use crate::region::Region;

/// Steps of the search for a usable d1, per side.
const D1_STEPS: usize = 400;

/// The point of `intervals` nearest to `v`, a millionth of its interval's width inside.
fn nearest_in(intervals: &[(f64, f64)], v: f64) -> Option<f64> {
    intervals
        .iter()
        .map(|&(a, b)| {
            let inset = 1e-6 * (b - a);
            let x = if v >= a && v <= b {
                v
            } else {
                v.clamp(a + inset, b - inset)
            };
            (x, (x - v).abs())
        })
        .min_by(|p, q| p.1.total_cmp(&q.1))
        .map(|p| p.0)
}

/// The valid d nearest to `d` at opening `d1` (d2 and d3 moved within their intervals), if
/// that opening has valid d2 and d3.
fn at_opening(b: &Region, d1: f64, d: [f64; 3]) -> Option<[f64; 3]> {
    let d2 = nearest_in(&b.d2_range(d1), d[1])?;
    let d3 = nearest_in(&b.d3_range(d1), d[2])?;
    let p = [d1, d2, d3];
    b.contains(p).then_some(p)
}

/// `d` moved onto the bounds (module docs); None when the bounds are empty.
pub fn project(b: &Region, d: [f64; 3]) -> Option<[f64; 3]> {
    if d.iter().all(|v| v.is_finite()) && b.contains(d) {
        return Some(d);
    }
    let (lo, hi) = b.d1_range();
    if hi.is_nan() || lo.is_nan() || hi < lo {
        return None;
    }
    let d = d.map(|v| if v.is_finite() { v } else { 0.0 });
    let d1 = d[0].clamp(lo, hi);
    let step = (hi - lo) / D1_STEPS as f64;
    for k in 0..=D1_STEPS {
        for s in [1.0, -1.0] {
            let c = (d1 + s * k as f64 * step).clamp(lo, hi);
            if let Some(p) = at_opening(b, c, d) {
                return Some(p);
            }
            if k == 0 {
                break;
            }
        }
    }
    None
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use jawkit_model::Bounds;

    /// A triangle of d1 ∈ [0, 1] whose d2 and d3 ranges shrink as d1 grows.
    pub(crate) fn triangle() -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for i in 0..=20 {
            for j in -10..=10 {
                let d1 = i as f64 / 20.0;
                let w = 4.0 * (1.0 - 0.8 * d1);
                v.push([d1, w * j as f64 / 10.0, 0.5 * w * j as f64 / 10.0]);
            }
        }
        v
    }

    #[test]
    fn valid_points_stay_and_others_land_on_the_nearest_interval_point() {
        let b = Region::new(&Bounds::new(&triangle(), 0.2).unwrap());
        let inside = [0.5, 1.0, -0.5];
        assert!(b.contains(inside));
        assert_eq!(project(&b, inside), Some(inside));
        // Too far left at d1 = 0.5: d2 goes to the edge of its interval, d1 and d3 stay.
        let p = project(&b, [0.5, 9.0, -0.5]).unwrap();
        assert!(b.contains(p));
        let edge = b.d2_range(0.5).last().unwrap().1;
        assert_eq!(p[0], 0.5);
        assert_eq!(p[2], -0.5);
        assert!((p[1] - edge).abs() < 1e-5 && p[1] < edge, "{p:?} vs {edge}");
        // d1 beyond the range is clamped into it.
        let p = project(&b, [1.7, 0.0, 0.0]).unwrap();
        assert!(
            b.contains(p) && (p[0] - b.d1_range().1).abs() < 0.01,
            "{p:?}"
        );
        // NaN is treated as 0 and still gives a valid point.
        assert!(b.contains(project(&b, [f64::NAN, 0.0, 0.0]).unwrap()));
    }

    #[test]
    fn nearest_in_picks_the_closer_interval() {
        let iv = [(0.0, 1.0), (3.0, 4.0)];
        assert_eq!(nearest_in(&iv, 0.5), Some(0.5));
        assert!((nearest_in(&iv, 2.4).unwrap() - 3.0).abs() < 1e-5);
        assert!((nearest_in(&iv, 1.2).unwrap() - 1.0).abs() < 1e-5);
        assert_eq!(nearest_in(&[], 1.0), None);
    }
}
