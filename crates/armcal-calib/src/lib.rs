//! # armcal-calib
//!
//! The calibration problem: from pairs (joint state q, measured tool position or pose) find the model
//! parameters (DH numbers, Hayati β, joint zeros and gains, base and tool) that make the model predict the
//! measurements, and say how good the result is.
//!
//! - [`calibrate()`] with [`Method::Lm`] (default): Hayati β on nearly parallel axes, automatic
//!   identifiability ([`identify`]), robust Levenberg–Marquardt ([`lm`]) with Huber or Cauchy loss,
//!   optional Gaussian priors, per-measurement weights and 3×3 covariances, parameter covariance,
//!   correlations and the predicted position uncertainty over the workspace. The solver is the
//!   workspace's one least-squares core, [`armcal_lsq`]: [`problem::Problem`] hands it one residual
//!   block per measurement (with the square root of its information) and the priors; the free
//!   parameters are its mask.
//! - [`Method::Paper`]: the seed's gradient descent (mean distance + λ·Σ|Δ|, learning rate 0.1, λ = 0.05,
//!   millimetres and degrees), with the train/test curve per step ([`paper`]).
//! - [`fit_subset`]: a chosen subset of the parameters refitted, the rest held ([`refit`]): what a
//!   calibration becomes in an export that holds only joint zeros.
//! - [`calibrate_selecting`]: the model chosen from the data — servo scale, gravity compliance and servo
//!   non-linearity freed where k-fold cross-validation on the training set says they help ([`select`]).
//! - [`evaluate`]: error statistics (mean, std, median, p95, max) of a model on a dataset.
//!
//! ## Conventions
//! - f64 everywhere; SI units (metres) and radians inside; `_mm` and `_deg` only in reported figures.
//! - Residuals are `model − measurement`, whitened by `L` with `LᵀL = weight·Σ⁻¹` (Σ = σ²·I without a covariance).
//! - The cost is `Σ ρ(‖r‖²) + Σ ((x − m)/σ)²` over measurements and priors (the core's convention).
//! - Errors are [`CalibError`]; non-convergence is a [`Termination`] in the result, never an error.

pub mod calibrate;
pub mod convergence;
pub mod error;
mod findings;
mod fit;
pub mod identify;
pub mod lm;
pub mod paper;
pub mod priors;
pub mod problem;
pub mod refit;
pub mod result;
pub mod select;
pub mod stats;

pub use calibrate::{
    BeforeAfter, CalibOptions, Calibration, Correlation, LossKind, Method, ParamReport, Priors,
    SolverReport, WorkspaceUncertainty, WorldFrame, align_rigid, calibrate, default_free,
    free_params,
};
pub use error::CalibError;
pub use identify::{Finding, Identifiability};
pub use lm::{LmOptions, Termination};
pub use paper::{CurvePoint, PaperOptions};
pub use problem::Loss;
pub use refit::{ParamGroup, SubsetFit, fit_subset};
pub use select::{SelectOptions, Selection, Term, TermDecision, calibrate_selecting};
pub use stats::{ErrorStats, RotationStats, evaluate};
