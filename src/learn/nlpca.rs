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
//! order of [`NlpcaParams::weights`]. The default optimiser is L-BFGS with 60 correction pairs
//! and early termination on a relative-improvement tolerance
//! ([`NlpcaConfig::DEFAULT_OPTIMISER`]); Scholz's Polak–Ribière conjugate gradient with a
//! golden-section line search and plain L-BFGS are offered too ([`Optimiser`]). On the bench
//! data the default reaches conjugate gradient's E_H or lower for k = 1..6 at about 1/12 of its
//! cost (table in the crate README). The gradient is analytic (back-propagation for all
//! sub-networks at once, see `Batch::evaluate`).
//!
//! # Component order and sign
//!
//! The hierarchy fixes the order of the components, so no sorting is done afterwards (as in
//! Scholz's method). The sign of each component is fixed after training: component j is
//! flipped (its encoder row and decoder column negated, which leaves every output unchanged)
//! so that the largest-magnitude entry of ∂Φ_gen/∂c_j at c = 0 is positive. Callers that need
//! an anatomical orientation (for example "d1 grows with opening") use
//! [`Nlpca::flip_component`].

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::fastmath::{tanh, tanh_fused_in_place};
use crate::optim::{self, Objective, OptimReport};
use crate::{LearnError, check_rows};

/// Weight of the E_{2..k} term in the hierarchical error (Scholz et al. 2008).
pub const TAIL_WEIGHT: f64 = 0.01;

/// Mixed into [`NlpcaConfig::seed`] for the restart kicks, so they are not the initial weights
/// stream.
const KICK_SEED: u64 = 0x6b69_636b;

/// Which minimiser trains the network.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Optimiser {
    /// Polak–Ribière conjugate gradient with golden-section line search (Scholz's choice).
    ConjugateGradient,
    /// Plain L-BFGS with this many correction pairs and a strong-Wolfe line search.
    Lbfgs {
        /// Number of correction pairs kept (10 is typical).
        memory: usize,
    },
    /// L-BFGS that restarts (memory cleared, small seeded kick) when it stalls on a plateau and
    /// stops early once the restarts are spent; see [`optim::LbfgsSettings`]. The iteration cap
    /// is [`NlpcaConfig::iterations`], the kick seed is derived from [`NlpcaConfig::seed`].
    LbfgsRestarting {
        /// Number of correction pairs kept.
        memory: usize,
        /// Iterations between stall checks.
        window: usize,
        /// Relative decrease per window below which the run counts as stalled.
        stall_tolerance: f64,
        /// Restarts allowed before the run stops.
        restarts: usize,
        /// Relative size of the kick at a restart.
        kick: f64,
    },
}

/// Settings of one NLPCA training.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NlpcaConfig {
    /// Number of nonlinear components k (≥ 1).
    pub components: usize,
    /// Hidden layer width h; `None` means 2 + 2k.
    pub hidden: Option<usize>,
    /// Weight decay ν of the penalty ν Σ w² (all weights and biases); ≥ 0.
    pub weight_decay: f64,
    /// Maximum optimiser iterations (line searches).
    pub iterations: usize,
    /// Seed of the initial weights.
    pub seed: u64,
    /// The minimiser.
    pub optimiser: Optimiser,
    /// Relative weight of each data column in the error (length d, all > 0); `None` weighs
    /// every column alike, as Scholz does. The data are centred, multiplied column by column by
    /// these weights, then by one factor so that the largest weighted column has a standard
    /// deviation of 0.1. Use it when the columns have different units, for example the
    /// radians and millimetres of an se(3) vector, where a lever arm in mm per radian makes
    /// the squared error a squared displacement.
    #[serde(default)]
    pub column_weights: Option<Vec<f64>>,
}

impl NlpcaConfig {
    /// The defaults for `components` components: h = 2 + 2k, ν = 0.001, 3000 iterations,
    /// seed 0, and the default optimiser ([`NlpcaConfig::DEFAULT_OPTIMISER`]).
    pub fn new(components: usize) -> NlpcaConfig {
        NlpcaConfig {
            components,
            hidden: None,
            weight_decay: 0.001,
            iterations: 3000,
            seed: 0,
            optimiser: Self::DEFAULT_OPTIMISER,
            column_weights: None,
        }
    }

    /// The default optimiser: L-BFGS with a long memory (60 correction pairs) that stops early
    /// when the objective falls by less than 1e-5 (relative) over 250 iterations, and no
    /// restarts. On the bench's 833 × 6 jaw-like data it reaches a hierarchical error E_H at or
    /// below Scholz's conjugate gradient's for every k = 1..6 (and for two other weight seeds)
    /// in about a twelfth of the CPU time: 5.7 CPU-seconds for all six trainings instead of
    /// 71 (`cargo bench -p jawkit-learn --bench nlpca`, tables in this crate's README). The
    /// long memory is what escapes the plateaus on which L-BFGS with 10 pairs stopped (k = 5:
    /// E_H 0.855 with m = 10, 0.7497 with m = 60, 0.7508 with conjugate gradient).
    pub const DEFAULT_OPTIMISER: Optimiser = Optimiser::LbfgsRestarting {
        memory: 60,
        window: 250,
        stall_tolerance: 1e-5,
        restarts: 0,
        kick: 0.0,
    };

    /// [`NlpcaConfig::new`] with plain L-BFGS (10 correction pairs, no early stop): about as
    /// fast as the default but it can end on a plateau (k = 5 on the bench data: E_H 14 %
    /// above the default's). Kept for callers that already use it.
    pub fn fast(components: usize) -> NlpcaConfig {
        NlpcaConfig {
            optimiser: Optimiser::Lbfgs { memory: 10 },
            ..NlpcaConfig::new(components)
        }
    }

    /// The hidden width this configuration uses.
    pub fn hidden_units(&self) -> usize {
        self.hidden.unwrap_or(2 + 2 * self.components)
    }

    fn validate(&self) -> Result<(), LearnError> {
        let bad = |name: &str, value: String, why: &str| {
            Err(LearnError::InvalidSetting {
                name: name.to_string(),
                value,
                why: why.to_string(),
            })
        };
        if self.components == 0 {
            return bad("components", "0".into(), "need at least one component");
        }
        if self.hidden == Some(0) {
            return bad("hidden", "0".into(), "need at least one hidden unit");
        }
        if !(self.weight_decay >= 0.0 && self.weight_decay.is_finite()) {
            return bad(
                "weight_decay",
                self.weight_decay.to_string(),
                "must be finite and ≥ 0 (default 0.001)",
            );
        }
        match self.optimiser {
            Optimiser::Lbfgs { memory: 0 } | Optimiser::LbfgsRestarting { memory: 0, .. } => {
                return bad("optimiser.memory", "0".into(), "L-BFGS needs memory ≥ 1");
            }
            Optimiser::LbfgsRestarting {
                stall_tolerance,
                kick,
                ..
            } => {
                if !(stall_tolerance >= 0.0 && stall_tolerance.is_finite()) {
                    return bad(
                        "optimiser.stall_tolerance",
                        stall_tolerance.to_string(),
                        "must be finite and ≥ 0 (default 1e-5)",
                    );
                }
                if !(kick >= 0.0 && kick.is_finite()) {
                    return bad(
                        "optimiser.kick",
                        kick.to_string(),
                        "must be finite and ≥ 0 (default 0)",
                    );
                }
            }
            _ => {}
        }
        if let Some(w) = &self.column_weights
            && let Some(bad_w) = w.iter().find(|w| !(**w > 0.0 && w.is_finite()))
        {
            return bad(
                "column_weights",
                bad_w.to_string(),
                "every column weight must be finite and > 0",
            );
        }
        Ok(())
    }
}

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
}

/// The serialisable state of a trained model, for writing the weights to a table.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NlpcaParams {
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
}

/// Offsets of the layers in the flat parameter vector.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layout {
    d: usize,
    h: usize,
    k: usize,
}

impl Layout {
    fn w1(&self) -> usize {
        0
    }
    fn b1(&self) -> usize {
        self.h * self.d
    }
    fn w2(&self) -> usize {
        self.b1() + self.h
    }
    fn b2(&self) -> usize {
        self.w2() + self.k * self.h
    }
    fn w3(&self) -> usize {
        self.b2() + self.k
    }
    fn b3(&self) -> usize {
        self.w3() + self.h * self.k
    }
    fn w4(&self) -> usize {
        self.b3() + self.h
    }
    fn b4(&self) -> usize {
        self.w4() + self.d * self.h
    }
    fn len(&self) -> usize {
        self.b4() + self.d
    }
    /// Number of sub-networks: k nested ones, plus 2..k when k ≥ 2.
    fn subnets(&self) -> usize {
        if self.k >= 2 { self.k + 1 } else { 1 }
    }
}

#[inline(always)]
fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// Dot product with four fixed partial sums (deterministic, vectorisable).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    crate::fastmath::dot_lanes::<4>(a, b)
}

/// Samples per tile of the evaluation. Every layer works on one tile at a time with its
/// accumulators in registers (six AVX2 vectors), so a weight is loaded once per tile and the
/// six independent vector chains hide the latency of the fused multiply–adds and of tanh.
/// Measured at k = 5, n = 833 on the 2-core dev machine (ms per evaluation with gradient):
/// 8 → 0.56, 16 → 0.47, 20 → 0.46, 24 → 0.44, 28 → 0.49, 32 → 0.51. (Changing it changes
/// results in the last bits: sums over outputs and sub-networks interleave with the tiles.)
const TILE: usize = 24;

/// Lanes of the gradient and error accumulators: each tile's sum over samples is folded into
/// `LANES` partial sums (one vector), and the lanes are added once per evaluation.
const LANES: usize = 4;

/// One value per sample of a tile.
type Tile = [f64; TILE];

/// Partial sums over samples, one per lane.
type Lanes = [f64; LANES];

/// `acc += a · x`, element by element (fused).
#[inline(always)]
fn axpy_tile(acc: &mut Tile, a: f64, x: &Tile) {
    for (acc, x) in acc.iter_mut().zip(x) {
        *acc = a.mul_add(*x, *acc);
    }
}

/// `a · x`, element by element.
#[inline(always)]
fn scale_tile(a: f64, x: &Tile) -> Tile {
    std::array::from_fn(|q| a * x[q])
}

/// `back ⊙ (1 − a²)`: a gradient through tanh, from tanh's output a.
#[inline(always)]
fn through_tanh(back: &Tile, a: &Tile) -> Tile {
    std::array::from_fn(|q| back[q] * (-a[q]).mul_add(a[q], 1.0))
}

/// Adds the tile's values to the lanes: sample q goes to lane q mod `LANES`, in order.
#[inline(always)]
fn add_fold(acc: &mut Lanes, t: &Tile) {
    for c in 0..TILE / LANES {
        for l in 0..LANES {
            acc[l] += t[c * LANES + l];
        }
    }
}

/// Adds the products `a · b` to the lanes (fused): sample q goes to lane q mod `LANES`, in
/// order.
#[inline(always)]
fn add_dot_fold(acc: &mut Lanes, a: &Tile, b: &Tile) {
    for c in 0..TILE / LANES {
        for l in 0..LANES {
            acc[l] = a[c * LANES + l].mul_add(b[c * LANES + l], acc[l]);
        }
    }
}

/// `out[o] = b[o] + Σ_i w[o · inputs.len() + i] · inputs[i]` (a row-major layer), summed over
/// i in order with fused multiply–adds.
#[inline(always)]
fn affine_tiles(out: &mut [Tile], w: &[f64], b: &[f64], inputs: &[Tile]) {
    for (o, (out, row)) in out.iter_mut().zip(w.chunks_exact(inputs.len())).enumerate() {
        let mut acc = [b[o]; TILE];
        for (w, x) in row.iter().zip(inputs) {
            axpy_tile(&mut acc, *w, x);
        }
        *out = acc;
    }
}

/// tanh of every value of `tiles`, one tile (six independent vector chains) at a time.
#[inline(always)]
fn tanh_tiles(tiles: &mut [Tile]) {
    for t in tiles {
        tanh_fused_in_place(t);
    }
}

/// The lanes' total, in a fixed order.
#[inline(always)]
fn reduce(l: &Lanes) -> f64 {
    (l[0] + l[1]) + (l[2] + l[3])
}

/// The training data cut into tiles of [`TILE`] samples (the last one padded with zero samples
/// that a mask removes from every sum), and every buffer of one evaluation. Within a tile the
/// data are feature-major: one [`Tile`] per column, so every layer is a few loops over whole
/// tiles that the compiler turns into vector code, and nothing is allocated per evaluation.
/// Tiles are visited in a fixed order and every sum over samples goes to fixed lanes in a fixed
/// order, so results are reproducible bit for bit (and do not depend on the thread count: one
/// training runs on one thread).
struct Batch {
    lay: Layout,
    nu: f64,
    /// Scaled data: `x[t * d + j]` is column j of tile t.
    x: Vec<Tile>,
    /// 1 for a real sample of the last tile, 0 for padding; `None` when it is full.
    last_mask: Option<Tile>,
    /// Encoder hidden activations (h).
    a1: Vec<Tile>,
    /// Components (k).
    c: Vec<Tile>,
    /// The nested decoder pre-activation, one component added per sub-network (h).
    z: Vec<Tile>,
    /// Per sub-network (subnets × h): the decoder hidden activations, overwritten by their δ
    /// once back-propagated through W4.
    a3: Vec<Tile>,
    /// Output residuals of the current sub-network, times its weight in E_H (d).
    r: Vec<Tile>,
    /// ∂E/∂c (k).
    dc: Vec<Tile>,
    /// Gradient accumulators, one per parameter.
    grad_lanes: Vec<Lanes>,
    /// Σ r² accumulators, one per sub-network.
    err_lanes: Vec<Lanes>,
    /// E_S per sub-network after the last evaluation.
    errors: Vec<f64>,
}

impl Batch {
    fn new(lay: Layout, scaled_rows: &[Vec<f64>], nu: f64) -> Batch {
        let (d, h, k) = (lay.d, lay.h, lay.k);
        let n = scaled_rows.len();
        let tiles = n.div_ceil(TILE);
        let mut x = vec![[0.0; TILE]; tiles * d];
        for (s, row) in scaled_rows.iter().enumerate() {
            let (t, q) = (s / TILE, s % TILE);
            for j in 0..d {
                x[t * d + j][q] = row[j];
            }
        }
        let last_mask = (!n.is_multiple_of(TILE))
            .then(|| std::array::from_fn(|q| if q < n % TILE { 1.0 } else { 0.0 }));
        Batch {
            lay,
            nu,
            x,
            last_mask,
            a1: vec![[0.0; TILE]; h],
            c: vec![[0.0; TILE]; k],
            z: vec![[0.0; TILE]; h],
            a3: vec![[0.0; TILE]; lay.subnets() * h],
            r: vec![[0.0; TILE]; d],
            dc: vec![[0.0; TILE]; k],
            grad_lanes: vec![[0.0; LANES]; lay.len()],
            err_lanes: vec![[0.0; LANES]; lay.subnets()],
            errors: vec![0.0; lay.subnets()],
        }
    }

    /// E_H + ν Σ w², and its gradient when `grad` is given. The forward pass is the same with
    /// and without gradient, so line searches see exactly the values the gradient belongs to.
    ///
    /// Back-propagation through all sub-networks at once: sub-network s keeps the component set
    /// S_s; its decoder error δ_s (h per sample, at the first decoder layer's pre-activation)
    /// reaches component j iff j ∈ S_s, so component j receives D_j = Σ_{s ∋ j} δ_s,
    /// accumulated as a suffix sum over the nested sets plus the 2..k set.
    ///
    /// Multiply–adds are fused (`f64::mul_add`, one rounding), so the result is the same on
    /// every CPU; where the CPU has AVX2 and FMA the code is compiled for them, elsewhere each
    /// fused multiply–add is a libm call (same bits, about 15 times slower on this machine).
    fn evaluate(&mut self, w: &[f64], grad: Option<&mut [f64]>) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            return unsafe { self.evaluate_avx2_fma(w, grad) };
        }
        self.evaluate_body(w, grad)
    }

    /// The same code compiled for AVX2 and FMA (4 lanes instead of SSE2's 2, and the FMA
    /// instruction for `mul_add`). Rust never contracts a·b + c into FMA by itself nor reorders
    /// sums, and `mul_add` is one IEEE rounding on either path, so the results are
    /// bit-identical to the baseline path's.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn evaluate_avx2_fma(&mut self, w: &[f64], grad: Option<&mut [f64]>) -> f64 {
        self.evaluate_body(w, grad)
    }

    #[inline(always)]
    fn evaluate_body(&mut self, w: &[f64], grad: Option<&mut [f64]>) -> f64 {
        let with_grad = grad.is_some();
        if with_grad {
            self.grad_lanes.fill([0.0; LANES]);
        }
        self.err_lanes.fill([0.0; LANES]);
        let tiles = self.x.len() / self.lay.d;
        for t in 0..tiles {
            let mask = if t + 1 == tiles { self.last_mask } else { None };
            self.tile_pass(t, mask.as_ref(), w, with_grad);
        }
        let k = self.lay.k;
        let mut total = 0.0;
        for (s, (e, l)) in self.errors.iter_mut().zip(&self.err_lanes).enumerate() {
            *e = 0.5 * reduce(l);
            total += if s < k { *e } else { TAIL_WEIGHT * *e };
        }
        if let Some(g) = grad {
            for ((g, l), w) in g.iter_mut().zip(&self.grad_lanes).zip(w) {
                *g = reduce(l) + 2.0 * self.nu * w;
            }
        }
        total + self.nu * dot(w, w)
    }

    /// Adds tile `t`'s squared errors to `err_lanes` and, when `with_grad`, its gradient
    /// (without weight decay) to `grad_lanes`. `mask` zeroes the padding's residuals.
    #[inline(always)]
    fn tile_pass(&mut self, t: usize, mask: Option<&Tile>, w: &[f64], with_grad: bool) {
        let Layout { d, h, k } = self.lay;
        let lay = self.lay;
        let subnets = lay.subnets();
        let Batch {
            x,
            a1,
            c,
            z,
            a3,
            r,
            dc,
            grad_lanes: g,
            err_lanes,
            ..
        } = self;
        let x = &x[t * d..(t + 1) * d];
        let (w1, w2, w3, w4) = (
            &w[lay.w1()..lay.b1()],
            &w[lay.w2()..lay.b2()],
            &w[lay.w3()..lay.b3()],
            &w[lay.w4()..lay.b4()],
        );
        // Encoder.
        affine_tiles(a1, w1, &w[lay.b1()..lay.w2()], x);
        tanh_tiles(a1);
        affine_tiles(c, w2, &w[lay.b2()..lay.w3()], a1);
        // Decoder, once per sub-network: the nested ones add one component each to z.
        for i in 0..h {
            z[i] = [w[lay.b3() + i]; TILE];
        }
        for s in 0..subnets {
            let a3 = &mut a3[s * h..(s + 1) * h];
            for i in 0..h {
                a3[i] = if s < k {
                    axpy_tile(&mut z[i], w3[i * k + s], &c[s]);
                    z[i]
                } else {
                    // 2..k: the full pre-activation without component 1.
                    let w0 = w3[i * k];
                    std::array::from_fn(|q| (-w0).mul_add(c[0][q], z[i][q]))
                };
            }
            tanh_tiles(a3);
            let err = &mut err_lanes[s];
            affine_tiles(r, w4, &w[lay.b4()..], a3);
            for o in 0..d {
                let mut y = r[o];
                for q in 0..TILE {
                    y[q] -= x[o][q];
                }
                if let Some(m) = mask {
                    y = std::array::from_fn(|q| y[q] * m[q]);
                }
                add_dot_fold(err, &y, &y);
                r[o] = if s < k {
                    y
                } else {
                    scale_tile(TAIL_WEIGHT, &y)
                };
            }
            if !with_grad {
                continue;
            }
            for o in 0..d {
                add_fold(&mut g[lay.b4() + o], &r[o]);
            }
            let g4 = &mut g[lay.w4()..lay.b4()];
            for i in 0..h {
                let a = a3[i];
                let mut back = scale_tile(w4[i], &r[0]);
                add_dot_fold(&mut g4[i], &r[0], &a);
                for o in 1..d {
                    add_dot_fold(&mut g4[o * h + i], &r[o], &a);
                    axpy_tile(&mut back, w4[o * h + i], &r[o]);
                }
                // δ_s = (W4ᵀ dy) ⊙ (1 − a3²), stored over a3.
                a3[i] = through_tanh(&back, &a);
            }
        }
        if !with_grad {
            return;
        }
        // Component j receives D_j = Σ_{s ≥ j} δ_s (nested sets), plus δ_tail for j ≥ 1.
        let tail = subnets > k;
        let a3 = &*a3;
        for i in 0..h {
            let mut running = a3[(k - 1) * h + i];
            for j in (0..k).rev() {
                if j < k - 1 {
                    let delta = &a3[j * h + i];
                    for q in 0..TILE {
                        running[q] += delta[q];
                    }
                }
                let dj: Tile = if tail && j >= 1 {
                    let tail = &a3[k * h + i];
                    std::array::from_fn(|q| running[q] + tail[q])
                } else {
                    running
                };
                add_dot_fold(&mut g[lay.w3() + i * k + j], &dj, &c[j]);
                if i == 0 {
                    dc[j] = scale_tile(w3[j], &dj);
                } else {
                    axpy_tile(&mut dc[j], w3[i * k + j], &dj);
                }
            }
            // ∂E/∂b3 = Σ_s δ_s: the nested sets' sum is the last running sum.
            if tail {
                for q in 0..TILE {
                    running[q] += a3[k * h + i][q];
                }
            }
            add_fold(&mut g[lay.b3() + i], &running);
        }
        // Encoder.
        for j in 0..k {
            add_fold(&mut g[lay.b2() + j], &dc[j]);
        }
        for i in 0..h {
            let a = a1[i];
            let mut back = scale_tile(w2[i], &dc[0]);
            add_dot_fold(&mut g[lay.w2() + i], &dc[0], &a);
            for j in 1..k {
                add_dot_fold(&mut g[lay.w2() + j * h + i], &dc[j], &a);
                axpy_tile(&mut back, w2[j * h + i], &dc[j]);
            }
            let delta = through_tanh(&back, &a);
            add_fold(&mut g[lay.b1() + i], &delta);
            for j in 0..d {
                add_dot_fold(&mut g[lay.w1() + i * d + j], &delta, &x[j]);
            }
        }
    }
}

impl Objective for Batch {
    fn value(&mut self, x: &[f64]) -> f64 {
        self.evaluate(x, None)
    }
    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        self.evaluate(x, Some(grad))
    }
}

/// A trained hierarchical NLPCA model.
#[derive(Debug, Clone, PartialEq)]
pub struct Nlpca {
    lay: Layout,
    weights: Vec<f64>,
    mean: Vec<f64>,
    scale: Vec<f64>,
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
        let mut var = vec![0.0; d];
        for row in data {
            for ((v, x), m) in var.iter_mut().zip(row.as_ref()).zip(&mean) {
                *v += (x - m) * (x - m);
            }
        }
        let col_weights = match &config.column_weights {
            None => vec![1.0; d],
            Some(w) if w.len() == d => w.clone(),
            Some(w) => {
                return Err(LearnError::WrongLength {
                    what: "NlpcaConfig column_weights (one per data column)".into(),
                    expected: d,
                    found: w.len(),
                });
            }
        };
        let max_std = var
            .iter()
            .zip(&col_weights)
            .map(|(v, w)| w * (v / (n - 1) as f64).sqrt())
            .fold(0.0, f64::max);
        if max_std.is_nan() || max_std <= 0.0 {
            return Err(LearnError::Degenerate(
                "NLPCA input has zero spread in every column: nothing to learn".into(),
            ));
        }
        let scale: Vec<f64> = col_weights.iter().map(|w| w * 0.1 / max_std).collect();
        let scaled: Vec<Vec<f64>> = data
            .iter()
            .map(|row| {
                row.as_ref()
                    .iter()
                    .zip(&mean)
                    .zip(&scale)
                    .map(|((x, m), s)| (x - m) * s)
                    .collect()
            })
            .collect();
        let lay = Layout {
            d,
            h: config.hidden_units(),
            k: config.components,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut weights: Vec<f64> = (0..lay.len())
            .map(|_| rng.random::<f64>() * 0.2 - 0.1)
            .collect();
        let mut batch = Batch::new(lay, &scaled, config.weight_decay);
        let run = match config.optimiser {
            Optimiser::ConjugateGradient => {
                optim::conjugate_gradient(&mut batch, &mut weights, config.iterations)
            }
            Optimiser::Lbfgs { memory } => {
                optim::lbfgs(&mut batch, &mut weights, config.iterations, memory)
            }
            Optimiser::LbfgsRestarting {
                memory,
                window,
                stall_tolerance,
                restarts,
                kick,
            } => optim::lbfgs_restarting(
                &mut batch,
                &mut weights,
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
        };
        let objective = batch.evaluate(&weights, None);
        let penalty = config.weight_decay * dot(&weights, &weights);
        let mut model = Nlpca {
            lay,
            weights,
            mean,
            scale,
            report: TrainReport {
                objective,
                hierarchical_error: objective - penalty,
                subnet_errors: batch.errors.clone(),
                weight_penalty: penalty,
                iterations: run.iterations,
                evaluations: run.evaluations,
            },
        };
        for j in 0..k_of(&model) {
            let jac = model.decoder_jacobian_at_zero(j);
            let largest = jac
                .iter()
                .fold(0.0f64, |b, v| if v.abs() > b.abs() { *v } else { b });
            if largest < 0.0 {
                model.flip_component(j);
            }
        }
        Ok(model)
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
        &self.mean
    }

    /// The factor applied to each column after centring (column weight × 0.1 / largest
    /// weighted std).
    pub fn scale(&self) -> &[f64] {
        &self.scale
    }

    /// Φ_extr: the k components of `x` (original units in).
    pub fn encode(&self, x: &[f64]) -> Result<Vec<f64>, LearnError> {
        let Layout { d, h, k } = self.lay;
        if x.len() != d {
            return Err(LearnError::WrongLength {
                what: "Nlpca::encode x".into(),
                expected: d,
                found: x.len(),
            });
        }
        let w = &self.weights;
        let lay = self.lay;
        let xs: Vec<f64> = x
            .iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((x, m), s)| (x - m) * s)
            .collect();
        let a1: Vec<f64> = (0..h)
            .map(|i| {
                let mut z = w[lay.b1() + i];
                for (j, x) in xs.iter().enumerate() {
                    z += w[lay.w1() + i * d + j] * x;
                }
                tanh(z)
            })
            .collect();
        Ok((0..k)
            .map(|j| {
                let mut c = w[lay.b2() + j];
                for (i, a) in a1.iter().enumerate() {
                    c += w[lay.w2() + j * h + i] * a;
                }
                c
            })
            .collect())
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
        Ok(decode_one(self.lay, &self.weights, c)
            .iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((y, m), s)| y / s + m)
            .collect())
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

    /// The decoder's parameters (W3, b3, W4, b4 in the layout of [`NlpcaParams::weights`]).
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
            for o in 0..d {
                // y = ys / scale + mean, so ∂L/∂ys = u / scale.
                let dy = u[o] / self.scale[o];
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
        struct Tune<'a> {
            model: Nlpca,
            codes: &'a [Vec<f64>],
            targets: Vec<Vec<f64>>,
            nu: f64,
        }
        impl Objective for Tune<'_> {
            fn value(&mut self, p: &[f64]) -> f64 {
                let mut g = vec![0.0; p.len()];
                self.value_and_gradient(p, &mut g)
            }
            fn value_and_gradient(&mut self, p: &[f64], grad: &mut [f64]) -> f64 {
                self.model.set_decoder_params(p).expect("length checked");
                let s = self.model.scale.clone();
                let mut e = 0.0;
                let upstream: Vec<Vec<f64>> = self
                    .codes
                    .iter()
                    .zip(&self.targets)
                    .map(|(c, t)| {
                        let y = self.model.decode(c).expect("length checked");
                        y.iter()
                            .zip(t)
                            .zip(&s)
                            .map(|((y, t), s)| {
                                let r = (y - t) * s;
                                e += 0.5 * r * r;
                                // ∂(½ r²)/∂y = r · s.
                                r * s
                            })
                            .collect()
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
        let codes: Vec<Vec<f64>> = codes.iter().map(|c| c.as_ref().to_vec()).collect();
        let mut tune = Tune {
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

    /// The serialisable state (layer sizes, flat weights, mean, scale).
    pub fn to_params(&self) -> NlpcaParams {
        let Layout { d, h, k } = self.lay;
        NlpcaParams {
            layer_sizes: vec![d, h, k, h, d],
            weights: self.weights.clone(),
            mean: self.mean.clone(),
            scale: self.scale.clone(),
        }
    }

    /// Rebuilds a model from [`Nlpca::to_params`]' output, checking every length.
    pub fn from_params(params: &NlpcaParams) -> Result<Nlpca, LearnError> {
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
                what: format!("NlpcaParams weights for layers {s:?}"),
                expected: lay.len(),
                found: params.weights.len(),
            });
        }
        if params.mean.len() != lay.d {
            return Err(LearnError::WrongLength {
                what: "NlpcaParams mean".into(),
                expected: lay.d,
                found: params.mean.len(),
            });
        }
        if params.scale.len() != lay.d {
            return Err(LearnError::WrongLength {
                what: "NlpcaParams scale".into(),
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
                "NlpcaParams: scale must be positive and every weight and mean finite".into(),
            ));
        }
        Ok(Nlpca {
            lay,
            weights: params.weights.clone(),
            mean: params.mean.clone(),
            scale: params.scale.clone(),
            report: TrainReport {
                objective: f64::NAN,
                hierarchical_error: f64::NAN,
                subnet_errors: Vec::new(),
                weight_penalty: f64::NAN,
                iterations: 0,
                evaluations: 0,
            },
        })
    }
}

fn k_of(m: &Nlpca) -> usize {
    m.lay.k
}

/// Decoder of one code vector in scaled units, with the same operation order as the batch.
fn decode_one(lay: Layout, w: &[f64], c: &[f64]) -> Vec<f64> {
    let Layout { d, h, k } = lay;
    let a: Vec<f64> = (0..h)
        .map(|i| {
            let mut z = w[lay.b3() + i];
            for (j, c) in c.iter().enumerate() {
                z += w[lay.w3() + i * k + j] * c;
            }
            tanh(z)
        })
        .collect();
    (0..d)
        .map(|o| {
            let mut y = w[lay.b4() + o];
            for (i, a) in a.iter().enumerate() {
                y += w[lay.w4() + o * h + i] * a;
            }
            y
        })
        .collect()
}

#[cfg(test)]
mod tests;
