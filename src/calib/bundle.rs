//! Levenberg–Marquardt bundle adjustment over cameras' intrinsics and extrinsics and the
//! board poses, with analytic Jacobians.
//!
//! # Why hand-written
//!
//! The problem is small and structured: each residual pair depends on one camera's 9
//! intrinsics, that camera's 6 pose parameters and one board pose (21 of a few hundred
//! parameters). `levenberg-marquardt` 0.15 and `argmin` 0.11 want a dense Jacobian (or a
//! generic-array problem type) and bring their own nalgebra/ndarray version trees; `tiny-solver`
//! pulls in a sparse-matrix stack (faer) that costs more build time than this whole crate. Here
//! the normal equations `JᵀJ` are accumulated block by block straight from the 2x21 local
//! Jacobians (no Jacobian matrix is ever stored) and solved densely with nalgebra's Cholesky:
//! for 13 views that is an 87x87 system, a few microseconds, and a set of 3 cameras with 40 shots is
//! still only ~270 parameters. The same accumulation gives `(JᵀJ)⁻¹` for the standard deviations.
//!
//! Poses are updated on the manifold by left perturbation: `x ↦ exp(δω) x + δv`, so the
//! Jacobians are `−[x]×` and `I` and there is no rotation-vector singularity.

use crate::model::{Intrinsics, N_INTRINSICS, project_jac};
use glam::{DMat3, DQuat, DVec3};
use jawkit_geometry::Pose;
use nalgebra::{DMatrix, DVector};

/// One camera's view of one board placement (shot).
#[derive(Clone, Debug)]
pub struct Observation {
    /// Camera index.
    pub cam: usize,
    /// Board placement (shot) index.
    pub board: usize,
    /// Detected corners, in the order of the object points.
    pub pts: Vec<[f64; 2]>,
}

/// Everything the solver changes.
#[derive(Clone, Debug)]
pub struct State {
    /// Per camera.
    pub intr: Vec<Intrinsics>,
    /// `T_cam_from_world` per camera; camera 0 is held at the identity.
    pub cam_pose: Vec<Pose>,
    /// `T_world_from_board` per shot.
    pub board: Vec<Pose>,
}

/// What the solver reports.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Residual sum of squares, px².
    pub rss: f64,
    /// Number of residual pairs (points).
    pub n_points: usize,
    /// Iterations run.
    pub iterations: usize,
    /// Standard deviation of each camera's 9 intrinsics.
    pub intr_std: Vec<[f64; N_INTRINSICS]>,
    /// Standard deviation of each camera's pose (ω then v; camera 0 is zero).
    pub cam_std: Vec<[f64; 6]>,
}

struct Layout {
    n_cams: usize,
    /// Per intrinsic parameter (fx, fy, cx, cy, k1, k2, p1, p2, k3): held fixed in every camera.
    fixed: [bool; N_INTRINSICS],
}

impl Layout {
    fn intr(&self, c: usize) -> usize {
        c * N_INTRINSICS
    }
    fn cam(&self, c: usize) -> usize {
        self.n_cams * N_INTRINSICS + 6 * (c - 1)
    }
    fn board(&self, s: usize) -> usize {
        self.n_cams * N_INTRINSICS + 6 * (self.n_cams - 1) + 6 * s
    }
    fn len(&self, n_boards: usize) -> usize {
        self.board(n_boards)
    }
    fn is_free(&self, i: usize) -> bool {
        i >= self.n_cams * N_INTRINSICS || !self.fixed[i % N_INTRINSICS]
    }
}

fn skew_neg(x: DVec3) -> DMat3 {
    // −[x]× : δ ↦ δ × x
    DMat3::from_cols(
        DVec3::new(0.0, -x.z, x.y),
        DVec3::new(x.z, 0.0, -x.x),
        DVec3::new(-x.y, x.x, 0.0),
    )
}

/// Residuals of every observation (predicted − measured), in observation then point order.
pub fn residuals(object: &[DVec3], obs: &[Observation], st: &State) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    for o in obs {
        for (xb, m) in object.iter().zip(&o.pts) {
            let xc = st.cam_pose[o.cam].transform_point(st.board[o.board].transform_point(*xb));
            let uv = st.intr[o.cam].project(xc);
            out.push([uv[0] - m[0], uv[1] - m[1]]);
        }
    }
    out
}

/// Accumulates `JᵀJ`, `Jᵀr` and the RSS.
fn linearize(
    object: &[DVec3],
    obs: &[Observation],
    st: &State,
    lay: &Layout,
) -> (DMatrix<f64>, DVector<f64>, f64) {
    let n = lay.len(st.board.len());
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut g = DVector::<f64>::zeros(n);
    let mut rss = 0.0;
    let mut idx = [0usize; 21];
    let mut jac = [[0.0f64; 21]; 2];
    for o in obs {
        let cp = st.cam_pose[o.cam];
        let rc = cp.rotation_matrix();
        let bp = st.board[o.board];
        let k = &st.intr[o.cam];
        let mut m = 0usize;
        let i0 = lay.intr(o.cam);
        for i in 0..N_INTRINSICS {
            idx[m + i] = i0 + i;
        }
        m += N_INTRINSICS;
        let cam_off = if o.cam > 0 {
            let c0 = lay.cam(o.cam);
            for i in 0..6 {
                idx[m + i] = c0 + i;
            }
            m += 6;
            Some(N_INTRINSICS)
        } else {
            None
        };
        let b0 = lay.board(o.board);
        let board_off = m;
        for i in 0..6 {
            idx[m + i] = b0 + i;
        }
        m += 6;
        let mut la = [[0.0f64; 21]; 21];
        let mut lg = [0.0f64; 21];
        for (xb, meas) in object.iter().zip(&o.pts) {
            let xw = bp.transform_point(*xb);
            let xc = cp.transform_point(xw);
            let (uv, ji, jp) = project_jac(k, xc, true);
            let r = [uv[0] - meas[0], uv[1] - meas[1]];
            rss += r[0] * r[0] + r[1] * r[1];
            // d xc / d camera (ω, v) and d xc / d board (ω, v).
            let dcw = skew_neg(xc);
            let dbw = rc * skew_neg(xw);
            for row in 0..2 {
                jac[row][..N_INTRINSICS].copy_from_slice(&ji[row]);
                let jpv = DVec3::new(jp[row][0], jp[row][1], jp[row][2]);
                if let Some(off) = cam_off {
                    let w = dcw.transpose() * jpv;
                    jac[row][off..off + 3].copy_from_slice(&[w.x, w.y, w.z]);
                    jac[row][off + 3..off + 6].copy_from_slice(&jp[row]);
                }
                let w = dbw.transpose() * jpv;
                let v = rc.transpose() * jpv;
                jac[row][board_off..board_off + 3].copy_from_slice(&[w.x, w.y, w.z]);
                jac[row][board_off + 3..board_off + 6].copy_from_slice(&[v.x, v.y, v.z]);
            }
            // Accumulate into the observation's local block; scattered once per observation.
            for p in 0..m {
                let (jp0, jp1) = (jac[0][p], jac[1][p]);
                lg[p] += jp0 * r[0] + jp1 * r[1];
                for q in p..m {
                    la[p][q] += jp0 * jac[0][q] + jp1 * jac[1][q];
                }
            }
        }
        for p in 0..m {
            g[idx[p]] += lg[p];
            for q in p..m {
                a[(idx[p], idx[q])] += la[p][q];
            }
        }
    }
    // Mirror the upper triangle (within a block pairs are accumulated for q ≥ p only, and the
    // index order is increasing inside every observation).
    for p in 0..n {
        for q in 0..p {
            a[(p, q)] = a[(q, p)];
        }
    }
    (a, g, rss)
}

fn rss_of(object: &[DVec3], obs: &[Observation], st: &State) -> f64 {
    residuals(object, obs, st)
        .iter()
        .map(|r| r[0] * r[0] + r[1] * r[1])
        .sum()
}

fn perturb(p: &Pose, d: &[f64]) -> Pose {
    let q = DQuat::from_scaled_axis(DVec3::new(d[0], d[1], d[2]));
    Pose {
        rotation: (q * p.rotation).normalize(),
        translation: q * p.translation + DVec3::new(d[3], d[4], d[5]),
    }
}

fn apply(st: &State, delta: &DVector<f64>, lay: &Layout) -> State {
    let mut s = st.clone();
    for (c, k) in s.intr.iter_mut().enumerate() {
        let mut p = k.to_params();
        for (i, v) in p.iter_mut().enumerate() {
            if !lay.fixed[i] {
                *v += delta[lay.intr(c) + i];
            }
        }
        *k = Intrinsics::from_params(&p);
    }
    for c in 1..s.cam_pose.len() {
        let o = lay.cam(c);
        s.cam_pose[c] = perturb(&s.cam_pose[c], &delta.as_slice()[o..o + 6]);
    }
    for b in 0..s.board.len() {
        let o = lay.board(b);
        s.board[b] = perturb(&s.board[b], &delta.as_slice()[o..o + 6]);
    }
    s
}

/// Minimises the reprojection error over `st` (in place). With `fix_intrinsics` only poses move.
pub fn solve(
    object: &[DVec3],
    obs: &[Observation],
    st: &mut State,
    fix_intrinsics: bool,
    max_iters: usize,
) -> Solution {
    solve_masked(object, obs, st, [fix_intrinsics; N_INTRINSICS], max_iters)
}

/// [`solve`] with a choice of intrinsics held fixed: `fixed[i]` holds parameter `i`
/// (fx, fy, cx, cy, k1, k2, p1, p2, k3) of every camera at its value in `st`.
pub fn solve_masked(
    object: &[DVec3],
    obs: &[Observation],
    st: &mut State,
    fixed: [bool; N_INTRINSICS],
    max_iters: usize,
) -> Solution {
    let lay = Layout {
        n_cams: st.intr.len(),
        fixed,
    };
    let n = lay.len(st.board.len());
    let free: Vec<bool> = (0..n).map(|i| lay.is_free(i)).collect();
    let mut lambda = 1e-3;
    let (mut a, mut g, mut rss) = linearize(object, obs, st, &lay);
    let mut iterations = 0;
    while iterations < max_iters {
        iterations += 1;
        let mut m = a.clone();
        let mut rhs = -g.clone();
        for i in 0..n {
            if free[i] {
                m[(i, i)] += lambda * a[(i, i)].max(1e-12);
            } else {
                m.row_mut(i).fill(0.0);
                m.column_mut(i).fill(0.0);
                m[(i, i)] = 1.0;
                rhs[i] = 0.0;
            }
        }
        let Some(ch) = m.cholesky() else {
            lambda *= 10.0;
            continue;
        };
        let delta = ch.solve(&rhs);
        let cand = apply(st, &delta, &lay);
        let new_rss = rss_of(object, obs, &cand);
        if new_rss.is_finite() && new_rss < rss {
            let gain = (rss - new_rss) / rss.max(1e-300);
            *st = cand;
            (a, g, rss) = linearize(object, obs, st, &lay);
            lambda = (lambda * 0.1).max(1e-12);
            if gain < 1e-12 || delta.amax() < 1e-12 {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    // Covariance of the free parameters: σ² (JᵀJ)⁻¹ with σ² = RSS / (2N − p).
    let n_points: usize = obs.iter().map(|o| o.pts.len()).sum();
    let n_free = free.iter().filter(|&&f| f).count();
    let dof = (2 * n_points).saturating_sub(n_free).max(1);
    let s2 = rss / dof as f64;
    let mut m = a.clone();
    for i in 0..n {
        if !free[i] {
            m.row_mut(i).fill(0.0);
            m.column_mut(i).fill(0.0);
            m[(i, i)] = 1.0;
        }
    }
    let inv = m
        .clone()
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN));
    let sd = |i: usize| {
        if free[i] {
            (s2 * inv[(i, i)]).sqrt()
        } else {
            0.0
        }
    };
    let intr_std = (0..lay.n_cams)
        .map(|c| std::array::from_fn(|i| sd(lay.intr(c) + i)))
        .collect();
    let cam_std = (0..lay.n_cams)
        .map(|c| {
            if c == 0 {
                [0.0; 6]
            } else {
                std::array::from_fn(|i| sd(lay.cam(c) + i))
            }
        })
        .collect();
    Solution {
        rss,
        n_points,
        iterations,
        intr_std,
        cam_std,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic pair of cameras: the solver must recover it from perturbed starts, and the
    /// analytic normal equations must match finite differences of the RSS.
    fn camera_pair() -> (Vec<DVec3>, Vec<Observation>, State) {
        let object: Vec<DVec3> = (0..6)
            .flat_map(|j| (0..9).map(move |i| DVec3::new(i as f64 * 20.0, j as f64 * 20.0, 0.0)))
            .collect();
        let k0 = Intrinsics {
            fx: 800.0,
            fy: 805.0,
            cx: 320.0,
            cy: 240.0,
            dist: [-0.2, 0.05, 0.001, -0.0005, 0.0],
        };
        let k1 = Intrinsics {
            fx: 780.0,
            fy: 779.0,
            cx: 330.0,
            cy: 250.0,
            dist: [-0.1, 0.02, 0.0, 0.0, 0.0],
        };
        let cam1 = Pose::new(DQuat::from_rotation_y(0.2), DVec3::new(-60.0, 2.0, 5.0));
        let board: Vec<Pose> = (0..6)
            .map(|s| {
                let a = s as f64;
                Pose::new(
                    DQuat::from_euler(
                        glam::EulerRot::XYZ,
                        0.3 * (a * 1.3).sin(),
                        0.35 * (a * 0.7).cos(),
                        0.2 * a,
                    ),
                    DVec3::new(-80.0 + 5.0 * a, -50.0, 450.0 + 20.0 * a),
                )
            })
            .collect();
        let st = State {
            intr: vec![k0, k1],
            cam_pose: vec![Pose::IDENTITY, cam1],
            board,
        };
        let mut obs = Vec::new();
        for c in 0..2 {
            for s in 0..6 {
                let pts = object
                    .iter()
                    .map(|x| {
                        st.intr[c].project(
                            st.cam_pose[c].transform_point(st.board[s].transform_point(*x)),
                        )
                    })
                    .collect();
                obs.push(Observation {
                    cam: c,
                    board: s,
                    pts,
                });
            }
        }
        (object, obs, st)
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let (object, obs, mut st) = camera_pair();
        st.intr[0].fx += 3.0;
        st.intr[1].dist[0] += 0.01;
        st.board[2].translation.x += 1.0;
        let lay = Layout {
            n_cams: 2,
            fixed: [false; N_INTRINSICS],
        };
        let (_, g, rss) = linearize(&object, &obs, &st, &lay);
        assert!((rss - rss_of(&object, &obs, &st)).abs() < 1e-9 * rss);
        let n = lay.len(st.board.len());
        for i in [
            0,
            4,
            9,
            13,
            18,
            21,
            23,
            lay.board(2),
            lay.board(2) + 4,
            n - 1,
        ] {
            let h = 1e-6;
            let mut d = DVector::zeros(n);
            d[i] = h;
            let up = rss_of(&object, &obs, &apply(&st, &d, &lay));
            d[i] = -h;
            let dn = rss_of(&object, &obs, &apply(&st, &d, &lay));
            let num = (up - dn) / (2.0 * h) / 2.0; // d(½·RSS) = Jᵀr
            assert!(
                (num - g[i]).abs() < 1e-4 * (1.0 + num.abs()),
                "param {i}: {num} vs {}",
                g[i]
            );
        }
    }

    #[test]
    fn recovers_a_camera_pair_from_a_perturbed_start() {
        let (object, obs, truth) = camera_pair();
        let mut st = truth.clone();
        st.intr[0] = Intrinsics {
            fx: 780.0,
            fy: 780.0,
            cx: 330.0,
            cy: 230.0,
            dist: [0.0; 5],
        };
        st.intr[1] = Intrinsics {
            fx: 800.0,
            fy: 800.0,
            cx: 320.0,
            cy: 240.0,
            dist: [0.0; 5],
        };
        st.cam_pose[1] = perturb(&st.cam_pose[1], &[0.02, -0.01, 0.01, 3.0, -2.0, 4.0]);
        for b in st.board.iter_mut() {
            *b = perturb(b, &[0.01, 0.02, -0.01, 2.0, 1.0, -5.0]);
        }
        let sol = solve(&object, &obs, &mut st, false, 200);
        assert!(sol.rss < 1e-12, "rss {}", sol.rss);
        for c in 0..2 {
            let (a, b) = (st.intr[c].to_params(), truth.intr[c].to_params());
            for i in 0..9 {
                assert!(
                    (a[i] - b[i]).abs() < 1e-6 * (1.0 + b[i].abs()),
                    "cam {c} param {i}: {} vs {}",
                    a[i],
                    b[i]
                );
            }
        }
        assert!((st.cam_pose[1].translation - truth.cam_pose[1].translation).length() < 1e-6);
        assert!(
            st.cam_pose[1]
                .rotation
                .angle_between(truth.cam_pose[1].rotation)
                < 1e-9
        );
    }

    #[test]
    fn masked_parameters_stay_and_the_rest_converge() {
        let (object, obs, truth) = camera_pair();
        let mut st = truth.clone();
        st.intr[0].fx += 4.0;
        st.intr[1].dist[0] += 0.01;
        st.board[1].translation.y += 0.5;
        // cx, cy of every camera held (at the truth): the others come back.
        let fixed = [false, false, true, true, false, false, false, false, false];
        let sol = solve_masked(&object, &obs, &mut st, fixed, 100);
        assert!(sol.rss < 1e-12, "rss {}", sol.rss);
        for c in 0..2 {
            assert_eq!(
                (st.intr[c].cx, st.intr[c].cy),
                (truth.intr[c].cx, truth.intr[c].cy)
            );
            assert_eq!((sol.intr_std[c][2], sol.intr_std[c][3]), (0.0, 0.0));
        }
        assert!((st.intr[0].fx - truth.intr[0].fx).abs() < 1e-6);
        assert!((st.intr[1].dist[0] - truth.intr[1].dist[0]).abs() < 1e-9);
    }
}
