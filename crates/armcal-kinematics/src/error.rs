//! The error type of the kinematics crate.

use std::path::PathBuf;

/// Everything that can go wrong with models, kinematics and data files.
#[derive(Debug, thiserror::Error)]
pub enum KinError {
    /// The model is not usable as it stands.
    #[error("invalid model: {reason}")]
    InvalidModel {
        /// What is wrong.
        reason: String,
    },
    /// A parameter the model does not have.
    #[error("the model has no parameter {name}")]
    NoSuchParameter {
        /// Its name.
        name: String,
    },
    /// A parameter vector of the wrong length.
    #[error("expected {expected} parameter values, got {got}")]
    ParameterCount {
        /// Expected count.
        expected: usize,
        /// Given count.
        got: usize,
    },
    /// A joint vector of the wrong length.
    #[error("the model has {expected} joints, got {got} joint values")]
    JointCount {
        /// Joints of the model.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// No built-in model of that name.
    #[error("unknown built-in model '{name}' (known: {known})")]
    UnknownModel {
        /// The name asked for.
        name: String,
        /// The names known.
        known: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A model file with wrong content.
    #[error("{path}: {message}")]
    ModelFile {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the line and key where known.
        message: String,
    },
    /// A data file with wrong content, with the line (1-based, the header is line 1) and column.
    #[error("{path}:{line}: column '{column}': {message}")]
    Data {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when the file as a whole is wrong).
        line: usize,
        /// Column name.
        column: String,
        /// What is wrong.
        message: String,
    },
    /// An input this operation cannot take, or a model a file format cannot express.
    #[error("{operation}: {reason}")]
    Unsupported {
        /// What was asked (`URDF export`, `inverse kinematics`, …).
        operation: String,
        /// Why it cannot be done.
        reason: String,
    },
}
