//! Single-camera calibration: Zhang's closed-form start, then Levenberg–Marquardt over the
//! intrinsics, OpenCV's five distortion terms and every view's board pose.
//!
//! Zhang (2000) solves `hᵢᵀ B hⱼ` constraints for `B = K⁻ᵀK⁻¹`; here with zero skew imposed
//! (`B₁₂ = 0`, OpenCV's model has no skew), which needs only 3 views and is better conditioned.
//! Image coordinates are normalised before the homographies are estimated (Hartley), and the
//! view poses come from decomposing each homography with `K`.

use crate::bundle::{Observation, Solution, State, solve};
use crate::model::Intrinsics;
use glam::{DMat3, DVec3};
use jawkit_geometry::Pose;
use nalgebra::{DMatrix, Matrix3, SMatrix, Vector3};

/// A 3x3 homography mapping board (X, Y, 1) to image (u, v, 1), up to scale.
pub(crate) type Homography = Matrix3<f64>;

/// Direct linear transform with Hartley normalisation of both point sets.
pub(crate) fn homography(board: &[[f64; 2]], image: &[[f64; 2]]) -> Option<Homography> {
    if board.len() < 4 || board.len() != image.len() {
        return None;
    }
    let norm = |p: &[[f64; 2]]| {
        let n = p.len() as f64;
        let (mx, my) = (
            p.iter().map(|q| q[0]).sum::<f64>() / n,
            p.iter().map(|q| q[1]).sum::<f64>() / n,
        );
        let d = p
            .iter()
            .map(|q| ((q[0] - mx).powi(2) + (q[1] - my).powi(2)).sqrt())
            .sum::<f64>()
            / n;
        let s = if d > 0.0 {
            std::f64::consts::SQRT_2 / d
        } else {
            1.0
        };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let (tb, ti) = (norm(board), norm(image));
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (b, i) in board.iter().zip(image) {
        let pb = tb * Vector3::new(b[0], b[1], 1.0);
        let pi = ti * Vector3::new(i[0], i[1], 1.0);
        let (x, y, u, v) = (pb[0], pb[1], pi[0], pi[1]);
        let r1 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r2 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for p in 0..9 {
            for q in 0..9 {
                ata[(p, q)] += r1[p] * r1[q] + r2[p] * r2[q];
            }
        }
    }
    let eig = ata.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let h = eig.eigenvectors.column(k);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = ti.try_inverse()? * hn * tb;
    let s = hm[(2, 2)];
    if !s.is_finite() || s.abs() < 1e-300 {
        return Some(hm / hm.norm());
    }
    Some(hm / s)
}

/// Zhang's closed form with zero skew: the camera matrix from three or more homographies.
/// `None` when the constraints are degenerate (e.g. all views parallel).
pub(crate) fn zhang(hs: &[Homography]) -> Option<Intrinsics> {
    if hs.len() < 3 {
        return None;
    }
    // b = (B11, B22, B13, B23, B33).
    let v = |h: &Homography, i: usize, j: usize| {
        let (hi, hj) = (h.column(i), h.column(j));
        [
            hi[0] * hj[0],
            hi[1] * hj[1],
            hi[2] * hj[0] + hi[0] * hj[2],
            hi[2] * hj[1] + hi[1] * hj[2],
            hi[2] * hj[2],
        ]
    };
    let mut rows: Vec<[f64; 5]> = Vec::new();
    for h in hs {
        let h = h / h.norm();
        rows.push(v(&h, 0, 1));
        let (a, b) = (v(&h, 0, 0), v(&h, 1, 1));
        rows.push(std::array::from_fn(|k| a[k] - b[k]));
    }
    let m = DMatrix::from_fn(rows.len(), 5, |r, c| rows[r][c]);
    let ata = m.transpose() * &m;
    let eig = ata.symmetric_eigen();
    let b = eig
        .eigenvectors
        .column(eig.eigenvalues.imin())
        .clone_owned();
    let (mut b11, mut b22, mut b13, mut b23, mut b33) = (b[0], b[1], b[2], b[3], b[4]);
    if b11 < 0.0 {
        (b11, b22, b13, b23, b33) = (-b11, -b22, -b13, -b23, -b33);
    }
    let v0 = -b23 / b22;
    let lambda = b33 - (b13 * b13 + v0 * (-b11 * b23)) / b11;
    let fx = (lambda / b11).sqrt();
    let fy = (lambda / b22).sqrt();
    let u0 = -b13 / b11;
    let k = Intrinsics {
        fx,
        fy,
        cx: u0,
        cy: v0,
        dist: [0.0; 5],
    };
    (fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0 && u0.is_finite() && v0.is_finite())
        .then_some(k)
}

/// OpenCV's fallback start (`initIntrinsicParams2D`): principal point at the image centre,
/// focal lengths from the vanishing points of every homography.
pub(crate) fn centred_start(hs: &[Homography], width: u32, height: u32) -> Option<Intrinsics> {
    let (cx, cy) = ((width as f64 - 1.0) * 0.5, (height as f64 - 1.0) * 0.5);
    let t = Matrix3::new(1.0, 0.0, -cx, 0.0, 1.0, -cy, 0.0, 0.0, 1.0);
    let mut ata = nalgebra::Matrix2::<f64>::zeros();
    let mut atb = nalgebra::Vector2::<f64>::zeros();
    for h in hs {
        let h = t * h;
        let (h1, h2) = (h.column(0).clone_owned(), h.column(1).clone_owned());
        // Orthogonal and equal-length columns of K⁻¹ h: two equations in (1/fx², 1/fy²).
        let d = (h1 + h2) * 0.5f64.sqrt();
        let e = (h1 - h2) * 0.5f64.sqrt();
        let n1 = h1.norm().max(1e-300);
        let n2 = h2.norm().max(1e-300);
        let rows = [
            (
                [h1[0] * h2[0] / (n1 * n2), h1[1] * h2[1] / (n1 * n2)],
                -h1[2] * h2[2] / (n1 * n2),
            ),
            (
                [d[0] * e[0] / (n1 * n2), d[1] * e[1] / (n1 * n2)],
                -d[2] * e[2] / (n1 * n2),
            ),
        ];
        for (a, b) in rows {
            for p in 0..2 {
                atb[p] += a[p] * b;
                for q in 0..2 {
                    ata[(p, q)] += a[p] * a[q];
                }
            }
        }
    }
    let f = ata.try_inverse()? * atb;
    let (fx, fy) = ((1.0 / f[0]).sqrt(), (1.0 / f[1]).sqrt());
    (fx.is_finite() && fy.is_finite()).then_some(Intrinsics {
        fx,
        fy,
        cx,
        cy,
        dist: [0.0; 5],
    })
}

/// The board pose `T_cam_from_board` from a homography and the camera matrix.
pub(crate) fn pose_from_homography(h: &Homography, k: &Intrinsics) -> Pose {
    let kinv = Matrix3::new(
        1.0 / k.fx,
        0.0,
        -k.cx / k.fx,
        0.0,
        1.0 / k.fy,
        -k.cy / k.fy,
        0.0,
        0.0,
        1.0,
    );
    let m = kinv * h;
    let mut s = 1.0 / m.column(0).norm();
    if (m[(2, 2)] * s) < 0.0 {
        s = -s; // the board is in front of the camera
    }
    let r1 = m.column(0) * s;
    let r2 = m.column(1) * s;
    let r3 = r1.cross(&r2);
    let t = m.column(2) * s;
    let r = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = r.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut rr = u * vt;
    if rr.determinant() < 0.0 {
        rr = -rr;
    }
    let g = DMat3::from_cols_array(&[
        rr[(0, 0)],
        rr[(1, 0)],
        rr[(2, 0)],
        rr[(0, 1)],
        rr[(1, 1)],
        rr[(2, 1)],
        rr[(0, 2)],
        rr[(1, 2)],
        rr[(2, 2)],
    ]);
    Pose::from_rotation_matrix(g, DVec3::new(t[0], t[1], t[2]))
}

/// The result of calibrating one camera from its views.
#[derive(Clone, Debug)]
pub(crate) struct Single {
    pub intr: Intrinsics,
    /// `T_cam_from_board` per view.
    pub poses: Vec<Pose>,
    pub solution: Solution,
    pub per_view_rms: Vec<f64>,
}

/// Calibrates one camera from corner sets (`views[i]` ordered like `object`).
pub(crate) fn calibrate_single(
    object: &[DVec3],
    views: &[Vec<[f64; 2]>],
    width: u32,
    height: u32,
) -> Option<Single> {
    let board2: Vec<[f64; 2]> = object.iter().map(|p| [p.x, p.y]).collect();
    let hs: Vec<Homography> = views
        .iter()
        .map(|v| homography(&board2, v))
        .collect::<Option<_>>()?;
    let start = zhang(&hs)
        .filter(|k| {
            // A closed form far off (principal point outside the image) is worse than OpenCV's start.
            k.cx > 0.0
                && k.cy > 0.0
                && k.cx < width as f64
                && k.cy < height as f64
                && (k.fx / k.fy - 1.0).abs() < 0.5
        })
        .or_else(|| centred_start(&hs, width, height))?;
    let poses: Vec<Pose> = hs.iter().map(|h| pose_from_homography(h, &start)).collect();
    let obs: Vec<Observation> = views
        .iter()
        .enumerate()
        .map(|(i, v)| Observation {
            cam: 0,
            board: i,
            pts: v.clone(),
        })
        .collect();
    let mut st = State {
        intr: vec![start],
        cam_pose: vec![Pose::IDENTITY],
        board: poses,
    };
    // Poses first with the start intrinsics, then everything.
    solve(object, &obs, &mut st, true, 20);
    let solution = solve(object, &obs, &mut st, false, 200);
    let per_view_rms = per_view_rms(object, &obs, &st);
    Some(Single {
        intr: st.intr[0],
        poses: st.board,
        solution,
        per_view_rms,
    })
}

/// RMS reprojection error of each observation, px.
pub(crate) fn per_view_rms(object: &[DVec3], obs: &[Observation], st: &State) -> Vec<f64> {
    let res = crate::bundle::residuals(object, obs, st);
    let mut out = Vec::with_capacity(obs.len());
    let mut at = 0;
    for o in obs {
        let n = o.pts.len();
        let s: f64 = res[at..at + n]
            .iter()
            .map(|r| r[0] * r[0] + r[1] * r[1])
            .sum();
        out.push((s / n as f64).sqrt());
        at += n;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    #[test]
    fn homography_maps_points_exactly() {
        let k = Intrinsics {
            fx: 600.0,
            fy: 610.0,
            cx: 320.0,
            cy: 240.0,
            dist: [0.0; 5],
        };
        let pose = Pose::new(
            DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.2, 0.1),
            DVec3::new(-3.0, -2.0, 12.0),
        );
        let board: Vec<[f64; 2]> = (0..20).map(|i| [(i % 5) as f64, (i / 5) as f64]).collect();
        let img: Vec<[f64; 2]> = board
            .iter()
            .map(|b| k.project(pose.transform_point(DVec3::new(b[0], b[1], 0.0))))
            .collect();
        let h = homography(&board, &img).unwrap();
        for (b, i) in board.iter().zip(&img) {
            let p = h * Vector3::new(b[0], b[1], 1.0);
            assert!((p[0] / p[2] - i[0]).abs() < 1e-8 && (p[1] / p[2] - i[1]).abs() < 1e-8);
        }
        let back = pose_from_homography(&h, &k);
        assert!((back.translation - pose.translation).length() < 1e-8);
        assert!(back.rotation.angle_between(pose.rotation) < 1e-9);
    }

    #[test]
    fn zhang_recovers_an_exact_camera() {
        let k = Intrinsics {
            fx: 700.0,
            fy: 690.0,
            cx: 330.0,
            cy: 250.0,
            dist: [0.0; 5],
        };
        let board: Vec<[f64; 2]> = (0..54).map(|i| [(i % 9) as f64, (i / 9) as f64]).collect();
        let hs: Vec<Homography> = (0..4)
            .map(|v| {
                let a = v as f64;
                let pose = Pose::new(
                    DQuat::from_euler(
                        glam::EulerRot::XYZ,
                        0.4 * (a - 1.5),
                        0.3 * (1.0 - a * 0.7),
                        0.2 * a,
                    ),
                    DVec3::new(-4.0, -3.0, 15.0 + a),
                );
                let img: Vec<[f64; 2]> = board
                    .iter()
                    .map(|b| k.project(pose.transform_point(DVec3::new(b[0], b[1], 0.0))))
                    .collect();
                homography(&board, &img).unwrap()
            })
            .collect();
        let z = zhang(&hs).unwrap();
        for (a, b) in [(z.fx, k.fx), (z.fy, k.fy), (z.cx, k.cx), (z.cy, k.cy)] {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        let c = centred_start(&hs, 661, 501).unwrap();
        assert!(
            (c.fx - k.fx).abs() < 0.05 * k.fx && (c.fy - k.fy).abs() < 0.05 * k.fy,
            "{c:?}"
        );
    }
}
