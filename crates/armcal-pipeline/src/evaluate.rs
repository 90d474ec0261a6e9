//! The `evaluate` stage's comparisons against a simulation's truth: the noise floor (the true model on
//! the noisy test set) and the calibrated model against the noise-free truth at the test joint states.

use armcal_calib::{ErrorStats, evaluate};
use armcal_kinematics::{Dataset, Kinematics, Model};
use serde::{Deserialize, Serialize};

use crate::error::PipelineError;

/// A calibration compared with the truth of a simulation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthEvaluation {
    /// The true model on the (noisy) test set: no calibration can do better on it.
    pub noise_floor: ErrorStats,
    /// The calibrated model against the true model's noise-free positions at the test joint states.
    pub vs_truth: ErrorStats,
}

/// Compares `calibrated` with `truth` on the joint states of `test` (see [`TruthEvaluation`]).
pub fn against_truth(
    truth: &Model,
    calibrated: &Model,
    test: &Dataset,
) -> Result<TruthEvaluation, PipelineError> {
    let kt = Kinematics::new(truth)?;
    let noise_floor = evaluate(&kt, test)?;
    let exact = noise_free(&kt, test)?;
    let vs_truth = evaluate(&Kinematics::new(calibrated)?, &exact)?;
    Ok(TruthEvaluation {
        noise_floor,
        vs_truth,
    })
}

/// The positions of `truth` at the joint states of `data`, without noise.
pub fn noise_free(truth: &Kinematics, data: &Dataset) -> Result<Dataset, PipelineError> {
    let mut exact = data.clone();
    for m in &mut exact.measurements {
        m.position = truth.tool_position_of(&m.q, m.dirs(), m.tool)?;
        m.covariance = None;
    }
    Ok(exact)
}
