//! Linear principal component analysis (the paper's §3.2.1 baseline).
//!
//! The fit is the singular value decomposition of the centred data matrix `X - mean` (n × d),
//! which is more accurate than an eigen-decomposition of the covariance. Components are the right
//! singular vectors, sorted by decreasing singular value.
//!
//! # Normalisation of the singular values
//!
//! [`Pca::singular_values`] are the **raw** singular values σ_i of the centred n × d data matrix
//! (no division by n). [`Pca::explained_variance`] is σ_i² / (n − 1), the sample variance along
//! component i, so [`Pca::standard_deviations`] (σ_i / √(n − 1)) is the standard deviation of the
//! data along that axis, in the data's units. The paper lists 10.38, 0.73, 0.44, 0.34, 0.25, 0.07
//! without saying which of these it means; the report should give both.
//!
//! # Sign convention
//!
//! A singular vector is defined only up to sign. Each component is flipped so that its entry of
//! largest magnitude is positive (the first such entry on a tie), which makes the fit
//! deterministic across platforms and SVD implementations.

use nalgebra::DMatrix;

use crate::{LearnError, check_rows};

/// A fitted PCA model: mean, sorted unit components and their singular values.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pca {
    /// The mean of the data (length d).
    pub mean: Vec<f64>,
    /// The principal components, one unit vector of length d per entry, sorted by decreasing
    /// singular value; there are min(n, d) of them.
    pub components: Vec<Vec<f64>>,
    /// Raw singular values σ_i of the centred data matrix, decreasing.
    pub singular_values: Vec<f64>,
    /// σ_i² / (n − 1): the variance of the data along each component (0 when n = 1).
    pub explained_variance: Vec<f64>,
    /// The number of samples the model was fitted on.
    pub samples: usize,
}

impl Pca {
    /// Fits PCA to `data` (n rows of d values).
    ///
    /// Fails on empty, ragged or non-finite data, naming the row.
    pub fn fit<R: AsRef<[f64]>>(data: &[R]) -> Result<Pca, LearnError> {
        let d = check_rows(data, "PCA input")?;
        let n = data.len();
        let mut mean = vec![0.0; d];
        for row in data {
            for (m, v) in mean.iter_mut().zip(row.as_ref()) {
                *m += v;
            }
        }
        for m in &mut mean {
            *m /= n as f64;
        }
        let centred = DMatrix::from_fn(n, d, |i, j| data[i].as_ref()[j] - mean[j]);
        let svd = centred.svd(false, true);
        let v_t = svd
            .v_t
            .ok_or_else(|| LearnError::Degenerate("PCA: SVD did not converge".to_string()))?;
        let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
        order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
        let mut components = Vec::with_capacity(order.len());
        let mut singular_values = Vec::with_capacity(order.len());
        for &i in &order {
            let mut c: Vec<f64> = v_t.row(i).iter().copied().collect();
            let norm = c.iter().map(|v| v * v).sum::<f64>().sqrt();
            let largest = c
                .iter()
                .enumerate()
                .fold((0, 0.0f64), |best, (j, v)| {
                    if v.abs() > best.1.abs() {
                        (j, *v)
                    } else {
                        best
                    }
                })
                .1;
            let s = if largest < 0.0 { -1.0 } else { 1.0 } / norm;
            for v in &mut c {
                *v *= s;
            }
            components.push(c);
            singular_values.push(svd.singular_values[i]);
        }
        let explained_variance = singular_values
            .iter()
            .map(|s| if n > 1 { s * s / (n - 1) as f64 } else { 0.0 })
            .collect();
        Ok(Pca {
            mean,
            components,
            singular_values,
            explained_variance,
            samples: n,
        })
    }

    /// The data dimension d.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// σ_i / √(n − 1): the standard deviation of the data along each component.
    pub fn standard_deviations(&self) -> Vec<f64> {
        self.explained_variance.iter().map(|v| v.sqrt()).collect()
    }

    /// The weights (PCA loadings) w_j = p_j · (x − mean) of `x` on every component.
    pub fn encode(&self, x: &[f64]) -> Result<Vec<f64>, LearnError> {
        self.check_len("Pca::encode x", x.len(), self.dim())?;
        Ok(self
            .components
            .iter()
            .map(|p| {
                p.iter()
                    .zip(x)
                    .zip(&self.mean)
                    .map(|((p, x), m)| p * (x - m))
                    .sum()
            })
            .collect())
    }

    /// mean + Σ_j w_j p_j for the first `weights.len()` components.
    pub fn decode(&self, weights: &[f64]) -> Result<Vec<f64>, LearnError> {
        if weights.len() > self.components.len() {
            return Err(LearnError::WrongLength {
                what: "Pca::decode weights (at most one per component)".to_string(),
                expected: self.components.len(),
                found: weights.len(),
            });
        }
        let mut y = self.mean.clone();
        for (w, p) in weights.iter().zip(&self.components) {
            for (y, p) in y.iter_mut().zip(p) {
                *y += w * p;
            }
        }
        Ok(y)
    }

    /// Projects `x` onto the first `k` components and maps back: the rank-k reconstruction.
    pub fn reconstruct(&self, x: &[f64], k: usize) -> Result<Vec<f64>, LearnError> {
        if k > self.components.len() {
            return Err(LearnError::InvalidSetting {
                name: "k".to_string(),
                value: k.to_string(),
                why: format!("the model has only {} components", self.components.len()),
            });
        }
        let w = self.encode(x)?;
        self.decode(&w[..k])
    }

    /// mean + Σ_{j: kept[j]} w_j p_j: the reconstruction of `x` from the components marked in
    /// `kept` (for example every one but the first).
    pub fn reconstruct_subset(&self, x: &[f64], kept: &[bool]) -> Result<Vec<f64>, LearnError> {
        if kept.len() > self.components.len() {
            return Err(LearnError::InvalidSetting {
                name: "kept".to_string(),
                value: kept.len().to_string(),
                why: format!("the model has only {} components", self.components.len()),
            });
        }
        let w: Vec<f64> = self
            .encode(x)?
            .iter()
            .zip(kept)
            .map(|(w, k)| if *k { *w } else { 0.0 })
            .collect();
        self.decode(&w)
    }

    fn check_len(&self, what: &str, found: usize, expected: usize) -> Result<(), LearnError> {
        if found == expected {
            Ok(())
        } else {
            Err(LearnError::WrongLength {
                what: what.to_string(),
                expected,
                found,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(a, b)| a * b).sum()
    }

    #[test]
    fn known_line_data() {
        // Points on the line (1, 2, 2)/3 · t around the mean (1, 1, 1), t = -2..2.
        let data: Vec<[f64; 3]> = (-2..=2)
            .map(|t| {
                let t = t as f64;
                [1.0 + t / 3.0, 1.0 + 2.0 * t / 3.0, 1.0 + 2.0 * t / 3.0]
            })
            .collect();
        let pca = Pca::fit(&data).unwrap();
        for (m, e) in pca.mean.iter().zip([1.0, 1.0, 1.0]) {
            assert!((m - e).abs() < 1e-12);
        }
        // Σ t² = 10, so σ1 = √10 and the variance is 10 / 4.
        assert!((pca.singular_values[0] - 10f64.sqrt()).abs() < 1e-12);
        assert!((pca.explained_variance[0] - 2.5).abs() < 1e-12);
        assert!(pca.singular_values[1] < 1e-12 && pca.singular_values[2] < 1e-12);
        // Largest-magnitude entry positive: (1, 2, 2)/3 (the second entry wins the tie).
        for (c, e) in pca.components[0]
            .iter()
            .zip([1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0])
        {
            assert!((c - e).abs() < 1e-12, "{:?}", pca.components[0]);
        }
        let w = pca.encode(&data[4]).unwrap();
        assert!((w[0] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn components_orthonormal_sorted_and_reconstruction_exact() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let scales = [5.0, 3.0, 2.0, 1.0, 0.5, 0.1];
        let data: Vec<[f64; 6]> = (0..200)
            .map(|_| {
                let mut r = [0.0; 6];
                for (j, v) in r.iter_mut().enumerate() {
                    *v = scales[j] * (rng.random::<f64>() - 0.5) + j as f64;
                }
                // Correlate the axes so the components are not the coordinate axes.
                r[1] += 0.5 * r[0];
                r[5] -= 0.3 * r[2];
                r
            })
            .collect();
        let pca = Pca::fit(&data).unwrap();
        assert_eq!(pca.components.len(), 6);
        for i in 0..6 {
            for j in 0..6 {
                let e = if i == j { 1.0 } else { 0.0 };
                assert!((dot(&pca.components[i], &pca.components[j]) - e).abs() < 1e-12);
            }
            let largest = pca.components[i]
                .iter()
                .copied()
                .max_by(|a, b| a.abs().total_cmp(&b.abs()))
                .unwrap();
            assert!(largest > 0.0);
        }
        for w in pca.singular_values.windows(2) {
            assert!(w[0] >= w[1]);
        }
        // The variance along each component equals the sample variance of the loadings.
        let loadings: Vec<Vec<f64>> = data.iter().map(|x| pca.encode(x).unwrap()).collect();
        for j in 0..6 {
            let var = loadings.iter().map(|w| w[j] * w[j]).sum::<f64>() / 199.0;
            assert!((var - pca.explained_variance[j]).abs() < 1e-9 * var.max(1.0));
        }
        for x in &data {
            let y = pca.reconstruct(x, 6).unwrap();
            for (a, b) in x.iter().zip(&y) {
                assert!((a - b).abs() < 1e-10);
            }
            // Fewer components can only lose accuracy.
            let e = |k| {
                let y = pca.reconstruct(x, k).unwrap();
                x.iter().zip(&y).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
            };
            assert!(e(1) + 1e-12 >= e(3) && e(3) + 1e-12 >= e(5));
        }
    }

    #[test]
    fn errors_name_the_row() {
        let bad = vec![vec![1.0, 2.0], vec![1.0]];
        let err = Pca::fit(&bad).unwrap_err();
        assert!(err.to_string().contains("row 1"), "{err}");
        let nan = vec![vec![1.0, 2.0], vec![f64::NAN, 0.0]];
        assert!(
            Pca::fit(&nan)
                .unwrap_err()
                .to_string()
                .contains("row 1, column 0")
        );
        let empty: Vec<Vec<f64>> = vec![];
        assert!(Pca::fit(&empty).is_err());
        let pca = Pca::fit(&[[0.0, 1.0], [1.0, 0.0]]).unwrap();
        assert!(pca.encode(&[1.0]).is_err());
        assert!(pca.reconstruct(&[1.0, 1.0], 3).is_err());
    }
}
