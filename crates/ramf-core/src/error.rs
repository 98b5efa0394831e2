//! One error type for the whole core: user input never panics, it returns one of these.

use thiserror::Error;

/// Everything that can go wrong in `ramf-core`.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A parameter is outside its valid range (negative σ, zero steps, ...).
    #[error("{name}: {reason} (got {value})")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// A vector or matrix has the wrong size.
    #[error("{what}: expected dimension {expected}, got {got}")]
    DimensionMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what}: contains NaN or infinity")]
    NonFinite { what: &'static str },
    /// A covariance matrix is not symmetric.
    #[error("{what}: covariance is not symmetric")]
    NotSymmetric { what: &'static str },
    /// A covariance matrix is not positive definite (its Cholesky factorization failed).
    #[error("{what}: covariance is not positive definite")]
    NotPositiveDefinite { what: &'static str },
    /// An estimator name that does not exist.
    #[error("unknown estimator '{0}' (known: {1})")]
    UnknownEstimator(String, String),
    /// A scenario that cannot be simulated or run.
    #[error("scenario: {0}")]
    InvalidScenario(String),
    /// A problem too large for the chosen estimator (its cost would explode).
    #[error("{0}")]
    TooLarge(String),
    /// An option key that does not exist; `scope` prefixes the message (e.g. "ramf_options: ").
    #[error("{scope}unknown key '{key}' (known: {known})")]
    UnknownOption {
        scope: &'static str,
        key: String,
        known: String,
    },
    /// An option given a value of the wrong kind.
    #[error("{key}: {message}")]
    InvalidOption { key: String, message: String },
    /// An argument of an entry point (array, control, scan) that is malformed.
    #[error("{0}")]
    InvalidArgument(String),
    /// An estimator that lost track of the state beyond what its model can represent (the
    /// message says what, and what keeps going).
    #[error("{0}")]
    Diverged(String),
    /// A broken invariant of the core itself: a bug, never the user's input.
    #[error("internal error: {0}")]
    Internal(String),
    /// An error an estimator met at a step of a run (0: the scan at the start pose).
    #[error("step {step}: {source}")]
    AtStep { step: usize, source: Box<Error> },
}

impl Error {
    /// The error itself, under any step it was met at.
    pub fn cause(&self) -> &Error {
        match self {
            Error::AtStep { source, .. } => source.cause(),
            e => e,
        }
    }

    /// This error as met at `step` of a run.
    pub fn at_step(self, step: usize) -> Error {
        Error::AtStep {
            step,
            source: Box::new(self),
        }
    }
}

/// Result with the core's error type.
pub type Result<T> = std::result::Result<T, Error>;

/// Checks that `value` is finite and ≥ 0: the rule for every σ, range and count-like input.
pub fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    if !value.is_finite() || value < 0.0 {
        return Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be finite and >= 0",
        });
    }
    Ok(value)
}

/// Checks that a count is at least 1: the rule for particles, steps between fusions, track
/// counts and size limits.
pub fn at_least_one(name: &'static str, value: u64) -> Result<()> {
    if value == 0 {
        return Err(Error::InvalidParameter {
            name,
            value: 0.0,
            reason: "must be at least 1",
        });
    }
    Ok(())
}

/// Checks that `value` is finite and > 0.
pub fn positive(name: &'static str, value: f64) -> Result<f64> {
    if !value.is_finite() || value <= 0.0 {
        return Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        });
    }
    Ok(value)
}

/// Checks that a probability lies in (0, 1) (NaN fails): the rule for gate masses.
pub fn probability(name: &'static str, value: f64) -> Result<f64> {
    if !(value > 0.0 && value < 1.0) {
        return Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be in (0, 1)",
        });
    }
    Ok(value)
}
