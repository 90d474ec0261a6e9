//! The general evaluator behind [`crate::Kinematics`] for models beyond a geometric serial chain:
//! branches (several tools), coupled joints, servo non-linearity, backlash, and joint / transversal
//! compliance under gravity from lumped point masses, solved as a static equilibrium.
//!
//! The model is compiled to a tree of elementary motions (each a translation along or rotation about an
//! axis of the current frame), stored parents first. A motion's value is
//! `v = p + gain·q + nl_sin·sin q + nl_cos·(cos q − 1) + backlash·dir` (or `Σ factor·q` for a coupled
//! row), plus the deflection `δ_k` when motion `k` is compliant. Transversal compliance adds two motions
//! (about the joint frame's x and y) whose value is the deflection alone.
//!
//! Gravity torque about compliant motion `k` (axis `u_k` through `o_k`):
//! `τ_k = u_k · (R_k × G)`, `R_k = Σ_{m below k} m_m (x_m − o_k)`. Its derivative with respect to the value
//! of motion `e`: for `e` above `k` (a rotation) `−u_k·(R_k × (u_e × G))`, for `e` at or below `k`
//! `u_k·((u_e × S_e) × G)` (rotation) or `u_k·((M_e u_e) × G)` (translation), where `S_e`, `M_e` are the
//! first moment about `o_e` and the total of the masses below `e`; zero otherwise. With `δ = C·τ`, the
//! tool's Jacobian is `Σ_e col_e · (∂v_e/∂θ + ∂δ_e/∂θ)`, `∂δ/∂θ = (I − C·∂τ/∂δ)⁻¹ (C·∂τ/∂v·∂v/∂θ +
//! ∂C/∂θ·τ + C·∂τ/∂m)` for the equilibrium (without the inverse and at the undeflected pose for the
//! first-order form).

use nalgebra::{DMatrix, Isometry3, Vector3};

use crate::chain::{Frame, Motion};
use crate::error::KinError;
use crate::terms::StaticSolve;
use crate::tree_grad::ValueGrad;

mod build;
mod walk;

use walk::Walked;

/// Largest number of fixed-point iterations of the static equilibrium.
const EQUILIBRIUM_MAX_ITERATIONS: usize = 100;
/// The equilibrium has converged when no deflection changes by more than this, rad.
const EQUILIBRIUM_TOLERANCE_RAD: f64 = 1e-14;

#[derive(Debug, Clone)]
enum Drive {
    None,
    Joint { joint: usize, gain: usize },
    Coupled(Vec<(usize, f64)>),
}

#[derive(Debug, Clone)]
struct TElem {
    motion: Motion,
    /// The parameter giving its constant value (none for a transversal-compliance motion).
    param: Option<usize>,
    drive: Drive,
    /// `(nl_sin, nl_cos)` parameters (joint rows).
    nonlinear: Option<(usize, usize)>,
    backlash: Option<usize>,
    /// Index into `compliant` when this motion deflects under gravity.
    compliant: Option<usize>,
    parent: Option<usize>,
}

#[derive(Debug, Clone, Copy)]
struct TMass {
    /// The mass is fixed in the frame after this motion.
    elem: usize,
    kg: usize,
    pos: [usize; 3],
}

/// The compiled tree.
#[derive(Debug, Clone)]
pub(crate) struct Tree {
    elems: Vec<TElem>,
    masses: Vec<TMass>,
    /// `(motion, compliance parameter)` of each compliant motion.
    compliant: Vec<(usize, usize)>,
    /// The last motion of each tool (main tool first, then each branch's).
    pub(crate) tools: Vec<usize>,
    /// The last motion of the base and of each main-chain row.
    pub(crate) main_frames: Vec<usize>,
    /// `anc[a·n + b]`: motion `a` is `b` or above it.
    anc: Vec<bool>,
    n_params: usize,
    n_joints: usize,
    gravity: Vector3<f64>,
    solve: StaticSolve,
    /// Whether motion `e` is compliant or below a compliant motion (its moment of the masses below
    /// enters the torque derivatives).
    moment_needed: Vec<bool>,
    /// `(value, cos, sin)` of each rotation whose value is a parameter alone, at the parameters of the
    /// last [`Tree::refresh`] (NaN values elsewhere).
    fixed_trig: Vec<(f64, f64, f64)>,
}

/// The result of one evaluation: frames after every motion, and the deflections (kept between
/// evaluations for their memory: see [`Tree::eval_into`]).
#[derive(Debug, Clone, Default)]
pub(crate) struct TreeEval {
    walked: Walked,
    /// Deflection of each compliant motion, rad.
    pub(crate) deflections: Vec<f64>,
    /// ∂(motion value incl. deflection)/∂(params, joints), when `has_dvalue`.
    dvalue: ValueGrad,
    has_dvalue: bool,
    /// The motion values without and with the deflections.
    v0: Vec<f64>,
    v: Vec<f64>,
    /// The deflections' derivatives, row-major `compliant × (params + joints)`.
    rhs: Vec<f64>,
    /// The gravity torques and their derivatives.
    torques: Torques,
}

/// The gravity torques of one evaluation ([`Tree::torques`]) and the memory they are made in.
#[derive(Debug, Clone, Default)]
struct Torques {
    /// About each compliant motion.
    tau: Vec<f64>,
    /// `∂τ_k/∂v_e`, row-major `compliant × motions`.
    dv: Vec<f64>,
    /// `∂τ_k/∂p_c` over the mass parameters, row-major `compliant × params`.
    dm: Vec<f64>,
    /// Scratch: the masses' positions, the moments below every motion, and each motion's vectors.
    xm: Vec<Vector3<f64>>,
    below: Vec<(Vector3<f64>, f64)>,
    per_motion: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl TreeEval {
    fn grad(&self) -> Option<&ValueGrad> {
        self.has_dvalue.then_some(&self.dvalue)
    }
}

impl Tree {
    fn is_at_or_above(&self, a: usize, b: usize) -> bool {
        self.anc[a * self.elems.len() + b]
    }

    /// Value of every motion without deflection, and (optionally) its sparse gradient over
    /// `(params, joints)`.
    fn values(
        &self,
        p: &[f64],
        q: &[f64],
        dirs: Option<&[f64]>,
        mut grad: Option<&mut ValueGrad>,
        out: &mut Vec<f64>,
    ) {
        let np = self.n_params;
        out.clear();
        for e in &self.elems {
            let mut g = |col: usize, v: f64| {
                if let Some(m) = grad.as_deref_mut() {
                    m.push(col, v);
                }
            };
            let mut v = 0.0;
            if let Some(k) = e.param {
                v += p[k];
                g(k, 1.0);
            }
            match &e.drive {
                Drive::None => {}
                Drive::Joint { joint, gain } => {
                    let qj = q[*joint];
                    v += p[*gain] * qj;
                    g(*gain, qj);
                    g(np + joint, p[*gain]);
                    if let Some((s, c)) = e.nonlinear {
                        let (sn, cs) = qj.sin_cos();
                        v += p[s] * sn + p[c] * (cs - 1.0);
                        g(s, sn);
                        g(c, cs - 1.0);
                        g(np + joint, p[s] * cs - p[c] * sn);
                    }
                    if let Some(bk) = e.backlash {
                        let d = dirs.map_or(0.0, |d| d[*joint]);
                        v += p[bk] * d;
                        g(bk, d);
                    }
                }
                Drive::Coupled(terms) => {
                    for &(j, f) in terms {
                        v += f * q[j];
                        g(np + j, f);
                    }
                }
            }
            if let Some(m) = grad.as_deref_mut() {
                m.end_row();
            }
            out.push(v);
        }
    }

    /// Gravity torques about every compliant motion into `out.tau`, and (optionally) their derivatives
    /// with respect to every motion value (`out.dv`, `K × E` row-major) and to the mass parameters
    /// (`out.dm`, `K × P` row-major).
    fn torques(
        &self,
        p: &[f64],
        frames: &[Frame],
        axes: &[(Vector3<f64>, Vector3<f64>)],
        derivs: bool,
        out: &mut Torques,
    ) {
        let n = self.elems.len();
        let np = self.n_params;
        let g = self.gravity;
        let Torques {
            tau,
            dv,
            dm,
            xm,
            below,
            per_motion,
        } = out;
        xm.clear();
        xm.extend(self.masses.iter().map(|m| {
            let f = &frames[m.elem];
            f.origin + f.cols[0] * p[m.pos[0]] + f.cols[1] * p[m.pos[1]] + f.cols[2] * p[m.pos[2]]
        }));
        let xm: &[Vector3<f64>] = xm;
        // First moment about o_e and total of the masses below every motion.
        let moment_below = |e: usize| -> (Vector3<f64>, f64) {
            let o = axes[e].1;
            let mut s = Vector3::zeros();
            let mut total = 0.0;
            for (m, x) in self.masses.iter().zip(xm) {
                if self.is_at_or_above(e, m.elem) {
                    s += (x - o) * p[m.kg];
                    total += p[m.kg];
                }
            }
            (s, total)
        };
        tau.clear();
        if !derivs {
            tau.extend(
                self.compliant
                    .iter()
                    .map(|&(e, _)| axes[e].0.dot(&moment_below(e).0.cross(&g))),
            );
            return;
        }
        // The moments of the compliant motions and of the motions below one (the only ones used).
        below.clear();
        below.extend((0..n).map(|e| {
            if self.moment_needed.get(e).copied().unwrap_or(true) {
                moment_below(e)
            } else {
                (Vector3::zeros(), 0.0)
            }
        }));
        let below: &[(Vector3<f64>, f64)] = below;
        tau.extend(
            self.compliant
                .iter()
                .map(|&(e, _)| axes[e].0.dot(&below[e].0.cross(&g))),
        );
        // Per motion, the vector its derivative dots with (or crosses then dots, above a compliant
        // motion), the same for every compliant motion.
        per_motion.clear();
        per_motion.extend(self.elems.iter().enumerate().map(|(e, te)| {
            let ue = axes[e].0;
            match te.motion {
                Motion::Rot(_) => (ue.cross(&g), ue.cross(&below[e].0).cross(&g)),
                Motion::Trans(_) => (Vector3::zeros(), (ue * below[e].1).cross(&g)),
            }
        }));
        let k_n = self.compliant.len();
        dv.clear();
        dv.resize(k_n * n, 0.0);
        dm.clear();
        dm.resize(k_n * np, 0.0);
        for (k, &(ek, _)) in self.compliant.iter().enumerate() {
            let (uk, ok) = axes[ek];
            let rk = below[ek].0;
            for (e, te) in self.elems.iter().enumerate() {
                let (ue_x_g, below_term) = &per_motion[e];
                let d = if e != ek && self.is_at_or_above(e, ek) {
                    match te.motion {
                        Motion::Rot(_) => -uk.dot(&rk.cross(ue_x_g)),
                        Motion::Trans(_) => 0.0,
                    }
                } else if self.is_at_or_above(ek, e) {
                    uk.dot(below_term)
                } else {
                    0.0
                };
                dv[k * n + e] = d;
            }
            for (m, x) in self.masses.iter().zip(xm) {
                if !self.is_at_or_above(ek, m.elem) {
                    continue;
                }
                dm[k * np + m.kg] += uk.dot(&(x - ok).cross(&g));
                let f = &frames[m.elem];
                for a in 0..3 {
                    dm[k * np + m.pos[a]] += uk.dot(&(f.cols[a] * p[m.kg]).cross(&g));
                }
            }
        }
    }

    /// Evaluates the tree at a joint state; with `derivs`, also the derivative of every motion's final
    /// value (deflection included) with respect to `(params, joints)`.
    pub(crate) fn eval(
        &self,
        p: &[f64],
        q: &[f64],
        dirs: Option<&[f64]>,
        derivs: bool,
    ) -> Result<TreeEval, KinError> {
        let mut ev = TreeEval::default();
        self.eval_into(p, q, dirs, derivs, &mut ev)?;
        Ok(ev)
    }

    /// [`Tree::eval`] into `ev`, reusing its memory (a hot loop keeps one `ev` for all its states).
    pub(crate) fn eval_into(
        &self,
        p: &[f64],
        q: &[f64],
        dirs: Option<&[f64]>,
        derivs: bool,
        ev: &mut TreeEval,
    ) -> Result<(), KinError> {
        let (n, np, nq) = (self.elems.len(), self.n_params, self.n_joints);
        let nv = np + nq;
        let TreeEval {
            walked,
            deflections,
            dvalue,
            has_dvalue,
            v0,
            v,
            rhs,
            torques,
        } = ev;
        *has_dvalue = derivs;
        if derivs {
            dvalue.reset(n, nv);
        }
        self.values(p, q, dirs, derivs.then_some(&mut *dvalue), v0);
        let v0: &[f64] = v0;
        deflections.clear();
        self.walk_on(v0, 0, walked);
        let k_n = self.compliant.len();
        if k_n == 0 {
            return Ok(());
        }
        let comp: Vec<f64> = self.compliant.iter().map(|&(_, c)| p[c]).collect();
        let with = |delta: &[f64], v: &mut Vec<f64>| {
            v.clear();
            v.extend_from_slice(v0);
            for (&(e, _), d) in self.compliant.iter().zip(delta) {
                v[e] += d;
            }
        };
        // The frames before the first compliant motion do not move with the deflections.
        let first = self.compliant.iter().map(|&(e, _)| e).min().unwrap_or(0);
        let mut delta = vec![0.0; k_n];
        if self.solve == StaticSolve::Equilibrium {
            let mut converged = false;
            for _ in 0..EQUILIBRIUM_MAX_ITERATIONS {
                self.torques(p, &walked.frames, &walked.axes, false, torques);
                let next: Vec<f64> = torques.tau.iter().zip(&comp).map(|(t, c)| t * c).collect();
                let change = next
                    .iter()
                    .zip(&delta)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                delta = next;
                with(&delta, v);
                self.walk_on(v, first, walked);
                if change < EQUILIBRIUM_TOLERANCE_RAD {
                    converged = true;
                    break;
                }
            }
            if !converged {
                return Err(KinError::Unsupported {
                    operation: "static equilibrium".into(),
                    reason: format!(
                        "the compliant joints did not settle in {EQUILIBRIUM_MAX_ITERATIONS} iterations (compliance too large for the load)"
                    ),
                });
            }
        }
        self.torques(p, &walked.frames, &walked.axes, derivs, torques);
        let tau = &torques.tau;
        if self.solve == StaticSolve::FirstOrder {
            delta = tau.iter().zip(&comp).map(|(t, c)| t * c).collect();
        }
        if derivs {
            let (dtv, dtm) = (&torques.dv, &torques.dm);
            // rhs = C (∂τ/∂v · ∂v/∂θ + ∂τ/∂m) + ∂C/∂θ τ, one row of `nv` per compliant motion.
            rhs.clear();
            rhs.resize(k_n * nv, 0.0);
            for (k, row) in rhs.chunks_exact_mut(nv.max(1)).enumerate().take(k_n) {
                for e in 0..n {
                    let s = dtv[k * n + e];
                    if s != 0.0 {
                        dvalue.add_sparse_scaled_row(e, s, row);
                    }
                }
                for (c, x) in row.iter_mut().enumerate().take(np) {
                    *x += dtm[k * np + c];
                }
                for x in row.iter_mut() {
                    *x *= comp[k];
                }
                if let Some(x) = row.get_mut(self.compliant[k].1) {
                    *x += tau[k];
                }
            }
            if self.solve == StaticSolve::Equilibrium {
                let mut a = DMatrix::identity(k_n, k_n);
                for k in 0..k_n {
                    for l in 0..k_n {
                        a[(k, l)] -= comp[k] * dtv[k * n + self.compliant[l].0];
                    }
                }
                let b = DMatrix::from_row_slice(k_n, nv, rhs);
                let x = a.lu().solve(&b).ok_or_else(|| KinError::Unsupported {
                    operation: "static equilibrium".into(),
                    reason: "the equilibrium is singular (compliance too large)".into(),
                })?;
                for (k, row) in rhs.chunks_exact_mut(nv.max(1)).enumerate().take(k_n) {
                    for (c, y) in row.iter_mut().enumerate() {
                        *y = x[(k, c)];
                    }
                }
            }
            for (row, &(e, _)) in rhs.chunks_exact(nv.max(1)).zip(&self.compliant) {
                dvalue.set_dense(e, row.iter().copied());
            }
        }
        if self.solve == StaticSolve::FirstOrder {
            with(&delta, v);
            self.walk_on(v, first, walked);
        }
        *deflections = delta;
        Ok(())
    }

    /// The compliance parameter of each deflection, in the order of [`TreeEval::deflections`].
    pub(crate) fn compliance_params(&self) -> impl Iterator<Item = usize> + '_ {
        self.compliant.iter().map(|&(_, c)| c)
    }

    /// The position after motion `e` (the translation of [`Tree::pose_after`]).
    pub(crate) fn position_after(ev: &TreeEval, e: usize) -> Vector3<f64> {
        ev.walked.frames[e].origin
    }

    /// The pose after motion `e`.
    pub(crate) fn pose_after(ev: &TreeEval, e: usize) -> Isometry3<f64> {
        ev.walked.frames[e].to_isometry()
    }

    /// The position Jacobian of the frame after motion `end`, the first matrix of [`Tree::jacobian`]
    /// without the orientation part: the parameter columns into `jac` (3 values per parameter, as many
    /// parameters as it holds), the joint columns into `jac_q` if given (3 per joint).
    pub(crate) fn position_jacobian(
        &self,
        ev: &TreeEval,
        end: usize,
        jac: &mut [f64],
        mut jac_q: Option<&mut [f64]>,
    ) {
        jac.fill(0.0);
        if let Some(jq) = jac_q.as_deref_mut() {
            jq.fill(0.0);
        }
        let Some(dval) = ev.grad() else {
            return;
        };
        let np = jac.len() / 3;
        let p = ev.walked.frames[end].origin;
        let mut e = Some(end);
        while let Some(i) = e {
            let (u, o) = ev.walked.axes[i];
            let dp = match self.elems[i].motion {
                Motion::Trans(_) => u,
                Motion::Rot(_) => u.cross(&(p - o)),
            };
            if let Some(row) = dval.dense_row(i) {
                // A compliant motion: every column, parameters then joints.
                let (rp, rq) = row.split_at(np.min(row.len()));
                add_scaled_columns(jac, rp, &dp);
                if let Some(jq) = jac_q.as_deref_mut() {
                    add_scaled_columns(jq, rq, &dp);
                }
                e = self.elems[i].parent;
                continue;
            }
            for &(c, s) in dval.sparse_row(i) {
                let out = if c < np {
                    jac.get_mut(3 * c..3 * c + 3)
                } else {
                    jac_q
                        .as_deref_mut()
                        .and_then(|jq| jq.get_mut(3 * (c - np)..3 * (c - np) + 3))
                };
                if let Some(out) = out {
                    for (x, d) in out.iter_mut().zip(dp.iter()) {
                        *x += s * d;
                    }
                }
            }
            e = self.elems[i].parent;
        }
    }

    /// Position and orientation Jacobians of the frame after motion `end` over `(params, joints)`:
    /// two `3 × (P + N)` matrices.
    pub(crate) fn jacobian(&self, ev: &TreeEval, end: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let nv = self.n_params + self.n_joints;
        let mut jp = DMatrix::zeros(3, nv);
        let mut jr = DMatrix::zeros(3, nv);
        let Some(dval) = ev.grad() else {
            return (jp, jr);
        };
        let p = ev.walked.frames[end].origin;
        let mut e = Some(end);
        while let Some(i) = e {
            let (u, o) = ev.walked.axes[i];
            let (dp, dr) = match self.elems[i].motion {
                Motion::Trans(_) => (u, Vector3::zeros()),
                Motion::Rot(_) => (u.cross(&(p - o)), u),
            };
            dval.for_each(i, |c, s| {
                for r in 0..3 {
                    jp[(r, c)] += s * dp[r];
                    jr[(r, c)] += s * dr[r];
                }
            });
            e = self.elems[i].parent;
        }
        (jp, jr)
    }
}

/// `out[3c..3c+3] += s_c · d` for every non-zero `s_c` of `scales` (as many as `out` holds).
fn add_scaled_columns(out: &mut [f64], scales: &[f64], d: &Vector3<f64>) {
    for (o, &s) in out.chunks_exact_mut(3).zip(scales) {
        if s != 0.0 {
            for (x, dv) in o.iter_mut().zip(d.iter()) {
                *x += s * dv;
            }
        }
    }
}
