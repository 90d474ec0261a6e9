//! The LM calibration proper: the identifiability analysis (structural, then of these measurements),
//! the plain least-squares solve and the robust rounds, shared by [`crate::calibrate()`] and the folds of
//! the model selection (which need the solution only).

use armcal_kinematics::{Dataset, Kinematics, ParamId};
use nalgebra::Point3;

use crate::calibrate::{
    CalibOptions, LossKind, MEDIAN_CHI3, Method, ROBUST_K_SIGMAS, ROBUST_ROUNDS, SolverReport,
    free_params,
};
use crate::error::CalibError;
use crate::identify::{Identifiability, analyse};
use crate::lm::{FinalNormal, LmOptions, solve_until};
use crate::priors::is_frame;
use crate::problem::{Loss, Normal, Problem, Recording};

/// Two joint states closer than this (rad or m, max norm) count as the same pose.
const SAME_POSE_TOLERANCE: f64 = 1e-9;

/// The structural identifiability of one model and candidate set, kept between calibrations of that
/// model on different measurements: it depends on the model's values and the candidates only (its poses
/// are drawn from a fixed seed), so calibrating the same model on each fold of a cross-validation need
/// not redo it.
#[derive(Debug, Clone, Default)]
pub(crate) struct StructuralCache {
    /// The parameter values, candidates and orientation use it was made for, and the analysis.
    entry: Option<(
        Vec<f64>,
        Vec<ParamId>,
        Vec<usize>,
        Option<f64>,
        Identifiability,
    )>,
}

impl StructuralCache {
    /// The structural identifiability of `candidates` of `k` (made, or the kept one when `k`, the
    /// candidates and the orientation σ are those it was made for).
    fn analysis(
        &mut self,
        k: &Kinematics,
        candidates: &[usize],
        with_orientation: bool,
        opts: &CalibOptions,
        osig: Option<f64>,
    ) -> Result<Identifiability, CalibError> {
        if let Some((p, ids, c, o, found)) = &self.entry {
            if p.as_slice() == k.params()
                && ids.as_slice() == k.param_ids()
                && c == candidates
                && *o == osig
            {
                return Ok(found.clone());
            }
        }
        let rich = structural_poses(k, with_orientation)?;
        let probe = Problem::new(
            &rich,
            candidates.to_vec(),
            opts.position_sigma_m,
            osig,
            Loss::Squared,
        )?;
        let found = analyse(k, candidates, &probe.normal(k)?.jtj);
        self.entry = Some((
            k.params().to_vec(),
            k.param_ids().to_vec(),
            candidates.to_vec(),
            osig,
            found.clone(),
        ));
        Ok(found)
    }
}

/// Per-axis σ of the whitened residuals from the median of their norms (given squared, per measurement).
fn robust_sigma(block_sq_norms: &[f64]) -> f64 {
    let mut norms: Vec<f64> = block_sq_norms.iter().map(|s| s.sqrt()).collect();
    norms.sort_by(f64::total_cmp);
    let med = crate::stats::percentile_sorted(&norms, 0.5);
    (med / MEDIAN_CHI3).max(1e-12)
}

fn orientation_sigma(train: &Dataset, opts: &CalibOptions) -> Option<f64> {
    let all = train.measurements.iter().all(|m| m.orientation.is_some());
    if all {
        Some(opts.orientation_sigma_rad)
    } else {
        None
    }
}

/// Number of distinct joint states in `data`, counted up to 3 (enough to tell degenerate data).
pub(crate) fn count_distinct_states(data: &Dataset) -> usize {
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

/// How far the solves of [`run_lm`] go: a calibration's in full, or less where only the solution's
/// held-out errors count (the folds of the model selection).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Schedule {
    /// Relative cost reduction at which the plain solve stops when robust rounds follow (the larger of
    /// this and the options' own): it only starts them and sets their robust scale.
    pub(crate) plain_ftol: f64,
    /// Robust rounds after the plain solve.
    pub(crate) robust_rounds: usize,
    /// What the last solve's normal equations must hold (the covariance needs them in full).
    pub(crate) final_normal: FinalNormal,
}

impl Schedule {
    /// A calibration's: the options' tolerance and [`ROBUST_ROUNDS`] rounds.
    pub(crate) const FULL: Schedule = Schedule {
        plain_ftol: 0.0,
        robust_rounds: ROBUST_ROUNDS,
        final_normal: FinalNormal::Full,
    };
}

/// The LM calibration of `k` on `train` (identifiability, plain then robust solves as `schedule`
/// says), `k` moved to the solution; `structural` holds the structural identifiability analysis
/// between calls. `start_rows`, if given, are `train`'s rows at a state the first evaluation
/// replays when `k` is at it.
pub(crate) fn run_lm(
    k: &mut Kinematics,
    train: &Dataset,
    opts: &CalibOptions,
    structural: &mut StructuralCache,
    schedule: Schedule,
    start_rows: Option<Recording>,
) -> Result<(Identifiability, SolverReport, Normal), CalibError> {
    let with_orientation = orientation_sigma(train, opts).is_some();
    let mut candidates = free_params(k, opts, with_orientation);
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
    if opts.priors.is_some() {
        // Frames first, so each keeps the part of an offset it shares with a robot number under a prior.
        candidates.sort_by_key(|&i| !is_frame(&k.param_ids()[i]));
    }
    let osig = orientation_sigma(train, opts);
    // Structural identifiability: which parameters any rich set of poses can tell apart.
    let structural = if opts.identifiability {
        structural.analysis(k, &candidates, with_orientation, opts, osig)?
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
    if let Some(rows) = start_rows {
        probe.replay(rows);
    }
    // The core's normal equations at the start: the plain solve below starts from them when it frees
    // the same parameters (they are its first evaluation).
    let raw0 = probe.solver(k, LmOptions::default()).normal(&probe, k)?;
    let normal0 = probe.in_free_order(raw0.clone());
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
            if let Some(sigma) = pr.sigma(&k.param_ids()[i]) {
                problem.add_prior(a, k.params()[i], sigma);
            }
        }
    }
    let start = opts.priors.is_none().then_some(raw0);
    let robust = opts.loss != LossKind::Squared;
    let mut plain_lm = opts.lm;
    if robust {
        plain_lm.ftol = plain_lm.ftol.max(schedule.plain_ftol);
    }
    let rounds = if robust { schedule.robust_rounds } else { 0 };
    // Only the last solve's normal equations are returned; the others start the next solve.
    let final_of = |last: bool| {
        if last {
            schedule.final_normal
        } else {
            FinalNormal::Full
        }
    };
    let mut out = solve_until(k, &problem, &plain_lm, start, final_of(rounds == 0))?;
    let mut iterations = out.iterations;
    if robust {
        for round in 0..rounds {
            let kk = match opts.robust_scale_m {
                Some(s) => s / opts.position_sigma_m,
                None => ROBUST_K_SIGMAS * robust_sigma(&out.normal.block_sq_norms),
            };
            problem.loss = match opts.loss {
                LossKind::Huber => Loss::Huber { k: kk },
                LossKind::Cauchy => Loss::Cauchy { k: kk },
                LossKind::Squared => Loss::Squared,
            };
            out = solve_until(k, &problem, &opts.lm, None, final_of(round + 1 == rounds))?;
            iterations += out.iterations;
        }
    }
    let sigma_whitened = robust_sigma(&out.normal.block_sq_norms);
    let solver = SolverReport {
        method: Method::Lm,
        termination: out.termination,
        iterations,
        final_cost: out.final_cost,
        loss: problem.loss,
        residual_sigma_mm: sigma_whitened * opts.position_sigma_m * 1000.0,
    };
    Ok((ident, solver, out.normal))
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
        // Approaches from either side, so a backlash term is seen like any other.
        let dirs: Vec<f64> = q
            .iter()
            .map(|_| {
                if rand::Rng::random_bool(&mut rng, 0.5) {
                    1.0
                } else {
                    -1.0
                }
            })
            .collect();
        // Every tool is measured: a branch's parameters move only its own tool.
        for tool in 1..k.n_tools() {
            let p = k.tool_position_of(&q, Some(&dirs), tool)?;
            let mut m = armcal_kinematics::Measurement::position(q.clone(), p);
            m.dirs = Some(dirs.clone());
            m.tool = tool;
            d.measurements.push(m);
        }
        let pose = k.tool_pose_at(&q, Some(&dirs))?;
        let mut m =
            armcal_kinematics::Measurement::position(q, Point3::from(pose.translation.vector));
        m.dirs = Some(dirs);
        if with_orientation {
            m.orientation = Some(pose.rotation);
        }
        d.measurements.push(m);
    }
    Ok(d)
}
