//! Golden-section search [the paper's ref. 16] for the minimum of a function on an interval.

/// 1/φ, the golden ratio's inverse.
const INV_PHI: f64 = 0.618_033_988_749_894_9;

/// The result of a line search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineMin {
    /// The best argument found.
    pub x: f64,
    /// Its value.
    pub value: f64,
    /// Function evaluations spent.
    pub evaluations: u32,
}

/// Minimises `f` on `[a, b]` by golden-section search until the bracket is shorter than `tol`,
/// returning the best point evaluated. For a unimodal `f` that is the minimum to within `tol`;
/// for a step function such as a pixel count it is a local minimum of the samples. The
/// interval ends themselves are not evaluated.
pub fn golden_section(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, tol: f64) -> LineMin {
    let (mut a, mut b) = (a.min(b), a.max(b));
    let mut c = b - INV_PHI * (b - a);
    let mut d = a + INV_PHI * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    let mut evaluations = 2;
    while b - a > tol {
        if fc <= fd {
            (b, d, fd) = (d, c, fc);
            c = b - INV_PHI * (b - a);
            fc = f(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + INV_PHI * (b - a);
            fd = f(d);
        }
        evaluations += 1;
    }
    let (x, value) = if fc <= fd { (c, fc) } else { (d, fd) };
    LineMin {
        x,
        value,
        evaluations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_minimum_of_a_parabola() {
        let m = golden_section(|x| (x - 0.3).powi(2) + 1.0, -2.0, 5.0, 1e-6);
        assert!((m.x - 0.3).abs() < 1e-6, "{m:?}");
        assert!((m.value - 1.0).abs() < 1e-12);
        // Each step shrinks the bracket by 1/φ: log(7e6)/log(φ) ≈ 32.8 steps, plus 2.
        assert!((33..=36).contains(&m.evaluations), "{m:?}");
    }

    #[test]
    fn reuses_one_point_per_step_and_handles_a_reversed_bracket() {
        let mut calls = 0;
        let m = golden_section(
            |x| {
                calls += 1;
                (x + 1.0).abs()
            },
            2.0,
            -3.0,
            1e-4,
        );
        assert_eq!(calls, m.evaluations);
        assert!((m.x + 1.0).abs() < 1e-4);
    }

    #[test]
    fn minimum_at_the_end_of_the_bracket() {
        let m = golden_section(|x| x, 0.0, 1.0, 1e-3);
        assert!(m.x < 1e-3);
    }
}
