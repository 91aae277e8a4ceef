//! OpenCV's pinhole camera with Brown–Conrady distortion, and its analytic Jacobians.
//!
//! Kept here (rather than only in `jawkit_geometry::camera`) because the solver needs the
//! derivatives of the projection with respect to every intrinsic parameter, which a camera
//! type for rendering has no reason to offer. The formula is OpenCV's `projectPoints` with
//! `(k1, k2, p1, p2, k3)` and no skew, so results compare one to one with `calibrateCamera`.

use glam::DVec3;
use serde::Serialize;

/// Number of intrinsic parameters: fx, fy, cx, cy, k1, k2, p1, p2, k3.
pub const N_INTRINSICS: usize = 9;

/// Intrinsic parameters of one camera, in pixels; distortion `(k1, k2, p1, p2, k3)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Intrinsics {
    /// Focal length along x, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point x, px (pixel centres at integers).
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Brown–Conrady distortion `(k1, k2, p1, p2, k3)`, OpenCV's order.
    pub dist: [f64; 5],
}

impl Intrinsics {
    /// The parameters as a vector in the solver's order `fx, fy, cx, cy, k1, k2, p1, p2, k3`.
    pub fn to_params(&self) -> [f64; N_INTRINSICS] {
        let d = self.dist;
        [
            self.fx, self.fy, self.cx, self.cy, d[0], d[1], d[2], d[3], d[4],
        ]
    }

    /// The inverse of [`Intrinsics::to_params`].
    pub fn from_params(p: &[f64]) -> Self {
        Self {
            fx: p[0],
            fy: p[1],
            cx: p[2],
            cy: p[3],
            dist: [p[4], p[5], p[6], p[7], p[8]],
        }
    }

    /// Projects a point in camera coordinates to pixels.
    pub fn project(&self, x: DVec3) -> [f64; 2] {
        project_jac(self, x, false).0
    }
}

/// Projection of a camera-frame point, with (when `want_jac`) its Jacobians with respect
/// to the 9 intrinsics (`2 x 9`, row-major) and to the point (`2 x 3`).
pub fn project_jac(
    k: &Intrinsics,
    p: DVec3,
    want_jac: bool,
) -> ([f64; 2], [[f64; 9]; 2], [[f64; 3]; 2]) {
    let [k1, k2, p1, p2, k3] = k.dist;
    let iz = 1.0 / p.z;
    let x = p.x * iz;
    let y = p.y * iz;
    let r2 = x * x + y * y;
    let r4 = r2 * r2;
    let r6 = r4 * r2;
    let rad = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
    let xd = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    let uv = [k.fx * xd + k.cx, k.fy * yd + k.cy];
    let mut ji = [[0.0; 9]; 2];
    let mut jp = [[0.0; 3]; 2];
    if want_jac {
        ji[0] = [
            xd,
            0.0,
            1.0,
            0.0,
            k.fx * x * r2,
            k.fx * x * r4,
            k.fx * 2.0 * x * y,
            k.fx * (r2 + 2.0 * x * x),
            k.fx * x * r6,
        ];
        ji[1] = [
            0.0,
            yd,
            0.0,
            1.0,
            k.fy * y * r2,
            k.fy * y * r4,
            k.fy * (r2 + 2.0 * y * y),
            k.fy * 2.0 * x * y,
            k.fy * y * r6,
        ];
        let drr = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4;
        let dxd_dx = rad + 2.0 * x * x * drr + 2.0 * p1 * y + 6.0 * p2 * x;
        let dxd_dy = 2.0 * x * y * drr + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dx = 2.0 * x * y * drr + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dy = rad + 2.0 * y * y * drr + 6.0 * p1 * y + 2.0 * p2 * x;
        // d(x, y)/d(X, Y, Z)
        let dx = [iz, 0.0, -x * iz];
        let dy = [0.0, iz, -y * iz];
        for c in 0..3 {
            jp[0][c] = k.fx * (dxd_dx * dx[c] + dxd_dy * dy[c]);
            jp[1][c] = k.fy * (dyd_dx * dx[c] + dyd_dy * dy[c]);
        }
    }
    (uv, ji, jp)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Intrinsics {
        Intrinsics {
            fx: 532.8,
            fy: 532.9,
            cx: 342.5,
            cy: 233.9,
            dist: [-0.28, 0.029, 0.0012, -0.00014, 0.15],
        }
    }

    #[test]
    fn undistorted_projection_is_pinhole() {
        let k = Intrinsics {
            dist: [0.0; 5],
            ..sample()
        };
        let uv = k.project(DVec3::new(0.1, -0.2, 2.0));
        assert!((uv[0] - (532.8 * 0.05 + 342.5)).abs() < 1e-12);
        assert!((uv[1] - (532.9 * -0.1 + 233.9)).abs() < 1e-12);
    }

    #[test]
    fn jacobians_match_central_differences() {
        let k = sample();
        let p = DVec3::new(0.3, -0.25, 1.7);
        let (_, ji, jp) = project_jac(&k, p, true);
        let params = k.to_params();
        for i in 0..9 {
            let h = 1e-6 * params[i].abs().max(1e-3);
            let mut a = params;
            let mut b = params;
            a[i] += h;
            b[i] -= h;
            let ua = Intrinsics::from_params(&a).project(p);
            let ub = Intrinsics::from_params(&b).project(p);
            for r in 0..2 {
                let num = (ua[r] - ub[r]) / (2.0 * h);
                assert!(
                    (num - ji[r][i]).abs() < 1e-5 * (1.0 + num.abs()),
                    "intrinsic {i} row {r}: {num} vs {}",
                    ji[r][i]
                );
            }
        }
        for c in 0..3 {
            let h = 1e-7;
            let mut e = DVec3::ZERO;
            e[c] = h;
            let ua = k.project(p + e);
            let ub = k.project(p - e);
            for r in 0..2 {
                let num = (ua[r] - ub[r]) / (2.0 * h);
                assert!(
                    (num - jp[r][c]).abs() < 1e-5 * (1.0 + num.abs()),
                    "point {c} row {r}: {num} vs {}",
                    jp[r][c]
                );
            }
        }
    }
}
