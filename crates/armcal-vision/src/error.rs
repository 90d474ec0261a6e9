//! The error type of the vision crate.

use std::path::PathBuf;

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
}
