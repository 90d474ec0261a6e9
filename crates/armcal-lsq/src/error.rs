//! The error type of the least-squares core. Non-convergence is a result ([`crate::Termination`]).

/// What keeps the core from starting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LsqError {
    /// The problem cannot be evaluated at the start (e.g. a point behind the camera).
    #[error("the least-squares problem cannot be evaluated at its start: {reason}")]
    InfeasibleStart {
        /// Which problem, in words.
        reason: String,
    },
    /// The mask of fixed parameters does not match the problem's dimension.
    #[error(
        "the mask of fixed parameters has {got} entries but the problem has {expected} parameters"
    )]
    MaskLength {
        /// The problem's dimension.
        expected: usize,
        /// Entries in the mask.
        got: usize,
    },
    /// A residual block's Jacobian or whitening matrix had the wrong length (a bug in the problem).
    #[error("a residual block's Jacobian or whitening matrix has the wrong length")]
    MalformedBlock,
}
