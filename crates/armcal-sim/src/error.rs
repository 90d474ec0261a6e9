//! The error type of the simulation crate.

use std::path::PathBuf;

use armcal_kinematics::KinError;
use armcal_vision::VisionError;

/// What can go wrong in a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// From the model or kinematics.
    #[error(transparent)]
    Kinematics(#[from] KinError),
    /// From the vision crate (camera model, board, pattern, their files).
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// Too few joint states put the tool where the camera sees it.
    #[error(
        "found only {found} of {wanted} joint states with the tool visible above the table: widen the workspace or move the camera"
    )]
    WorkspaceTooSmall {
        /// States found.
        found: usize,
        /// States wanted.
        wanted: usize,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A bench file that cannot be used.
    #[error("{path}: {message}")]
    BenchFile {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the key.
        message: String,
    },
    /// No built-in bench of that name.
    #[error("unknown built-in bench `{name}` (known: {known}); give a bench file instead")]
    UnknownBench {
        /// The name asked for.
        name: String,
        /// The built-in names.
        known: String,
    },
    /// The model has no flange frame (no rows).
    #[error("the model has no flange frame to mount the pattern on")]
    NoFlange,
}
