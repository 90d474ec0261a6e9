//! Levenberg–Marquardt (Nielsen's damping update, Marquardt's diagonal scaling) on a [`Problem`].

use armcal_kinematics::Kinematics;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::error::CalibError;
use crate::problem::{Normal, Problem};

/// Initial damping, relative to each parameter's own diagonal entry of JᵀJ (Marquardt scaling).
const INITIAL_DAMPING: f64 = 1e-3;
/// Smallest diagonal scale, relative to the largest, so that weak parameters still get damped.
const MIN_DIAGONAL_RATIO: f64 = 1e-12;
/// Damping beyond which no step can reduce the cost any more.
const MAX_DAMPING: f64 = 1e16;

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Termination {
    /// The relative cost reduction fell below the tolerance.
    CostConverged,
    /// The step became negligible relative to the parameters.
    StepConverged,
    /// The gradient vanished.
    GradientConverged,
    /// The iteration limit was reached.
    MaxIterations,
    /// No step reduced the cost even with very strong damping.
    NoProgress,
}

impl Termination {
    /// Whether this counts as converged.
    pub fn converged(self) -> bool {
        matches!(
            self,
            Termination::CostConverged
                | Termination::StepConverged
                | Termination::GradientConverged
        )
    }
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LmOptions {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Relative cost reduction for convergence.
    pub ftol: f64,
    /// Relative step size for convergence.
    pub xtol: f64,
    /// Gradient infinity norm for convergence.
    pub gtol: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            max_iterations: 100,
            ftol: 1e-9,
            xtol: 1e-9,
            gtol: 1e-12,
        }
    }
}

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
    /// Normal equations at the solution.
    pub normal: Normal,
}

fn free_values(k: &Kinematics, free: &[usize]) -> Vec<f64> {
    free.iter().map(|&i| k.params()[i]).collect()
}

fn set_free(k: &mut Kinematics, free: &[usize], x: &[f64]) -> Result<(), CalibError> {
    let mut full = k.params().to_vec();
    for (&i, &v) in free.iter().zip(x) {
        full[i] = v;
    }
    k.set_params(&full)?;
    Ok(())
}

/// Minimises the problem's cost over its free parameters, starting from (and updating) `k`.
pub fn solve(
    k: &mut Kinematics,
    problem: &Problem,
    opts: &LmOptions,
) -> Result<LmOutcome, CalibError> {
    let free = &problem.free;
    let mut x = free_values(k, free);
    let mut normal = problem.normal(k, &x)?;
    let initial_cost = normal.cost;
    let mut mu = INITIAL_DAMPING;
    let mut nu = 2.0;
    let mut iterations = 0;
    let termination = loop {
        if normal.jtr.amax() <= opts.gtol {
            break Termination::GradientConverged;
        }
        if iterations >= opts.max_iterations {
            break Termination::MaxIterations;
        }
        iterations += 1;
        let max_diag = (0..free.len())
            .map(|i| normal.jtj[(i, i)])
            .fold(0.0, f64::max);
        let mut a = normal.jtj.clone();
        for i in 0..free.len() {
            a[(i, i)] += mu * normal.jtj[(i, i)].max(MIN_DIAGONAL_RATIO * max_diag);
        }
        let Some(chol) = a.cholesky() else {
            mu *= nu;
            nu *= 2.0;
            if mu > MAX_DAMPING {
                break Termination::NoProgress;
            }
            continue;
        };
        let step: DVector<f64> = -chol.solve(&normal.jtr);
        let x_norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        if step.norm() <= opts.xtol * (x_norm + opts.xtol) {
            break Termination::StepConverged;
        }
        let x_new: Vec<f64> = x.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
        set_free(k, free, &x_new)?;
        // One pass gives the new cost and, if the step is accepted, the next normal equations.
        let trial = problem.normal(k, &x_new)?;
        // Predicted reduction of the quadratic model (cost = Σ‖r‖²): −(2 gᵀδ + δᵀJᵀJδ).
        let jd = &normal.jtj * &step;
        let predicted = -(2.0 * step.dot(&normal.jtr) + step.dot(&jd));
        let actual = normal.cost - trial.cost;
        if trial.cost.is_finite() && actual > 0.0 {
            let rho = if predicted > 0.0 {
                actual / predicted
            } else {
                0.5
            };
            mu *= (1.0_f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
            nu = 2.0;
            let old_cost = normal.cost;
            x = x_new;
            normal = trial;
            if actual <= opts.ftol * old_cost.max(f64::MIN_POSITIVE) {
                break Termination::CostConverged;
            }
        } else {
            set_free(k, free, &x)?;
            mu *= nu;
            nu *= 2.0;
            if mu > MAX_DAMPING {
                break Termination::NoProgress;
            }
        }
    };
    set_free(k, free, &x)?;
    Ok(LmOutcome {
        termination,
        iterations,
        initial_cost,
        final_cost: normal.cost,
        normal,
    })
}
