//! What a problem hands the core at one state: residual blocks (with their Jacobians when asked) and
//! priors, accumulated at once into the robust, whitened normal equations of the free parameters.

use nalgebra::{DMatrix, DMatrixView, DVector, DVectorView};

use crate::accumulate::{Accumulator, Run};
use crate::loss::Loss;

/// Marks a fixed parameter in the free-position map.
const FIXED: usize = usize::MAX;
/// Blocks that touch every free parameter of a problem with at least this many are stacked into one
/// dense Jacobian and multiplied once (a blocked matrix product), instead of one rank-m update each.
const DENSE_MIN_FREE: usize = 8;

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
    /// The squared whitened norm `‖L·r‖²` of each block, in the order the problem handed them in
    /// (e.g. for a robust scale from the median).
    pub block_sq_norms: Vec<f64>,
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

/// `jf[t·k + a] = (L·J[:, src[a]])[t]`: the whitened block columns `src`, row-major.
fn whiten_columns<const M: usize>(b: &Block<'_>, src: &[usize], jf: &mut [f64]) {
    let k = src.len();
    let l: Option<[[f64; M]; M]> = match b.sqrt_info {
        SqrtInfo::Matrix(l) => Some(std::array::from_fn(|t| {
            std::array::from_fn(|u| l[t * M + u])
        })),
        _ => None,
    };
    for (a, &c) in src.iter().enumerate() {
        let col: [f64; M] = std::array::from_fn(|t| b.jacobian[c * M + t]);
        for t in 0..M {
            jf[t * k + a] = match (&l, b.sqrt_info) {
                (Some(l), _) => {
                    let mut s = 0.0;
                    for u in 0..M {
                        s += l[t][u] * col[u];
                    }
                    s
                }
                (None, SqrtInfo::Scalar(w)) => col[t] * w,
                _ => col[t],
            };
        }
    }
}

/// Appends `w·(L·J[:, free])` row by row (each row `free.len()` long) to `dense`.
fn push_dense_rows<const M: usize>(b: &Block<'_>, free: &[usize], w: f64, dense: &mut Vec<f64>) {
    let k = free.len();
    let start = dense.len();
    dense.resize(start + M * k, 0.0);
    let out = &mut dense[start..];
    let column = |c: usize| -> [f64; M] { std::array::from_fn(|t| b.jacobian[c * M + t]) };
    match b.sqrt_info {
        SqrtInfo::Matrix(l) => {
            let l: [[f64; M]; M] = std::array::from_fn(|t| std::array::from_fn(|u| l[t * M + u]));
            for (a, &c) in free.iter().enumerate() {
                let col = column(c);
                for t in 0..M {
                    let mut s = 0.0;
                    for u in 0..M {
                        s += l[t][u] * col[u];
                    }
                    out[t * k + a] = s * w;
                }
            }
        }
        SqrtInfo::Scalar(sw) => {
            for (a, &c) in free.iter().enumerate() {
                let col = column(c);
                for t in 0..M {
                    out[t * k + a] = col[t] * sw * w;
                }
            }
        }
        SqrtInfo::Identity => {
            for (a, &c) in free.iter().enumerate() {
                let col = column(c);
                for t in 0..M {
                    out[t * k + a] = col[t] * w;
                }
            }
        }
    }
}

/// [`push_dense_rows`] for any block height.
fn push_dense_rows_any(b: &Block<'_>, m: usize, free: &[usize], w: f64, dense: &mut Vec<f64>) {
    for t in 0..m {
        dense.extend(
            free.iter()
                .map(|&c| whitened(b.sqrt_info, &b.jacobian[c * m..(c + 1) * m], t) * w),
        );
    }
}

/// Row `t` of `L·v`.
fn whitened(info: SqrtInfo<'_>, v: &[f64], t: usize) -> f64 {
    let m = v.len();
    match info {
        SqrtInfo::Identity => v[t],
        SqrtInfo::Scalar(w) => v[t] * w,
        SqrtInfo::Matrix(l) => l[t * m..(t + 1) * m]
            .iter()
            .zip(v)
            .map(|(a, x)| a * x)
            .sum(),
    }
}

/// [`whiten_columns`] for any block height.
fn whiten_columns_any(b: &Block<'_>, m: usize, src: &[usize], jf: &mut [f64]) {
    let k = src.len();
    for (a, &c) in src.iter().enumerate() {
        let col = &b.jacobian[c * m..(c + 1) * m];
        for t in 0..m {
            jf[t * k + a] = whitened(b.sqrt_info, col, t);
        }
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
    src: Vec<usize>,
    jf: Vec<f64>,
    runs: Vec<Run>,
    /// Stacked dense rows `√ρ'·L·J` (each `nf` long) and their residuals `√ρ'·L·r`.
    dense: Vec<f64>,
    dense_r: Vec<f64>,
    block_sq_norms: Vec<f64>,
}

impl Evaluation {
    /// An empty evaluation over `fixed.len()` parameters (`fixed[i]`: parameter `i` is held).
    /// `rows_hint`: the number of residuals expected (to size the buffers once).
    pub(crate) fn new(fixed: &[bool], loss: Loss, jacobian: bool, rows_hint: usize) -> Evaluation {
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
            src: Vec::new(),
            jf: Vec::new(),
            runs: Vec::new(),
            dense: if jacobian && nf >= DENSE_MIN_FREE {
                Vec::with_capacity(rows_hint * nf)
            } else {
                Vec::new()
            },
            dense_r: Vec::with_capacity(if jacobian { rows_hint } else { 0 }),
            block_sq_norms: Vec::with_capacity(rows_hint),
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
        self.r
            .extend((0..m).map(|t| whitened(b.sqrt_info, b.residual, t)));
        let s: f64 = self.r.iter().map(|v| v * v).sum();
        let (rho, drho) = self.loss.eval(s);
        self.cost += rho;
        self.n_residuals += m;
        self.block_sq_norms.push(s);
        if !self.jacobian {
            return;
        }
        let nf = self.free.len();
        let every_parameter = b.columns.len() == self.free_position.len()
            && b.columns.iter().enumerate().all(|(i, &c)| i == c);
        if every_parameter && nf >= DENSE_MIN_FREE {
            // The block's free columns are the problem's free parameters in order: stack its rows.
            let w = drho.sqrt();
            match m {
                2 => push_dense_rows::<2>(b, &self.free, w, &mut self.dense),
                3 => push_dense_rows::<3>(b, &self.free, w, &mut self.dense),
                6 => push_dense_rows::<6>(b, &self.free, w, &mut self.dense),
                _ => push_dense_rows_any(b, m, &self.free, w, &mut self.dense),
            }
            self.dense_r.extend(self.r.iter().map(|v| v * w));
            return;
        }
        // The free columns of the block, then their whitened values row-major (`jf[t·k + a]`), so that
        // the accumulation runs along contiguous rows.
        self.cols.clear();
        self.src.clear();
        for (c, &p) in b.columns.iter().enumerate() {
            let fp = self.free_position.get(p).copied().unwrap_or(FIXED);
            if fp != FIXED {
                self.cols.push(fp);
                self.src.push(c);
            }
        }
        let k = self.cols.len();
        self.jf.clear();
        self.jf.resize(m * k, 0.0);
        match m {
            2 => whiten_columns::<2>(b, &self.src, &mut self.jf),
            3 => whiten_columns::<3>(b, &self.src, &mut self.jf),
            6 => whiten_columns::<6>(b, &self.src, &mut self.jf),
            _ => whiten_columns_any(b, m, &self.src, &mut self.jf),
        }
        let acc = Accumulator {
            jtj: &mut self.jtj,
            jtr: &mut self.jtr,
            nf,
            cols: &self.cols,
            jf: &self.jf,
            r: &self.r,
            drho,
        };
        match m {
            2 => acc.add::<2>(&mut self.runs),
            3 => acc.add::<3>(&mut self.runs),
            6 => acc.add::<6>(&mut self.runs),
            _ => acc.add_any(m),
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
        let mut jtr = if self.jacobian {
            DVector::from_vec(self.jtr)
        } else {
            DVector::zeros(nf)
        };
        let rows = self.dense_r.len();
        if nf > 0 && rows > 0 && self.dense.len() == rows * nf {
            // Jᵀ (nf × rows) and J (rows × nf) are two views of the stacked rows.
            let jt = DMatrixView::from_slice_with_strides(&self.dense, nf, rows, 1, nf);
            let j = DMatrixView::from_slice_with_strides(&self.dense, rows, nf, nf, 1);
            let r = DVectorView::from_slice(&self.dense_r, rows);
            jtj.gemm(1.0, &jt, &j, 1.0);
            jtr.gemv(1.0, &jt, &r, 1.0);
        }
        Normal {
            jtj,
            jtr,
            cost: self.cost,
            n_residuals: self.n_residuals,
            free: self.free,
            block_sq_norms: self.block_sq_norms,
        }
    }
}
