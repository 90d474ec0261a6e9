//! The least-squares problem: weighted, robust residuals of the tool position (and orientation) with
//! respect to the free parameters, assembled as normal equations.

use armcal_kinematics::{Dataset, Kinematics, Scratch};
use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion, Vector3};

use serde::{Deserialize, Serialize};

use crate::error::CalibError;

/// A robust loss on the squared, whitened residual norm `s = ‖r‖²` of one measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Loss {
    /// Plain least squares: ρ(s) = s.
    Squared,
    /// Huber with threshold `k` (whitened units): quadratic inside, linear outside.
    Huber {
        /// Threshold on ‖r‖.
        k: f64,
    },
    /// Cauchy (Lorentzian) with scale `k`: ρ(s) = k²·ln(1 + s/k²).
    Cauchy {
        /// Scale on ‖r‖.
        k: f64,
    },
}

impl Loss {
    /// ρ(s) and ρ'(s).
    pub fn eval(&self, s: f64) -> (f64, f64) {
        match *self {
            Loss::Squared => (s, 1.0),
            Loss::Huber { k } => {
                let k2 = k * k;
                if s <= k2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * k * r - k2, k / r)
                }
            }
            Loss::Cauchy { k } => {
                let k2 = k * k;
                (k2 * (1.0 + s / k2).ln(), 1.0 / (1.0 + s / k2))
            }
        }
    }
}

/// One measurement prepared for the solver: the square root of its information matrix.
#[derive(Debug, Clone)]
struct Prepared {
    q: Vec<f64>,
    target: Vector3<f64>,
    /// `L` with `LᵀL = weight · Σ⁻¹`: whitened residual `r = L (p − m)`.
    sqrt_info: Matrix3<f64>,
    orientation: Option<UnitQuaternion<f64>>,
}

/// The calibration problem on a training set.
#[derive(Debug, Clone)]
pub struct Problem {
    items: Vec<Prepared>,
    /// Indices (into the model's parameters) of the free parameters.
    pub free: Vec<usize>,
    /// Whitening of orientation residuals (1/σ, 1/rad); `None` ignores orientations.
    orientation_weight: Option<f64>,
    /// Gaussian priors `(free index, mean, 1/σ)`.
    priors: Vec<(usize, f64, f64)>,
    /// The robust loss.
    pub loss: Loss,
}

/// Normal equations at one point.
#[derive(Debug, Clone)]
pub struct Normal {
    /// JᵀWJ (F × F).
    pub jtj: DMatrix<f64>,
    /// JᵀWr (F).
    pub jtr: DVector<f64>,
    /// Σ ρ(s) (+ priors).
    pub cost: f64,
    /// Number of scalar residuals.
    pub n_residuals: usize,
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
            items.push(Prepared {
                q: m.q.clone(),
                target: m.position.coords,
                sqrt_info: chol.l().transpose(),
                orientation: m.orientation,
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
        })
    }

    /// Adds a Gaussian prior on a free parameter (by position in `free`).
    pub fn add_prior(&mut self, free_index: usize, mean: f64, sigma: f64) {
        if sigma > 0.0 {
            self.priors.push((free_index, mean, 1.0 / sigma));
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
        self.items
            .iter()
            .map(|it| Ok(self.item_residual(k, it)?.1.sqrt()))
            .collect()
    }

    /// Whitened residual of one measurement (3 or 6 values) and its squared norm.
    fn item_residual(&self, k: &Kinematics, it: &Prepared) -> Result<([f64; 6], f64), CalibError> {
        let mut r = [0.0; 6];
        match (self.orientation_weight, it.orientation) {
            (Some(w), Some(o)) => {
                let pose = k.tool_pose(&it.q)?;
                let rp = it.sqrt_info * (pose.translation.vector - it.target);
                let ro = (pose.rotation * o.inverse()).scaled_axis() * w;
                r[..3].copy_from_slice(rp.as_slice());
                r[3..].copy_from_slice(ro.as_slice());
            }
            _ => {
                let p = k.tool_position(&it.q)?;
                let rp = it.sqrt_info * (p.coords - it.target);
                r[..3].copy_from_slice(rp.as_slice());
            }
        }
        let s = r.iter().map(|v| v * v).sum();
        Ok((r, s))
    }

    /// The robust cost at the kinematics' current parameters (with priors on `x_free`).
    pub fn cost(&self, k: &Kinematics, x_free: &[f64]) -> Result<f64, CalibError> {
        let mut c = 0.0;
        for it in &self.items {
            let (_, s) = self.item_residual(k, it)?;
            c += self.loss.eval(s).0;
        }
        Ok(c + self.prior_cost(x_free))
    }

    fn prior_cost(&self, x_free: &[f64]) -> f64 {
        self.priors
            .iter()
            .map(|&(i, m, w)| ((x_free[i] - m) * w).powi(2))
            .sum()
    }

    /// Normal equations (IRLS-weighted by the robust loss) at the kinematics' current parameters.
    pub fn normal(&self, k: &Kinematics, x_free: &[f64]) -> Result<Normal, CalibError> {
        let nf = self.free.len();
        let np = k.n_params();
        let mut jtj = vec![0.0; nf * nf];
        let mut jtr = vec![0.0; nf];
        let mut cost = 0.0;
        let mut scratch = Scratch::default();
        let mut full = vec![0.0; 3 * np];
        let mut jf = vec![0.0; 6 * nf];
        for it in &self.items {
            let rows;
            let mut r = [0.0; 6];
            if let Some(w) = self.orientation_weight {
                let jac = k.jacobians(&it.q)?;
                let e = it.sqrt_info * (jac.world_from_tool.translation.vector - it.target);
                let o = it.orientation.unwrap_or_else(UnitQuaternion::identity);
                let eo = (jac.world_from_tool.rotation * o.inverse()).scaled_axis() * w;
                r[..3].copy_from_slice(e.as_slice());
                r[3..].copy_from_slice(eo.as_slice());
                for (c, &fi) in self.free.iter().enumerate() {
                    let col = it.sqrt_info * jac.d_position_d_params.fixed_view::<3, 1>(0, fi);
                    let colo = jac.d_orientation_d_params.fixed_view::<3, 1>(0, fi) * w;
                    for t in 0..3 {
                        jf[c * 6 + t] = col[t];
                        jf[c * 6 + 3 + t] = colo[t];
                    }
                }
                rows = 6;
            } else {
                let p = k.position_and_jacobian_into(&it.q, &mut scratch, &mut full, None)?;
                let e = it.sqrt_info * (p.coords - it.target);
                r[..3].copy_from_slice(e.as_slice());
                let l = &it.sqrt_info;
                for (c, &fi) in self.free.iter().enumerate() {
                    let (a, b, d) = (full[3 * fi], full[3 * fi + 1], full[3 * fi + 2]);
                    for t in 0..3 {
                        jf[c * 6 + t] = l[(t, 0)] * a + l[(t, 1)] * b + l[(t, 2)] * d;
                    }
                }
                rows = 3;
            }
            let s: f64 = r[..rows].iter().map(|v| v * v).sum();
            let (rho, drho) = self.loss.eval(s);
            cost += rho;
            for a in 0..nf {
                let ja = &jf[a * 6..a * 6 + rows];
                let mut g = 0.0;
                for t in 0..rows {
                    g += ja[t] * r[t];
                }
                jtr[a] += drho * g;
                for b in a..nf {
                    let jb = &jf[b * 6..b * 6 + rows];
                    let mut h = 0.0;
                    for t in 0..rows {
                        h += ja[t] * jb[t];
                    }
                    jtj[a * nf + b] += drho * h;
                }
            }
        }
        for &(i, m, w) in &self.priors {
            jtj[i * nf + i] += w * w;
            jtr[i] += w * w * (x_free[i] - m);
        }
        let mut jtj = DMatrix::from_row_slice(nf, nf, &jtj);
        for a in 0..nf {
            for b in 0..a {
                jtj[(a, b)] = jtj[(b, a)];
            }
        }
        Ok(Normal {
            jtj,
            jtr: DVector::from_vec(jtr),
            cost: cost + self.prior_cost(x_free),
            n_residuals: self.items.len() * self.residuals_per_item(),
        })
    }
}
