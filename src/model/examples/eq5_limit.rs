//! How low can a model of Eq. 5's form go on a generated actor's true poses (issue 13)? Eq. 5
//! is additive: x ≈ o + f1(d1) + f2(d2) + f3(d3), one curve per rig parameter. This example
//! fits that form with each f_j as free as it can be (a Chebyshev polynomial of degree `deg`
//! with a 6-D coefficient per term, fitted by linear least squares), first in the actor's own
//! controls (opening, lateral, protrusion), then with every pose's three codes free as well
//! (alternating: the curves by least squares, then each pose's codes by Gauss–Newton under the
//! mandible displacement metric, `rounds` times). The free-code figure is a floor for any
//! Eq. 5 rig whatever its encoders and part networks: below it only a non-additive model
//! goes. For comparison it prints PCA-3 and a non-additive polynomial (all terms of total
//! degree ≤ `deg`) in the same three codes. Errors are the mean over poses of the largest
//! mandible-vertex distance (mm), the pipeline's metric.
//!
//! With a file (`codes`: one pose a line, its se(3) vector and a rig's d1 d2 d3, whitespace
//! separated, e.g. `jawkit show log` pasted beside `jawkit show reduction --output params`),
//! those poses and codes are used instead of the generated ones: the fixed-code figure is then
//! the floor of Eq. 5 with that rig's encoders and every part's curve free.
//!
//! `cargo run --release -p jawkit-model --example eq5_limit -- [actor] [deg] [rounds] [codes]`
use glam::DVec3;
use jawkit_actor::{generate, preset};
use jawkit_geometry::se3;
use jawkit_learn::Pca;
use jawkit_model::Xi;
use jawkit_model::metric::{Stats, displacement_map, pose_errors};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// T_0..T_deg at u and their derivatives.
fn chebyshev(u: f64, deg: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut t, mut dt) = (vec![1.0, u], vec![0.0, 1.0]);
    for m in 1..deg {
        t.push(2.0 * u * t[m] - t[m - 1]);
        dt.push(2.0 * t[m] + 2.0 * u * dt[m] - dt[m - 1]);
    }
    t.truncate(deg + 1);
    dt.truncate(deg + 1);
    (t, dt)
}

/// The additive basis row of codes `d` (each in [−1, 1]): 1, then T_1..T_deg of each code.
fn additive_row(d: &[f64; 3], deg: usize) -> Vec<f64> {
    let mut row = vec![1.0];
    for dj in d {
        row.extend_from_slice(&chebyshev(*dj, deg).0[1..]);
    }
    row
}

/// The non-additive basis row: every product T_a(d1) T_b(d2) T_c(d3) with a + b + c ≤ deg.
fn full_row(d: &[f64; 3], deg: usize) -> Vec<f64> {
    let t: Vec<Vec<f64>> = d.iter().map(|u| chebyshev(*u, deg).0).collect();
    let mut row = Vec::new();
    for a in 0..=deg {
        for b in 0..=deg - a {
            for c in 0..=deg - a - b {
                row.push(t[0][a] * t[1][b] * t[2][c]);
            }
        }
    }
    row
}

/// Least squares coefficients W (basis × 6) of rows → poses, with a tiny ridge for conditioning.
fn fit(rows: &[Vec<f64>], xs: &[Xi]) -> DMatrix<f64> {
    let (n, p) = (rows.len(), rows[0].len());
    let a = DMatrix::from_fn(n, p, |i, j| rows[i][j]);
    let x = DMatrix::from_fn(n, 6, |i, j| xs[i][j]);
    let ata = a.transpose() * &a + DMatrix::identity(p, p) * 1e-10;
    ata.cholesky()
        .expect("positive definite")
        .solve(&(a.transpose() * x))
}

fn predict(row: &[f64], w: &DMatrix<f64>) -> Xi {
    std::array::from_fn(|j| (0..row.len()).map(|i| row[i] * w[(i, j)]).sum())
}

fn mean_mm(pts: &[DVec3], xs: &[Xi], rec: &[Xi]) -> f64 {
    Stats::of(&pose_errors(pts, xs, rec)).mean
}

/// Each control scaled to [−1, 1] over the poses.
fn scaled(c: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let lo: [f64; 3] = std::array::from_fn(|j| c.iter().map(|v| v[j]).fold(f64::MAX, f64::min));
    let hi: [f64; 3] = std::array::from_fn(|j| c.iter().map(|v| v[j]).fold(f64::MIN, f64::max));
    c.iter()
        .map(|v| std::array::from_fn(|j| 2.0 * (v[j] - lo[j]) / (hi[j] - lo[j]).max(1e-12) - 1.0))
        .collect()
}

/// ‖R (x − f(d))‖² and its Gauss–Newton step for one pose's codes under the additive curves.
fn residual(x: &Xi, d: &[f64; 3], w: &DMatrix<f64>, r: &[f64], deg: usize) -> (f64, [f64; 3]) {
    let y = predict(&additive_row(d, deg), w);
    let e: Vec<f64> = (0..6).map(|i| x[i] - y[i]).collect();
    let re: Vec<f64> = (0..6)
        .map(|i| (0..6).map(|k| r[i * 6 + k] * e[k]).sum())
        .collect();
    // J (6 × 3): ∂f/∂d_j = Σ_m W_{1 + j deg + m − 1} T_m'(d_j), mapped by R.
    let mut jac = [[0.0; 3]; 6];
    for (j, dj) in d.iter().enumerate() {
        let dt = chebyshev(*dj, deg).1;
        let col: Vec<f64> = (0..6)
            .map(|i| (1..=deg).map(|m| w[(1 + j * deg + m - 1, i)] * dt[m]).sum())
            .collect();
        for (i, row) in jac.iter_mut().enumerate() {
            row[j] = (0..6).map(|k| r[i * 6 + k] * col[k]).sum();
        }
    }
    let jtj = Matrix3::from_fn(|a, b| (0..6).map(|i| jac[i][a] * jac[i][b]).sum::<f64>());
    let jte = Vector3::from_fn(|a, _| (0..6).map(|i| jac[i][a] * re[i]).sum::<f64>());
    let step = (jtj + Matrix3::identity() * 1e-9)
        .try_inverse()
        .map_or(Vector3::zeros(), |m| m * jte);
    (re.iter().map(|v| v * v).sum(), [step[0], step[1], step[2]])
}

/// A few Gauss–Newton steps on one pose's codes (halving a step that does not lower the
/// residual; codes kept in [−1.05, 1.05], where the curves were fitted).
fn refit_codes(x: &Xi, d: &mut [f64; 3], w: &DMatrix<f64>, r: &[f64], deg: usize) {
    for _ in 0..8 {
        let (e0, step) = residual(x, d, w, r, deg);
        let mut s = 1.0;
        while s > 1e-3 {
            let t: [f64; 3] = std::array::from_fn(|j| (d[j] + s * step[j]).clamp(-1.05, 1.05));
            if residual(x, &t, w, r, deg).0 < e0 {
                *d = t;
                break;
            }
            s *= 0.5;
        }
    }
}

/// Poses and codes from a file of lines `x0 … x5 d1 d2 d3`.
fn read_codes(path: &str) -> anyhow::Result<(Vec<Xi>, Vec<[f64; 3]>)> {
    let text = std::fs::read_to_string(path)?;
    let mut out = (Vec::new(), Vec::new());
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| anyhow::anyhow!("{path} line {}: {e}", i + 1))?;
        anyhow::ensure!(v.len() == 9, "{path} line {}: 9 numbers needed", i + 1);
        out.0.push(std::array::from_fn(|j| v[j]));
        out.1.push([v[6], v[7], v[8]]);
    }
    Ok(out)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let actor = args.get(1).cloned().unwrap_or_else(|| "actor-a".into());
    let deg: usize = args.get(2).map_or(8, |s| s.parse().unwrap());
    let rounds: usize = args.get(3).map_or(30, |s| s.parse().unwrap());
    let t = generate(&preset(&actor)?, 833, 1)?;
    let pts = &t.mandible.positions;
    let (xs, codes, what) = match args.get(4) {
        None => (
            se3::log_many(&t.relative_poses()),
            t.controls
                .iter()
                .map(|c| [c.opening, c.lateral, c.protrusion])
                .collect::<Vec<_>>(),
            "true controls (opening, lateral, protrusion)",
        ),
        Some(path) => {
            let (xs, codes) = read_codes(path)?;
            (xs, codes, "the rig's codes (d1, d2, d3)")
        }
    };
    let r = displacement_map(pts).expect("mandible points");
    let pca = Pca::fit(&xs)?;
    let p3: Vec<Xi> = xs
        .iter()
        .map(|x| pca.reconstruct(x, 3).unwrap().try_into().unwrap())
        .collect();
    println!(
        "{actor}: {} poses; PCA-3 {:.3} mm",
        xs.len(),
        mean_mm(pts, &xs, &p3)
    );
    let mut d = scaled(&codes);
    let report = |name: &str, d: &[[f64; 3]]| {
        for (kind, row) in [
            (
                "additive (Eq. 5's form)",
                additive_row as fn(&[f64; 3], usize) -> Vec<f64>,
            ),
            ("non-additive", full_row),
        ] {
            let rows: Vec<Vec<f64>> = d.iter().map(|d| row(d, deg)).collect();
            let w = fit(&rows, &xs);
            let rec: Vec<Xi> = rows.iter().map(|row| predict(row, &w)).collect();
            println!(
                "  {name}, {kind}, degree {deg}: {:.3} mm",
                mean_mm(pts, &xs, &rec)
            );
        }
    };
    report(what, &d);
    for round in 1..=rounds {
        let rows: Vec<Vec<f64>> = d.iter().map(|d| additive_row(d, deg)).collect();
        let w = fit(&rows, &xs);
        for (x, d) in xs.iter().zip(d.iter_mut()) {
            refit_codes(x, d, &w, &r, deg);
        }
        if round % 5 == 0 || round == rounds {
            let rows: Vec<Vec<f64>> = d.iter().map(|d| additive_row(d, deg)).collect();
            let w = fit(&rows, &xs);
            let rec: Vec<Xi> = rows.iter().map(|row| predict(row, &w)).collect();
            println!(
                "  free codes, round {round}: additive {:.3} mm",
                mean_mm(pts, &xs, &rec)
            );
        }
    }
    report("free codes (final)", &d);
    Ok(())
}
