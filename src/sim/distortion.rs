//! Brown–Conrady lens distortion (OpenCV's k1, k2, p1, p2, k3) and its inverse, written here
//! on purpose: issue 3 requires the simulator's image formation to be independent of the
//! tracker's camera code (`jawkit_geometry::camera`), so that a sign or axis mistake in one
//! of them shows up as a disagreement instead of cancelling out.
//!
//! Coordinates are normalised image coordinates (x/z, y/z in the camera frame, OpenCV axes).

use glam::DVec2;

/// Distortion coefficients in OpenCV order `[k1, k2, p1, p2, k3]`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct BrownConrady {
    /// `[k1, k2, p1, p2, k3]`.
    pub coeffs: [f64; 5],
}

impl BrownConrady {
    /// Wraps OpenCV-ordered coefficients.
    pub fn new(coeffs: [f64; 5]) -> Self {
        Self { coeffs }
    }

    /// Maps an ideal (pinhole) normalised point to its distorted normalised position:
    /// `x' = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)`,
    /// `y' = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y`.
    pub fn distort(&self, p: DVec2) -> DVec2 {
        let [k1, k2, p1, p2, k3] = self.coeffs;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        DVec2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// The 2x2 Jacobian of [`distort`](Self::distort) at `p`, as columns (d/dx, d/dy).
    pub fn jacobian(&self, p: DVec2) -> (DVec2, DVec2) {
        let [k1, k2, p1, p2, k3] = self.coeffs;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // d(radial)/d(r2)
        let dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let dxdx = radial + x * dradial * 2.0 * x + 2.0 * p1 * y + p2 * 6.0 * x;
        let dxdy = x * dradial * 2.0 * y + 2.0 * p1 * x + p2 * 2.0 * y;
        let dydx = y * dradial * 2.0 * x + p1 * 2.0 * x + 2.0 * p2 * y;
        let dydy = radial + y * dradial * 2.0 * y + p1 * 6.0 * y + 2.0 * p2 * x;
        (DVec2::new(dxdx, dydx), DVec2::new(dxdy, dydy))
    }

    /// Inverts [`distort`](Self::distort) by Newton's method started at the distorted point
    /// itself. Converges to ~1e-14 in a handful of steps for the mild lens distortions the
    /// simulator uses; returns the best estimate after at most 20 steps.
    pub fn undistort(&self, distorted: DVec2) -> DVec2 {
        let mut p = distorted;
        for _ in 0..20 {
            let f = self.distort(p) - distorted;
            if f.length_squared() < 1e-28 {
                break;
            }
            let (c0, c1) = self.jacobian(p);
            let det = c0.x * c1.y - c1.x * c0.y;
            if det.abs() < 1e-12 {
                break;
            }
            // Solve J d = f with J = [c0 c1].
            let dx = (f.x * c1.y - c1.x * f.y) / det;
            let dy = (c0.x * f.y - f.x * c0.y) / det;
            p -= DVec2::new(dx, dy);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LENS: [f64; 5] = [-0.06, 0.012, 4e-4, -3e-4, -0.002];

    #[test]
    fn zero_coefficients_are_identity() {
        let d = BrownConrady::default();
        let p = DVec2::new(0.3, -0.7);
        assert_eq!(d.distort(p), p);
        assert_eq!(d.undistort(p), p);
    }

    #[test]
    fn known_value() {
        // x = 0.5, y = 0.25: r2 = 0.3125; radial = 1 + k1 r2 = 1 - 0.1 * 0.3125.
        let d = BrownConrady::new([-0.1, 0.0, 0.0, 0.0, 0.0]);
        let q = d.distort(DVec2::new(0.5, 0.25));
        assert!((q.x - 0.5 * 0.96875).abs() < 1e-15);
        assert!((q.y - 0.25 * 0.96875).abs() < 1e-15);
        // Tangential only: x' = x + 2 p1 x y + p2 (r2 + 2x²).
        let d = BrownConrady::new([0.0, 0.0, 0.01, 0.02, 0.0]);
        let q = d.distort(DVec2::new(0.5, 0.25));
        assert!((q.x - (0.5 + 2.0 * 0.01 * 0.125 + 0.02 * (0.3125 + 0.5))).abs() < 1e-15);
        assert!((q.y - (0.25 + 0.01 * (0.3125 + 0.125) + 2.0 * 0.02 * 0.125)).abs() < 1e-15);
    }

    #[test]
    fn undistort_inverts_distort_across_a_wide_field() {
        let d = BrownConrady::new(LENS);
        for i in -10..=10 {
            for j in -6..=6 {
                let p = DVec2::new(i as f64 * 0.11, j as f64 * 0.1);
                let back = d.undistort(d.distort(p));
                assert!((back - p).length() < 1e-12, "{p:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let d = BrownConrady::new(LENS);
        let p = DVec2::new(0.4, -0.3);
        let h = 1e-6;
        let (c0, c1) = d.jacobian(p);
        let fx = (d.distort(p + DVec2::X * h) - d.distort(p - DVec2::X * h)) / (2.0 * h);
        let fy = (d.distort(p + DVec2::Y * h) - d.distort(p - DVec2::Y * h)) / (2.0 * h);
        assert!((fx - c0).length() < 1e-8);
        assert!((fy - c1).length() < 1e-8);
    }
}
