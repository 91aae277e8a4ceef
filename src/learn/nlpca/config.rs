//! Settings of one NLPCA training: the network size, weight decay, iteration cap, seed, the
//! minimiser and the column weights, and their validation.

use super::Init;
use crate::LearnError;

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
    /// stops early once the restarts are spent; see [`crate::optim::LbfgsSettings`]. The iteration cap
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
    /// A d × d matrix M (row-major, invertible) applied to the centred data instead of
    /// column weights, then one factor so that the largest mapped column has a standard
    /// deviation of 0.1: the error of a reconstruction x̂ is then ½ ‖M (x̂ − x)‖² (times that
    /// factor squared), a quadratic form with cross terms between the columns. For an se(3)
    /// vector and M the Cholesky factor of the mandible vertices' second moments it is the
    /// mean squared vertex displacement, rotation–translation cross terms included
    /// (`jawkit_model::metric::displacement_map`). Cannot be combined with `column_weights`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_map: Option<Vec<f64>>,
    /// Where the weights start ([`Init::Random`], Scholz's, unless set).
    #[serde(default)]
    pub init: Init,
    /// Bounds on the nested errors during training ([`Bound::None`], Scholz's, unless set).
    #[serde(default)]
    pub bound: Bound,
}

/// Which bounds the nested errors E_{1..j} are trained under.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Bound {
    /// None: E_H + ν Σ w² is minimised over every network (Scholz's).
    #[default]
    None,
    /// E_H + ν Σ w² is minimised subject to E_{1..j} ≤ PCA's E_{1..j} on the same data for
    /// every j ≤ k (`nlpca/constrained.rs`): never worse than PCA at any level of the hierarchy.
    Pca,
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
            input_map: None,
            init: Init::Random,
            bound: Bound::None,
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

    /// Refuses settings that cannot train, naming the setting and the valid range.
    pub(super) fn validate(&self) -> Result<(), LearnError> {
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
        if self.input_map.is_some() && self.column_weights.is_some() {
            return bad(
                "input_map",
                "set".into(),
                "set either column_weights or input_map, not both",
            );
        }
        Ok(())
    }
}
