//! Inverse kinematics for any [`Model`](crate::Model): damped least squares (Levenberg–Marquardt with
//! adaptive damping) inside the joint limits, tried from several seeds.
//!
//! The residual stacks the position error (metres) and, when asked, an orientation error scaled by
//! [`IkOptions::orientation_length_m`] (so one radian weighs as much as that many metres):
//! - [`IkTarget::Position`]: 3 rows.
//! - [`IkTarget::PositionApproach`]: the tool z axis must point along a given direction (the
//!   *approach*, e.g. straight down for a 5-DOF arm); the rotation about it is free. 3 + 3 rows
//!   (`z_target − z`, rank 2).
//! - [`IkTarget::Pose`]: full pose; the orientation row is `log(R_target·Rᵀ)` in the world.
//!
//! Joint limits are kept by projection: each step is solved with the joints that sit on a limit and
//! would leave it held fixed (an active set), then clamped into the limits. The first seed is the one
//! given; then come deterministic spread seeds (a Halton sequence over the limit box). The first seed
//! that converges wins; otherwise the best residual is returned with [`IkStatus::Unreachable`]: a
//! result, not an error.

use nalgebra::{DMatrix, DVector, Isometry3, Point3, Unit, Vector3};

use crate::chain::Kinematics;
use crate::error::KinError;

/// Default position tolerance: far below any measurement (and the 1e-6 m the tests ask for).
pub const DEFAULT_POSITION_TOLERANCE_M: f64 = 1e-10;
/// Default angle tolerance: far below any servo resolution.
pub const DEFAULT_ANGLE_TOLERANCE_RAD: f64 = 1e-10;
/// Default weight of one radian of orientation error, in metres: the size of a small arm's wrist.
pub const DEFAULT_ORIENTATION_LENGTH_M: f64 = 0.1;
/// Default iteration budget per seed: LM converges in ~10–30 steps when the seed is in the basin.
pub const DEFAULT_MAX_ITERATIONS: usize = 100;
/// Default number of spread seeds after the given one.
pub const DEFAULT_SPREAD_SEEDS: usize = 40;
/// Initial damping relative to the largest diagonal entry of JᵀJ.
const INITIAL_RELATIVE_DAMPING: f64 = 1e-3;
/// Damping shrinks by this after an accepted step…
const DAMPING_DOWN: f64 = 0.3;
/// …and grows by this after a rejected one.
const DAMPING_UP: f64 = 4.0;
/// Lower bound of the damping (relative), so a step never becomes an undamped Gauss–Newton step
/// through an exact singularity.
const MIN_RELATIVE_DAMPING: f64 = 1e-12;
/// Above this relative damping the seed is stalled in a local minimum: give up on it.
const MAX_RELATIVE_DAMPING: f64 = 1e8;
/// Floor of the Marquardt scaling diagonal, relative to its largest entry, so joints without effect
/// (a roll about the tool point) are still damped.
const DIAGONAL_FLOOR: f64 = 1e-9;
/// A joint closer than this to a limit counts as on it (radians or metres).
const ON_LIMIT: f64 = 1e-12;
/// A step shorter than this (joint units) with no cost decrease means the seed has converged as far
/// as it can.
const MIN_STEP: f64 = 1e-15;

/// What the tool must reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkTarget {
    /// The tool point only (world frame).
    Position(Point3<f64>),
    /// The tool point and the direction of the tool z axis (world frame, need not be unit length).
    PositionApproach {
        /// Tool point.
        position: Point3<f64>,
        /// Direction the tool z axis must point to (e.g. `(0, 0, −1)`: straight down).
        approach: Vector3<f64>,
    },
    /// The full tool pose `world_from_tool`.
    Pose(Isometry3<f64>),
}

/// Tuning of the solver; [`Default`] uses the `DEFAULT_*` constants.
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Converged when the position error is at most this (m).
    pub position_tolerance_m: f64,
    /// …and the angle error at most this (rad).
    pub angle_tolerance_rad: f64,
    /// Weight of one radian of orientation error, in metres.
    pub orientation_length_m: f64,
    /// Iteration budget per seed (each cost evaluation counts as one).
    pub max_iterations_per_seed: usize,
    /// Number of deterministic spread seeds tried after the given seed.
    pub spread_seeds: usize,
    /// The direction from which each joint will approach the solution (see
    /// [`Kinematics::tool_pose_at`]): a model with backlash is solved for where the arm will really
    /// be; `None` takes the middle of the play.
    pub dirs: Option<Vec<f64>>,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            position_tolerance_m: DEFAULT_POSITION_TOLERANCE_M,
            angle_tolerance_rad: DEFAULT_ANGLE_TOLERANCE_RAD,
            orientation_length_m: DEFAULT_ORIENTATION_LENGTH_M,
            max_iterations_per_seed: DEFAULT_MAX_ITERATIONS,
            spread_seeds: DEFAULT_SPREAD_SEEDS,
            dirs: None,
        }
    }
}

/// Whether the target was reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IkStatus {
    /// Within both tolerances.
    Converged,
    /// No seed reached the tolerances: the target is out of reach (or out of the joint limits);
    /// the solution holds the best residual found.
    Unreachable,
}

/// The outcome of [`solve_ik`].
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// The joint values (always within the limits): the solution, or the best found.
    pub q: Vec<f64>,
    /// Distance from the tool point to the target point (m).
    pub position_error_m: f64,
    /// Angle between the tool z axis and the approach, or of the remaining rotation (rad); 0 for a
    /// position-only target.
    pub angle_error_rad: f64,
    /// Cost evaluations over all seeds tried.
    pub iterations: usize,
    /// Seeds tried (1 = the given one sufficed).
    pub seeds_tried: usize,
    /// Converged or not.
    pub status: IkStatus,
}

impl IkSolution {
    /// Whether the target was reached.
    pub fn converged(&self) -> bool {
        self.status == IkStatus::Converged
    }
}

/// One evaluation: residual, Jacobian, cost and the true errors.
struct Eval {
    r: DVector<f64>,
    j: DMatrix<f64>,
    cost: f64,
    position_error: f64,
    angle_error: f64,
}

/// Target with a unit approach, checked once.
enum Goal {
    Position(Vector3<f64>),
    Approach(Vector3<f64>, Unit<Vector3<f64>>),
    Pose(Isometry3<f64>),
}

fn evaluate(
    kin: &Kinematics,
    goal: &Goal,
    w: f64,
    q: &[f64],
    dirs: Option<&[f64]>,
) -> Result<Eval, KinError> {
    let jac = kin.jacobians_at(q, dirs)?;
    let n = q.len();
    let pose = jac.world_from_tool;
    let p = pose.translation.vector;
    let (target_p, rows) = match goal {
        Goal::Position(t) => (*t, 3),
        Goal::Approach(t, _) => (*t, 6),
        Goal::Pose(t) => (t.translation.vector, 6),
    };
    let mut r = DVector::zeros(rows);
    let mut j = DMatrix::zeros(rows, n);
    let dp = target_p - p;
    r.fixed_rows_mut::<3>(0).copy_from(&dp);
    j.view_mut((0, 0), (3, n))
        .copy_from(&jac.d_position_d_joints);
    let mut angle_error = 0.0;
    match goal {
        Goal::Position(_) => {}
        Goal::Approach(_, a) => {
            let z = pose.rotation * Vector3::z();
            r.fixed_rows_mut::<3>(3)
                .copy_from(&((a.into_inner() - z) * w));
            // dz/dq = ω × z = −[z]× ω
            let zx = z.cross_matrix();
            let jw = &jac.d_orientation_d_joints;
            let ja = -(zx * jw) * w;
            j.view_mut((3, 0), (3, n)).copy_from(&ja);
            angle_error = z.cross(a).norm().atan2(z.dot(a));
        }
        Goal::Pose(t) => {
            let e = (t.rotation * pose.rotation.inverse()).scaled_axis();
            r.fixed_rows_mut::<3>(3).copy_from(&(e * w));
            j.view_mut((3, 0), (3, n))
                .copy_from(&(&jac.d_orientation_d_joints * w));
            angle_error = e.norm();
        }
    }
    Ok(Eval {
        cost: r.norm_squared(),
        position_error: dp.norm(),
        r,
        j,
        angle_error,
    })
}

/// The radical inverse of `k` in base `b` (one coordinate of a Halton point), in [0, 1).
fn radical_inverse(mut k: usize, b: usize) -> f64 {
    let (mut x, mut f) = (0.0, 1.0 / b as f64);
    while k > 0 {
        x += f * (k % b) as f64;
        k /= b;
        f /= b as f64;
    }
    x
}

/// Deterministic spread seeds: Halton points 1..=n over the limit box (one prime base per joint).
pub fn spread_seeds(limits: &[(f64, f64)], n: usize) -> Vec<Vec<f64>> {
    const PRIMES: [usize; 12] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37];
    (1..=n)
        .map(|k| {
            limits
                .iter()
                .enumerate()
                .map(|(i, &(lo, hi))| lo + (hi - lo) * radical_inverse(k, PRIMES[i % PRIMES.len()]))
                .collect()
        })
        .collect()
}

fn clamp_into(q: &mut [f64], limits: &[(f64, f64)]) {
    for (v, &(lo, hi)) in q.iter_mut().zip(limits) {
        *v = v.clamp(lo, hi);
    }
}

/// Solves `(A + λD) δ = g` with the joints in `held` fixed at δ = 0.
fn damped_step(
    a: &DMatrix<f64>,
    g: &DVector<f64>,
    lambda: f64,
    floor: f64,
    held: &[bool],
) -> Option<DVector<f64>> {
    let n = g.len();
    let mut m = a.clone();
    let mut rhs = g.clone();
    for i in 0..n {
        m[(i, i)] += lambda * a[(i, i)].max(floor);
        if held[i] {
            for k in 0..n {
                m[(i, k)] = 0.0;
                m[(k, i)] = 0.0;
            }
            m[(i, i)] = 1.0;
            rhs[i] = 0.0;
        }
    }
    m.cholesky().map(|c| c.solve(&rhs))
}

/// A limit-aware step: holds the joints on a limit whose step would leave it, and re-solves.
fn projected_step(
    a: &DMatrix<f64>,
    g: &DVector<f64>,
    lambda: f64,
    floor: f64,
    q: &[f64],
    limits: &[(f64, f64)],
) -> Option<DVector<f64>> {
    let n = q.len();
    let mut held = vec![false; n];
    for _ in 0..=n {
        let d = damped_step(a, g, lambda, floor, &held)?;
        let mut changed = false;
        for i in 0..n {
            let (lo, hi) = limits[i];
            let leaves =
                (q[i] <= lo + ON_LIMIT && d[i] < 0.0) || (q[i] >= hi - ON_LIMIT && d[i] > 0.0);
            if leaves && !held[i] {
                held[i] = true;
                changed = true;
            }
        }
        if !changed {
            return Some(d);
        }
    }
    None
}

struct SeedRun {
    q: Vec<f64>,
    eval: Eval,
    iterations: usize,
}

fn run_seed(
    kin: &Kinematics,
    goal: &Goal,
    opts: &IkOptions,
    limits: &[(f64, f64)],
    seed: &[f64],
) -> Result<SeedRun, KinError> {
    let w = opts.orientation_length_m;
    let mut q = seed.to_vec();
    clamp_into(&mut q, limits);
    let mut eval = evaluate(kin, goal, w, &q, opts.dirs.as_deref())?;
    let mut iterations = 1;
    let mut lambda = f64::NAN;
    while iterations < opts.max_iterations_per_seed {
        if eval.position_error <= opts.position_tolerance_m
            && eval.angle_error <= opts.angle_tolerance_rad
        {
            break;
        }
        let a = eval.j.transpose() * &eval.j;
        let g = eval.j.transpose() * &eval.r;
        let floor = a.diagonal().max() * DIAGONAL_FLOOR + f64::MIN_POSITIVE;
        if lambda.is_nan() {
            lambda = INITIAL_RELATIVE_DAMPING;
        }
        let mut accepted = false;
        while iterations < opts.max_iterations_per_seed && lambda <= MAX_RELATIVE_DAMPING {
            let Some(step) = projected_step(&a, &g, lambda, floor, &q, limits) else {
                lambda *= DAMPING_UP;
                continue;
            };
            let mut q_new: Vec<f64> = q.iter().zip(step.iter()).map(|(x, d)| x + d).collect();
            clamp_into(&mut q_new, limits);
            let moved = q_new
                .iter()
                .zip(&q)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let e_new = evaluate(kin, goal, w, &q_new, opts.dirs.as_deref())?;
            iterations += 1;
            if e_new.cost < eval.cost {
                q = q_new;
                eval = e_new;
                lambda = (lambda * DAMPING_DOWN).max(MIN_RELATIVE_DAMPING);
                accepted = true;
                break;
            }
            if moved < MIN_STEP {
                break;
            }
            lambda *= DAMPING_UP;
        }
        if !accepted {
            break;
        }
    }
    Ok(SeedRun {
        q,
        eval,
        iterations,
    })
}

/// Solves the inverse kinematics of `target` from `seed`, then from spread seeds.
///
/// Errors only for unusable input (a seed of the wrong length, a non-finite target, a zero approach
/// direction); an unreachable target is an [`IkSolution`] with [`IkStatus::Unreachable`].
pub fn solve_ik(
    kin: &Kinematics,
    target: &IkTarget,
    seed: &[f64],
    opts: &IkOptions,
) -> Result<IkSolution, KinError> {
    let n = kin.n_joints();
    if seed.len() != n {
        return Err(KinError::JointCount {
            expected: n,
            got: seed.len(),
        });
    }
    let bad = |reason: &str| KinError::Unsupported {
        operation: "inverse kinematics".into(),
        reason: reason.into(),
    };
    let goal = match target {
        IkTarget::Position(p) => Goal::Position(p.coords),
        IkTarget::PositionApproach { position, approach } => {
            let a = Unit::try_new(*approach, f64::EPSILON)
                .ok_or_else(|| bad("the approach direction is zero"))?;
            Goal::Approach(position.coords, a)
        }
        IkTarget::Pose(t) => Goal::Pose(*t),
    };
    let finite = match &goal {
        Goal::Position(p) => p.iter().all(|v| v.is_finite()),
        Goal::Approach(p, a) => p.iter().chain(a.iter()).all(|v| v.is_finite()),
        Goal::Pose(t) => t.to_homogeneous().iter().all(|v| v.is_finite()),
    };
    if !finite || seed.iter().any(|v| !v.is_finite()) {
        return Err(bad("the target or the seed is not finite"));
    }
    let limits = kin.model().joint_limits();
    let seeds = std::iter::once(seed.to_vec()).chain(spread_seeds(&limits, opts.spread_seeds));
    let mut best: Option<SeedRun> = None;
    let (mut iterations, mut tried) = (0, 0);
    for s in seeds {
        let run = run_seed(kin, &goal, opts, &limits, &s)?;
        iterations += run.iterations;
        tried += 1;
        let done = run.eval.position_error <= opts.position_tolerance_m
            && run.eval.angle_error <= opts.angle_tolerance_rad;
        if best.as_ref().is_none_or(|b| run.eval.cost < b.eval.cost) || done {
            best = Some(run);
        }
        if done {
            break;
        }
    }
    let Some(best) = best else {
        return Err(bad("no seed"));
    };
    let converged = best.eval.position_error <= opts.position_tolerance_m
        && best.eval.angle_error <= opts.angle_tolerance_rad;
    Ok(IkSolution {
        q: best.q,
        position_error_m: best.eval.position_error,
        angle_error_rad: best.eval.angle_error,
        iterations,
        seeds_tried: tried,
        status: if converged {
            IkStatus::Converged
        } else {
            IkStatus::Unreachable
        },
    })
}
