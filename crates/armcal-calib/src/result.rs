//! What a calibration returns: the calibrated model, every parameter, how the solver ended, the
//! predicted uncertainty and the before/after statistics (serde, read back by the report).

use armcal_kinematics::{Model, ParamKind};
use serde::{Deserialize, Serialize};

use crate::calibrate::Method;
use crate::identify::Identifiability;
use crate::lm::Termination;
use crate::paper::CurvePoint;
use crate::problem::Loss;
use crate::stats::ErrorStats;

/// One parameter in the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamReport {
    /// Name (`row2.a`).
    pub name: String,
    /// Physical kind (lengths in m, angles in rad, gains unitless).
    pub kind: ParamKind,
    /// Nominal value (SI).
    pub nominal: f64,
    /// Calibrated value (SI).
    pub calibrated: f64,
    /// Standard deviation (SI), for estimated parameters.
    pub std: Option<f64>,
    /// Whether it was estimated.
    pub estimated: bool,
}

/// A strongly correlated pair of estimated parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correlation {
    /// First parameter.
    pub a: String,
    /// Second parameter.
    pub b: String,
    /// Correlation coefficient.
    pub rho: f64,
}

/// How the solver ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverReport {
    /// The method used.
    pub method: Method,
    /// Why it stopped (LM) or `MaxIterations` after the fixed number of steps (paper).
    pub termination: Termination,
    /// Iterations (LM, all robust rounds) or steps (paper).
    pub iterations: usize,
    /// Final cost.
    pub final_cost: f64,
    /// The robust loss used, with its threshold in whitened units.
    pub loss: Loss,
    /// Estimated per-axis σ of the position residuals, mm.
    pub residual_sigma_mm: f64,
}

/// Predicted position uncertainty of the calibrated model over a set of joint states.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorkspaceUncertainty {
    /// Mean of the 1-σ position uncertainty (√trace of the 3×3 covariance), mm.
    pub mean_mm: f64,
    /// Largest, mm.
    pub max_mm: f64,
    /// Per joint state, mm.
    pub per_point_mm: Vec<f64>,
}

/// Before/after statistics of one dataset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BeforeAfter {
    /// With the nominal model.
    pub before: ErrorStats,
    /// With the calibrated model.
    pub after: ErrorStats,
}

/// The result of a calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The calibrated model.
    pub model: Model,
    /// Every parameter, nominal and calibrated.
    pub params: Vec<ParamReport>,
    /// Rows (0-based) that got a Hayati β.
    pub hayati_rows: Vec<usize>,
    /// The identifiability analysis (LM).
    pub identifiability: Option<Identifiability>,
    /// How the solver ended.
    pub solver: SolverReport,
    /// Correlations above [`HIGH_CORRELATION`](crate::calibrate::HIGH_CORRELATION).
    pub correlations: Vec<Correlation>,
    /// Predicted position uncertainty over the test (or training) joint states.
    pub workspace_uncertainty: Option<WorkspaceUncertainty>,
    /// The per-step curve (paper method).
    pub curve: Vec<CurvePoint>,
    /// Training set statistics.
    pub train: BeforeAfter,
    /// Test set statistics, if a test set was given.
    pub test: Option<BeforeAfter>,
    /// Which terms beyond geometry the data supports, when the model was chosen from the data
    /// ([`crate::select`]).
    #[serde(default)]
    pub selection: Option<crate::select::Selection>,
}
