//! Levenberg–Marquardt on a calibration [`Problem`]: the core's solver ([`armcal_lsq::Solver`]:
//! Nielsen's damping update, Marquardt's diagonal scaling) over the problem's free parameters.

use armcal_kinematics::Kinematics;

use crate::error::CalibError;
use crate::problem::{Normal, Problem};

pub use armcal_lsq::{FinalNormal, Options as LmOptions, Termination};

/// What the solver did.
#[derive(Debug, Clone)]
pub struct LmOutcome {
    /// Why it stopped.
    pub termination: Termination,
    /// Iterations made (accepted or rejected steps).
    pub iterations: usize,
    /// Cost at the start.
    pub initial_cost: f64,
    /// Cost at the end.
    pub final_cost: f64,
    /// Normal equations at the solution, rows in the order of the problem's `free`.
    pub normal: Normal,
}

/// Minimises the problem's cost over its free parameters, starting from (and updating) `k`.
pub fn solve(
    k: &mut Kinematics,
    problem: &Problem,
    opts: &LmOptions,
) -> Result<LmOutcome, CalibError> {
    solve_from(k, problem, opts, None)
}

/// [`solve`], given the core's normal equations at `k` if they are known already (from
/// [`Problem::solver`]'s `normal` at `k` with this problem's loss and free parameters; other free
/// parameters are evaluated again).
pub(crate) fn solve_from(
    k: &mut Kinematics,
    problem: &Problem,
    opts: &LmOptions,
    start: Option<Normal>,
) -> Result<LmOutcome, CalibError> {
    solve_until(k, problem, opts, start, FinalNormal::Full)
}

/// [`solve_from`], with the outcome's normal equations as `final_normal` asks (see
/// [`armcal_lsq::Solver::solve_until`]): the same solution.
pub(crate) fn solve_until(
    k: &mut Kinematics,
    problem: &Problem,
    opts: &LmOptions,
    start: Option<Normal>,
    final_normal: FinalNormal,
) -> Result<LmOutcome, CalibError> {
    let solution = problem
        .solver(k, *opts)
        .solve_until(problem, k.clone(), start, final_normal)?;
    *k = solution.state;
    Ok(LmOutcome {
        termination: solution.termination,
        iterations: solution.iterations,
        initial_cost: solution.initial_cost,
        final_cost: solution.final_cost,
        normal: problem.in_free_order(solution.normal),
    })
}
