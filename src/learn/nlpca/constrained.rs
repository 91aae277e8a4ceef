//! Scholz's hierarchical objective under PCA's bounds ([`super::Bound::Pca`]): minimise
//!
//! E_H + ν Σ w²  subject to  E_{1..j} ≤ B_j  for j = 1..k,
//!
//! where B_j = ½ Σ_{i > j} σ_i² is the nested error of PCA with j components on the same
//! (centred, scaled) data, σ_i its singular values: the least squared error any linear model
//! with j components reaches.
//!
//! # Why this is still Scholz's method
//!
//! The objective is unchanged, E_H with its weights and the weight decay; only the set of
//! networks it is minimised over shrinks, to those that reconstruct at least as well as PCA at
//! every level of the hierarchy. The tanh network contains the linear auto-encoder, and the
//! linear auto-encoder that is optimal at every level at once is PCA ([`super::init`]), so the
//! unconstrained optimum of E_H is never worse than PCA's E_H; but E_H is a sum in which the
//! last levels weigh almost nothing (E_{1..5} is about 1/2000 of E_1 on jaw data), so an
//! optimiser that lowers E_H may make E_{1..k}, the full reconstruction, several times worse
//! than PCA's while curving the first component (issue 13). The bounds say what a nonlinear
//! generalisation of PCA must keep: each nested reconstruction at least as good as the linear
//! one. PCA's own weights satisfy them with equality (to the tanh's curvature at the start,
//! [`super::Init::Pca`]), so the constrained optimum is never worse than PCA at any level and
//! its E_H is at most PCA's E_H. The bounds are PCA's, computed from the data, never a
//! target: nothing here looks at a test error.
//!
//! # Method
//!
//! An augmented Lagrangian for inequality constraints (Nocedal and Wright, 2nd ed., §17.4),
//! with the relative violations g_j = E_{1..j} / c_j − 1, c_j = B_j + τ:
//!
//! Φ(w) = E_H + ν Σ w² + (S / 2μ) Σ_j [max(0, λ_j + μ g_j)² − λ_j²]
//!
//! S is the objective at the start (so μ is dimensionless), τ = [`SLACK`] times the data's
//! total ½ Σ ‖x‖² (a floor for a bound of zero, as B_d is).
//! ∂Φ/∂E_{1..j} = 1 + S max(0, λ_j + μ g_j) / c_j, so each evaluation is one forward pass of
//! the kernel for the errors (its state kept) and one backward pass for the gradient with the
//! sub-networks weighted by these derivatives. Each round minimises
//! Φ with the configured optimiser, then updates λ_j ← max(0, λ_j + μ g_j), and multiplies μ by
//! 10 where the largest violation did not fall to a quarter. The rounds stop once every
//! g_j ≤ [`FEASIBLE`], or after [`ROUNDS`]; the first round may use the configured iterations,
//! each later one [`LATER_ROUNDS`] of them.
//!
//! # Levels PCA does not bound, and grown models
//!
//! At j ≥ d PCA reconstructs exactly (B_j = 0), which no tanh network can, so PCA gives no
//! bound there. A model grown from one with k − 1 components ([`super::Nlpca::grow`], the
//! chain) is also held at its new level to the smaller model's full reconstruction:
//! E_{1..k} ≤ E_{1..k−1} of the k − 1 model (+ τ), the cap being the lower of this and PCA's.
//! A component more should never reconstruct worse; the warm start meets this bound (its new
//! component starts at the best rank-one fit to the smaller model's residual), and at k = d it
//! is the only bound of the last level. (Holding the new level to the warm start's own
//! E_{1..k}, a tighter cap, was measured and made actor-a's NLPCA-4..6 worse in mm: issue 13.)

use super::kernel::{TiledObjective, default_weights, dot};
use crate::optim::Objective;
use crate::{LearnError, Pca};

/// The floor of the bounds, relative to the data's total ½ Σ ‖x‖².
pub const SLACK: f64 = 1e-7;

/// The largest relative violation g_j that counts as feasible.
pub const FEASIBLE: f64 = 1e-4;

/// The most augmented-Lagrangian rounds.
pub const ROUNDS: usize = 4;

/// The penalty parameter μ of the first round.
const MU0: f64 = 100.0;

/// The penalty parameter μ of the refinement phase's first round (`super::Nlpca::refine`),
/// whose S is its own objective E_{1..k} at the start: there a relative violation g of a cap
/// costs S μ g² / 2, so a 1 % excess costs 5 % of the objective, firm enough that the four
/// rounds end feasible (with μ = [`MU0`] some phases ended infeasible and were discarded) and
/// soft enough that the optimiser can walk along the caps (issue 13, session 11: at 1e4 the
/// phase lowered E_{1..k} less; both kept NLPCA-k ≤ PCA-k on every actor-seed measured).
pub const REFINE_MU0: f64 = 1e3;

/// The iteration cap of every round after the first, as a fraction of the configured one.
pub const LATER_ROUNDS: f64 = 0.25;

/// The caps c_j = B_j + τ on E_{1..j} for the centred and scaled rows (module docs), for
/// j = 1..min(k, d − 1): at j ≥ d PCA reconstructs exactly, which no tanh network can, so
/// PCA gives no bound there. `smaller`: for a model grown from one with k − 1 components, that
/// model's E_{1..k−1} on these rows; the new level k is then capped by it too (module docs).
pub(super) fn pca_caps(
    scaled: &[Vec<f64>],
    k: usize,
    smaller: Option<f64>,
) -> Result<Vec<f64>, LearnError> {
    let d = scaled.first().map_or(0, Vec::len);
    let pca = Pca::fit(scaled)?;
    let total: f64 = 0.5 * scaled.iter().map(|x| dot(x, x)).sum::<f64>();
    let tau = SLACK * total;
    let s2: Vec<f64> = pca.singular_values.iter().map(|s| s * s).collect();
    let mut caps: Vec<f64> = (1..=k.min(d.saturating_sub(1)))
        .map(|j| 0.5 * s2.iter().skip(j).sum::<f64>() + tau)
        .collect();
    if let Some(e) = smaller {
        let own = e + tau;
        if let Some(c) = caps.get_mut(k - 1) {
            *c = c.min(own);
        } else if caps.len() + 1 == k {
            caps.push(own);
        }
    }
    Ok(caps)
}

/// The relative violations g_j = E_{1..j} / c_j − 1 of the nested errors `errors`.
pub(super) fn violations(errors: &[f64], caps: &[f64]) -> Vec<f64> {
    caps.iter().zip(errors).map(|(c, e)| e / c - 1.0).collect()
}

/// Φ of the module docs over a [`TiledObjective`], with multipliers λ and penalty μ.
pub(super) struct Constrained<'a> {
    inner: &'a mut TiledObjective,
    caps: Vec<f64>,
    /// λ_j, one per bound.
    pub(super) lambda: Vec<f64>,
    /// μ.
    pub(super) mu: f64,
    scale: f64,
    base: Vec<f64>,
}

impl<'a> Constrained<'a> {
    /// Φ over `inner` with the caps `caps` (one per nested sub-network), λ = 0, μ = [`MU0`] and
    /// S = `scale`.
    pub(super) fn new(inner: &'a mut TiledObjective, caps: Vec<f64>, scale: f64) -> Self {
        let base = default_weights(inner.layout());
        Self::with_base(inner, caps, scale, base)
    }

    /// [`Constrained::new`] with the sub-networks weighed by `base` in the plain objective
    /// instead of E_H's weights (the refinement phase: only the full reconstruction).
    pub(super) fn with_base(
        inner: &'a mut TiledObjective,
        caps: Vec<f64>,
        scale: f64,
        base: Vec<f64>,
    ) -> Self {
        Constrained {
            lambda: vec![0.0; caps.len()],
            inner,
            caps,
            mu: MU0,
            scale,
            base,
        }
    }

    /// max(0, λ_j + μ g_j) per bound, from the last evaluation's errors.
    fn shifted(&self) -> Vec<f64> {
        violations(&self.inner.errors, &self.caps)
            .iter()
            .zip(&self.lambda)
            .map(|(g, l)| (l + self.mu * g).max(0.0))
            .collect()
    }

    /// E_H + ν Σ w² (`plain`, from the default weights) plus the penalty.
    fn with_penalty(&self, plain: f64) -> f64 {
        let p: f64 = self
            .shifted()
            .iter()
            .zip(&self.lambda)
            .map(|(s, l)| s * s - l * l)
            .sum();
        plain + self.scale / (2.0 * self.mu) * p
    }

    /// E_H + ν Σ w² at `w`, with the default weights (and the errors of `w` in `inner`).
    fn plain(&mut self, w: &[f64]) -> f64 {
        self.inner.set_subnet_weights(&self.base);
        self.inner.evaluate(w, None)
    }

    /// The largest relative violation max_j g_j at `w`.
    pub(super) fn excess(&mut self, w: &[f64]) -> f64 {
        self.plain(w);
        violations(&self.inner.errors, &self.caps)
            .iter()
            .fold(f64::NEG_INFINITY, |m, v| m.max(*v))
    }

    /// The multiplier update after a round at `w`; returns the largest violation there.
    pub(super) fn update(&mut self, w: &[f64]) -> f64 {
        let excess = self.excess(w);
        self.lambda = self.shifted();
        excess
    }
}

impl Objective for Constrained<'_> {
    fn value(&mut self, w: &[f64]) -> f64 {
        let plain = self.plain(w);
        self.with_penalty(plain)
    }

    /// One forward pass (the errors, kept), then one backward pass with the sub-networks
    /// weighted by ∂Φ/∂E_S at those errors.
    fn value_and_gradient(&mut self, w: &[f64], grad: &mut [f64]) -> f64 {
        self.inner.set_subnet_weights(&self.base);
        let plain = self.inner.forward(w);
        let value = self.with_penalty(plain);
        let mut weights = self.base.clone();
        for ((w, s), c) in weights.iter_mut().zip(self.shifted()).zip(&self.caps) {
            *w += self.scale * s / c;
        }
        self.inner.set_subnet_weights(&weights);
        self.inner.backward(w, grad);
        self.inner.set_subnet_weights(&self.base);
        value
    }
}
