//! The least-squares problem of the calibration: weighted, robust residuals of the tool position (and
//! orientation) with respect to the model's parameters, handed to the core ([`armcal_lsq`]) one
//! measurement (one 3- or 6-row block, whitened by its square-root information) at a time.

use std::cell::RefCell;

use armcal_kinematics::{Dataset, Kinematics, ParamId, Scratch};
use armcal_lsq::{Block, Evaluation, Feasibility, Solver, SqrtInfo};
use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion, Vector3};

use crate::error::CalibError;

pub use armcal_lsq::{Loss, Normal};

/// One measurement prepared for the solver: the square root of its information matrix.
#[derive(Debug, Clone)]
struct Prepared {
    q: Vec<f64>,
    target: Vector3<f64>,
    /// `L` with `LᵀL = weight · Σ⁻¹`: whitened residual `r = L (p − m)`.
    sqrt_info: Matrix3<f64>,
    /// The same, row-major, for the core.
    sqrt_info_rows: [f64; 9],
    /// `w` when `L = w·I` exactly (no covariance given): the core then whitens by one product per value.
    sqrt_info_scalar: Option<f64>,
    orientation: Option<UnitQuaternion<f64>>,
    /// Approach directions, if recorded (backlash).
    dirs: Option<Vec<f64>>,
    /// The tool measured (0 the main tool, `k` the `k`-th branch's).
    tool: usize,
}

/// The calibration problem on a training set.
#[derive(Debug, Clone)]
pub struct Problem {
    items: Vec<Prepared>,
    /// Indices (into the model's parameters) of the free parameters.
    pub free: Vec<usize>,
    /// Whitening of orientation residuals (1/σ, 1/rad); `None` ignores orientations.
    orientation_weight: Option<f64>,
    /// Gaussian priors `(parameter index, mean, σ)`.
    priors: Vec<(usize, f64, f64)>,
    /// The robust loss.
    pub loss: Loss,
    /// The last position Jacobian evaluations, replayed at the same state.
    replay: RefCell<Vec<Recorded>>,
}

/// How many Jacobian evaluations a problem keeps for [`Recorded`] replays: the last accepted state and
/// the trial after it.
const REPLAY_SLOTS: usize = 2;

/// One position-only Jacobian evaluation: the residuals and Jacobians every measurement handed the core
/// at one state. A robust round starts where the last solve stopped, with another loss only: its first
/// evaluation replays these instead of walking the kinematics again (the same blocks, so the same
/// normal equations).
#[derive(Debug, Clone, Default)]
struct Recorded {
    ids: Vec<ParamId>,
    params: Vec<f64>,
    /// 3 per measurement.
    residuals: Vec<f64>,
    /// `3·P` per measurement, column-major.
    jacobians: Vec<f64>,
}

/// The residuals and position Jacobians of every measurement of a data set at one state: a problem on
/// a subset of those measurements (a fold of a cross-validation) replays its rows at that state
/// instead of evaluating them again.
#[derive(Debug, Clone)]
pub(crate) struct Recording(Recorded);

impl Recording {
    /// The rows of the measurements `keep` selects (by index), in their order.
    pub(crate) fn subset(&self, keep: impl Fn(usize) -> bool) -> Recording {
        let r = &self.0;
        let n = r.residuals.len() / 3;
        let per = r.jacobians.len().checked_div(n).unwrap_or(0);
        let mut out = Recorded {
            ids: r.ids.clone(),
            params: r.params.clone(),
            residuals: Vec::new(),
            jacobians: Vec::new(),
        };
        for i in (0..n).filter(|&i| keep(i)) {
            out.residuals
                .extend_from_slice(&r.residuals[3 * i..3 * i + 3]);
            out.jacobians
                .extend_from_slice(&r.jacobians[per * i..per * (i + 1)]);
        }
        Recording(out)
    }
}

impl Problem {
    /// Prepares a problem. `position_sigma_m` whitens measurements without a covariance;
    /// `orientation_sigma_rad` (if given) uses measured orientations too.
    pub fn new(
        data: &Dataset,
        free: Vec<usize>,
        position_sigma_m: f64,
        orientation_sigma_rad: Option<f64>,
        loss: Loss,
    ) -> Result<Problem, CalibError> {
        let mut items = Vec::with_capacity(data.len());
        for (i, m) in data.measurements.iter().enumerate() {
            if !m.position.coords.iter().all(|v| v.is_finite())
                || !m.q.iter().all(|v| v.is_finite())
            {
                return Err(CalibError::NotFinite {
                    set: "train".into(),
                    index: i,
                    what: "q or position".into(),
                });
            }
            let info = match m.covariance {
                Some(c) => {
                    c.try_inverse().ok_or_else(|| CalibError::InvalidOption {
                        reason: format!("measurement {i}: covariance is singular"),
                    })? * m.weight
                }
                None => Matrix3::identity() * (m.weight / (position_sigma_m * position_sigma_m)),
            };
            let chol = info.cholesky().ok_or_else(|| CalibError::InvalidOption {
                reason: format!("measurement {i}: information matrix is not positive definite"),
            })?;
            let sqrt_info = chol.l().transpose();
            items.push(Prepared {
                q: m.q.clone(),
                target: m.position.coords,
                sqrt_info,
                sqrt_info_rows: std::array::from_fn(|e| sqrt_info[(e / 3, e % 3)]),
                sqrt_info_scalar: scalar_of(&sqrt_info),
                orientation: m.orientation,
                dirs: m.dirs.clone(),
                tool: m.tool,
            });
        }
        let has_orientation = items.iter().all(|p| p.orientation.is_some());
        let orientation_weight = match (orientation_sigma_rad, has_orientation) {
            (Some(s), true) => Some(1.0 / s),
            _ => None,
        };
        Ok(Problem {
            items,
            free,
            orientation_weight,
            priors: Vec::new(),
            loss,
            replay: RefCell::new(Vec::new()),
        })
    }

    /// The residuals and position Jacobians of every measurement at the kinematics' current
    /// parameters (see [`Recording`]).
    pub(crate) fn record(&self, k: &Kinematics) -> Result<Recording, CalibError> {
        Ok(Recording(self.evaluate_all(k, Recorded::default())?))
    }

    /// Replays `rec` (of exactly this problem's measurements) when evaluated at its state.
    pub(crate) fn replay(&self, rec: Recording) {
        if rec.0.residuals.len() != 3 * self.items.len() {
            return;
        }
        if let Ok(mut slots) = self.replay.try_borrow_mut() {
            if slots.len() >= REPLAY_SLOTS {
                slots.remove(0);
            }
            slots.push(rec.0);
        }
    }

    /// Every measurement's residual and position Jacobian at `k`, into `rec`'s memory.
    fn evaluate_all(&self, k: &Kinematics, mut rec: Recorded) -> Result<Recorded, CalibError> {
        let np = k.n_params();
        let n = self.items.len();
        rec.ids.clear();
        rec.params.clear();
        // Every value is written below (the Jacobian fills its whole slice).
        rec.residuals.resize(3 * n, 0.0);
        rec.jacobians.resize(3 * np * n, 0.0);
        let mut scratch = Scratch::default();
        for ((it, r), jac) in self
            .items
            .iter()
            .zip(rec.residuals.chunks_exact_mut(3))
            .zip(rec.jacobians.chunks_exact_mut(3 * np.max(1)))
        {
            let p = k.position_and_jacobian_of(
                &it.q,
                it.dirs.as_deref(),
                it.tool,
                &mut scratch,
                jac,
                None,
            )?;
            r.copy_from_slice((p.coords - it.target).as_slice());
        }
        rec.ids.extend_from_slice(k.param_ids());
        rec.params.extend_from_slice(k.params());
        Ok(rec)
    }

    /// Adds a Gaussian prior on a free parameter (by position in `free`).
    pub fn add_prior(&mut self, free_index: usize, mean: f64, sigma: f64) {
        if let Some(&i) = self.free.get(free_index) {
            if sigma > 0.0 {
                self.priors.push((i, mean, sigma));
            }
        }
    }

    /// Number of measurements.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there are no measurements.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Residuals per measurement (3, or 6 with orientation).
    pub fn residuals_per_item(&self) -> usize {
        if self.orientation_weight.is_some() {
            6
        } else {
            3
        }
    }

    /// Whitened residual norms ‖r_j‖ per measurement at the kinematics' current parameters.
    pub fn whitened_norms(&self, k: &Kinematics) -> Result<Vec<f64>, CalibError> {
        let mut scratch = Scratch::default();
        self.items
            .iter()
            .map(|it| Ok(self.item_residual(k, it, &mut scratch)?.1.sqrt()))
            .collect()
    }

    /// Whitened residual of one measurement (3 or 6 values) and its squared norm.
    fn item_residual(
        &self,
        k: &Kinematics,
        it: &Prepared,
        scratch: &mut Scratch,
    ) -> Result<([f64; 6], f64), CalibError> {
        let mut r = [0.0; 6];
        match (self.orientation_weight, it.orientation) {
            (Some(w), Some(o)) => {
                let pose = k.tool_pose_at(&it.q, it.dirs.as_deref())?;
                let rp = it.sqrt_info * (pose.translation.vector - it.target);
                let ro = (pose.rotation * o.inverse()).scaled_axis() * w;
                r[..3].copy_from_slice(rp.as_slice());
                r[3..].copy_from_slice(ro.as_slice());
            }
            _ => {
                let p = k.tool_position_with(&it.q, it.dirs.as_deref(), it.tool, scratch)?;
                let rp = it.sqrt_info * (p.coords - it.target);
                r[..3].copy_from_slice(rp.as_slice());
            }
        }
        let s = r.iter().map(|v| v * v).sum();
        Ok((r, s))
    }

    /// The core solver for this problem: its loss, its free parameters, these options.
    pub fn solver(&self, k: &Kinematics, options: armcal_lsq::Options) -> Solver {
        Solver::new(options)
            .with_loss(self.loss)
            .with_free(k.n_params(), &self.free)
    }

    /// The robust cost at the kinematics' current parameters (with the priors).
    pub fn cost(&self, k: &Kinematics) -> Result<f64, CalibError> {
        let solver = self.solver(k, armcal_lsq::Options::default());
        Ok(solver.cost(self, k)?.unwrap_or(f64::INFINITY))
    }

    /// Normal equations (IRLS-weighted by the robust loss, with the priors) at the kinematics' current
    /// parameters, rows in the order of `free`.
    pub fn normal(&self, k: &Kinematics) -> Result<Normal, CalibError> {
        let solver = self.solver(k, armcal_lsq::Options::default());
        let normal = solver.normal(self, k)?;
        Ok(self.in_free_order(normal))
    }

    /// Reorders normal equations from the core's ascending parameter order to the order of `free`.
    pub(crate) fn in_free_order(&self, n: Normal) -> Normal {
        if n.free == self.free {
            return n;
        }
        let pos: Vec<usize> = self
            .free
            .iter()
            .filter_map(|i| n.free.iter().position(|j| j == i))
            .collect();
        let m = pos.len();
        Normal {
            jtj: DMatrix::from_fn(m, m, |a, b| n.jtj[(pos[a], pos[b])]),
            jtr: DVector::from_fn(m, |a, _| n.jtr[pos[a]]),
            cost: n.cost,
            n_residuals: n.n_residuals,
            free: pos.iter().map(|&p| n.free[p]).collect(),
            block_sq_norms: n.block_sq_norms,
        }
    }

    /// [`armcal_lsq::Problem::evaluate`] of position measurements with Jacobians: replayed from
    /// [`Recorded`] when this state was evaluated last or the time before, and recorded otherwise.
    fn evaluate_positions(
        &self,
        k: &Kinematics,
        out: &mut Evaluation,
        columns: &[usize],
    ) -> Result<Feasibility, CalibError> {
        let np = k.n_params();
        let Ok(mut slots) = self.replay.try_borrow_mut() else {
            return Err(CalibError::InvalidOption {
                reason: "a problem evaluated within its own evaluation".into(),
            });
        };
        let found = slots
            .iter()
            .position(|r| r.params.as_slice() == k.params() && r.ids.as_slice() == k.param_ids());
        let at = match found {
            Some(at) => at,
            None => {
                // Overwrite the older slot (the first), keeping the newer one.
                let rec = if slots.len() >= REPLAY_SLOTS {
                    slots.remove(0)
                } else {
                    Recorded::default()
                };
                slots.push(self.evaluate_all(k, rec)?);
                slots.len() - 1
            }
        };
        let rec = &slots[at];
        for ((it, r), jac) in self
            .items
            .iter()
            .zip(rec.residuals.chunks_exact(3))
            .zip(rec.jacobians.chunks_exact(3 * np.max(1)))
        {
            out.block(&Block {
                residual: r,
                columns,
                jacobian: jac,
                sqrt_info: match it.sqrt_info_scalar {
                    Some(w) => SqrtInfo::Scalar(w),
                    None => SqrtInfo::Matrix(&it.sqrt_info_rows),
                },
            });
        }
        for &(i, mean, sigma) in &self.priors {
            out.prior(i, k.params()[i] - mean, sigma);
        }
        Ok(Feasibility::Feasible)
    }
}

impl armcal_lsq::Problem for Problem {
    type State = Kinematics;
    type Error = CalibError;

    fn dim(&self, k: &Kinematics) -> usize {
        k.n_params()
    }

    fn evaluate(&self, k: &Kinematics, out: &mut Evaluation) -> Result<Feasibility, CalibError> {
        let np = k.n_params();
        let columns: Vec<usize> = (0..np).collect();
        if self.orientation_weight.is_none() && out.wants_jacobian() && np > 0 {
            return self.evaluate_positions(k, out, &columns);
        }
        let mut full6 = Vec::new();
        let mut info6 = [0.0; 36];
        let mut scratch = Scratch::default();
        for it in &self.items {
            match (self.orientation_weight, out.wants_jacobian()) {
                (Some(w), true) => {
                    let jac = k.jacobians_at(&it.q, it.dirs.as_deref())?;
                    let e = jac.world_from_tool.translation.vector - it.target;
                    let o = it.orientation.unwrap_or_else(UnitQuaternion::identity);
                    let eo = (jac.world_from_tool.rotation * o.inverse()).scaled_axis();
                    let r = [e.x, e.y, e.z, eo.x, eo.y, eo.z];
                    full6.clear();
                    for c in 0..np {
                        full6.extend(jac.d_position_d_params.column(c).iter());
                        full6.extend(jac.d_orientation_d_params.column(c).iter());
                    }
                    orientation_info(&it.sqrt_info_rows, w, &mut info6);
                    out.block(&Block {
                        residual: &r,
                        columns: &columns,
                        jacobian: &full6,
                        sqrt_info: SqrtInfo::Matrix(&info6),
                    });
                }
                // Position measurements with Jacobians go through `evaluate_positions`.
                _ => {
                    let (r, _) = self.item_residual(k, it, &mut scratch)?;
                    let rows = self.residuals_per_item();
                    out.block(&Block {
                        residual: &r[..rows],
                        columns: &[],
                        jacobian: &[],
                        sqrt_info: SqrtInfo::Identity,
                    });
                }
            }
        }
        for &(i, mean, sigma) in &self.priors {
            out.prior(i, k.params()[i] - mean, sigma);
        }
        Ok(Feasibility::Feasible)
    }

    fn retract(&self, k: &Kinematics, step: &[f64]) -> Result<Kinematics, CalibError> {
        let full: Vec<f64> = k.params().iter().zip(step).map(|(x, d)| x + d).collect();
        let mut next = k.clone();
        next.set_params(&full)?;
        Ok(next)
    }

    fn state_norm(&self, k: &Kinematics) -> f64 {
        self.free
            .iter()
            .map(|&i| k.params()[i].powi(2))
            .sum::<f64>()
            .sqrt()
    }
}

/// The 6×6 row-major square-root information of a pose measurement: `L` for the position, `w·I` for
/// the orientation.
fn orientation_info(l: &[f64; 9], w: f64, out: &mut [f64; 36]) {
    out.fill(0.0);
    for t in 0..3 {
        for u in 0..3 {
            out[t * 6 + u] = l[t * 3 + u];
        }
        out[(t + 3) * 6 + t + 3] = w;
    }
}

/// `w` when `l` is exactly `w·I`.
fn scalar_of(l: &Matrix3<f64>) -> Option<f64> {
    let w = l[(0, 0)];
    let diagonal = (0..3).all(|t| l[(t, t)] == w);
    let off = (0..3).all(|t| (0..3).all(|u| t == u || l[(t, u)] == 0.0));
    (diagonal && off).then_some(w)
}
