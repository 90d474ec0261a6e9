//! The calibration: parameter selection, identifiability, robust LM or the seed's gradient descent,
//! uncertainty, and the evaluation before and after.

use armcal_kinematics::{Dataset, Kinematics, Model, ParamId, Pose6, PoseField, Tool};
use nalgebra::{DMatrix, Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::error::CalibError;
use crate::fit::{Schedule, StructuralCache, count_distinct_states, run_lm};
use crate::lm::{LmOptions, Termination};
use crate::paper::{PaperOptions, gradient_descent};
pub use crate::priors::Priors;
use crate::problem::{Loss, Normal, Problem, Recording};
pub use crate::result::{
    BeforeAfter, Calibration, Correlation, ParamReport, SolverReport, WorkspaceUncertainty,
};
use crate::stats::evaluate;

/// Consecutive axes closer to parallel than this get a Hayati β (5°: beyond it plain DH is well conditioned).
pub const HAYATI_MAX_ANGLE_DEG: f64 = 5.0;
/// Median of the norm of a 3-D standard normal vector: turns a median residual norm into a per-axis σ.
pub const MEDIAN_CHI3: f64 = 1.538_172;
/// Robust threshold in units of the estimated per-axis σ (≈ 97 % of 3-D Gaussian inliers stay quadratic).
pub const ROBUST_K_SIGMAS: f64 = 3.0;
/// Rounds of re-estimating the robust scale.
pub const ROBUST_ROUNDS: usize = 3;
/// Correlations above this are flagged in the report.
pub const HIGH_CORRELATION: f64 = 0.9;

/// Which method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Method {
    /// Robust Levenberg–Marquardt with automatic identifiability (the default).
    Lm,
    /// The seed's gradient descent with an L1 penalty.
    Paper,
}

/// Which robust loss the LM method uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LossKind {
    /// Plain least squares.
    Squared,
    /// Huber.
    Huber,
    /// Cauchy.
    Cauchy,
}

/// What is known about the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum WorldFrame {
    /// Measurements are in (nearly) the robot base frame, or the model's base transform is a good start.
    Known,
    /// The base pose in the world is unknown: it is estimated, from `guess` or by aligning the nominal
    /// tool positions to the measured ones.
    Unknown {
        /// A rough initial `world_from_base`, if known.
        guess: Option<Pose6>,
    },
}

/// Settings of a calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibOptions {
    /// The method.
    pub method: Method,
    /// Robust loss for `lm`.
    pub loss: LossKind,
    /// Fixed robust threshold on the position residual (m); `None` estimates it from the data.
    pub robust_scale_m: Option<f64>,
    /// Free the joint gains (servo scale errors).
    pub free_gains: bool,
    /// Free the joint compliances the model has (`rowN.compliance`; its point masses stay fixed).
    #[serde(default)]
    pub free_compliance: bool,
    /// Free the servo non-linearity terms the model has (`rowN.nl_sin`, `rowN.nl_cos`).
    #[serde(default)]
    pub free_nonlinear: bool,
    /// Free the backlash terms the model has (`rowN.backlash`; needs approach directions in the data).
    #[serde(default)]
    pub free_backlash: bool,
    /// Give nearly parallel consecutive axes a Hayati β.
    pub hayati: bool,
    /// What is known about the world frame.
    pub world: WorldFrame,
    /// σ of a position measurement without its own covariance, metres.
    pub position_sigma_m: f64,
    /// σ of a measured orientation, radians (used when every measurement has one).
    pub orientation_sigma_rad: f64,
    /// Optional Gaussian priors on the robot's own parameters (never on the base and tool frames, see
    /// [`Priors`]) instead of no regularisation.
    pub priors: Option<Priors>,
    /// Parameters (by name) to keep fixed in addition to the automatic choice.
    pub fix: Vec<String>,
    /// Run the automatic identifiability analysis (fixing redundant parameters).
    pub identifiability: bool,
    /// LM settings.
    pub lm: LmOptions,
    /// Settings of the seed's method.
    pub paper: PaperOptions,
}

impl Default for CalibOptions {
    fn default() -> Self {
        CalibOptions {
            method: Method::Lm,
            loss: LossKind::Huber,
            robust_scale_m: None,
            free_gains: false,
            free_compliance: false,
            free_nonlinear: false,
            free_backlash: false,
            hayati: true,
            world: WorldFrame::Known,
            position_sigma_m: 1e-3,
            orientation_sigma_rad: 1f64.to_radians(),
            priors: None,
            fix: Vec::new(),
            identifiability: true,
            lm: LmOptions::default(),
            paper: PaperOptions::default(),
        }
    }
}

/// The checks every calibration makes of a data set first (the errors count its measurements from 1).
pub(crate) fn check_data(model: &Model, data: &Dataset, set: &str) -> Result<(), CalibError> {
    if data.is_empty() {
        return Err(CalibError::NoMeasurements { set: set.into() });
    }
    let n = model.n_joints();
    let tools = 1 + model.branches.len();
    for (i, m) in data.measurements.iter().enumerate() {
        if m.tool >= tools {
            return Err(CalibError::InvalidOption {
                reason: format!(
                    "{set} measurement {} (line {} of a CSV with a header): tool {} is not one of \
                     the model's {tools} tool(s) (0 the main tool, 1.. its branches')",
                    i + 1,
                    i + 2,
                    m.tool
                ),
            });
        }
        if m.tool > 0 && m.orientation.is_some() {
            return Err(CalibError::InvalidOption {
                reason: format!(
                    "{set} measurement {} (line {} of a CSV with a header): an orientation of a \
                     branch's tool (tool {}) is not used; give its position only",
                    i + 1,
                    i + 2,
                    m.tool
                ),
            });
        }
        if m.q.len() != n {
            return Err(CalibError::JointCountMismatch {
                set: set.into(),
                model: n,
                data: m.q.len(),
            });
        }
        if !m
            .q
            .iter()
            .chain(m.position.coords.iter())
            .all(|v| v.is_finite())
        {
            return Err(CalibError::NotFinite {
                set: set.into(),
                index: i,
                what: "joint or position value".into(),
            });
        }
    }
    Ok(())
}

/// The default free parameters: every row number, the base, the tool point (and the tool rotation when
/// orientations are measured), and the gains if asked; no non-geometric term.
pub fn default_free(k: &Kinematics, free_gains: bool, with_orientation: bool) -> Vec<usize> {
    let opts = CalibOptions {
        free_gains,
        ..CalibOptions::default()
    };
    free_params(k, &opts, with_orientation)
}

/// The free parameters of `opts`: [`default_free`] plus the compliances, non-linearity and backlash
/// terms the model has when asked. Point masses are never free (a common scale of masses and
/// compliances is not identifiable).
pub fn free_params(k: &Kinematics, opts: &CalibOptions, with_orientation: bool) -> Vec<usize> {
    k.param_ids()
        .iter()
        .enumerate()
        .filter(|(_, id)| match id {
            ParamId::Gain { .. } => opts.free_gains,
            ParamId::Compliance { .. } => opts.free_compliance,
            ParamId::Nonlinear { .. } => opts.free_nonlinear,
            ParamId::Backlash { .. } => opts.free_backlash,
            ParamId::Mass { .. } => false,
            ParamId::Tool(f) => with_orientation || !f.is_angle(),
            // A branch's tool orientation is never measured (only its point).
            ParamId::BranchTool { field, .. } => !field.is_angle(),
            _ => true,
        })
        .map(|(i, _)| i)
        .collect()
}

/// Least-squares rigid alignment (Kabsch): `world_from_base` mapping `base_pts` onto `world_pts`
/// (the identity if there are no points).
pub fn align_rigid(base_pts: &[Point3<f64>], world_pts: &[Point3<f64>]) -> Isometry3<f64> {
    armcal_lsq::kabsch(base_pts, world_pts).unwrap_or_else(Isometry3::identity)
}

/// The model the solver starts from (Hayati β where asked, the world frame's start) and the rows that
/// got a β; an error if the training measurements cannot calibrate anything.
fn solver_start(
    nominal: &Model,
    train: &Dataset,
    opts: &CalibOptions,
) -> Result<(Kinematics, Vec<usize>), CalibError> {
    let mut model = nominal.clone();
    let mut hayati_rows = Vec::new();
    if opts.method == Method::Lm && opts.hayati {
        hayati_rows = model.add_hayati_beta_where_parallel(HAYATI_MAX_ANGLE_DEG.to_radians());
    }
    if let (Method::Lm, WorldFrame::Unknown { guess }) = (opts.method, opts.world) {
        let start = match guess {
            Some(g) => g,
            None => {
                let base_pts: Vec<Point3<f64>> = {
                    let mut m0 = model.clone();
                    m0.world_from_base = Pose6::IDENTITY;
                    let k0 = Kinematics::new(&m0)?;
                    train
                        .measurements
                        .iter()
                        .map(|m| k0.tool_position_of(&m.q, m.dirs(), m.tool))
                        .collect::<Result<_, _>>()?
                };
                let world_pts: Vec<Point3<f64>> =
                    train.measurements.iter().map(|m| m.position).collect();
                Pose6::from_isometry(&align_rigid(&base_pts, &world_pts))
            }
        };
        model.world_from_base = start;
    }
    let k = Kinematics::new(&model)?;
    let distinct = count_distinct_states(train);
    if distinct < 2 {
        return Err(CalibError::Degenerate {
            rank: 0,
            reason: format!(
                "all {} training measurements have the same joint state",
                train.len()
            ),
        });
    }
    Ok((k, hayati_rows))
}

/// The calibrated model of `nominal` on `train` with the LM method, and nothing else: no uncertainty,
/// no evaluation (what cross-validation needs of each fold). The same solution as [`calibrate`]'s
/// when `schedule` is [`Schedule::FULL`]; `structural` keeps the structural identifiability analysis
/// between calls on the same model. `start_rows`, if given, are `train`'s rows at the solver's start
/// (see [`fit_start`]), replayed rather than evaluated again.
pub(crate) fn fit_lm(
    nominal: &Model,
    train: &Dataset,
    opts: &CalibOptions,
    structural: &mut StructuralCache,
    schedule: Schedule,
    start_rows: Option<Recording>,
) -> Result<Model, CalibError> {
    check_data(nominal, train, "train")?;
    Kinematics::new(nominal)?;
    let opts = CalibOptions {
        method: Method::Lm,
        ..opts.clone()
    };
    let (mut k, _) = solver_start(nominal, train, &opts)?;
    run_lm(&mut k, train, &opts, structural, schedule, start_rows)?;
    Ok(k.model().clone())
}

/// The residuals and Jacobians of every measurement of `data` at the state [`fit_lm`] of `nominal`
/// starts from on `data` (or on a subset of it, when the start does not depend on the measurements:
/// a known world frame); `None` when that start or an evaluation at it fails (the fits then say why,
/// each of its own measurements).
pub(crate) fn fit_start(nominal: &Model, data: &Dataset, opts: &CalibOptions) -> Option<Recording> {
    let opts = CalibOptions {
        method: Method::Lm,
        ..opts.clone()
    };
    // With an orientation in every measurement the problem's blocks are poses, which it never replays.
    if data.measurements.iter().all(|m| m.orientation.is_some()) {
        return None;
    }
    let (k, _) = solver_start(nominal, data, &opts).ok()?;
    let all = Problem::new(data, Vec::new(), opts.position_sigma_m, None, Loss::Squared).ok()?;
    all.record(&k).ok()
}

/// Calibrates `nominal` on `train`; evaluates on `test` if given.
pub fn calibrate(
    nominal: &Model,
    train: &Dataset,
    test: Option<&Dataset>,
    opts: &CalibOptions,
) -> Result<Calibration, CalibError> {
    check_data(nominal, train, "train")?;
    if let Some(t) = test {
        check_data(nominal, t, "test")?;
    }
    let k_nominal = Kinematics::new(nominal)?;
    let (mut k, hayati_rows) = solver_start(nominal, train, opts)?;
    let mut final_normal: Option<Normal> = None;
    let (identifiability, solver, curve, free) = match opts.method {
        Method::Paper => {
            let curve = gradient_descent(&mut k, train, test, &opts.paper)?;
            let final_cost = curve.last().map(|c| c.loss).unwrap_or(0.0);
            let free = crate::paper::paper_free(&k);
            let solver = SolverReport {
                method: Method::Paper,
                termination: Termination::MaxIterations,
                iterations: opts.paper.steps,
                final_cost,
                loss: Loss::Squared,
                residual_sigma_mm: 0.0,
            };
            (None, solver, curve, free)
        }
        Method::Lm => {
            let (ident, solver, normal) = run_lm(
                &mut k,
                train,
                opts,
                &mut StructuralCache::default(),
                Schedule::FULL,
                None,
            )?;
            let free = ident.kept.clone();
            final_normal = Some(normal);
            (Some(ident), solver, Vec::new(), free)
        }
    };
    // Uncertainty of the estimated parameters (LM only: the paper's L1 gradient descent has no such
    // model): σ²·(JᵀWJ)⁻¹ from the solver's normal equations at the solution (robust weights and priors).
    let mut std = vec![None; k.n_params()];
    let mut correlations = Vec::new();
    let mut workspace_uncertainty = None;
    if let Some(normal) = final_normal {
        let sigma = solver.residual_sigma_mm / 1000.0 / opts.position_sigma_m;
        if let Some(cov) = normal.covariance(sigma * sigma) {
            for (a, &i) in free.iter().enumerate() {
                std[i] = Some(cov[(a, a)].max(0.0).sqrt());
            }
            for a in 0..free.len() {
                for b in (a + 1)..free.len() {
                    let rho = cov[(a, b)] / (cov[(a, a)] * cov[(b, b)]).sqrt();
                    if rho.abs() > HIGH_CORRELATION {
                        correlations.push(Correlation {
                            a: k.param_ids()[free[a]].name(),
                            b: k.param_ids()[free[b]].name(),
                            rho,
                        });
                    }
                }
            }
            workspace_uncertainty = Some(position_uncertainty(
                &k,
                &free,
                &cov,
                test.unwrap_or(train),
            )?);
        }
    }
    let ids = k.param_ids().to_vec();
    let free_set: std::collections::HashSet<usize> = free.iter().copied().collect();
    let params = ids
        .iter()
        .enumerate()
        .map(|(i, id)| ParamReport {
            name: id.name(),
            kind: id.kind(),
            nominal: nominal.get(*id).unwrap_or(0.0),
            calibrated: k.params()[i],
            std: std[i],
            estimated: free_set.contains(&i),
        })
        .collect();
    let train_stats = BeforeAfter {
        before: evaluate(&k_nominal, train)?,
        after: evaluate(&k, train)?,
    };
    let test_stats = match test {
        Some(t) => Some(BeforeAfter {
            before: evaluate(&k_nominal, t)?,
            after: evaluate(&k, t)?,
        }),
        None => None,
    };
    Ok(Calibration {
        model: k.model().clone(),
        params,
        hayati_rows,
        identifiability,
        solver,
        correlations,
        workspace_uncertainty,
        curve,
        train: train_stats,
        test: test_stats,
        selection: None,
    })
}

/// 1-σ position uncertainty `√trace(J·C·Jᵀ)` at each joint state, from one product of the stacked
/// position Jacobians (3 rows per state, free columns) with the covariance.
fn position_uncertainty(
    k: &Kinematics,
    free: &[usize],
    cov: &DMatrix<f64>,
    data: &Dataset,
) -> Result<WorkspaceUncertainty, CalibError> {
    let mut scratch = armcal_kinematics::Scratch::default();
    let mut jac = vec![0.0; 3 * k.n_params()];
    let mut stacked = DMatrix::<f64>::zeros(3 * data.len(), free.len());
    for (i, m) in data.measurements.iter().enumerate() {
        k.position_and_jacobian_of(&m.q, m.dirs(), m.tool, &mut scratch, &mut jac, None)?;
        for (c, &fi) in free.iter().enumerate() {
            for t in 0..3 {
                stacked[(3 * i + t, c)] = jac[3 * fi + t];
            }
        }
    }
    let jc = &stacked * cov;
    let per: Vec<f64> = (0..data.len())
        .map(|i| {
            let rows = 3 * i..3 * i + 3;
            let trace: f64 = (0..free.len())
                .map(|c| {
                    rows.clone()
                        .map(|r| jc[(r, c)] * stacked[(r, c)])
                        .sum::<f64>()
                })
                .sum();
            trace.max(0.0).sqrt() * 1000.0
        })
        .collect();
    let mean = per.iter().sum::<f64>() / per.len().max(1) as f64;
    let max = per.iter().copied().fold(0.0, f64::max);
    Ok(WorkspaceUncertainty {
        mean_mm: mean,
        max_mm: max,
        per_point_mm: per,
    })
}

/// Whether a tool is a point (position-only calibration) — for callers choosing defaults.
pub fn tool_is_point(model: &Model) -> bool {
    matches!(model.tool, Tool::Point(_))
}

/// All pose fields, for callers building parameter names.
pub const POSE_FIELDS: [PoseField; 6] = PoseField::ALL;
