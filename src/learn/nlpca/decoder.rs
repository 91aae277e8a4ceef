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

impl Nlpca {
    /// The one-component network of component `j` (j < k): its encoder gives this model's c_j
    /// (its first layer is this one's, its code row this one's row j) and its decoder is
    /// Φ_gen with only c_j set, Φ_gen(0, …, c_j, …, 0) (W3's column j, b3, W4, b4). Same mean,
    /// scale and input map. So a part of a composed model (Eq. 5's Φ1 = Φ_gen(c1, 0, 0, 0, 0))
    /// can get a decoder of its own, to be fitted apart from the model it came from. Its report
    /// is this model's. Panics if j ≥ k.
    pub fn component(&self, j: usize) -> Nlpca {
        let Layout { d, h, k } = self.lay;
        assert!(j < k, "component({j}) of a model with {k} components");
        let (lay, w) = (self.lay, &self.weights);
        let one = Layout { d, h, k: 1 };
        let mut weights = w[..lay.w2()].to_vec();
        weights.extend_from_slice(&w[lay.w2() + j * h..lay.w2() + (j + 1) * h]);
        weights.push(w[lay.b2() + j]);
        weights.extend((0..h).map(|i| w[lay.w3() + i * k + j]));
        weights.extend_from_slice(&w[lay.b3()..]);
        debug_assert_eq!(weights.len(), one.len());
        Nlpca {
            lay: one,
            weights,
            input: self.input.clone(),
            report: self.report.clone(),
        }
    }

    /// The same network with more hidden units, each of the new ones given by its decoder
    /// input weights (a W3 row of k values) and bias b3, and zero output weights; the encoder
    /// gets as many units with all-zero weights. Every code and every decoded point stays what
    /// it was (the new units add exact zeros); a decoder fit can then put the new units to use.
    /// Fails when a W3 row does not have k values.
    pub fn widened(&self, units: &[(Vec<f64>, f64)]) -> Result<Nlpca, LearnError> {
        let Layout { d, h, k } = self.lay;
        if let Some((row, _)) = units.iter().find(|(row, _)| row.len() != k) {
            return Err(LearnError::WrongLength {
                what: "Nlpca::widened: a new unit's decoder input weights (one per component)"
                    .into(),
                expected: k,
                found: row.len(),
            });
        }
        let (lay, w) = (self.lay, &self.weights);
        let e = units.len();
        let wide = Layout { d, h: h + e, k };
        let mut out = Vec::with_capacity(wide.len());
        out.extend_from_slice(&w[..lay.b1()]);
        out.extend(std::iter::repeat_n(0.0, e * d));
        out.extend_from_slice(&w[lay.b1()..lay.w2()]);
        out.extend(std::iter::repeat_n(0.0, e));
        for j in 0..k {
            out.extend_from_slice(&w[lay.w2() + j * h..lay.w2() + (j + 1) * h]);
            out.extend(std::iter::repeat_n(0.0, e));
        }
        out.extend_from_slice(&w[lay.b2()..lay.w3()]);
        out.extend_from_slice(&w[lay.w3()..lay.b3()]);
        out.extend(units.iter().flat_map(|(row, _)| row.iter().copied()));
        out.extend_from_slice(&w[lay.b3()..lay.w4()]);
        out.extend(units.iter().map(|(_, b)| *b));
        for o in 0..d {
            out.extend_from_slice(&w[lay.w4() + o * h..lay.w4() + (o + 1) * h]);
            out.extend(std::iter::repeat_n(0.0, e));
        }
        out.extend_from_slice(&w[lay.b4()..]);
        debug_assert_eq!(out.len(), wide.len());
        Ok(Nlpca {
            lay: wide,
            weights: out,
            input: self.input.clone(),
            report: self.report.clone(),
        })
    }

    /// Fine-tunes the decoders of several models together so that their sum fits the data:
    /// Σ_m Φ_gen,m(codes[m][n]) + `offset` ≈ `data[n]`, minimising
    /// ½ Σ_n ‖r_n‖² + ν Σ p² over every model's decoder parameters p (L-BFGS, at most
    /// `iterations`), where r_n is the sum's error in `metric`'s scaled units (its mean, scale
    /// and input map: one yardstick for all the parts). The encoders are left as they are. An
    /// additive model fitted at once rather than part by part (backfitting): the parts do not
    /// wait on each other's rounds. Returns the optimiser's report; its value never exceeds
    /// the objective at the start. Fails on mismatched lengths.
    pub fn fine_tune_sum<R: AsRef<[f64]>>(
        parts: &mut [Nlpca],
        codes: &[Vec<Vec<f64>>],
        data: &[R],
        offset: &[f64],
        metric: &Nlpca,
        weight_decay: f64,
        iterations: usize,
    ) -> Result<OptimReport, LearnError> {
        check_sum(parts, codes, data, offset, metric)?;
        let mut fit = SumFit {
            parts: parts.to_vec(),
            codes,
            targets: data.iter().map(|r| r.as_ref().to_vec()).collect(),
            offset,
            metric,
            nu: weight_decay,
        };
        let mut p: Vec<f64> = parts
            .iter()
            .flat_map(|m| m.decoder_params().to_vec())
            .collect();
        let report = optim::lbfgs(&mut fit, &mut p, iterations, 10);
        fit.set(&p);
        for (m, tuned) in parts.iter_mut().zip(fit.parts) {
            *m = tuned;
        }
        Ok(report)
    }
}

/// The lengths [`Nlpca::fine_tune_sum`] needs: one code set per part, one code per data row
/// and of the part's k, every part and the metric of the data's dimension.
fn check_sum<R: AsRef<[f64]>>(
    parts: &[Nlpca],
    codes: &[Vec<Vec<f64>>],
    data: &[R],
    offset: &[f64],
    metric: &Nlpca,
) -> Result<(), LearnError> {
    let d = check_rows(data, "fine_tune_sum data")?;
    let wrong = |what: String, expected: usize, found: usize| LearnError::WrongLength {
        what,
        expected,
        found,
    };
    if codes.len() != parts.len() {
        return Err(wrong(
            "fine_tune_sum code sets (one per part)".into(),
            parts.len(),
            codes.len(),
        ));
    }
    if offset.len() != d || metric.lay.d != d {
        return Err(wrong(
            "fine_tune_sum offset and metric (the data's dimension)".into(),
            d,
            offset.len().min(metric.lay.d),
        ));
    }
    for (m, (part, c)) in parts.iter().zip(codes).enumerate() {
        if c.len() != data.len() || part.lay.d != d {
            return Err(wrong(
                format!("fine_tune_sum part {m}: codes (one per data row)"),
                data.len(),
                c.len(),
            ));
        }
        if let Some((n, row)) = c.iter().enumerate().find(|(_, r)| r.len() != part.lay.k) {
            return Err(wrong(
                format!("fine_tune_sum part {m}, code row {n} (the part's k)"),
                part.lay.k,
                row.len(),
            ));
        }
    }
    Ok(())
}

/// The objective of [`Nlpca::fine_tune_sum`].
struct SumFit<'a> {
    /// Copies of the parts whose decoders are being fitted.
    parts: Vec<Nlpca>,
    /// Per part, the codes of every data row.
    codes: &'a [Vec<Vec<f64>>],
    /// The data points (original units).
    targets: Vec<Vec<f64>>,
    /// The constant added to the parts' sum.
    offset: &'a [f64],
    /// The model whose scaled units measure the error.
    metric: &'a Nlpca,
    /// Weight decay ν.
    nu: f64,
}

impl SumFit<'_> {
    /// Splits the concatenated parameters `p` into the parts' decoders.
    fn set(&mut self, p: &[f64]) {
        let mut at = 0;
        for m in &mut self.parts {
            let n = m.decoder_params().len();
            m.set_decoder_params(&p[at..at + n])
                .expect("lengths checked");
            at += n;
        }
    }

    /// Part `m`'s decoded point at code `c` (original units), its hidden activations written
    /// to `a`.
    fn part_point(&self, m: usize, c: &[f64], a: &mut [f64]) -> Vec<f64> {
        let part = &self.parts[m];
        let (lay, w) = (part.lay, &part.weights);
        for (i, a) in a.iter_mut().enumerate() {
            let mut z = w[lay.b3() + i];
            for (j, c) in c.iter().enumerate() {
                z += w[lay.w3() + i * lay.k + j] * c;
            }
            *a = tanh(z);
        }
        let ys: Vec<f64> = (0..lay.d)
            .map(|o| {
                let row = &w[lay.w4() + o * lay.h..lay.w4() + (o + 1) * lay.h];
                w[lay.b4() + o] + dot(row, a)
            })
            .collect();
        part.input.unscaled(&ys)
    }

    /// Adds part `m`'s decoder gradient at code `c` (activations `a`) for the upstream
    /// gradient `u` = ∂L/∂x (original units) to `g` (its slice of the gradient).
    fn add_part_gradient(&self, m: usize, c: &[f64], a: &[f64], u: &[f64], g: &mut [f64]) {
        let part = &self.parts[m];
        let (lay, w) = (part.lay, &part.weights);
        let start = lay.w3();
        let dys = part.input.pull_back(u);
        let mut delta = vec![0.0; lay.h];
        for (o, &dy) in dys.iter().enumerate() {
            g[lay.b4() - start + o] += dy;
            let row = lay.w4() + o * lay.h;
            for i in 0..lay.h {
                g[row - start + i] += dy * a[i];
                delta[i] += w[row + i] * dy;
            }
        }
        for i in 0..lay.h {
            let di = delta[i] * (1.0 - a[i] * a[i]);
            g[lay.b3() - start + i] += di;
            for (j, c) in c.iter().enumerate() {
                g[lay.w3() - start + i * lay.k + j] += di * c;
            }
        }
    }
}

impl Objective for SumFit<'_> {
    fn value(&mut self, p: &[f64]) -> f64 {
        let mut g = vec![0.0; p.len()];
        self.value_and_gradient(p, &mut g)
    }
    fn value_and_gradient(&mut self, p: &[f64], grad: &mut [f64]) -> f64 {
        self.set(p);
        grad.fill(0.0);
        let sizes: Vec<usize> = self
            .parts
            .iter()
            .map(|m| m.decoder_params().len())
            .collect();
        let mut acts: Vec<Vec<f64>> = self.parts.iter().map(|m| vec![0.0; m.lay.h]).collect();
        let mut e = 0.0;
        for (n, t) in self.targets.iter().enumerate() {
            let mut y = self.offset.to_vec();
            for (m, a) in acts.iter_mut().enumerate() {
                let x = self.part_point(m, &self.codes[m][n], a);
                y.iter_mut().zip(x).for_each(|(y, x)| *y += x);
            }
            let r = self.metric.input.scaled_difference(&y, t);
            e += 0.5 * dot(&r, &r);
            let u = self.metric.input.difference_gradient(&r);
            let mut at = 0;
            for (m, a) in acts.iter().enumerate() {
                let g = &mut grad[at..at + sizes[m]];
                self.add_part_gradient(m, &self.codes[m][n], a, &u, g);
                at += sizes[m];
            }
        }
        for (g, p) in grad.iter_mut().zip(p) {
            *g += 2.0 * self.nu * p;
        }
        e + self.nu * dot(p, p)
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
