//! The error type of the calibration crate. Non-convergence is a result (see [`crate::Termination`]), not an error.

use armcal_kinematics::KinError;

/// What can make a calibration impossible.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// An error from the model or kinematics.
    #[error(transparent)]
    Kinematics(#[from] KinError),
    /// The least-squares core could not start.
    #[error(transparent)]
    Solver(#[from] armcal_lsq::LsqError),
    /// No measurements.
    #[error("the {set} set has no measurements")]
    NoMeasurements {
        /// Which set (`train`, `test`).
        set: String,
    },
    /// The dataset's joint count differs from the model's.
    #[error("the model has {model} joints but the {set} measurements have {data}")]
    JointCountMismatch {
        /// Which set.
        set: String,
        /// Joints of the model.
        model: usize,
        /// Joints in the data.
        data: usize,
    },
    /// Fewer residuals than identifiable parameters.
    #[error(
        "too few measurements: {got} residuals for {needed} identifiable parameters (need at least {needed})"
    )]
    TooFewMeasurements {
        /// Residuals needed.
        needed: usize,
        /// Residuals available.
        got: usize,
    },
    /// The poses carry no information about any parameter (e.g. all identical).
    #[error("the measurements identify only {rank} of the free parameters: {reason}")]
    Degenerate {
        /// Number of identifiable parameters found.
        rank: usize,
        /// Why.
        reason: String,
    },
    /// A measurement value that is not finite.
    #[error("{set} measurement {index}: {what} is not finite")]
    NotFinite {
        /// Which set.
        set: String,
        /// 0-based index.
        index: usize,
        /// Which value.
        what: String,
    },
    /// A named parameter that the model does not have, or an option that does not fit.
    #[error("invalid option: {reason}")]
    InvalidOption {
        /// Why.
        reason: String,
    },
}
