//! The error type of the simulation crate.

use armcal_kinematics::KinError;

/// What can go wrong in a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// From the model or kinematics.
    #[error(transparent)]
    Kinematics(#[from] KinError),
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
}
