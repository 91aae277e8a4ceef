//! jawkit-learn: the generic learning maths behind the jaw model.
//!
//! Nothing in this crate knows about jaws, files or stages: it takes plain `n × d` data (one
//! sample per row, given as any slice of rows such as `&[[f64; 6]]` or `&[Vec<f64>]`) and returns
//! plain numbers, so the model stages can test and reuse each piece on its own.
//!
//! - [`pca`]: linear principal component analysis (the paper's §3.2.1 baseline).
//! - [`nlpca`]: Scholz's hierarchical nonlinear PCA, an auto-encoder whose components are ordered
//!   like PCA's (the paper's §3.2.2).
//! - [`optim`]: the optimisers NLPCA trains with (L-BFGS, the default with a long memory and
//!   early stopping, and Polak–Ribière conjugate gradient with a golden-section line search),
//!   public so that a stage can fine-tune composed decoders with the same machinery.
//! - [`alpha`]: 2-D alpha shapes on spade's Delaunay triangulation, for the paper's
//!   d1-dependent bounds of d2 and d3 (Fig. 7).

#![warn(missing_docs)]

pub mod alpha;
mod error;
mod fastmath;
pub mod nlpca;
pub mod optim;
pub mod pca;

pub use alpha::AlphaShape;
pub use error::LearnError;
pub use nlpca::{
    Bound, Grow, Hierarchy, Init, Nlpca, NlpcaConfig, NlpcaWeights, Optimiser, Refine, TrainReport,
};
pub use optim::{Objective, OptimReport};
pub use pca::Pca;

/// Checks that `rows` is a non-empty, rectangular, finite `n × d` data set and returns `d`.
///
/// `what` names the data in error messages (for example "PCA input").
pub(crate) fn check_rows<R: AsRef<[f64]>>(rows: &[R], what: &str) -> Result<usize, LearnError> {
    let first = rows.first().ok_or_else(|| LearnError::Empty {
        what: what.to_string(),
    })?;
    let d = first.as_ref().len();
    if d == 0 {
        return Err(LearnError::Empty {
            what: format!("{what} (rows have no columns)"),
        });
    }
    for (i, row) in rows.iter().enumerate() {
        let row = row.as_ref();
        if row.len() != d {
            return Err(LearnError::RaggedRow {
                what: what.to_string(),
                row: i,
                expected: d,
                found: row.len(),
            });
        }
        if let Some(col) = row.iter().position(|v| !v.is_finite()) {
            return Err(LearnError::NotFinite {
                what: what.to_string(),
                row: i,
                col,
                value: row[col],
            });
        }
    }
    Ok(d)
}
