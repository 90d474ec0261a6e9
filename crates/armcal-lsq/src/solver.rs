//! Levenberg–Marquardt: Marquardt's diagonal scaling, Nielsen's damping update, robust IRLS weights,
//! fixed parameters, and stopping as data.

use nalgebra::DVector;

use crate::error::LsqError;
use crate::evaluation::{Evaluation, Feasibility, Normal};
use crate::loss::Loss;

/// Smallest diagonal scale, relative to the largest, so that weak parameters still get damped.
const MIN_DIAGONAL_RATIO: f64 = 1e-12;
/// Damping beyond which no step can reduce the cost any more.
const MAX_DAMPING: f64 = 1e16;
/// Nielsen's lower bound on the damping decrease after a good step.
const MIN_DAMPING_FACTOR: f64 = 1.0 / 3.0;

/// A least-squares problem: residual blocks (and their Jacobian) at a state, and how a step moves it.
pub trait Problem {
    /// What the solver moves: a parameter vector, a pose, a camera with its views…
    type State: Clone;
    /// The problem's own error (it must be able to carry the core's).
    type Error: From<LsqError>;

    /// Number of parameters at `x` (the length of a step and of the mask).
    fn dim(&self, x: &Self::State) -> usize;

    /// Hands every residual block at `x` to `out` (with Jacobians when `out.wants_jacobian()`), and any
    /// priors; `Infeasible` if `x` lies outside the problem's domain.
    fn evaluate(&self, x: &Self::State, out: &mut Evaluation) -> Result<Feasibility, Self::Error>;

    /// `x ⊞ step` (`step.len() == dim()`, exactly zero at fixed parameters).
    fn retract(&self, x: &Self::State, step: &[f64]) -> Result<Self::State, Self::Error>;

    /// The size of `x` for the relative step test (e.g. the norm of the free parameters, or of a
    /// translation in metres).
    fn state_norm(&self, x: &Self::State) -> f64;
}

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Options {
    /// Iteration limit (accepted and rejected steps).
    pub max_iterations: usize,
    /// Relative cost reduction for convergence.
    pub ftol: f64,
    /// Step size for convergence, relative to [`Problem::state_norm`] (`‖δ‖ ≤ xtol·(‖x‖ + xtol)`).
    pub xtol: f64,
    /// Gradient infinity norm for convergence.
    pub gtol: f64,
    /// Initial damping, relative to each parameter's own diagonal entry of JᵀJ (Marquardt scaling).
    #[cfg_attr(feature = "serde", serde(default = "default_initial_damping"))]
    pub initial_damping: f64,
    /// Evaluate the Jacobian together with the residuals at every trial state (one pass per step when
    /// most steps are accepted, as for a Jacobian that costs little more than the residuals); `false`
    /// evaluates residuals only at the trial and the Jacobian once a step is accepted.
    #[cfg_attr(feature = "serde", serde(default = "default_true"))]
    pub jacobian_with_trial: bool,
}

#[cfg(feature = "serde")]
fn default_initial_damping() -> f64 {
    Options::default().initial_damping
}

#[cfg(feature = "serde")]
fn default_true() -> bool {
    true
}

impl Default for Options {
    fn default() -> Self {
        Options {
            max_iterations: 100,
            ftol: 1e-9,
            xtol: 1e-9,
            gtol: 1e-12,
            initial_damping: 1e-3,
            jacobian_with_trial: true,
        }
    }
}

/// What the normal equations of a solution hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FinalNormal {
    /// `JᵀWJ` and `JᵀWr` at the solution (for a covariance or the next solve's start).
    Full,
    /// The cost and the block norms at the solution; `JᵀWJ` and `JᵀWr` may be zero (a solve whose
    /// solution only is wanted saves its last Jacobian).
    CostOnly,
}

/// The result of a solve.
#[derive(Debug, Clone)]
pub struct Solution<S> {
    /// The final state.
    pub state: S,
    /// Why it stopped.
    pub termination: Termination,
    /// Iterations made (accepted or rejected steps).
    pub iterations: usize,
    /// Cost at the start.
    pub initial_cost: f64,
    /// Cost at the end.
    pub final_cost: f64,
    /// Normal equations at the final state (for the covariance: [`Normal::covariance`]).
    pub normal: Normal,
}

/// The solver: settings, the robust loss, and the fixed parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Solver {
    /// Settings.
    pub options: Options,
    /// The robust loss on every residual block.
    pub loss: Loss,
    /// `fixed[i]`: parameter `i` is held at its value; empty means every parameter is free.
    pub fixed: Vec<bool>,
}

impl Default for Solver {
    fn default() -> Self {
        Solver {
            options: Options::default(),
            loss: Loss::Squared,
            fixed: Vec::new(),
        }
    }
}

impl Solver {
    /// A solver with these options, squared loss and nothing fixed.
    pub fn new(options: Options) -> Solver {
        Solver {
            options,
            ..Solver::default()
        }
    }

    /// Holds the parameters not in `free` (indices into `0..dim`).
    pub fn with_free(mut self, dim: usize, free: &[usize]) -> Solver {
        let mut fixed = vec![true; dim];
        for &i in free {
            if let Some(f) = fixed.get_mut(i) {
                *f = false;
            }
        }
        self.fixed = fixed;
        self
    }

    /// The loss.
    pub fn with_loss(mut self, loss: Loss) -> Solver {
        self.loss = loss;
        self
    }

    fn mask(&self, dim: usize) -> Result<Vec<bool>, LsqError> {
        if self.fixed.is_empty() {
            return Ok(vec![false; dim]);
        }
        if self.fixed.len() != dim {
            return Err(LsqError::MaskLength {
                expected: dim,
                got: self.fixed.len(),
            });
        }
        Ok(self.fixed.clone())
    }

    /// Evaluates the problem at `x` into `eval`; `None` if `x` is infeasible.
    fn run<P: Problem>(
        &self,
        problem: &P,
        x: &P::State,
        eval: &mut Evaluation,
        jacobian: bool,
    ) -> Result<Option<Normal>, P::Error> {
        eval.reset(jacobian);
        let feasible = problem.evaluate(x, eval)?;
        if eval.malformed() {
            return Err(LsqError::MalformedBlock.into());
        }
        Ok((feasible == Feasibility::Feasible).then(|| eval.normal()))
    }

    /// The normal equations at `x` (for an analysis or a covariance without solving).
    pub fn normal<P: Problem>(&self, problem: &P, x: &P::State) -> Result<Normal, P::Error> {
        let mut eval = Evaluation::new(&self.mask(problem.dim(x))?, self.loss);
        self.run(problem, x, &mut eval, true)?.ok_or_else(|| {
            LsqError::InfeasibleStart {
                reason: "the problem is infeasible at this state".into(),
            }
            .into()
        })
    }

    /// The cost at `x` (`None` if infeasible).
    pub fn cost<P: Problem>(&self, problem: &P, x: &P::State) -> Result<Option<f64>, P::Error> {
        let mut eval = Evaluation::new(&self.mask(problem.dim(x))?, self.loss);
        Ok(self.run(problem, x, &mut eval, false)?.map(|n| n.cost))
    }

    /// Minimises the problem's cost from `x0`.
    pub fn solve<P: Problem>(
        &self,
        problem: &P,
        x0: P::State,
    ) -> Result<Solution<P::State>, P::Error> {
        self.solve_from(problem, x0, None)
    }

    /// [`Self::solve`], given the normal equations at `x0` if they are known already: `start` must be
    /// what [`Self::normal`] of this solver gives at `x0` (same problem, loss and fixed parameters),
    /// which then is not evaluated again. `None`, or a `start` over other free parameters, evaluates it.
    pub fn solve_from<P: Problem>(
        &self,
        problem: &P,
        x0: P::State,
        start: Option<Normal>,
    ) -> Result<Solution<P::State>, P::Error> {
        self.solve_until(problem, x0, start, FinalNormal::Full)
    }

    /// [`Self::solve_from`], with the solution's normal equations as `final_normal` asks: with
    /// [`FinalNormal::CostOnly`] a step predicted to end the solve is tried without the Jacobian (its
    /// cost decides alone), so the solution's `jtj` and `jtr` may be zero. The steps, and so the
    /// solution, are those of [`Self::solve_from`].
    pub fn solve_until<P: Problem>(
        &self,
        problem: &P,
        x0: P::State,
        start: Option<Normal>,
        final_normal: FinalNormal,
    ) -> Result<Solution<P::State>, P::Error> {
        let opts = &self.options;
        let mut x = x0;
        let dim = problem.dim(&x);
        let mut eval = Evaluation::new(&self.mask(dim)?, self.loss);
        let mut normal = match start.filter(|n| n.free == eval.free()) {
            Some(n) => n,
            None => self.run(problem, &x, &mut eval, true)?.ok_or_else(|| {
                LsqError::InfeasibleStart {
                    reason: "the problem is infeasible at the start state".into(),
                }
            })?,
        };
        let nf = normal.free.len();
        let initial_cost = normal.cost;
        let mut mu = opts.initial_damping;
        let mut nu = 2.0;
        let mut iterations = 0;
        let mut full_step = vec![0.0; dim];
        let termination = loop {
            if nf == 0 || normal.jtr.amax() <= opts.gtol {
                break Termination::GradientConverged;
            }
            if iterations >= opts.max_iterations {
                break Termination::MaxIterations;
            }
            iterations += 1;
            let max_diag = (0..nf).map(|i| normal.jtj[(i, i)]).fold(0.0, f64::max);
            let mut a = normal.jtj.clone();
            for i in 0..nf {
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
            let x_norm = problem.state_norm(&x);
            if step.norm() <= opts.xtol * (x_norm + opts.xtol) {
                break Termination::StepConverged;
            }
            for (&i, &s) in normal.free.iter().zip(step.iter()) {
                full_step[i] = s;
            }
            let x_new = problem.retract(&x, &full_step)?;
            // Predicted reduction of the quadratic model (cost = Σρ ≈ ‖r‖²): −(2 gᵀδ + δᵀJᵀJδ).
            let jd = &normal.jtj * &step;
            let predicted = -(2.0 * step.dot(&normal.jtr) + step.dot(&jd));
            // A step that should end the solve needs no Jacobian when the solution's is not wanted
            // (it is evaluated after all if the step is accepted without ending it).
            let likely_last = predicted <= opts.ftol * normal.cost.max(f64::MIN_POSITIVE);
            let jacobian_with_trial =
                opts.jacobian_with_trial && !(final_normal == FinalNormal::CostOnly && likely_last);
            let trial = self.run(problem, &x_new, &mut eval, jacobian_with_trial)?;
            let trial_cost = trial.as_ref().map_or(f64::INFINITY, |t| t.cost);
            let actual = normal.cost - trial_cost;
            if trial_cost.is_finite() && actual > 0.0 {
                let rho = if predicted > 0.0 {
                    actual / predicted
                } else {
                    0.5
                };
                mu *= MIN_DAMPING_FACTOR.max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                let old_cost = normal.cost;
                x = x_new;
                let converged = actual <= opts.ftol * old_cost.max(f64::MIN_POSITIVE);
                normal = match trial {
                    Some(t)
                        if jacobian_with_trial
                            || (converged && final_normal == FinalNormal::CostOnly) =>
                    {
                        t
                    }
                    _ => self.run(problem, &x, &mut eval, true)?.ok_or(
                        LsqError::InfeasibleStart {
                            reason: "the accepted state became infeasible".into(),
                        },
                    )?,
                };
                if converged {
                    break Termination::CostConverged;
                }
            } else {
                mu *= nu;
                nu *= 2.0;
                if mu > MAX_DAMPING {
                    break Termination::NoProgress;
                }
            }
        };
        Ok(Solution {
            state: x,
            termination,
            iterations,
            initial_cost,
            final_cost: normal.cost,
            normal,
        })
    }
}
