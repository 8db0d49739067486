//! The one error type of the crate.
//!
//! Every public entry point validates its input and reports problems through [`GeomError`]
//! instead of panicking, because callers (the pipeline engine) feed it data produced by neural
//! networks, where empty masks, NaN depths and degenerate point sets are ordinary events.

use thiserror::Error;

/// Why a geometry computation could not produce a meaningful answer.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeomError {
    /// Fewer elements than the algorithm's minimal problem needs.
    #[error("need at least {needed} {what}, got {got}")]
    TooFew {
        /// What was counted (`point pairs`, `frames`).
        what: &'static str,
        /// The minimum.
        needed: usize,
        /// What was given.
        got: usize,
    },
    /// Two inputs that must correspond one-to-one have different lengths or sizes.
    #[error("size mismatch: {what} ({left} vs {right})")]
    SizeMismatch {
        /// Which inputs.
        what: &'static str,
        /// Length or size of the first.
        left: usize,
        /// Length or size of the second.
        right: usize,
    },
    /// The configuration does not determine a unique answer (collinear points, zero area...).
    #[error("degenerate input: {0}")]
    Degenerate(&'static str),
    /// A NaN or infinite value where a finite one is required.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// A parameter outside its valid range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// The valid range, in words.
        reason: &'static str,
    },
    /// A mesh index points past the vertex array.
    #[error("triangle {triangle} references vertex {vertex}, mesh has {count} vertices")]
    BadIndex {
        /// Index of the offending triangle.
        triangle: usize,
        /// The out-of-range vertex index.
        vertex: usize,
        /// Vertices the mesh has.
        count: usize,
    },
}

/// Shorthand used throughout the crate.
pub type Result<T> = std::result::Result<T, GeomError>;
