//! The calibration: parameter selection, identifiability, robust LM or the seed's gradient descent,
//! uncertainty, and the evaluation before and after.

use armcal_kinematics::{Dataset, Kinematics, Model, ParamId, ParamKind, Pose6, PoseField, Tool};
use nalgebra::{DMatrix, Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::error::CalibError;
use crate::identify::{Identifiability, analyse};
use crate::lm::{LmOptions, Termination, solve};
use crate::paper::{CurvePoint, PaperOptions, gradient_descent};
use crate::problem::{Loss, Problem};
use crate::stats::{ErrorStats, evaluate};

/// Consecutive axes closer to parallel than this get a Hayati β (5°: beyond it plain DH is well conditioned).
pub const HAYATI_MAX_ANGLE_DEG: f64 = 5.0;
/// Median of the norm of a 3-D standard normal vector: turns a median residual norm into a per-axis σ.
const MEDIAN_CHI3: f64 = 1.538_172;
/// Robust threshold in units of the estimated per-axis σ (≈ 97 % of 3-D Gaussian inliers stay quadratic).
pub const ROBUST_K_SIGMAS: f64 = 3.0;
/// Rounds of re-estimating the robust scale.
const ROBUST_ROUNDS: usize = 3;
/// Correlations above this are flagged in the report.
pub const HIGH_CORRELATION: f64 = 0.9;
/// Two joint states closer than this (rad or m, max norm) count as the same pose.
const SAME_POSE_TOLERANCE: f64 = 1e-9;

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

/// Gaussian priors on the corrections (manufacturing tolerances), one σ per kind.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Priors {
    /// σ of length corrections, metres.
    pub length_m: f64,
    /// σ of angle corrections, radians.
    pub angle_rad: f64,
    /// σ of gain corrections.
    pub gain: f64,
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
    /// Give nearly parallel consecutive axes a Hayati β.
    pub hayati: bool,
    /// What is known about the world frame.
    pub world: WorldFrame,
    /// σ of a position measurement without its own covariance, metres.
    pub position_sigma_m: f64,
    /// σ of a measured orientation, radians (used when every measurement has one).
    pub orientation_sigma_rad: f64,
    /// Optional Gaussian priors instead of no regularisation.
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
    /// Correlations above [`HIGH_CORRELATION`].
    pub correlations: Vec<Correlation>,
    /// Predicted position uncertainty over the test (or training) joint states.
    pub workspace_uncertainty: Option<WorkspaceUncertainty>,
    /// The per-step curve (paper method).
    pub curve: Vec<CurvePoint>,
    /// Training set statistics.
    pub train: BeforeAfter,
    /// Test set statistics, if a test set was given.
    pub test: Option<BeforeAfter>,
}

fn check_data(model: &Model, data: &Dataset, set: &str) -> Result<(), CalibError> {
    if data.is_empty() {
        return Err(CalibError::NoMeasurements { set: set.into() });
    }
    let n = model.n_joints();
    for (i, m) in data.measurements.iter().enumerate() {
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
/// orientations are measured), and the gains if asked.
pub fn default_free(k: &Kinematics, free_gains: bool, with_orientation: bool) -> Vec<usize> {
    k.param_ids()
        .iter()
        .enumerate()
        .filter(|(_, id)| match id {
            ParamId::Gain { .. } => free_gains,
            ParamId::Tool(f) => with_orientation || !f.is_angle(),
            _ => true,
        })
        .map(|(i, _)| i)
        .collect()
}

/// Least-squares rigid alignment (Kabsch): `world_from_base` mapping `base_pts` onto `world_pts`.
pub fn align_rigid(base_pts: &[Point3<f64>], world_pts: &[Point3<f64>]) -> Isometry3<f64> {
    let n = base_pts.len().max(1) as f64;
    let cb = base_pts
        .iter()
        .map(|p| p.coords)
        .sum::<nalgebra::Vector3<f64>>()
        / n;
    let cw = world_pts
        .iter()
        .map(|p| p.coords)
        .sum::<nalgebra::Vector3<f64>>()
        / n;
    let mut h = Matrix3::zeros();
    for (b, w) in base_pts.iter().zip(world_pts) {
        h += (b.coords - cb) * (w.coords - cw).transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Isometry3::identity();
    };
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = cw - rot * cb;
    Isometry3::from_parts(Translation3::from(t), rot)
}

fn robust_sigma(problem: &Problem, k: &Kinematics) -> Result<f64, CalibError> {
    let mut norms = problem.whitened_norms(k)?;
    norms.sort_by(f64::total_cmp);
    let med = crate::stats::percentile_sorted(&norms, 0.5);
    Ok((med / MEDIAN_CHI3).max(1e-12))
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
                        .map(|m| k0.tool_position(&m.q))
                        .collect::<Result<_, _>>()?
                };
                let world_pts: Vec<Point3<f64>> =
                    train.measurements.iter().map(|m| m.position).collect();
                Pose6::from_isometry(&align_rigid(&base_pts, &world_pts))
            }
        };
        model.world_from_base = start;
    }
    let mut k = Kinematics::new(&model)?;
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
            let (ident, solver) = run_lm(&mut k, train, opts)?;
            let free = ident.kept.clone();
            (Some(ident), solver, Vec::new(), free)
        }
    };
    // Uncertainty of the estimated parameters (LM only: the paper's L1 gradient descent has no such model).
    let mut std = vec![None; k.n_params()];
    let mut correlations = Vec::new();
    let mut workspace_uncertainty = None;
    if opts.method == Method::Lm {
        let problem = Problem::new(
            train,
            free.clone(),
            opts.position_sigma_m,
            orientation_sigma(train, opts),
            solver.loss,
        )?;
        let x: Vec<f64> = free.iter().map(|&i| k.params()[i]).collect();
        let normal = problem.normal(&k, &x)?;
        let sigma = solver.residual_sigma_mm / 1000.0 / opts.position_sigma_m;
        if let Some(inv) = normal.jtj.clone().try_inverse() {
            let cov = inv * (sigma * sigma);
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
    })
}

fn orientation_sigma(train: &Dataset, opts: &CalibOptions) -> Option<f64> {
    let all = train.measurements.iter().all(|m| m.orientation.is_some());
    if all {
        Some(opts.orientation_sigma_rad)
    } else {
        None
    }
}

fn count_distinct_states(data: &Dataset) -> usize {
    let mut reps: Vec<&[f64]> = Vec::new();
    for m in &data.measurements {
        let same = |r: &&[f64]| {
            r.iter()
                .zip(&m.q)
                .all(|(a, b)| (a - b).abs() <= SAME_POSE_TOLERANCE)
        };
        if !reps.iter().any(same) {
            reps.push(&m.q);
            if reps.len() > 2 {
                break;
            }
        }
    }
    reps.len()
}

fn run_lm(
    k: &mut Kinematics,
    train: &Dataset,
    opts: &CalibOptions,
) -> Result<(Identifiability, SolverReport), CalibError> {
    let with_orientation = orientation_sigma(train, opts).is_some();
    let mut candidates = default_free(k, opts.free_gains, with_orientation);
    if !opts.fix.is_empty() {
        let names: Vec<String> = k.param_ids().iter().map(ParamId::name).collect();
        for f in &opts.fix {
            if !names.contains(f) {
                return Err(CalibError::InvalidOption {
                    reason: format!(
                        "--fix {f}: the model has no such parameter (known: {})",
                        names.join(", ")
                    ),
                });
            }
        }
        candidates.retain(|&i| !opts.fix.contains(&names[i]));
    }
    let osig = orientation_sigma(train, opts);
    // Structural identifiability: which parameters any rich set of poses can tell apart.
    let structural = if opts.identifiability {
        let rich = structural_poses(k, with_orientation)?;
        let probe = Problem::new(
            &rich,
            candidates.clone(),
            opts.position_sigma_m,
            osig,
            Loss::Squared,
        )?;
        let x0: Vec<f64> = candidates.iter().map(|&i| k.params()[i]).collect();
        analyse(k, &candidates, &probe.normal(k, &x0)?.jtj)
    } else {
        Identifiability {
            kept: candidates.clone(),
            findings: vec![],
            condition_number: f64::NAN,
        }
    };
    let n_res = train.len() * if osig.is_some() { 6 } else { 3 };
    if n_res <= structural.kept.len() {
        return Err(CalibError::TooFewMeasurements {
            needed: structural.kept.len() + 1,
            got: n_res,
        });
    }
    // What these particular measurements can tell apart among the structurally identifiable parameters.
    let probe = Problem::new(
        train,
        structural.kept.clone(),
        opts.position_sigma_m,
        osig,
        Loss::Squared,
    )?;
    let x0: Vec<f64> = structural.kept.iter().map(|&i| k.params()[i]).collect();
    let normal0 = probe.normal(k, &x0)?;
    let ident = if opts.identifiability {
        let mut data = analyse(k, &structural.kept, &normal0.jtj);
        for f in &mut data.findings {
            f.message = format!("not excited by these measurements: {}", f.message);
        }
        let mut findings = structural.findings.clone();
        findings.extend(data.findings);
        Identifiability {
            kept: data.kept,
            findings,
            condition_number: data.condition_number,
        }
    } else {
        structural
    };
    if ident.kept.is_empty() {
        return Err(CalibError::Degenerate {
            rank: 0,
            reason: "no parameter moves the tool".into(),
        });
    }
    let mut problem = Problem::new(
        train,
        ident.kept.clone(),
        opts.position_sigma_m,
        osig,
        Loss::Squared,
    )?;
    if let Some(pr) = opts.priors {
        for (a, &i) in ident.kept.iter().enumerate() {
            let sigma = match k.param_ids()[i].kind() {
                ParamKind::Length => pr.length_m,
                ParamKind::Angle => pr.angle_rad,
                ParamKind::Scale => pr.gain,
            };
            problem.add_prior(a, k.params()[i], sigma);
        }
    }
    let mut out = solve(k, &problem, &opts.lm)?;
    let mut iterations = out.iterations;
    let robust = opts.loss != LossKind::Squared;
    if robust {
        for _ in 0..ROBUST_ROUNDS {
            let kk = match opts.robust_scale_m {
                Some(s) => s / opts.position_sigma_m,
                None => ROBUST_K_SIGMAS * robust_sigma(&problem, k)?,
            };
            problem.loss = match opts.loss {
                LossKind::Huber => Loss::Huber { k: kk },
                LossKind::Cauchy => Loss::Cauchy { k: kk },
                LossKind::Squared => Loss::Squared,
            };
            out = solve(k, &problem, &opts.lm)?;
            iterations += out.iterations;
        }
    }
    let sigma_whitened = robust_sigma(&problem, k)?;
    let solver = SolverReport {
        method: Method::Lm,
        termination: out.termination,
        iterations,
        final_cost: out.final_cost,
        loss: problem.loss,
        residual_sigma_mm: sigma_whitened * opts.position_sigma_m * 1000.0,
    };
    Ok((ident, solver))
}

/// Joint states spread over the limits (seeded), for the structural identifiability analysis.
const STRUCTURAL_POSES: usize = 200;

fn structural_poses(k: &Kinematics, with_orientation: bool) -> Result<Dataset, CalibError> {
    use rand::SeedableRng;
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x5eed);
    let sampler = armcal_kinematics::JointSampler::new(k.model());
    let mut d = Dataset::default();
    for _ in 0..STRUCTURAL_POSES {
        let q = sampler.sample(&mut rng);
        let pose = k.tool_pose(&q)?;
        let mut m =
            armcal_kinematics::Measurement::position(q, Point3::from(pose.translation.vector));
        if with_orientation {
            m.orientation = Some(pose.rotation);
        }
        d.measurements.push(m);
    }
    Ok(d)
}

fn position_uncertainty(
    k: &Kinematics,
    free: &[usize],
    cov: &DMatrix<f64>,
    data: &Dataset,
) -> Result<WorkspaceUncertainty, CalibError> {
    let mut scratch = armcal_kinematics::Scratch::default();
    let mut jac = vec![0.0; 3 * k.n_params()];
    let mut per = Vec::with_capacity(data.len());
    for m in &data.measurements {
        k.position_and_jacobian_into(&m.q, &mut scratch, &mut jac, None)?;
        let jf = DMatrix::from_fn(3, free.len(), |r, c| jac[3 * free[c] + r]);
        let c3 = &jf * cov * jf.transpose();
        per.push(c3.trace().max(0.0).sqrt() * 1000.0);
    }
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
