//! Forward kinematics and analytic Jacobians of a [`Model`], compiled to a chain of elementary motions.
//!
//! Every row, the base and the tool are written as a product of elementary translations and
//! rotations about the current frame's x, y or z axis; each elementary motion's value is one model
//! parameter (plus `gain·q` when a joint drives it). A motion about unit axis `u` (in the world) at
//! origin `o` moves the tool point `p` by `u` (translation) or `u × (p − o)` (rotation) per unit of its
//! value, and turns the tool by `u` (rotation only): this gives every Jacobian column exactly.

use nalgebra::{DMatrix, Isometry3, Point3, Vector3};

use crate::error::KinError;
pub(crate) use crate::frame::{Frame, Motion};
use crate::model::{
    DhConvention, DhField, JointKind, Model, ParamId, PoseField, RowGeometry, Tool,
};
use crate::tree::{Tree, TreeEval};

#[derive(Debug, Clone, Copy)]
struct Elem {
    motion: Motion,
    /// Index of the parameter that is this motion's value (or its offset when a joint drives it).
    param: usize,
    /// `(joint index, gain parameter index)` when a joint drives this motion.
    joint: Option<(usize, usize)>,
    /// Cached value, cosine and sine for motions without a joint.
    value: f64,
    cos: f64,
    sin: f64,
    /// No joint and a value of exactly zero: the motion is the identity and can be skipped.
    identity: bool,
}

/// Jacobians of the tool pose at one joint state. Orientation derivatives are angular velocities
/// in the world frame (`δR ≈ [ω]× R`).
#[derive(Debug, Clone)]
pub struct ToolJacobians {
    /// The tool pose in the world.
    pub world_from_tool: Isometry3<f64>,
    /// ∂ tool position / ∂ parameters, 3 × P (metres per parameter unit).
    pub d_position_d_params: DMatrix<f64>,
    /// ∂ tool orientation / ∂ parameters, 3 × P (radians per parameter unit).
    pub d_orientation_d_params: DMatrix<f64>,
    /// ∂ tool position / ∂ joints, 3 × N.
    pub d_position_d_joints: DMatrix<f64>,
    /// ∂ tool orientation / ∂ joints, 3 × N.
    pub d_orientation_d_joints: DMatrix<f64>,
}

/// A model compiled for fast forward kinematics and Jacobians.
#[derive(Debug, Clone)]
pub struct Kinematics {
    model: Model,
    pub(crate) ids: Vec<ParamId>,
    pub(crate) values: Vec<f64>,
    elems: Vec<Elem>,
    /// Index into `elems` after the base, after each row, and after the tool.
    frame_ends: Vec<usize>,
    pub(crate) n_joints: usize,
    /// The general evaluator, for models beyond a geometric serial chain (`None`: the fast path).
    pub(crate) tree: Option<Box<Tree>>,
}

/// Reusable memory for the Jacobian hot path (so that no allocation happens per joint state).
#[derive(Debug, Default, Clone)]
pub struct Scratch {
    pub(crate) axes: Vec<(Vector3<f64>, Vector3<f64>)>,
    pub(crate) tree: TreeEval,
}

impl Kinematics {
    /// Compiles a model; fails if the model is invalid.
    pub fn new(model: &Model) -> Result<Self, KinError> {
        model.validate()?;
        let ids = model.params();
        let values = model.param_values();
        let index = |id: ParamId| {
            ids.iter()
                .position(|&x| x == id)
                .ok_or(KinError::NoSuchParameter { name: id.name() })
        };
        let mut elems = Vec::new();
        let mut frame_ends = Vec::new();
        fn push(
            elems: &mut Vec<Elem>,
            motion: Motion,
            param: usize,
            joint: Option<(usize, usize)>,
        ) {
            elems.push(Elem {
                motion,
                param,
                joint,
                value: 0.0,
                cos: 1.0,
                sin: 0.0,
                identity: false,
            });
        }
        // world_from_base = Tx Ty Tz Rz(yaw) Ry(pitch) Rx(roll)
        for (f, m) in pose_motions() {
            push(&mut elems, m, index(ParamId::Base(f))?, None);
        }
        let mut push_ends = vec![];
        let mut n_joints = 0;
        let mut pending: Vec<(Motion, usize, Option<(usize, usize)>)> = Vec::new();
        for (row, r) in model.rows.iter().enumerate() {
            let joint = match &r.joint {
                Some(j) => {
                    let g = index(ParamId::Gain { row })?;
                    n_joints += 1;
                    Some((j.kind, (n_joints - 1, g)))
                }
                None => None,
            };
            let jf = |kind: JointKind| joint.filter(|(k, _)| *k == kind).map(|(_, x)| x);
            match &r.geometry {
                RowGeometry::Dh(dh) => {
                    let p = |field| index(ParamId::Dh { row, field });
                    let tz = (Motion::Trans(2), p(DhField::D)?, jf(JointKind::Prismatic));
                    let rz = (Motion::Rot(2), p(DhField::Theta)?, jf(JointKind::Revolute));
                    let tx = (Motion::Trans(0), p(DhField::A)?, None);
                    let rx = (Motion::Rot(0), p(DhField::Alpha)?, None);
                    let ry = match dh.beta {
                        Some(_) => Some((Motion::Rot(1), p(DhField::Beta)?, None)),
                        None => None,
                    };
                    pending.extend(dh_order(dh.convention, [tz, rz, tx, rx], ry));
                }
                RowGeometry::Rigid(_) => {
                    for (f, m) in pose_motions() {
                        pending.push((m, index(ParamId::Rigid { row, field: f })?, None));
                    }
                }
            }
            push_ends.push(pending.len());
        }
        let base_len = elems.len();
        frame_ends.push(base_len);
        for (m, p, j) in pending.drain(..) {
            push(&mut elems, m, p, j);
        }
        frame_ends.extend(push_ends.iter().map(|e| e + base_len));
        let tool_fields: &[(PoseField, Motion)] = match model.tool {
            Tool::Point(_) => &pose_motions()[..3],
            Tool::Frame(_) => &pose_motions(),
        };
        for &(f, m) in tool_fields {
            push(&mut elems, m, index(ParamId::Tool(f))?, None);
        }
        frame_ends.push(elems.len());
        let tree = if model.is_geometric_chain() {
            None
        } else {
            Some(Box::new(Tree::new(model, &ids)?))
        };
        let n_joints = if tree.is_some() {
            model.n_joints()
        } else {
            n_joints
        };
        let mut k = Kinematics {
            model: model.clone(),
            ids,
            values,
            elems,
            frame_ends,
            n_joints,
            tree,
        };
        k.refresh_cache();
        Ok(k)
    }

    fn refresh_cache(&mut self) {
        if let Some(t) = self.tree.as_mut() {
            t.refresh(&self.values);
        }
        for e in &mut self.elems {
            e.value = self.values[e.param];
            let (s, c) = e.value.sin_cos();
            e.cos = c;
            e.sin = s;
            e.identity = e.joint.is_none() && e.value == 0.0;
        }
    }

    /// The model, with the current parameter values.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The parameters, in the order of [`Model::params`].
    pub fn param_ids(&self) -> &[ParamId] {
        &self.ids
    }

    /// Current parameter values.
    pub fn params(&self) -> &[f64] {
        &self.values
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.ids.len()
    }

    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.n_joints
    }

    /// Replaces all parameter values.
    pub fn set_params(&mut self, values: &[f64]) -> Result<(), KinError> {
        if values.len() != self.values.len() {
            return Err(KinError::ParameterCount {
                expected: self.values.len(),
                got: values.len(),
            });
        }
        self.model.set_param_values(values)?;
        self.values.copy_from_slice(values);
        self.refresh_cache();
        Ok(())
    }

    pub(crate) fn check_joints(&self, q: &[f64]) -> Result<(), KinError> {
        if q.len() != self.n_joints {
            return Err(KinError::JointCount {
                expected: self.n_joints,
                got: q.len(),
            });
        }
        Ok(())
    }

    #[inline(always)]
    fn elem_value(&self, e: &Elem, q: &[f64]) -> (f64, f64, f64) {
        match e.joint {
            None => (e.value, e.cos, e.sin),
            Some((j, g)) => {
                let v = e.value + self.values[g] * q[j];
                let (s, c) = v.sin_cos();
                (v, c, s)
            }
        }
    }

    fn walk(&self, q: &[f64], end: usize) -> Frame {
        let mut f = Frame::identity();
        for e in self.elems[..end].iter().filter(|e| !e.identity) {
            let (v, c, s) = self.elem_value(e, q);
            f.apply(e.motion, v, c, s);
        }
        f
    }

    /// The tool pose in the world, `world_from_tool` (approach directions unknown: see
    /// [`Kinematics::tool_pose_at`]).
    pub fn tool_pose(&self, q: &[f64]) -> Result<Isometry3<f64>, KinError> {
        self.tool_pose_at(q, None)
    }

    /// The tool pose in the world with the joints' approach directions (`dirs[j]` = +1 / −1 when joint
    /// j last moved in the positive / negative direction, 0 or `None` when unknown; only backlash
    /// uses them).
    pub fn tool_pose_at(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
    ) -> Result<Isometry3<f64>, KinError> {
        self.check_joints(q)?;
        if let Some(t) = &self.tree {
            self.check_dirs(dirs)?;
            let ev = t.eval(&self.values, q, dirs, false)?;
            return Ok(Tree::pose_after(&ev, t.tools[0]));
        }
        Ok(self.walk(q, self.elems.len()).to_isometry())
    }

    /// The tool point in the world (approach directions unknown).
    pub fn tool_position(&self, q: &[f64]) -> Result<Point3<f64>, KinError> {
        self.tool_position_at(q, None)
    }

    /// The tool point in the world with approach directions as in [`Kinematics::tool_pose_at`].
    pub fn tool_position_at(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
    ) -> Result<Point3<f64>, KinError> {
        self.check_joints(q)?;
        if let Some(t) = &self.tree {
            self.check_dirs(dirs)?;
            let ev = t.eval(&self.values, q, dirs, false)?;
            return Ok(Point3::from(Tree::position_after(&ev, t.tools[0])));
        }
        Ok(Point3::from(self.walk(q, self.elems.len()).origin))
    }

    /// Frames along the chain in the world: after the base, after each row, and the tool frame.
    pub fn frames(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>, KinError> {
        self.frames_at(q, None)
    }

    /// [`Kinematics::frames`] with approach directions as in [`Kinematics::tool_pose_at`].
    pub fn frames_at(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
    ) -> Result<Vec<Isometry3<f64>>, KinError> {
        self.check_joints(q)?;
        if let Some(t) = &self.tree {
            self.check_dirs(dirs)?;
            let ev = t.eval(&self.values, q, dirs, false)?;
            return Ok(t
                .main_frames
                .iter()
                .chain(std::iter::once(&t.tools[0]))
                .map(|&e| Tree::pose_after(&ev, e))
                .collect());
        }
        Ok(self
            .frame_ends
            .iter()
            .map(|&end| self.walk(q, end).to_isometry())
            .collect())
    }

    /// The hot path: tool position and ∂position/∂parameters written column-major into `jac`
    /// (column k at `jac[3k..3k+3]`, length `3·P`), optionally ∂position/∂joints into `jac_q` (`3·N`).
    pub fn position_and_jacobian_into(
        &self,
        q: &[f64],
        scratch: &mut Scratch,
        jac: &mut [f64],
        jac_q: Option<&mut [f64]>,
    ) -> Result<Point3<f64>, KinError> {
        self.position_and_jacobian_at(q, None, scratch, jac, jac_q)
    }

    /// [`Kinematics::position_and_jacobian_into`] with approach directions as in
    /// [`Kinematics::tool_pose_at`].
    pub fn position_and_jacobian_at(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
        scratch: &mut Scratch,
        jac: &mut [f64],
        mut jac_q: Option<&mut [f64]>,
    ) -> Result<Point3<f64>, KinError> {
        self.check_joints(q)?;
        self.check_position_jacobian_buffers(jac, jac_q.as_deref())?;
        if let Some(t) = &self.tree {
            self.check_dirs(dirs)?;
            let ev = &mut scratch.tree;
            t.eval_into(&self.values, q, dirs, true, ev)?;
            t.position_jacobian(ev, t.tools[0], jac, jac_q);
            return Ok(Point3::from(Tree::position_after(ev, t.tools[0])));
        }
        // Forward: the world axis and origin of every motion. Backward: its column.
        let n = self.elems.len();
        scratch.axes.clear();
        scratch.axes.resize(n, (Vector3::zeros(), Vector3::zeros()));
        // The frame as four columns with constant indices in every arm (so it stays in registers).
        let (mut c0, mut c1, mut c2, mut o) =
            (Vector3::x(), Vector3::y(), Vector3::z(), Vector3::zeros());
        for (e, slot) in self.elems.iter().zip(scratch.axes.iter_mut()) {
            let moves = !e.identity;
            let (v, c, s) = if moves {
                self.elem_value(e, q)
            } else {
                (0.0, 1.0, 0.0)
            };
            match e.motion {
                Motion::Trans(0) => {
                    *slot = (c0, o);
                    if moves {
                        o += c0 * v;
                    }
                }
                Motion::Trans(1) => {
                    *slot = (c1, o);
                    if moves {
                        o += c1 * v;
                    }
                }
                Motion::Trans(_) => {
                    *slot = (c2, o);
                    if moves {
                        o += c2 * v;
                    }
                }
                Motion::Rot(0) => {
                    *slot = (c0, o);
                    if moves {
                        (c1, c2) = (c1 * c + c2 * s, c2 * c - c1 * s);
                    }
                }
                Motion::Rot(1) => {
                    *slot = (c1, o);
                    if moves {
                        (c2, c0) = (c2 * c + c0 * s, c0 * c - c2 * s);
                    }
                }
                Motion::Rot(_) => {
                    *slot = (c2, o);
                    if moves {
                        (c0, c1) = (c0 * c + c1 * s, c1 * c - c0 * s);
                    }
                }
            }
        }
        let p = o;
        jac.fill(0.0);
        if let Some(jq) = jac_q.as_deref_mut() {
            jq.fill(0.0);
        }
        for (e, (u, o)) in self.elems.iter().zip(scratch.axes.iter()) {
            let col = match e.motion {
                Motion::Trans(_) => *u,
                Motion::Rot(_) => u.cross(&(p - o)),
            };
            add3(jac, e.param, &col, 1.0);
            if let Some((j, g)) = e.joint {
                add3(jac, g, &col, q[j]);
                if let Some(jq) = jac_q.as_deref_mut() {
                    add3(jq, j, &col, self.values[g]);
                }
            }
        }
        Ok(Point3::from(p))
    }

    /// The buffers of a position Jacobian: `3·P` values for the parameters, `3·N` for the joints.
    pub(crate) fn check_position_jacobian_buffers(
        &self,
        jac: &[f64],
        jac_q: Option<&[f64]>,
    ) -> Result<(), KinError> {
        if jac.len() != 3 * self.ids.len() {
            return Err(KinError::ParameterCount {
                expected: 3 * self.ids.len(),
                got: jac.len(),
            });
        }
        if let Some(jq) = jac_q {
            if jq.len() != 3 * self.n_joints {
                return Err(KinError::JointCount {
                    expected: 3 * self.n_joints,
                    got: jq.len(),
                });
            }
        }
        Ok(())
    }

    /// Full Jacobians of tool position and orientation with respect to every parameter and joint.
    pub fn jacobians(&self, q: &[f64]) -> Result<ToolJacobians, KinError> {
        self.jacobians_at(q, None)
    }

    /// [`Kinematics::jacobians`] with approach directions as in [`Kinematics::tool_pose_at`].
    pub fn jacobians_at(&self, q: &[f64], dirs: Option<&[f64]>) -> Result<ToolJacobians, KinError> {
        self.check_joints(q)?;
        if self.tree.is_some() {
            let mut all = self.tool_jacobians(q, dirs)?;
            return Ok(all.swap_remove(0));
        }
        let (np, nq) = (self.ids.len(), self.n_joints);
        let mut out = ToolJacobians {
            world_from_tool: Isometry3::identity(),
            d_position_d_params: DMatrix::zeros(3, np),
            d_orientation_d_params: DMatrix::zeros(3, np),
            d_position_d_joints: DMatrix::zeros(3, nq),
            d_orientation_d_joints: DMatrix::zeros(3, nq),
        };
        let mut axes = Vec::with_capacity(self.elems.len());
        let mut f = Frame::identity();
        for e in &self.elems {
            let (v, c, s) = self.elem_value(e, q);
            let k = match e.motion {
                Motion::Trans(k) | Motion::Rot(k) => k,
            };
            axes.push((f.col(k), f.origin));
            f.apply(e.motion, v, c, s);
        }
        let p = f.origin;
        for (e, (u, o)) in self.elems.iter().zip(&axes) {
            let (dp, dr) = match e.motion {
                Motion::Trans(_) => (*u, Vector3::zeros()),
                Motion::Rot(_) => (u.cross(&(p - o)), *u),
            };
            let add = |m: &mut DMatrix<f64>, col: usize, v: &Vector3<f64>, s: f64| {
                for r in 0..3 {
                    m[(r, col)] += s * v[r];
                }
            };
            add(&mut out.d_position_d_params, e.param, &dp, 1.0);
            add(&mut out.d_orientation_d_params, e.param, &dr, 1.0);
            if let Some((j, g)) = e.joint {
                add(&mut out.d_position_d_params, g, &dp, q[j]);
                add(&mut out.d_orientation_d_params, g, &dr, q[j]);
                add(&mut out.d_position_d_joints, j, &dp, self.values[g]);
                add(&mut out.d_orientation_d_joints, j, &dr, self.values[g]);
            }
        }
        out.world_from_tool = f.to_isometry();
        Ok(out)
    }
}

/// One elementary motion of the compiled chain, for tools that re-implement the chain elsewhere
/// (e.g. the SciPy comparison script).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionInfo {
    /// `tx`, `ty`, `tz`, `rx`, `ry` or `rz` about/along the current frame's axis.
    pub kind: String,
    /// Index of the parameter giving its value (offset when a joint drives it).
    pub param: usize,
    /// The joint that drives it, if any.
    pub joint: Option<usize>,
    /// Index of that joint's gain parameter.
    pub gain_param: Option<usize>,
}

impl Kinematics {
    /// The chain as elementary motions, base first: value = `params[param] + params[gain_param]·q[joint]`.
    pub fn motions(&self) -> Vec<MotionInfo> {
        self.elems
            .iter()
            .map(|e| {
                let (t, k) = match e.motion {
                    Motion::Trans(k) => ("t", k),
                    Motion::Rot(k) => ("r", k),
                };
                MotionInfo {
                    kind: format!("{t}{}", ["x", "y", "z"][k]),
                    param: e.param,
                    joint: e.joint.map(|j| j.0),
                    gain_param: e.joint.map(|j| j.1),
                }
            })
            .collect()
    }
}

#[inline(always)]
fn add3(buf: &mut [f64], col: usize, v: &Vector3<f64>, s: f64) {
    let b = &mut buf[3 * col..3 * col + 3];
    b[0] += s * v.x;
    b[1] += s * v.y;
    b[2] += s * v.z;
}

/// The elementary motions of a [`crate::Pose6`]: `Tx Ty Tz Rz(yaw) Ry(pitch) Rx(roll)`.
pub(crate) fn pose_motions() -> [(PoseField, Motion); 6] {
    [
        (PoseField::X, Motion::Trans(0)),
        (PoseField::Y, Motion::Trans(1)),
        (PoseField::Z, Motion::Trans(2)),
        (PoseField::Yaw, Motion::Rot(2)),
        (PoseField::Pitch, Motion::Rot(1)),
        (PoseField::Roll, Motion::Rot(0)),
    ]
}

/// A DH row's elementary motions in the order they apply: `Tz(d)·Rz(θ)·Tx(a)·Rx(α)[·Ry(β)]` for
/// standard DH, `Rx(α)[·Ry(β)]·Tx(a)·Rz(θ)·Tz(d)` for modified; `[tz, rz, tx, rx]` in, `ry` for a
/// Hayati β.
pub(crate) fn dh_order<T>(
    convention: DhConvention,
    [tz, rz, tx, rx]: [T; 4],
    ry: Option<T>,
) -> Vec<T> {
    let mut order = Vec::with_capacity(5);
    match convention {
        DhConvention::Standard => {
            order.extend([tz, rz, tx, rx]);
            order.extend(ry);
        }
        DhConvention::Modified => {
            order.push(rx);
            order.extend(ry);
            order.extend([tx, rz, tz]);
        }
    }
    order
}
