//! # armcal-lsq
//!
//! The one damped least-squares core of armcal, used by the arm calibration (`armcal-calib`), PnP,
//! camera calibration and the sphere-pattern pose (`armcal-vision`); and the geometry they share:
//! one Kabsch fit ([`kabsch`]) and one SE(3) pose increment ([`pose`]).
//!
//! A [`Problem`] supplies residual blocks and, when asked, their Jacobian ([`Evaluation`]: the
//! residuals are the operator, the Jacobian its derivative, as in argmin's `Operator`/`Jacobian`),
//! plus how a step changes its state ([`Problem::retract`]: a vector adds, a pose composes). The
//! [`Solver`] does the rest: damped Gauss–Newton / Levenberg–Marquardt with Marquardt's diagonal
//! scaling and Nielsen's damping update, a robust [`Loss`] per residual block, whitening by the
//! square root of each block's information ([`SqrtInfo`]), fixed parameters (a mask), Gaussian
//! priors ([`Evaluation::prior`]), and the normal equations at the solution ([`Normal`]) from which
//! [`Normal::covariance`] follows. Why it stopped is data ([`Termination`]), not an error.
//!
//! ```
//! use armcal_lsq::{Block, Evaluation, Feasibility, Problem, Solver, SqrtInfo};
//!
//! /// Fit y = a·exp(b·x).
//! struct Exp(Vec<(f64, f64)>);
//!
//! impl Problem for Exp {
//!     type State = [f64; 2];
//!     type Error = armcal_lsq::LsqError;
//!     fn dim(&self, _: &Self::State) -> usize { 2 }
//!     fn evaluate(&self, p: &[f64; 2], out: &mut Evaluation) -> Result<Feasibility, Self::Error> {
//!         for &(x, y) in &self.0 {
//!             let e = (p[1] * x).exp();
//!             out.block(&Block {
//!                 residual: &[p[0] * e - y],
//!                 columns: &[0, 1],
//!                 jacobian: &[e, p[0] * x * e],
//!                 sqrt_info: SqrtInfo::Identity,
//!             });
//!         }
//!         Ok(Feasibility::Feasible)
//!     }
//!     fn retract(&self, p: &[f64; 2], step: &[f64]) -> Result<[f64; 2], Self::Error> {
//!         Ok([p[0] + step[0], p[1] + step[1]])
//!     }
//!     fn state_norm(&self, p: &[f64; 2]) -> f64 { p[0].hypot(p[1]) }
//! }
//!
//! let data: Vec<(f64, f64)> = (0..20).map(|i| f64::from(i) * 0.1).map(|x| (x, 2.0 * (0.7 * x).exp())).collect();
//! let sol = Solver::default().solve(&Exp(data), [1.0, 0.0])?;
//! assert!(sol.termination.converged());
//! assert!((sol.state[0] - 2.0).abs() < 1e-8 && (sol.state[1] - 0.7).abs() < 1e-8);
//! # Ok::<(), armcal_lsq::LsqError>(())
//! ```
//!
//! ## Conventions
//! - f64 everywhere; the core knows no units: each problem states its own (metres, radians, pixels).
//! - The cost is `Σ_blocks ρ(‖L·r‖²) + Σ_priors ((x − m)/σ)²` (no factor ½), with `L` the square root of
//!   the block's information matrix (`LᵀL = Σ⁻¹`) and ρ the robust [`Loss`] on the squared whitened norm.
//! - Jacobians are column-major: entry (row `t`, column `c`) of an `m`-row block is `jacobian[c·m + t]`,
//!   column `c` belonging to parameter `columns[c]`.
//! - Steps and masks live in the problem's parameter space of dimension [`Problem::dim`]; a fixed
//!   parameter's step entry is exactly zero. [`Normal`] holds the free parameters only, in ascending order.
//! - Pose increments are `(δt, δω)`: `t ← t + δt`, `R ← exp(δω)·R`, both in the frame the pose maps into
//!   ([`pose::perturb`]).
//! - Transforms are `nalgebra::Isometry3<f64>` named `a_from_b`.
//! - Errors are [`LsqError`]; non-convergence is a [`Termination`], never an error.

mod accumulate;
mod error;
mod evaluation;
mod kabsch;
mod loss;
pub mod pose;
mod solver;

pub use error::LsqError;
pub use evaluation::{Block, Evaluation, Feasibility, Normal, SqrtInfo};
pub use kabsch::kabsch;
pub use loss::Loss;
pub use solver::{FinalNormal, Options, Problem, Solution, Solver, Termination};
