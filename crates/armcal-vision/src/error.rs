//! The error type of the vision crate.

use std::path::{Path, PathBuf};

/// Everything that can go wrong in the vision crate. Rejected frames are not errors: see the rejection types.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// Camera intrinsics that cannot be used.
    #[error("invalid camera intrinsics: {reason}")]
    InvalidCamera {
        /// What is wrong.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file could be read but its content is wrong.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the line or key where known.
        message: String,
    },
    /// Too few correspondences or points for an estimate.
    #[error("too few points: needed {needed}, got {got}")]
    TooFewPoints {
        /// How many are needed.
        needed: usize,
        /// How many there were.
        got: usize,
    },
    /// Two inputs that must correspond one to one have different lengths.
    #[error("mismatched lengths: {what} ({left} vs {right})")]
    MismatchedLengths {
        /// Which inputs.
        what: &'static str,
        /// Length of the first.
        left: usize,
        /// Length of the second.
        right: usize,
    },
    /// An input value is NaN or infinite.
    #[error("non-finite input: {what}")]
    NonFinite {
        /// Which input.
        what: String,
    },
    /// A pose or calibration estimate could not be computed (degenerate geometry, divergence).
    #[error("estimation failed: {reason}")]
    EstimationFailed {
        /// Why.
        reason: String,
    },
    /// The least-squares core could not start.
    #[error(transparent)]
    Solver(#[from] armcal_lsq::LsqError),
    /// A board description that cannot be used.
    #[error("invalid board: {key}: {reason}")]
    InvalidBoard {
        /// The offending key.
        key: String,
        /// What is wrong.
        reason: String,
    },
}

impl VisionError {
    /// The [`VisionError::Io`] of the file at `path`, for `.map_err(VisionError::io(path))`.
    pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> VisionError + '_ {
        move |source| VisionError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
