//! The error type of the pipeline crate.

use std::path::PathBuf;

/// What can go wrong in a stage.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// From the kinematics crate (models, datasets).
    #[error(transparent)]
    Kinematics(#[from] armcal_kinematics::KinError),
    /// From the calibration.
    #[error(transparent)]
    Calib(#[from] armcal_calib::CalibError),
    /// From the vision crate (camera, board, pattern, renderer).
    #[error(transparent)]
    Vision(#[from] armcal_vision::VisionError),
    /// From the simulator.
    #[error(transparent)]
    Sim(#[from] armcal_sim::SimError),
    /// A file could not be written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// From the drivers (a rig file, a servo bus, a webcam).
    #[error(transparent)]
    Drivers(#[from] armcal_drivers::DriverError),
    /// From the hardware layer (the arm refused, failed or was stopped).
    #[error(transparent)]
    Hw(#[from] armcal_hw::HwError),
    /// An error during a capture, after which holding or relaxing the arm failed too.
    #[error("{original}; then putting the arm into a safe state failed: {safe_stop}")]
    SafeStopFailed {
        /// The first error.
        original: Box<PipelineError>,
        /// The error of the hold or relax that followed.
        safe_stop: armcal_hw::HwError,
    },
    /// A line of a text file (plan CSV, session log) that cannot be read.
    #[error("{path}:{line}: {message}")]
    BadLine {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Settings or inputs that leave nothing to do.
    #[error("invalid input: {reason}")]
    InvalidInput {
        /// What is wrong.
        reason: String,
    },
    /// A simulated grasping experiment found no set place that both models can grasp from above,
    /// so it would test nothing.
    #[error(
        "no cube place for the grasping experiment: of {candidates} places tried in the sector, the \
         nominal model plans a top grasp at {nominal} and the calibrated model at none of those \
         (within {tilt_deg:.0}° of the gripper pointing straight down)"
    )]
    NoGraspPlaces {
        /// Places tried.
        candidates: usize,
        /// Of those, the places the nominal model grasps from above.
        nominal: usize,
        /// The tilt of the approach a top grasp tolerates, degrees.
        tilt_deg: f64,
    },
    /// A JSON file could not be made or read.
    #[error("{path}: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The HTML report could not be made (no `report.json` found, a plot failed).
    #[error("report {path}: {message}")]
    Report {
        /// The folder or the plot.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

pub(crate) fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> PipelineError + '_ {
    move |source| PipelineError::Io {
        path: path.to_path_buf(),
        source,
    }
}
