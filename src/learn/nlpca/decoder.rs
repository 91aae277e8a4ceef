//! Decoder fine-tuning: the decoder's parameters, its vector–Jacobian product, and a fit of
//! the decoder alone to given codes and data (the paper's final Φ_gen adjustment).

use super::Nlpca;
use super::kernel::{Layout, dot};
use crate::fastmath::tanh;
use crate::optim::{self, Objective, OptimReport};
use crate::{LearnError, check_rows};

impl Nlpca {
    /// The decoder's parameters (W3, b3, W4, b4 in the layout of [`super::NlpcaWeights::weights`]).
    pub fn decoder_params(&self) -> &[f64] {
        &self.weights[self.lay.w3()..]
    }

    /// Replaces the decoder's parameters (same layout and length as [`Nlpca::decoder_params`]).
    pub fn set_decoder_params(&mut self, params: &[f64]) -> Result<(), LearnError> {
        let start = self.lay.w3();
        let expected = self.weights.len() - start;
        if params.len() != expected {
            return Err(LearnError::WrongLength {
                what: "Nlpca::set_decoder_params".into(),
                expected,
                found: params.len(),
            });
        }
        self.weights[start..].copy_from_slice(params);
        Ok(())
    }

    /// Φ_gen of many code vectors at once (each of length k), original units.
    pub fn decode_batch<R: AsRef<[f64]>>(&self, codes: &[R]) -> Result<Vec<Vec<f64>>, LearnError> {
        codes.iter().map(|c| self.decode(c.as_ref())).collect()
    }

    /// The vector–Jacobian product of the decoder: given codes c_n (length k) and upstream
    /// gradients u_n = ∂L/∂y_n of some loss with respect to the decoded points y_n = Φ_gen(c_n)
    /// (original units, length d), returns ∂L/∂(decoder params) in the layout of
    /// [`Nlpca::decoder_params`]. With [`Nlpca::set_decoder_params`] and [`crate::optim`] this
    /// lets a stage fine-tune a decoder composed of several models, e.g. Φ1 + Φ2 + Φ3.
    pub fn decoder_vjp<R: AsRef<[f64]>, U: AsRef<[f64]>>(
        &self,
        codes: &[R],
        upstream: &[U],
    ) -> Result<Vec<f64>, LearnError> {
        let Layout { d, h, k } = self.lay;
        let lay = self.lay;
        if codes.len() != upstream.len() {
            return Err(LearnError::WrongLength {
                what: "Nlpca::decoder_vjp upstream rows (one per code)".into(),
                expected: codes.len(),
                found: upstream.len(),
            });
        }
        let w = &self.weights;
        let start = lay.w3();
        let mut g = vec![0.0; w.len() - start];
        let mut a = vec![0.0; h];
        let mut delta = vec![0.0; h];
        for (row, (c, u)) in codes.iter().zip(upstream).enumerate() {
            let (c, u) = (c.as_ref(), u.as_ref());
            if c.len() != k || u.len() != d {
                return Err(LearnError::WrongLength {
                    what: format!("Nlpca::decoder_vjp row {row} (code k, upstream d)"),
                    expected: if c.len() != k { k } else { d },
                    found: if c.len() != k { c.len() } else { u.len() },
                });
            }
            for i in 0..h {
                let mut z = w[lay.b3() + i];
                for (j, c) in c.iter().enumerate() {
                    z += w[lay.w3() + i * k + j] * c;
                }
                a[i] = tanh(z);
            }
            delta.fill(0.0);
            // y = mean + (M⁻¹ ys) ⊘ scale, so ∂L/∂ys = M⁻ᵀ (u ⊘ scale).
            let dys = self.input.pull_back(u);
            for (o, &dy) in dys.iter().enumerate() {
                g[lay.b4() - start + o] += dy;
                for i in 0..h {
                    g[lay.w4() - start + o * h + i] += dy * a[i];
                    delta[i] += w[lay.w4() + o * h + i] * dy;
                }
            }
            for i in 0..h {
                let di = delta[i] * (1.0 - a[i] * a[i]);
                g[lay.b3() - start + i] += di;
                for (j, c) in c.iter().enumerate() {
                    g[lay.w3() - start + i * k + j] += di * c;
                }
            }
        }
        Ok(g)
    }

    /// Fine-tunes the decoder alone so that Φ_gen(codes_n) ≈ data_n: minimises
    /// ½ Σ_n ‖Φ_gen(c_n) − x_n‖² (scaled units) + ν Σ (decoder params)² with L-BFGS for at most
    /// `iterations` iterations. The encoder is left as it is. Returns the optimiser's report.
    pub fn fine_tune_decoder<R: AsRef<[f64]>, C: AsRef<[f64]>>(
        &mut self,
        data: &[R],
        codes: &[C],
        weight_decay: f64,
        iterations: usize,
    ) -> Result<OptimReport, LearnError> {
        let d = check_rows(data, "fine_tune_decoder data")?;
        let k = check_rows(codes, "fine_tune_decoder codes")?;
        if d != self.lay.d || k != self.lay.k || data.len() != codes.len() {
            return Err(LearnError::WrongLength {
                what: format!(
                    "fine_tune_decoder: data {}×{d} and codes {}×{k} for a model with d = {}, k = {}",
                    data.len(),
                    codes.len(),
                    self.lay.d,
                    self.lay.k
                ),
                expected: self.lay.d,
                found: d,
            });
        }
        let codes: Vec<Vec<f64>> = codes.iter().map(|c| c.as_ref().to_vec()).collect();
        let mut tune = DecoderFit {
            model: self.clone(),
            codes: &codes,
            targets: data.iter().map(|r| r.as_ref().to_vec()).collect(),
            nu: weight_decay,
        };
        let mut p = self.decoder_params().to_vec();
        let report = optim::lbfgs(&mut tune, &mut p, iterations, 10);
        self.set_decoder_params(&p)?;
        Ok(report)
    }
}

/// The fine-tuning objective: ½ Σ_n ‖Φ_gen(c_n) − x_n‖² (scaled units) + ν Σ p² over the
/// decoder parameters p.
struct DecoderFit<'a> {
    /// A copy of the model whose decoder is being fitted.
    model: Nlpca,
    /// The codes c_n.
    codes: &'a [Vec<f64>],
    /// The data points x_n (original units).
    targets: Vec<Vec<f64>>,
    /// Weight decay ν.
    nu: f64,
}
impl Objective for DecoderFit<'_> {
    fn value(&mut self, p: &[f64]) -> f64 {
        let mut g = vec![0.0; p.len()];
        self.value_and_gradient(p, &mut g)
    }
    fn value_and_gradient(&mut self, p: &[f64], grad: &mut [f64]) -> f64 {
        self.model.set_decoder_params(p).expect("length checked");
        let mut e = 0.0;
        let upstream: Vec<Vec<f64>> = self
            .codes
            .iter()
            .zip(&self.targets)
            .map(|(c, t)| {
                let y = self.model.decode(c).expect("length checked");
                let r = self.model.input.scaled_difference(&y, t);
                e += 0.5 * dot(&r, &r);
                self.model.input.difference_gradient(&r)
            })
            .collect();
        let g = self
            .model
            .decoder_vjp(self.codes, &upstream)
            .expect("checked");
        for ((o, g), p) in grad.iter_mut().zip(g).zip(p) {
            *o = g + 2.0 * self.nu * p;
        }
        e + self.nu * dot(p, p)
    }
}
