//! The one error type of jawkit-learn: every message names the data, row or setting at fault.

/// What can go wrong when fitting or using a model of this crate.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum LearnError {
    /// The data set has no rows (or rows without columns).
    #[error("{what} is empty: give at least one row with at least one column")]
    Empty {
        /// Which data set.
        what: String,
    },
    /// Not every row has the same number of columns.
    #[error("{what}: row {row} has {found} columns, but row 0 has {expected}")]
    RaggedRow {
        /// Which data set.
        what: String,
        /// The row at fault (0-based).
        row: usize,
        /// The number of columns of row 0.
        expected: usize,
        /// The number of columns of this row.
        found: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what}: row {row}, column {col} is {value}; remove or repair that row")]
    NotFinite {
        /// Which data set.
        what: String,
        /// The row at fault (0-based).
        row: usize,
        /// The column at fault (0-based).
        col: usize,
        /// The value found.
        value: f64,
    },
    /// A vector given to encode/decode has the wrong length.
    #[error("{what}: expected {expected} values, got {found}")]
    WrongLength {
        /// Which call or argument.
        what: String,
        /// The length the model needs.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// A setting is out of its valid range.
    #[error("invalid setting {name} = {value}: {why}")]
    InvalidSetting {
        /// The setting's name.
        name: String,
        /// Its value, as text.
        value: String,
        /// What is wrong and what would be valid.
        why: String,
    },
    /// The data do not allow the requested construction (for example, collinear points for an
    /// alpha shape, or data with zero spread for NLPCA scaling).
    #[error("{0}")]
    Degenerate(String),
}
