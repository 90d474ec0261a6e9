//! What a problem hands the core at one state: residual blocks (with their Jacobians when asked) and
//! priors, accumulated at once into the robust, whitened normal equations of the free parameters.

use nalgebra::{DMatrix, DVector};

use crate::loss::Loss;

/// Marks a fixed parameter in the free-position map.
const FIXED: usize = usize::MAX;

/// The square root `L` of a residual block's information matrix (`LᵀL = Σ⁻¹`): the core whitens the
/// residual and its Jacobian by it before the loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SqrtInfo<'a> {
    /// Already whitened (`L = I`).
    Identity,
    /// `L = w·I` (a per-block weight `w²`, or `1/σ`).
    Scalar(f64),
    /// A full `m × m` matrix, row-major (`L[t][u] = values[t·m + u]`).
    Matrix(&'a [f64]),
}

/// One residual block: `m` residuals, and (when [`Evaluation::wants_jacobian`]) their Jacobian.
#[derive(Debug, Clone, Copy)]
pub struct Block<'a> {
    /// The residuals (unwhitened), `m` values.
    pub residual: &'a [f64],
    /// The parameter (index in `0..dim`) of each Jacobian column; fixed ones are skipped by the core.
    pub columns: &'a [usize],
    /// `m × columns.len()`, column-major; ignored (may be empty) when no Jacobian is wanted.
    pub jacobian: &'a [f64],
    /// Whitening of this block.
    pub sqrt_info: SqrtInfo<'a>,
}

/// Whether a problem could be evaluated at a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feasibility {
    /// Every residual was computed.
    Feasible,
    /// The state lies outside the problem's domain (a point behind the camera, an invalid camera): the
    /// solver rejects a step that lands there.
    Infeasible,
}

/// The normal equations of the free parameters at one state: `JᵀWJ`, `JᵀWr` (W the robust weights
/// ρ' of each block, after whitening, plus the priors) and the cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Normal {
    /// `JᵀWJ` (F × F), free parameters in ascending order.
    pub jtj: DMatrix<f64>,
    /// `JᵀWr` (F), the gradient of half the cost.
    pub jtr: DVector<f64>,
    /// `Σ ρ(s)` plus the prior terms.
    pub cost: f64,
    /// Number of scalar residuals (priors not counted).
    pub n_residuals: usize,
    /// The free parameters (indices in `0..dim`), in the order of the rows of `jtj`.
    pub free: Vec<usize>,
}

impl Normal {
    /// `scale · (JᵀWJ)⁻¹` over the free parameters (`scale` is the residual variance σ² in whitened
    /// units; 1 when the whitening is the true noise). `None` if `JᵀWJ` is singular.
    pub fn covariance(&self, scale: f64) -> Option<DMatrix<f64>> {
        let inv = match self.jtj.clone().cholesky() {
            Some(c) => c.inverse(),
            None => self.jtj.clone().try_inverse()?,
        };
        Some(inv * scale)
    }
}

/// The sink a [`crate::Problem`] fills at one state.
#[derive(Debug)]
pub struct Evaluation {
    jacobian: bool,
    loss: Loss,
    /// Free position of each parameter, or [`FIXED`].
    free_position: Vec<usize>,
    free: Vec<usize>,
    /// Upper triangle of JᵀWJ, row-major F × F.
    jtj: Vec<f64>,
    jtr: Vec<f64>,
    cost: f64,
    n_residuals: usize,
    /// A block whose Jacobian or whitening had the wrong length (a bug in the problem).
    malformed: bool,
    /// Scratch: the whitened residual, the free positions and the whitened free Jacobian columns of a block.
    r: Vec<f64>,
    cols: Vec<usize>,
    jf: Vec<f64>,
}

impl Evaluation {
    /// An empty evaluation over `fixed.len()` parameters (`fixed[i]`: parameter `i` is held).
    pub(crate) fn new(fixed: &[bool], loss: Loss, jacobian: bool) -> Evaluation {
        let mut free = Vec::with_capacity(fixed.len());
        let free_position = fixed
            .iter()
            .enumerate()
            .map(|(i, &f)| {
                if f {
                    FIXED
                } else {
                    free.push(i);
                    free.len() - 1
                }
            })
            .collect();
        let nf = free.len();
        Evaluation {
            jacobian,
            loss,
            free_position,
            jtj: if jacobian {
                vec![0.0; nf * nf]
            } else {
                Vec::new()
            },
            jtr: if jacobian { vec![0.0; nf] } else { Vec::new() },
            free,
            cost: 0.0,
            n_residuals: 0,
            malformed: false,
            r: Vec::new(),
            cols: Vec::new(),
            jf: Vec::new(),
        }
    }

    /// Whether the solver needs the Jacobian of this evaluation (otherwise only residuals count).
    pub fn wants_jacobian(&self) -> bool {
        self.jacobian
    }

    /// Adds one residual block: whitens it, applies the loss, and accumulates its normal equations.
    /// A block whose `jacobian` (when wanted) or `SqrtInfo::Matrix` has the wrong length is not used
    /// and makes the solver fail with [`crate::LsqError::MalformedBlock`].
    pub fn block(&mut self, b: &Block<'_>) {
        let m = b.residual.len();
        let bad_info = matches!(b.sqrt_info, SqrtInfo::Matrix(l) if l.len() != m * m);
        let bad_jacobian = self.jacobian && b.jacobian.len() != m * b.columns.len();
        if bad_info || bad_jacobian {
            self.malformed = true;
            return;
        }
        self.r.clear();
        match b.sqrt_info {
            SqrtInfo::Identity => self.r.extend_from_slice(b.residual),
            SqrtInfo::Scalar(w) => self.r.extend(b.residual.iter().map(|v| v * w)),
            SqrtInfo::Matrix(l) => {
                for t in 0..m {
                    let row = &l[t * m..(t + 1) * m];
                    self.r
                        .push(row.iter().zip(b.residual).map(|(a, v)| a * v).sum());
                }
            }
        }
        let s: f64 = self.r.iter().map(|v| v * v).sum();
        let (rho, drho) = self.loss.eval(s);
        self.cost += rho;
        self.n_residuals += m;
        if !self.jacobian {
            return;
        }
        self.cols.clear();
        self.jf.clear();
        for (c, &p) in b.columns.iter().enumerate() {
            let fp = self.free_position.get(p).copied().unwrap_or(FIXED);
            if fp == FIXED {
                continue;
            }
            self.cols.push(fp);
            let col = &b.jacobian[c * m..(c + 1) * m];
            match b.sqrt_info {
                SqrtInfo::Identity => self.jf.extend_from_slice(col),
                SqrtInfo::Scalar(w) => self.jf.extend(col.iter().map(|v| v * w)),
                SqrtInfo::Matrix(l) => {
                    for t in 0..m {
                        let row = &l[t * m..(t + 1) * m];
                        self.jf.push(row.iter().zip(col).map(|(a, v)| a * v).sum());
                    }
                }
            }
        }
        let nf = self.free.len();
        let k = self.cols.len();
        for a in 0..k {
            let ja = &self.jf[a * m..(a + 1) * m];
            let g: f64 = ja.iter().zip(&self.r).map(|(j, r)| j * r).sum();
            let ia = self.cols[a];
            self.jtr[ia] += drho * g;
            for bcol in a..k {
                let jb = &self.jf[bcol * m..(bcol + 1) * m];
                let h: f64 = ja.iter().zip(jb).map(|(x, y)| x * y).sum();
                let ib = self.cols[bcol];
                let (lo, hi) = if ia <= ib { (ia, ib) } else { (ib, ia) };
                self.jtj[lo * nf + hi] += drho * h;
            }
        }
    }

    /// Adds a Gaussian prior `((x − mean)/σ)²` on parameter `index`, given `deviation = x − mean`
    /// (quadratic whatever the loss; ignored for a fixed parameter's normal equations, and when σ ≤ 0).
    pub fn prior(&mut self, index: usize, deviation: f64, sigma: f64) {
        if sigma.is_nan() || sigma <= 0.0 {
            return;
        }
        let w = 1.0 / sigma;
        self.cost += (deviation * w).powi(2);
        if !self.jacobian {
            return;
        }
        let fp = self.free_position.get(index).copied().unwrap_or(FIXED);
        if fp != FIXED {
            let nf = self.free.len();
            self.jtj[fp * nf + fp] += w * w;
            self.jtr[fp] += w * w * deviation;
        }
    }

    /// The cost so far.
    pub fn cost(&self) -> f64 {
        self.cost
    }

    /// Whether a malformed block was handed in.
    pub(crate) fn malformed(&self) -> bool {
        self.malformed
    }

    /// The normal equations (a zero system when no Jacobian was wanted).
    pub(crate) fn into_normal(self) -> Normal {
        let nf = self.free.len();
        let mut jtj = if self.jacobian {
            DMatrix::from_row_slice(nf, nf, &self.jtj)
        } else {
            DMatrix::zeros(nf, nf)
        };
        for a in 0..nf {
            for b in 0..a {
                jtj[(a, b)] = jtj[(b, a)];
            }
        }
        let jtr = if self.jacobian {
            DVector::from_vec(self.jtr)
        } else {
            DVector::zeros(nf)
        };
        Normal {
            jtj,
            jtr,
            cost: self.cost,
            n_residuals: self.n_residuals,
            free: self.free,
        }
    }
}
