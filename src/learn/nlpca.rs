//! Hierarchical nonlinear PCA (Scholz and Vigário 2002; Scholz, Fraunholz and Selbig 2008),
//! implemented from the papers.
//!
//! # Network
//!
//! An auto-encoder `[d, h, k, h, d]` with h = 2 + 2k by default: a tanh hidden layer, a linear
//! component layer of k units (the nonlinear components c), a tanh hidden layer and a linear
//! output layer. The encoder x → c is Φ_extr, the decoder c → x is Φ_gen. Every layer has a bias.
//!
//! # Hierarchical error
//!
//! Let E_S be ½ Σ_samples Σ_dims (x̂_S − x)², the squared reconstruction error of the
//! sub-network that keeps only the components in S and sets the others to zero (the
//! sub-networks share encoder and decoder and differ only by a mask on the component layer),
//! measured in the scaled units below and summed (not averaged) over samples. The trained
//! objective is
//!
//! E = E_H + ν Σ w²,  E_H = Σ_{j=1..k} E_{1..j} + 0.01 · E_{2..k}  (the last term only for k ≥ 2)
//!
//! where the weight-decay sum runs over **every** network parameter, weights and biases alike,
//! and ν defaults to 0.001. The first sum forces component 1 alone to explain as much as it can,
//! components 1–2 the most that two can, and so on, which orders the components like PCA's;
//! the small E_{2..k} term discourages components 2..k from relying on component 1.
//!
//! # Data scaling
//!
//! Training data are centred by their mean and multiplied by one factor, 0.1 / (largest
//! per-column standard deviation, n − 1 normalised), so the largest column has a standard
//! deviation of 0.1 and tanh starts in its linear range. Both are stored; [`Nlpca::encode`] and
//! [`Nlpca::decode`] work in the original units. The components c are the raw outputs of the
//! component layer (the paper's Fig. 5 values, c1 ∈ [−0.19, 0.33], are in these units).
//!
//! # Training
//!
//! Initial weights are uniform in [−0.1, 0.1] from `ChaCha8Rng::seed_from_u64(seed)`, drawn in the
//! order of [`NlpcaWeights::weights`]. The default optimiser is L-BFGS with 60 correction pairs
//! and early termination on a relative-improvement tolerance
//! ([`NlpcaConfig::DEFAULT_OPTIMISER`]); Scholz's Polak–Ribière conjugate gradient with a
//! golden-section line search and plain L-BFGS are offered too ([`Optimiser`]). On the bench
//! data the default reaches conjugate gradient's E_H or lower for k = 1..6 at about 1/12 of its
//! cost (table in the crate README). The gradient is analytic (back-propagation for all
//! sub-networks at once, see `kernel::TiledObjective::evaluate`).
//!
//! # Component order and sign
//!
//! The hierarchy fixes the order of the components, so no sorting is done afterwards (as in
//! Scholz's method). The sign of each component is fixed after training: component j is
//! flipped (its encoder row and decoder column negated, which leaves every output unchanged)
//! so that the largest-magnitude entry of ∂Φ_gen/∂c_j at c = 0 is positive. Callers that need
//! an anatomical orientation (for example "d1 grows with opening") use
//! [`Nlpca::flip_component`].

mod config;
pub mod constrained;
mod decoder;
pub mod init;
mod input;
mod kernel;

pub use config::{Bound, NlpcaConfig, Optimiser};
pub use init::Init;
pub use input::map_of_form;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::fastmath::tanh;
use crate::optim::{self, OptimReport};
use crate::{LearnError, check_rows};
use kernel::{Layout, TiledObjective, axpy, decode_one, dot};

/// Weight of the E_{2..k} term in the hierarchical error (Scholz et al. 2008).
pub const TAIL_WEIGHT: f64 = 0.01;

/// Mixed into [`NlpcaConfig::seed`] for the restart kicks, so they are not the initial weights
/// stream.
const KICK_SEED: u64 = 0x6b69_636b;

/// What a training did.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainReport {
    /// The final objective E_H + ν Σ w².
    pub objective: f64,
    /// The final hierarchical error E_H (scaled units, no weight decay).
    pub hierarchical_error: f64,
    /// E_{1..j} for j = 1..k, then E_{2..k} when k ≥ 2 (scaled units).
    pub subnet_errors: Vec<f64>,
    /// ν Σ w² at the end.
    pub weight_penalty: f64,
    /// Optimiser iterations used.
    pub iterations: usize,
    /// Objective evaluations used.
    pub evaluations: usize,
    /// The objective at the initial weights (NaN where unknown).
    #[serde(default = "nan")]
    pub start_objective: f64,
    /// Under [`Bound::Pca`]: the largest relative excess of a nested error over PCA's,
    /// max_j E_{1..j} / (B_j + τ) − 1 (≤ 0 when no bound is exceeded); None without bounds.
    #[serde(default)]
    pub bound_excess: Option<f64>,
}

fn nan() -> f64 {
    f64::NAN
}

/// The serialisable state of a trained model, for writing the weights to a table.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NlpcaWeights {
    /// `[d, h, k, h, d]`.
    pub layer_sizes: Vec<usize>,
    /// All parameters, layer by layer: W1 (h × d, row-major: `W1[i][j]` maps input j to hidden
    /// unit i), b1 (h), W2 (k × h), b2 (k), W3 (h × k), b3 (h), W4 (d × h), b4 (d). The decoder
    /// is the contiguous tail from W3 on.
    pub weights: Vec<f64>,
    /// The mean subtracted from the data (length d).
    pub mean: Vec<f64>,
    /// The factor applied to each column after centring (length d): the column weight times
    /// 0.1 / the largest weighted standard deviation.
    pub scale: Vec<f64>,
    /// A d × d matrix M (row-major) applied after `scale`: the network's input is
    /// M (scale ⊙ (x − mean)) and a data point is mean + (M⁻¹ y) ⊘ scale of its output y
    /// ([`NlpcaConfig::input_map`]); absent (the identity) unless the training had one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_map: Option<Vec<f64>>,
}

/// A trained hierarchical NLPCA model.
#[derive(Debug, Clone, PartialEq)]
pub struct Nlpca {
    lay: Layout,
    weights: Vec<f64>,
    input: input::Input,
    /// How the training went (for a model made by [`Nlpca::from_params`], the report is empty:
    /// zero iterations and NaN errors).
    pub report: TrainReport,
}

impl Nlpca {
    /// Trains a model on `data` (n ≥ 2 rows of d values) with `config`.
    ///
    /// Fails on empty, ragged or non-finite data (naming the row), on data with zero spread,
    /// and on invalid settings.
    pub fn train<R: AsRef<[f64]>>(data: &[R], config: &NlpcaConfig) -> Result<Nlpca, LearnError> {
        config.validate()?;
        let d = check_rows(data, "NLPCA input")?;
        let input = scaling(data, d, config)?;
        let scaled = input.rows(data);
        let lay = Layout {
            d,
            h: config.hidden_units(),
            k: config.components,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let weights = match config.init {
            Init::Random => (0..lay.len())
                .map(|_| rng.random::<f64>() * 0.2 - 0.1)
                .collect(),
            Init::Pca { reach } => init::pca_weights(lay, &scaled, reach, &mut rng)?,
        };
        fit(lay, weights, input, &scaled, config, Warm::default())
    }

    /// Trains a model with one component more than this one, starting from it (a warm start,
    /// see [`init`]): `config.components` must be k + 1 and its hidden width at least h + 1.
    /// The data are scaled with this model's mean and scale (so they should be the data it
    /// was trained on); the new units' reach is `config.init`'s, or [`Init::PCA`]'s for
    /// [`Init::Random`]; the spare units' random weights come from `config.seed`. With
    /// [`Grow::NewOnly`] only the weights that the new component's sub-networks use are
    /// trained, so E_{1..j} for j ≤ k stay exactly this model's.
    pub fn grow<R: AsRef<[f64]>>(
        &self,
        data: &[R],
        config: &NlpcaConfig,
        grow: Grow,
    ) -> Result<Nlpca, LearnError> {
        config.validate()?;
        let d = self.check_input(data, "NLPCA warm-start data")?;
        let scaled = self.input.rows(data);
        let residual: Vec<Vec<f64>> = scaled
            .iter()
            .map(|x| {
                let y = decode_one(self.lay, &self.weights, &self.encode_scaled(x));
                x.iter().zip(&y).map(|(x, y)| x - y).collect()
            })
            .collect();
        let lay = Layout {
            d,
            h: config.hidden_units(),
            k: config.components,
        };
        let reach = match config.init {
            Init::Pca { reach } => reach,
            Init::Random => init::DEFAULT_REACH,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let start = init::Start {
            old: self.lay,
            old_w: &self.weights,
            reach,
            keep_old: grow == Grow::NewOnly,
        };
        let weights = init::warm_weights(lay, &start, &scaled, &residual, &mut rng)?;
        let free = (grow == Grow::NewOnly).then(|| init::new_only(lay, self.lay));
        let smaller: f64 = residual.iter().map(|r| 0.5 * dot(r, r)).sum();
        let warm = Warm {
            free: free.as_deref(),
            smaller: Some(smaller),
        };
        fit(lay, weights, self.input.clone(), &scaled, config, warm)
    }

    /// Checks that `data` are rows of this model's inputs (`what`, e.g. "NLPCA refinement
    /// data", names them in the error); returns their width.
    fn check_input<R: AsRef<[f64]>>(&self, data: &[R], what: &str) -> Result<usize, LearnError> {
        let d = check_rows(data, "NLPCA input")?;
        if d != self.lay.d {
            return Err(LearnError::WrongLength {
                what: format!("{what} (one column per model input)"),
                expected: self.lay.d,
                found: d,
            });
        }
        Ok(d)
    }

    /// The final refinement phase ([`Refine`]): from this trained model (on `data`, the rows it
    /// was trained on), minimises the full reconstruction error E_{1..k} subject to every term
    /// of E_H, E_{1..j} for j = 1..k and E_{2..k}, staying within `refine.slack` (relative) of
    /// its value in this model, and at every level that PCA bounds at or below PCA's
    /// (`constrained::pca_caps`). So E_H rises by at most that fraction while the full
    /// reconstruction, which E_H weighs like any level though it is thousands of times smaller
    /// than E_1, gets the optimiser's attention. The refined weights are kept only if they meet
    /// these caps (to [`constrained::FEASIBLE`]) and lower E_{1..k}; otherwise this model is
    /// returned as it is. The report is on `config`'s terms (E_H + ν Σ w²), its iterations
    /// this model's plus the phase's. A model with one component is returned unchanged (its
    /// E_H is E_{1..1}: there is nothing to trade).
    pub fn refine<R: AsRef<[f64]>>(
        &self,
        data: &[R],
        config: &NlpcaConfig,
        refine: Refine,
    ) -> Result<Nlpca, LearnError> {
        config.validate()?;
        self.check_input(data, "NLPCA refinement data")?;
        if self.lay.k < 2 || refine.iterations == 0 {
            return Ok(self.clone());
        }
        let scaled = self.input.rows(data);
        let mut plain = TiledObjective::new(self.lay, &scaled, config.weight_decay);
        plain.evaluate(&self.weights, None);
        let own = plain.errors.clone();
        let caps = refine_caps(
            &own,
            &constrained::pca_caps(&scaled, self.lay.k, None)?,
            refine,
        );
        let mut weights = self.weights.clone();
        let mut bare = TiledObjective::new(self.lay, &scaled, 0.0);
        let mut base = vec![0.0; own.len()];
        base[self.lay.k - 1] = 1.0;
        let cfg = NlpcaConfig {
            iterations: refine.iterations,
            ..config.clone()
        };
        let phi = refine_phi(&mut bare, caps, own[self.lay.k - 1], base);
        let (run, excess) = rounds(phi, &mut weights, &cfg, None);
        let better = bare.evaluate(&weights, None) < own[self.lay.k - 1];
        if excess > constrained::FEASIBLE || !better {
            return Ok(self.clone());
        }
        let mut out = self.clone();
        out.weights = weights;
        let nu = config.weight_decay;
        out.report = refined_report(&mut plain, &out.weights, nu, &scaled, (&self.report, &run))?;
        out.fix_signs();
        Ok(out)
    }

    /// Flips every component whose decoder direction at c = 0 has a negative largest entry
    /// (the sign convention of the module docs).
    fn fix_signs(&mut self) {
        for j in 0..self.lay.k {
            let jac = self.decoder_jacobian_at_zero(j);
            let largest = jac
                .iter()
                .fold(0.0f64, |b, v| if v.abs() > b.abs() { *v } else { b });
            if largest < 0.0 {
                self.flip_component(j);
            }
        }
    }

    /// Trains one model per configuration on the same data, in parallel (rayon). Each training
    /// is independent and seeded, so the results do not depend on thread scheduling; they are
    /// returned in the order of `configs`.
    pub fn train_all<R: AsRef<[f64]> + Sync>(
        data: &[R],
        configs: &[NlpcaConfig],
    ) -> Vec<Result<Nlpca, LearnError>> {
        configs
            .par_iter()
            .with_max_len(1)
            .map(|c| Nlpca::train(data, c))
            .collect()
    }

    /// The number of components k.
    pub fn components(&self) -> usize {
        self.lay.k
    }

    /// The data dimension d.
    pub fn dim(&self) -> usize {
        self.lay.d
    }

    /// The hidden width h.
    pub fn hidden(&self) -> usize {
        self.lay.h
    }

    /// The mean subtracted from the data.
    pub fn mean(&self) -> &[f64] {
        &self.input.mean
    }

    /// The factor applied to each column after centring (column weight × 0.1 / largest
    /// weighted std).
    pub fn scale(&self) -> &[f64] {
        &self.input.scale
    }

    /// The input map M applied after [`Nlpca::scale`] (d × d, row-major), if the model has one
    /// ([`NlpcaWeights::input_map`]).
    pub fn input_map(&self) -> Option<&[f64]> {
        self.input.mix.as_ref().map(|m| m.forward.as_slice())
    }

    /// Φ_extr: the k components of `x` (original units in).
    pub fn encode(&self, x: &[f64]) -> Result<Vec<f64>, LearnError> {
        let d = self.lay.d;
        if x.len() != d {
            return Err(LearnError::WrongLength {
                what: "Nlpca::encode x".into(),
                expected: d,
                found: x.len(),
            });
        }
        Ok(self.encode_scaled(&self.input.scaled(x)))
    }

    /// Φ_extr in scaled units.
    fn encode_scaled(&self, xs: &[f64]) -> Vec<f64> {
        let Layout { d, h, k } = self.lay;
        let w = &self.weights;
        let lay = self.lay;
        let a1: Vec<f64> = (0..h)
            .map(|i| {
                let mut z = w[lay.b1() + i];
                for (j, x) in xs.iter().enumerate() {
                    z += w[lay.w1() + i * d + j] * x;
                }
                tanh(z)
            })
            .collect();
        (0..k)
            .map(|j| {
                let mut c = w[lay.b2() + j];
                for (i, a) in a1.iter().enumerate() {
                    c += w[lay.w2() + j * h + i] * a;
                }
                c
            })
            .collect()
    }

    /// Φ_gen: the data point (original units) of the k components `c`. To use only some
    /// components (for example Φ_gen(c1, 0, 0, 0, 0)), set the others to zero.
    pub fn decode(&self, c: &[f64]) -> Result<Vec<f64>, LearnError> {
        if c.len() != self.lay.k {
            return Err(LearnError::WrongLength {
                what: "Nlpca::decode c".into(),
                expected: self.lay.k,
                found: c.len(),
            });
        }
        Ok(self.input.unscaled(&decode_one(self.lay, &self.weights, c)))
    }

    /// Φ_gen(Φ_extr(x)).
    pub fn reconstruct(&self, x: &[f64]) -> Result<Vec<f64>, LearnError> {
        self.decode(&self.encode(x)?)
    }

    /// The reconstruction of `x` by the sub-network with only the first `j` components (the
    /// others set to zero), j ≤ k: what E_{1..j} measures.
    pub fn reconstruct_first(&self, x: &[f64], j: usize) -> Result<Vec<f64>, LearnError> {
        if j > self.lay.k {
            return Err(LearnError::InvalidSetting {
                name: "j".into(),
                value: j.to_string(),
                why: format!("the model has only {} components", self.lay.k),
            });
        }
        let mut c = self.encode(x)?;
        c[j..].iter_mut().for_each(|c| *c = 0.0);
        self.decode(&c)
    }

    /// Negates component `j` (its encoder row and bias, and its decoder column): every
    /// reconstruction stays the same, c_j changes sign. Panics if j ≥ k.
    pub fn flip_component(&mut self, j: usize) {
        let Layout { h, k, .. } = self.lay;
        assert!(j < k, "flip_component({j}) on a model with {k} components");
        let lay = self.lay;
        for i in 0..h {
            self.weights[lay.w2() + j * h + i] *= -1.0;
            self.weights[lay.w3() + i * k + j] *= -1.0;
        }
        self.weights[lay.b2() + j] *= -1.0;
    }

    /// ∂Φ_gen/∂c_j at c = 0 in scaled units (the sign convention's reference direction).
    fn decoder_jacobian_at_zero(&self, j: usize) -> Vec<f64> {
        let Layout { d, h, k } = self.lay;
        let lay = self.lay;
        let w = &self.weights;
        let slope: Vec<f64> = (0..h)
            .map(|i| {
                let a = tanh(w[lay.b3() + i]);
                (1.0 - a * a) * w[lay.w3() + i * k + j]
            })
            .collect();
        (0..d)
            .map(|o| (0..h).map(|i| w[lay.w4() + o * h + i] * slope[i]).sum())
            .collect()
    }

    /// The serialisable state (layer sizes, flat weights, mean, scale).
    pub fn to_params(&self) -> NlpcaWeights {
        let Layout { d, h, k } = self.lay;
        NlpcaWeights {
            layer_sizes: vec![d, h, k, h, d],
            weights: self.weights.clone(),
            mean: self.input.mean.clone(),
            scale: self.input.scale.clone(),
            input_map: self.input_map().map(<[f64]>::to_vec),
        }
    }

    /// The same network without an input map: M folded into the first and the last layer
    /// (W1 ← W1 M, W4 ← M⁻¹ W4, b4 ← M⁻¹ b4), so that encode and decode give the same values
    /// (to rounding) with only the mean and the per-column scale, for readers that know no
    /// input map (the rig export, the viewer). Its scaled units, and so its E_H, are no longer
    /// the training's. A model without a map is returned as it is.
    pub fn without_input_map(&self) -> Nlpca {
        let Some(mix) = &self.input.mix else {
            return self.clone();
        };
        let Layout { d, h, .. } = self.lay;
        let lay = self.lay;
        let mut out = self.clone();
        for i in 0..h {
            let row = &self.weights[lay.w1() + i * d..lay.w1() + (i + 1) * d];
            for j in 0..d {
                out.weights[lay.w1() + i * d + j] =
                    (0..d).map(|t| row[t] * mix.forward[t * d + j]).sum();
            }
        }
        for i in 0..h {
            let col: Vec<f64> = (0..d).map(|o| self.weights[lay.w4() + o * h + i]).collect();
            for (o, v) in mix.unapply(&col).into_iter().enumerate() {
                out.weights[lay.w4() + o * h + i] = v;
            }
        }
        let b4 = mix.unapply(&self.weights[lay.b4()..lay.b4() + d]);
        out.weights[lay.b4()..lay.b4() + d].copy_from_slice(&b4);
        out.input.mix = None;
        out
    }

    /// Rebuilds a model from [`Nlpca::to_params`]' output, checking every length.
    pub fn from_params(params: &NlpcaWeights) -> Result<Nlpca, LearnError> {
        let s = &params.layer_sizes;
        if s.len() != 5 || s[0] != s[4] || s[1] != s[3] || s.contains(&0) {
            return Err(LearnError::InvalidSetting {
                name: "layer_sizes".into(),
                value: format!("{s:?}"),
                why: "must be [d, h, k, h, d] with every size ≥ 1".into(),
            });
        }
        let lay = Layout {
            d: s[0],
            h: s[1],
            k: s[2],
        };
        if params.weights.len() != lay.len() {
            return Err(LearnError::WrongLength {
                what: format!("NlpcaWeights weights for layers {s:?}"),
                expected: lay.len(),
                found: params.weights.len(),
            });
        }
        if params.mean.len() != lay.d {
            return Err(LearnError::WrongLength {
                what: "NlpcaWeights mean".into(),
                expected: lay.d,
                found: params.mean.len(),
            });
        }
        if params.scale.len() != lay.d {
            return Err(LearnError::WrongLength {
                what: "NlpcaWeights scale".into(),
                expected: lay.d,
                found: params.scale.len(),
            });
        }
        if params.scale.iter().any(|s| !(*s > 0.0 && s.is_finite()))
            || params
                .weights
                .iter()
                .chain(&params.mean)
                .any(|v| !v.is_finite())
        {
            return Err(LearnError::Degenerate(
                "NlpcaWeights: scale must be positive and every weight and mean finite".into(),
            ));
        }
        let mix = params
            .input_map
            .as_ref()
            .map(|m| input::Mix::new(lay.d, m, "NlpcaWeights input_map"))
            .transpose()?;
        Ok(Nlpca {
            lay,
            weights: params.weights.clone(),
            input: input::Input {
                mean: params.mean.clone(),
                scale: params.scale.clone(),
                mix,
            },
            report: TrainReport {
                objective: f64::NAN,
                hierarchical_error: f64::NAN,
                subnet_errors: Vec::new(),
                weight_penalty: f64::NAN,
                iterations: 0,
                evaluations: 0,
                start_objective: f64::NAN,
                bound_excess: None,
            },
        })
    }
}

/// Which weights a warm start ([`Nlpca::grow`]) trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Grow {
    /// Every weight: the grown network is trained on the whole objective.
    All,
    /// Only the weights that reach the output through the new component (its encoder row, its
    /// new hidden units and its column into the decoder): the smaller model's sub-networks are
    /// kept as they were, and the new component minimises E_{1..k+1} + 0.01 E_{2..k+1} + ν Σ w²
    /// given them.
    NewOnly,
}

/// The final refinement phase of a trained model ([`Nlpca::refine`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Refine {
    /// Optimiser iterations of the phase's first augmented-Lagrangian round (0: no phase).
    pub iterations: usize,
    /// How far (relative) each term of E_H may rise above its value at the start.
    pub slack: f64,
}

/// The terms of the hierarchical error of a reconstruction, in a model's scaled units.
#[derive(Debug, Clone, PartialEq)]
pub struct Hierarchy {
    /// E_{1..j} for j = 1..k, then E_{2..k} when k ≥ 2.
    pub subnet_errors: Vec<f64>,
    /// E_H = Σ_j E_{1..j} + 0.01 · E_{2..k}.
    pub hierarchical_error: f64,
}

impl Nlpca {
    /// The hierarchical error of this model's own sub-networks on `data` (no weight decay):
    /// what [`TrainReport::hierarchical_error`] is on the training data.
    pub fn hierarchy<R: AsRef<[f64]>>(&self, data: &[R]) -> Result<Hierarchy, LearnError> {
        self.hierarchy_of(data, |x, kept| {
            let mut c = self.encode(x)?;
            for (c, k) in c.iter_mut().zip(kept) {
                if !k {
                    *c = 0.0;
                }
            }
            self.decode(&c)
        })
    }

    /// The hierarchical error, on this model's terms (its k, mean and scale), of any model
    /// that can reconstruct `x` from a subset of k components: `reconstruct(x, kept)` uses
    /// component j where `kept[j]`. With PCA's projection this is E_H of PCA's weights, which
    /// a trained NLPCA's E_H can be compared with.
    pub fn hierarchy_of<R: AsRef<[f64]>>(
        &self,
        data: &[R],
        reconstruct: impl Fn(&[f64], &[bool]) -> Result<Vec<f64>, LearnError>,
    ) -> Result<Hierarchy, LearnError> {
        let k = self.lay.k;
        let mut sets: Vec<Vec<bool>> = (1..=k).map(|j| (0..k).map(|i| i < j).collect()).collect();
        if k >= 2 {
            sets.push((0..k).map(|i| i >= 1).collect());
        }
        let mut errors = vec![0.0; sets.len()];
        for x in data {
            let x = x.as_ref();
            for (e, set) in errors.iter_mut().zip(&sets) {
                let r = self.input.scaled_difference(x, &reconstruct(x, set)?);
                *e += 0.5 * dot(&r, &r);
            }
        }
        let hierarchical_error = errors
            .iter()
            .enumerate()
            .map(|(s, e)| if s < k { *e } else { TAIL_WEIGHT * e })
            .sum();
        Ok(Hierarchy {
            subnet_errors: errors,
            hierarchical_error,
        })
    }
}

/// What a warm start ([`Nlpca::grow`]) tells the training.
#[derive(Default, Clone, Copy)]
struct Warm<'a> {
    /// The indices of the weights trained, all if None.
    free: Option<&'a [usize]>,
    /// The smaller model's full reconstruction error E_{1..k − 1} on the scaled rows.
    smaller: Option<f64>,
}

/// Minimises the objective on the scaled rows from `weights` (under `config.bound`'s bounds)
/// and makes the model (signs fixed).
fn fit(
    lay: Layout,
    mut weights: Vec<f64>,
    input: input::Input,
    scaled: &[Vec<f64>],
    config: &NlpcaConfig,
    warm: Warm<'_>,
) -> Result<Nlpca, LearnError> {
    let free = warm.free;
    let mut objective = TiledObjective::new(lay, scaled, config.weight_decay);
    let start = objective.evaluate(&weights, None);
    let (run, excess) = match config.bound {
        Bound::None => (
            minimise_some(&mut objective, &mut weights, config, free),
            None,
        ),
        Bound::Pca => {
            let caps = constrained::pca_caps(scaled, lay.k, warm.smaller)?;
            let (run, excess) =
                minimise_bounded(&mut objective, &mut weights, config, free, caps, start);
            (run, Some(excess))
        }
    };
    let value = objective.evaluate(&weights, None);
    let penalty = config.weight_decay * dot(&weights, &weights);
    let mut model = Nlpca {
        lay,
        weights,
        input,
        report: TrainReport {
            objective: value,
            hierarchical_error: value - penalty,
            subnet_errors: objective.errors.clone(),
            weight_penalty: penalty,
            iterations: run.iterations,
            evaluations: run.evaluations,
            start_objective: start,
            bound_excess: excess,
        },
    };
    model.fix_signs();
    Ok(model)
}

/// [`minimise`] over the weights `free` (all if None), the others held.
fn minimise_some<O: optim::Objective>(
    objective: &mut O,
    weights: &mut [f64],
    config: &NlpcaConfig,
    free: Option<&[usize]>,
) -> OptimReport {
    let Some(free) = free else {
        return minimise(objective, weights, config);
    };
    let mut sub: Vec<f64> = free.iter().map(|&i| weights[i]).collect();
    let mut masked = Masked {
        inner: objective,
        full: weights.to_vec(),
        grad: vec![0.0; weights.len()],
        free,
    };
    let run = minimise(&mut masked, &mut sub, config);
    for (&i, v) in free.iter().zip(&sub) {
        weights[i] = *v;
    }
    run
}

/// The augmented-Lagrangian rounds of [`Bound::Pca`] (`nlpca/constrained.rs`) from `weights`,
/// whose objective is `start`: (the optimiser's work summed over rounds, the largest relative
/// excess over the caps at the end).
fn minimise_bounded(
    objective: &mut TiledObjective,
    weights: &mut [f64],
    config: &NlpcaConfig,
    free: Option<&[usize]>,
    caps: Vec<f64>,
    start: f64,
) -> (OptimReport, f64) {
    let phi = constrained::Constrained::new(objective, caps, start);
    rounds(phi, weights, config, free)
}

/// The augmented-Lagrangian rounds on Φ from `weights` (in place): the first with `config`'s
/// iterations, each later one with [`constrained::LATER_ROUNDS`] of them, until the largest
/// relative violation is at most [`constrained::FEASIBLE`] or [`constrained::ROUNDS`] are
/// done. Returns the optimiser's work summed over rounds and that violation at the end.
fn rounds(
    mut phi: constrained::Constrained<'_>,
    weights: &mut [f64],
    config: &NlpcaConfig,
    free: Option<&[usize]>,
) -> (OptimReport, f64) {
    let mut total = OptimReport {
        value: f64::NAN,
        iterations: 0,
        evaluations: 0,
    };
    let mut excess = phi.excess(weights);
    let later = NlpcaConfig {
        iterations: ((config.iterations as f64 * constrained::LATER_ROUNDS) as usize).max(1),
        ..config.clone()
    };
    for round in 0..constrained::ROUNDS {
        let cfg = if round == 0 { config } else { &later };
        let run = minimise_some(&mut phi, weights, cfg, free);
        total.iterations += run.iterations;
        total.evaluations += run.evaluations;
        total.value = run.value;
        let before = excess;
        excess = phi.update(weights);
        if excess <= constrained::FEASIBLE {
            break;
        }
        if excess > 0.25 * before {
            phi.mu *= 10.0;
        }
    }
    (total, excess)
}

/// Φ of the refinement phase ([`Nlpca::refine`]) over `bare` (no weight decay): the
/// sub-networks weighed by `base` (the full reconstruction alone), the penalty scaled by the
/// phase's own objective at its start, `full` = E_{1..k} (S of `nlpca/constrained.rs`: the
/// objective at the start, so that μ is relative to what the phase minimises), and μ starting
/// at [`constrained::REFINE_MU0`]. (Until session 11 S was the training's E_H + ν Σ w², a
/// thousand times E_{1..5}: the penalty walls then dwarfed the objective, and the phase's
/// 1000 iterations ended far from its optimum, issue 13.)
fn refine_phi<'a>(
    bare: &'a mut TiledObjective,
    caps: Vec<f64>,
    full: f64,
    base: Vec<f64>,
) -> constrained::Constrained<'a> {
    let mut phi = constrained::Constrained::with_base(bare, caps, full, base);
    phi.mu = constrained::REFINE_MU0;
    phi
}

/// The caps of the refinement phase ([`Nlpca::refine`]): each term `own[s]` of E_H times
/// 1 + slack, and at most PCA's cap `pca[s]` where PCA bounds that level.
fn refine_caps(own: &[f64], pca: &[f64], refine: Refine) -> Vec<f64> {
    own.iter()
        .enumerate()
        .map(|(s, e)| {
            let c = e * (1.0 + refine.slack);
            pca.get(s).map_or(c, |p| c.min(*p))
        })
        .collect()
}

/// The report of a refined model: its objective on the training's terms (`plain`: E_H +
/// ν Σ w²), the excess over PCA's caps, and the iterations of the training (`before`) plus
/// the refinement's (`run`).
fn refined_report(
    plain: &mut TiledObjective,
    weights: &[f64],
    nu: f64,
    scaled: &[Vec<f64>],
    (before, run): (&TrainReport, &OptimReport),
) -> Result<TrainReport, LearnError> {
    let value = plain.evaluate(weights, None);
    let penalty = nu * dot(weights, weights);
    let lay = plain.layout();
    let pca = constrained::pca_caps(scaled, lay.k, None)?;
    let excess = constrained::violations(&plain.errors, &pca)
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max);
    Ok(TrainReport {
        objective: value,
        hierarchical_error: value - penalty,
        subnet_errors: plain.errors.clone(),
        weight_penalty: penalty,
        iterations: before.iterations + run.iterations,
        evaluations: before.evaluations + run.evaluations,
        start_objective: before.start_objective,
        bound_excess: before.bound_excess.map(|_| excess),
    })
}

/// The objective as a function of some of the weights (`free`), the others held at `full`'s.
struct Masked<'a, O> {
    inner: &'a mut O,
    full: Vec<f64>,
    grad: Vec<f64>,
    free: &'a [usize],
}

impl<O> Masked<'_, O> {
    fn place(&mut self, x: &[f64]) {
        for (&i, v) in self.free.iter().zip(x) {
            self.full[i] = *v;
        }
    }
}

impl<O: optim::Objective> optim::Objective for Masked<'_, O> {
    fn value(&mut self, x: &[f64]) -> f64 {
        self.place(x);
        self.inner.value(&self.full)
    }

    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        self.place(x);
        let v = self.inner.value_and_gradient(&self.full, &mut self.grad);
        for (g, &i) in grad.iter_mut().zip(self.free) {
            *g = self.grad[i];
        }
        v
    }
}

/// The data's mean and the per-column factor applied after centring: the column weight times
/// 0.1 / the largest weighted standard deviation (n − 1 normalised); or, with an input map M
/// ([`NlpcaConfig::input_map`]), one factor 0.1 / the largest standard deviation of the mapped
/// columns, and M after it.
fn scaling<R: AsRef<[f64]>>(
    data: &[R],
    d: usize,
    config: &NlpcaConfig,
) -> Result<input::Input, LearnError> {
    let n = data.len();
    if n < 2 {
        return Err(LearnError::Degenerate(
            "NLPCA input has one row: need at least two samples to scale the data".into(),
        ));
    }
    let mut mean = vec![0.0; d];
    for row in data {
        axpy(1.0, row.as_ref(), &mut mean);
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    if let Some(m) = &config.input_map {
        let mix = input::Mix::new(d, m, "NlpcaConfig input_map")?;
        let f = input::mapped_factor(data, &mean, &mix).ok_or_else(no_spread)?;
        return Ok(input::Input {
            mean,
            scale: vec![f; d],
            mix: Some(mix),
        });
    }
    let col_weights = column_weights(config, d)?;
    let mut var = vec![0.0; d];
    for row in data {
        for ((v, x), m) in var.iter_mut().zip(row.as_ref()).zip(&mean) {
            *v += (x - m) * (x - m);
        }
    }
    let max_std = var
        .iter()
        .zip(&col_weights)
        .map(|(v, w)| w * (v / (n - 1) as f64).sqrt())
        .fold(0.0, f64::max);
    if max_std.is_nan() || max_std <= 0.0 {
        return Err(no_spread());
    }
    let scale = col_weights.iter().map(|w| w * 0.1 / max_std).collect();
    Ok(input::Input {
        mean,
        scale,
        mix: None,
    })
}

fn no_spread() -> LearnError {
    LearnError::Degenerate("NLPCA input has zero spread in every column: nothing to learn".into())
}

/// The configured column weights (all 1 unless set), checked against d.
fn column_weights(config: &NlpcaConfig, d: usize) -> Result<Vec<f64>, LearnError> {
    match &config.column_weights {
        None => Ok(vec![1.0; d]),
        Some(w) if w.len() == d => Ok(w.clone()),
        Some(w) => Err(LearnError::WrongLength {
            what: "NlpcaConfig column_weights (one per data column)".into(),
            expected: d,
            found: w.len(),
        }),
    }
}

/// Runs `config`'s minimiser on `objective` from `weights` (in place).
fn minimise<O: optim::Objective>(
    objective: &mut O,
    weights: &mut [f64],
    config: &NlpcaConfig,
) -> OptimReport {
    match config.optimiser {
        Optimiser::ConjugateGradient => {
            optim::conjugate_gradient(objective, weights, config.iterations)
        }
        Optimiser::Lbfgs { memory } => optim::lbfgs(objective, weights, config.iterations, memory),
        Optimiser::LbfgsRestarting {
            memory,
            window,
            stall_tolerance,
            restarts,
            kick,
        } => optim::lbfgs_restarting(
            objective,
            weights,
            &optim::LbfgsSettings {
                max_iterations: config.iterations,
                memory,
                window,
                stall_tolerance,
                restarts,
                kick,
                seed: config.seed ^ KICK_SEED,
            },
        ),
    }
}

#[cfg(test)]
mod tests;
