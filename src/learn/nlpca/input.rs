//! The map from the data's units to the network's scaled units: centre, multiply each column by
//! its factor (`scale`), then, optionally, by a d × d matrix M (the *input map*):
//!
//! scaled = M (scale ⊙ (x − mean)),   x = mean + (M⁻¹ y) ⊘ scale.
//!
//! Without M the squared error ½ ‖scaled(x̂) − scaled(x)‖² weighs every column on its own, as
//! Scholz's one factor (or per-column weights) does. With M it is the quadratic form
//! ½ δᵀ Mᵀ M δ of the (scaled) error δ, cross terms included: for an se(3) error and M the
//! Cholesky factor of the mandible vertices' second moments, the mean squared displacement of
//! the vertices (`jawkit_model::metric::displacement_map`).

use crate::LearnError;

/// The whole map: mean, per-column factor and optional input map.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Input {
    /// The mean subtracted from the data (length d).
    pub(super) mean: Vec<f64>,
    /// The factor of each column after centring (length d).
    pub(super) scale: Vec<f64>,
    /// The input map M applied after the factors, if any.
    pub(super) mix: Option<Mix>,
}

impl Input {
    /// M (scale ⊙ (x − mean)).
    pub(super) fn scaled(&self, x: &[f64]) -> Vec<f64> {
        let v: Vec<f64> = x
            .iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((x, m), s)| (x - m) * s)
            .collect();
        self.mix.as_ref().map_or(v.clone(), |m| m.apply(&v))
    }

    /// mean + (M⁻¹ y) ⊘ scale: the data point of the scaled `y`.
    pub(super) fn unscaled(&self, y: &[f64]) -> Vec<f64> {
        let v = self.mix.as_ref().map_or(y.to_vec(), |m| m.unapply(y));
        v.iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((y, m), s)| y / s + m)
            .collect()
    }

    /// M (scale ⊙ (x − y)): the difference of two data points in scaled units.
    pub(super) fn scaled_difference(&self, x: &[f64], y: &[f64]) -> Vec<f64> {
        let v: Vec<f64> = x
            .iter()
            .zip(y)
            .zip(&self.scale)
            .map(|((x, y), s)| (x - y) * s)
            .collect();
        self.mix.as_ref().map_or(v.clone(), |m| m.apply(&v))
    }

    /// ∂L/∂y of a loss L given ∂L/∂x = `u` at x = [`Input::unscaled`] (y):
    /// M⁻ᵀ (u ⊘ scale).
    pub(super) fn pull_back(&self, u: &[f64]) -> Vec<f64> {
        let v: Vec<f64> = u.iter().zip(&self.scale).map(|(u, s)| u / s).collect();
        self.mix
            .as_ref()
            .map_or(v.clone(), |m| mat_t_vec(&m.inverse, &v))
    }

    /// ∂(½ ‖r‖²)/∂x at r = [`Input::scaled_difference`] (x, y): scale ⊙ (Mᵀ r).
    pub(super) fn difference_gradient(&self, r: &[f64]) -> Vec<f64> {
        let v = self
            .mix
            .as_ref()
            .map_or(r.to_vec(), |m| mat_t_vec(&m.forward, r));
        v.iter().zip(&self.scale).map(|(v, s)| v * s).collect()
    }

    /// [`Input::scaled`] of every row.
    pub(super) fn rows<R: AsRef<[f64]>>(&self, data: &[R]) -> Vec<Vec<f64>> {
        data.iter().map(|r| self.scaled(r.as_ref())).collect()
    }
}

/// An input map M with its inverse, both d × d row-major.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Mix {
    /// M.
    pub(super) forward: Vec<f64>,
    /// M⁻¹.
    inverse: Vec<f64>,
}

impl Mix {
    /// M from its d × d row-major entries; refuses a wrong length, a non-finite entry or a
    /// singular matrix, naming `what`.
    pub(super) fn new(d: usize, forward: &[f64], what: &str) -> Result<Mix, LearnError> {
        if forward.len() != d * d {
            return Err(LearnError::WrongLength {
                what: format!("{what} (d × d = {d} × {d} entries, row-major)"),
                expected: d * d,
                found: forward.len(),
            });
        }
        if forward.iter().any(|v| !v.is_finite()) {
            return Err(LearnError::Degenerate(format!(
                "{what} has a non-finite entry: every entry must be finite"
            )));
        }
        let inverse = invert(d, forward).ok_or_else(|| {
            LearnError::Degenerate(format!("{what} is singular: it must be invertible"))
        })?;
        Ok(Mix {
            forward: forward.to_vec(),
            inverse,
        })
    }

    /// M v.
    pub(super) fn apply(&self, v: &[f64]) -> Vec<f64> {
        mat_vec(&self.forward, v)
    }

    /// M⁻¹ v.
    pub(super) fn unapply(&self, v: &[f64]) -> Vec<f64> {
        mat_vec(&self.inverse, v)
    }
}

/// `m v` for a square row-major `m`, each row summed in order.
pub(super) fn mat_vec(m: &[f64], v: &[f64]) -> Vec<f64> {
    m.chunks_exact(v.len())
        .map(|row| row.iter().zip(v).map(|(a, b)| a * b).sum())
        .collect()
}

/// The input map ([`super::NlpcaConfig::input_map`]) whose squared length is the quadratic form
/// of the symmetric d × d row-major `form` M: the upper-triangular R with Rᵀ R = M (the
/// transpose of nalgebra's Cholesky factor), so ‖R v‖² = vᵀ M v. None when M is not positive
/// definite.
pub fn map_of_form(d: usize, form: &[f64]) -> Option<Vec<f64>> {
    if form.len() != d * d {
        return None;
    }
    let m = nalgebra::DMatrix::from_row_slice(d, d, form);
    let l = m.cholesky()?.l();
    let r: Vec<f64> = (0..d * d).map(|t| l[(t % d, t / d)]).collect();
    r.iter().all(|v| v.is_finite()).then_some(r)
}

/// `mᵀ v` for a square row-major `m`, in the order of `m`'s rows.
fn mat_t_vec(m: &[f64], v: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; v.len()];
    for (row, vi) in m.chunks_exact(v.len()).zip(v) {
        for (o, a) in out.iter_mut().zip(row) {
            *o += a * vi;
        }
    }
    out
}

/// The inverse of the d × d row-major `m` (nalgebra's LU decomposition with partial
/// pivoting); None when `m` is singular or its inverse is not finite.
pub(super) fn invert(d: usize, m: &[f64]) -> Option<Vec<f64>> {
    let inv = nalgebra::DMatrix::from_row_slice(d, d, m).try_inverse()?;
    let rows: Vec<f64> = (0..d * d).map(|i| inv[(i / d, i % d)]).collect();
    rows.iter().all(|v| v.is_finite()).then_some(rows)
}

/// The per-column factor of a training with input map `forward` on `data`: the data centred
/// by `mean` and mapped, one factor for every column so that the largest mapped column has a
/// standard deviation of 0.1 (n − 1 normalised); None when the mapped data have no spread.
pub(super) fn mapped_factor<R: AsRef<[f64]>>(data: &[R], mean: &[f64], mix: &Mix) -> Option<f64> {
    let d = mean.len();
    let mut var = vec![0.0; d];
    for row in data {
        let centred: Vec<f64> = row.as_ref().iter().zip(mean).map(|(x, m)| x - m).collect();
        for (v, z) in var.iter_mut().zip(mix.apply(&centred)) {
            *v += z * z;
        }
    }
    let n = data.len() as f64;
    let max_std = var
        .iter()
        .map(|v| (v / (n - 1.0)).sqrt())
        .fold(0.0, f64::max);
    (max_std > 0.0 && max_std.is_finite()).then(|| 0.1 / max_std)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seeded(d: usize, seed: u64) -> Vec<f64> {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..d * d)
            .map(|_| rng.random::<f64>() * 2.0 - 1.0)
            .collect()
    }

    #[test]
    fn the_map_of_a_form_is_its_upper_cholesky_factor() {
        // M = Aᵀ A + I for a seeded A is positive definite; R is upper triangular and Rᵀ R = M.
        let d = 5;
        let a = seeded(d, 11);
        let m: Vec<f64> = (0..d * d)
            .map(|t| {
                let (i, j) = (t / d, t % d);
                (0..d).map(|r| a[r * d + i] * a[r * d + j]).sum::<f64>()
                    + if i == j { 1.0 } else { 0.0 }
            })
            .collect();
        let r = map_of_form(d, &m).expect("positive definite");
        for i in 0..d {
            for j in 0..d {
                if i > j {
                    assert_eq!(r[i * d + j], 0.0);
                }
                let rtr: f64 = (0..d).map(|t| r[t * d + i] * r[t * d + j]).sum();
                assert!((rtr - m[i * d + j]).abs() < 1e-12, "({i},{j}): {rtr}");
            }
        }
        assert!(
            map_of_form(2, &[1.0, 2.0, 2.0, 1.0]).is_none(),
            "indefinite"
        );
        assert!(map_of_form(2, &[1.0, 0.0, 0.0]).is_none(), "wrong length");
    }

    #[test]
    fn inverse_times_matrix_is_the_identity() {
        for (d, seed) in [(1, 1), (3, 2), (6, 3), (6, 4)] {
            let m = seeded(d, seed);
            let inv = invert(d, &m).expect("a random matrix is invertible");
            for i in 0..d {
                for j in 0..d {
                    let p: f64 = (0..d).map(|t| m[i * d + t] * inv[t * d + j]).sum();
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((p - want).abs() < 1e-10, "d {d}: ({i},{j}) = {p}");
                }
            }
        }
    }

    #[test]
    fn a_singular_matrix_is_refused_by_name() {
        assert!(invert(2, &[1.0, 2.0, 2.0, 4.0]).is_none());
        assert!(invert(2, &[0.0; 4]).is_none());
        let e = Mix::new(2, &[1.0, 2.0, 2.0, 4.0], "the test map").unwrap_err();
        assert!(e.to_string().contains("the test map is singular"), "{e}");
        let e = Mix::new(2, &[1.0, 0.0, 0.0], "the test map").unwrap_err();
        assert!(e.to_string().contains("the test map"), "{e}");
        let e = Mix::new(1, &[f64::NAN], "the test map").unwrap_err();
        assert!(e.to_string().contains("non-finite"), "{e}");
    }

    #[test]
    fn apply_then_unapply_is_the_identity_and_the_factor_gives_std_0_1() {
        let mix = Mix::new(3, &seeded(3, 9), "m").unwrap();
        let v = [0.3, -1.2, 2.5];
        let back = mix.unapply(&mix.apply(&v));
        for (a, b) in v.iter().zip(&back) {
            assert!((a - b).abs() < 1e-12);
        }
        let data: Vec<Vec<f64>> = (0..50)
            .map(|i| {
                let t = i as f64 * 0.3;
                vec![t.sin(), t.cos() * 2.0, 0.1 * t]
            })
            .collect();
        let mean: Vec<f64> = (0..3)
            .map(|j| data.iter().map(|r| r[j]).sum::<f64>() / 50.0)
            .collect();
        let f = mapped_factor(&data, &mean, &mix).unwrap();
        let stds: Vec<f64> = (0..3)
            .map(|j| {
                let s: f64 = data
                    .iter()
                    .map(|r| {
                        let c: Vec<f64> = r.iter().zip(&mean).map(|(x, m)| x - m).collect();
                        (f * mix.apply(&c)[j]).powi(2)
                    })
                    .sum();
                (s / 49.0).sqrt()
            })
            .collect();
        let max = stds.iter().fold(0.0f64, |a, b| a.max(*b));
        assert!((max - 0.1).abs() < 1e-12, "{stds:?}");
    }
}
