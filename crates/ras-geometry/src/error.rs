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
        what: &'static str,
        needed: usize,
        got: usize,
    },
    /// Two inputs that must correspond one-to-one have different lengths or sizes.
    #[error("size mismatch: {what} ({left} vs {right})")]
    SizeMismatch {
        what: &'static str,
        left: usize,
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
        name: &'static str,
        reason: &'static str,
    },
    /// A mesh index points past the vertex array.
    #[error("triangle {triangle} references vertex {vertex}, mesh has {count} vertices")]
    BadIndex {
        triangle: usize,
        vertex: usize,
        count: usize,
    },
}

/// Shorthand used throughout the crate.
pub type Result<T> = std::result::Result<T, GeomError>;
