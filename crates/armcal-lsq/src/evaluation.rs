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
    /// An empty evaluation over `fixed.len()` parameters (`fixed[i]`: parameter `i` is held); call
    /// [`Self::reset`] before each use.
    pub(crate) fn new(fixed: &[bool], loss: Loss) -> Evaluation {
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
        Evaluation {
            jacobian: false,
            loss,
            free_position,
            jtj: Vec::new(),
            jtr: Vec::new(),
            free,
            cost: 0.0,
            n_residuals: 0,
            malformed: false,
            r: Vec::new(),
            cols: Vec::new(),
            src: Vec::new(),
            jf: Vec::new(),
            runs: Vec::new(),
            dense: Vec::new(),
            dense_r: Vec::new(),
            block_sq_norms: Vec::new(),
        }
    }

    /// Empties the accumulators (keeping their memory) for an evaluation with or without Jacobians.
    pub(crate) fn reset(&mut self, jacobian: bool) {
        let nf = self.free.len();
        self.jacobian = jacobian;
        self.jtj.clear();
        self.jtr.clear();
        if jacobian {
            self.jtj.resize(nf * nf, 0.0);
            self.jtr.resize(nf, 0.0);
        }
        self.cost = 0.0;
        self.n_residuals = 0;
        self.malformed = false;
        self.dense.clear();
        self.dense_r.clear();
        self.block_sq_norms.clear();
    }

    /// The free parameters (indices in `0..dim`), ascending.
    pub(crate) fn free(&self) -> &[usize] {
        &self.free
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
        match m {
            2 => self.block_of::<2>(b),
            3 => self.block_of::<3>(b),
            6 => self.block_of::<6>(b),
            _ => {
                self.r.clear();
                self.r
                    .extend((0..m).map(|t| whitened(b.sqrt_info, b.residual, t)));
                let drho = self.add_cost(self.r.iter().map(|v| v * v).sum(), m);
                if self.jacobian {
                    self.jacobian_block_any(b, drho);
                }
            }
        }
    }

    /// Adds a block's loss at squared norm `s`; returns ρ'(s).
    fn add_cost(&mut self, s: f64, m: usize) -> f64 {
        let (rho, drho) = self.loss.eval(s);
        self.cost += rho;
        self.n_residuals += m;
        self.block_sq_norms.push(s);
        drho
    }

    /// [`Self::block`] for `M` rows.
    fn block_of<const M: usize>(&mut self, b: &Block<'_>) {
        let wh = Whiten::<M>::of(b.sqrt_info);
        let r = wh.apply(std::array::from_fn(|t| b.residual[t]));
        let mut s = 0.0;
        for v in &r {
            s += v * v;
        }
        let drho = self.add_cost(s, M);
        if self.jacobian {
            self.jacobian_block::<M>(b, &wh, &r, drho);
        }
    }

    /// Whether the block's columns are every parameter in order (its free columns are then the
    /// problem's free parameters, in order).
    fn covers_every_parameter(&self, b: &Block<'_>) -> bool {
        b.columns.len() == self.free_position.len()
            && b.columns.iter().enumerate().all(|(i, &c)| i == c)
    }

    /// The block's free columns: their free positions in `cols`, their block columns in `src`.
    fn gather_free_columns(&mut self, b: &Block<'_>) {
        self.cols.clear();
        self.src.clear();
        for (c, &p) in b.columns.iter().enumerate() {
            let fp = self.free_position.get(p).copied().unwrap_or(FIXED);
            if fp != FIXED {
                self.cols.push(fp);
                self.src.push(c);
            }
        }
    }

    /// Gathers the block's free columns and stacks them row-major into `jf` (`m` rows × the free
    /// columns): `column(c)` is block column `c`, whitened, as a function of the row.
    fn stack_free_columns<C: Fn(usize) -> f64>(
        &mut self,
        b: &Block<'_>,
        m: usize,
        column: impl Fn(usize) -> C,
    ) {
        self.gather_free_columns(b);
        let k = self.cols.len();
        self.jf.clear();
        self.jf.resize(m * k, 0.0);
        for (a, &c) in self.src.iter().enumerate() {
            let col = column(c);
            for t in 0..m {
                self.jf[t * k + a] = col(t);
            }
        }
    }

    /// The Jacobian of an `M`-row block (whitened `L·J`, weighted by ρ'): stacked for the one dense
    /// product, added to a small dense system directly, or added by runs of consecutive columns.
    fn jacobian_block<const M: usize>(
        &mut self,
        b: &Block<'_>,
        wh: &Whiten<M>,
        r: &[f64; M],
        drho: f64,
    ) {
        let column = |c: usize| wh.apply(std::array::from_fn(|t| b.jacobian[c * M + t]));
        let nf = self.free.len();
        if self.covers_every_parameter(b) {
            if nf >= DENSE_MIN_FREE {
                let w = drho.sqrt();
                let start = self.dense.len();
                self.dense.resize(start + M * nf, 0.0);
                let out = &mut self.dense[start..];
                for (a, &c) in self.free.iter().enumerate() {
                    let col = column(c);
                    for t in 0..M {
                        out[t * nf + a] = col[t] * w;
                    }
                }
                self.dense_r.extend(r.iter().map(|v| v * w));
            } else {
                let mut rows = [[0.0; DENSE_MIN_FREE]; M];
                for (a, &c) in self.free.iter().enumerate() {
                    let col = column(c);
                    for t in 0..M {
                        rows[t][a] = col[t];
                    }
                }
                add_small(&mut self.jtj, &mut self.jtr, nf, &rows, r, drho);
            }
            return;
        }
        self.stack_free_columns(b, M, |c| {
            let col = column(c);
            move |t| col[t]
        });
        let acc = Accumulator {
            jtj: &mut self.jtj,
            jtr: &mut self.jtr,
            nf,
            cols: &self.cols,
            jf: &self.jf,
            r,
            drho,
        };
        acc.add::<M>(&mut self.runs);
    }

    /// [`Self::jacobian_block`] for any block height (no small dense path).
    fn jacobian_block_any(&mut self, b: &Block<'_>, drho: f64) {
        let m = self.r.len();
        let nf = self.free.len();
        if self.covers_every_parameter(b) && nf >= DENSE_MIN_FREE {
            let w = drho.sqrt();
            for t in 0..m {
                self.dense.extend(
                    self.free
                        .iter()
                        .map(|&c| whitened(b.sqrt_info, &b.jacobian[c * m..(c + 1) * m], t) * w),
                );
            }
            self.dense_r.extend(self.r.iter().map(|v| v * w));
            return;
        }
        self.stack_free_columns(b, m, |c| {
            let col = &b.jacobian[c * m..(c + 1) * m];
            move |t| whitened(b.sqrt_info, col, t)
        });
        let acc = Accumulator {
            jtj: &mut self.jtj,
            jtr: &mut self.jtr,
            nf,
            cols: &self.cols,
            jf: &self.jf,
            r: &self.r,
            drho,
        };
        acc.add_any(m);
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

    /// The normal equations so far (a zero system when no Jacobian was wanted).
    pub(crate) fn normal(&self) -> Normal {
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
            DVector::from_column_slice(&self.jtr)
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
            free: self.free.clone(),
            block_sq_norms: self.block_sq_norms.clone(),
        }
    }
}

/// Adds a block of `M` whitened rows over all `nf` (< [`DENSE_MIN_FREE`]) free parameters.
fn add_small<const M: usize>(
    jtj: &mut [f64],
    jtr: &mut [f64],
    nf: usize,
    rows: &[[f64; DENSE_MIN_FREE]; M],
    r: &[f64; M],
    drho: f64,
) {
    let nf = nf.min(DENSE_MIN_FREE);
    for a in 0..nf {
        let mut g = 0.0;
        for t in 0..M {
            g += rows[t][a] * r[t];
        }
        jtr[a] += drho * g;
        for b in a..nf {
            let mut h = 0.0;
            for t in 0..M {
                h += rows[t][a] * rows[t][b];
            }
            jtj[a * nf + b] += drho * h;
        }
    }
}

/// The square-root information of an `M`-row block, read once.
enum Whiten<const M: usize> {
    Identity,
    Scalar(f64),
    Matrix([[f64; M]; M]),
}

impl<const M: usize> Whiten<M> {
    fn of(info: SqrtInfo<'_>) -> Whiten<M> {
        match info {
            SqrtInfo::Identity => Whiten::Identity,
            SqrtInfo::Scalar(w) => Whiten::Scalar(w),
            SqrtInfo::Matrix(l) => Whiten::Matrix(std::array::from_fn(|t| {
                std::array::from_fn(|u| l[t * M + u])
            })),
        }
    }

    /// `L·v`.
    fn apply(&self, v: [f64; M]) -> [f64; M] {
        match self {
            Whiten::Identity => v,
            Whiten::Scalar(w) => v.map(|x| x * w),
            Whiten::Matrix(l) => std::array::from_fn(|t| {
                let mut s = 0.0;
                for u in 0..M {
                    s += l[t][u] * v[u];
                }
                s
            }),
        }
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
