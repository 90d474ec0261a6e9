//! The model's structure and parameters: rows of the whole tree, joints, the canonical parameter list,
//! reading and writing one parameter, validation.
//!
//! Rows are numbered over the main chain first, then each branch in order ([`Model::row`]); joints
//! likewise ([`Model::joints`]).

use crate::error::KinError;
use crate::model::{DhField, Joint, JointKind, Model, ParamId, PoseField, Row, RowGeometry, Tool};
use crate::model::{GAIN_RANGE, MAX_ANGLE_RAD, MAX_LENGTH_M, ParamKind};
use crate::terms::{ComplianceAxis, MassField, NonlinearTerm};

fn tool_get(tool: &Tool, f: PoseField) -> Option<f64> {
    match tool {
        Tool::Point(p) => match f {
            PoseField::X => Some(p[0]),
            PoseField::Y => Some(p[1]),
            PoseField::Z => Some(p[2]),
            _ => None,
        },
        Tool::Frame(p) => Some(p.get(f)),
    }
}

fn tool_set(tool: &mut Tool, f: PoseField, v: f64) -> bool {
    match tool {
        Tool::Point(p) => match f {
            PoseField::X => p[0] = v,
            PoseField::Y => p[1] = v,
            PoseField::Z => p[2] = v,
            _ => return false,
        },
        Tool::Frame(p) => p.set(f, v),
    }
    true
}

fn tool_fields(tool: &Tool) -> &'static [PoseField] {
    match tool {
        Tool::Point(_) => &PoseField::XYZ,
        Tool::Frame(_) => &PoseField::ALL,
    }
}

fn invalid(reason: String) -> KinError {
    KinError::InvalidModel { reason }
}

impl Model {
    /// Rows of the whole tree: the main chain, then each branch's rows.
    pub fn all_rows(&self) -> impl Iterator<Item = &Row> {
        self.rows
            .iter()
            .chain(self.branches.iter().flat_map(|b| b.rows.iter()))
    }

    /// Number of rows of the whole tree.
    pub fn row_count(&self) -> usize {
        self.rows.len() + self.branches.iter().map(|b| b.rows.len()).sum::<usize>()
    }

    /// The global index of the first row of branch `b`.
    pub fn branch_row_offset(&self, b: usize) -> usize {
        self.rows.len()
            + self.branches[..b.min(self.branches.len())]
                .iter()
                .map(|x| x.rows.len())
                .sum::<usize>()
    }

    /// A row by its global index.
    pub fn row(&self, i: usize) -> Option<&Row> {
        self.all_rows().nth(i)
    }

    /// A row by its global index, mutable.
    pub fn row_mut(&mut self, i: usize) -> Option<&mut Row> {
        let n = self.rows.len();
        if i < n {
            return self.rows.get_mut(i);
        }
        let mut k = i - n;
        for b in &mut self.branches {
            if k < b.rows.len() {
                return b.rows.get_mut(k);
            }
            k -= b.rows.len();
        }
        None
    }

    /// The independent joints: the main chain's in order, then each branch's.
    pub fn joints(&self) -> impl Iterator<Item = &Joint> {
        self.all_rows().filter_map(|r| r.joint.as_ref())
    }

    /// Number of independent joint variables.
    pub fn n_joints(&self) -> usize {
        self.joints().count()
    }

    /// Joint limits `(lower, upper)` in joint order.
    pub fn joint_limits(&self) -> Vec<(f64, f64)> {
        self.joints().map(|j| (j.lower, j.upper)).collect()
    }

    /// Whether the model is a plain serial chain of geometry: no branches, coupled joints or
    /// non-geometric terms (the fast path of [`crate::Kinematics`]).
    pub fn is_geometric_chain(&self) -> bool {
        self.branches.is_empty()
            && self
                .rows
                .iter()
                .all(|r| r.coupling.is_none() && r.terms.is_empty())
    }

    /// What a purely geometric serial export (URDF without mimic joints, Manus, LeRobot) cannot carry:
    /// one line per branch, coupled row and non-geometric term; empty for a geometric chain.
    pub fn terms_beyond_geometry(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .branches
            .iter()
            .map(|b| format!("branch '{}' ({} rows)", b.name, b.rows.len()))
            .collect();
        for (i, r) in self.all_rows().enumerate() {
            if r.coupling.is_some() {
                out.push(format!("row {}: coupled joint", i + 1));
            }
            let t = &r.terms;
            let names = [
                (t.nonlinear.is_some(), "servo non-linearity"),
                (t.backlash.is_some(), "backlash"),
                (t.compliance.is_some(), "compliance"),
                (t.mass.is_some(), "point mass"),
            ];
            for (present, what) in names {
                if present {
                    out.push(format!("row {}: {what}", i + 1));
                }
            }
        }
        out
    }

    /// The first branch or coupled row, named, if the model has one: the structure no serial-chain export
    /// (URDF without mimic joints, Manus, LeRobot) can hold, as opposed to terms it merely drops.
    pub fn tree_structure(&self) -> Option<String> {
        self.terms_beyond_geometry()
            .into_iter()
            .find(|t| t.starts_with("branch") || t.ends_with("coupled joint"))
    }

    /// `base_from_world`, the inverse of the stored `world_from_base`.
    pub fn base_from_world(&self) -> nalgebra::Isometry3<f64> {
        self.world_from_base.to_isometry().inverse()
    }

    /// Sets the base transform from `base_from_world`.
    pub fn set_base_from_world(&mut self, base_from_world: &nalgebra::Isometry3<f64>) {
        self.world_from_base = crate::model::Pose6::from_isometry(&base_from_world.inverse());
    }

    /// Checks the model: finite numbers, joints and couplings only on DH rows, sane limits and gains,
    /// terms only where they mean something, couplings that name existing joints, branches that attach
    /// to the main chain.
    pub fn validate(&self) -> Result<(), KinError> {
        if self.rows.is_empty() {
            return Err(invalid("the model has no rows".into()));
        }
        let n_joints = self.n_joints();
        for (i, row) in self.all_rows().enumerate() {
            let at = format!("row {}", i + 1);
            let is_dh = matches!(row.geometry, RowGeometry::Dh(_));
            if !is_dh && (row.joint.is_some() || row.coupling.is_some()) {
                return Err(invalid(format!(
                    "{at}: a rigid row cannot carry a joint or a coupling"
                )));
            }
            if row.joint.is_some() && row.coupling.is_some() {
                return Err(invalid(format!(
                    "{at}: a row has either a joint or a coupling, not both"
                )));
            }
            if let Some(j) = &row.joint {
                let ok = j.lower.is_finite() && j.upper.is_finite() && j.gain.is_finite();
                if !ok || j.lower > j.upper || j.gain == 0.0 {
                    return Err(invalid(format!(
                        "{at} joint {}: limits {}..{} and gain {} must be finite, ordered and non-zero",
                        j.name, j.lower, j.upper, j.gain
                    )));
                }
                let max = match j.kind {
                    JointKind::Revolute => MAX_ANGLE_RAD,
                    JointKind::Prismatic => MAX_LENGTH_M,
                };
                if j.lower.abs() > max || j.upper.abs() > max || !GAIN_RANGE.contains(&j.gain.abs())
                {
                    return Err(invalid(format!(
                        "{at} joint {}: limits {}..{} (at most ±{max}) or gain {} (magnitude {GAIN_RANGE:?}) out of range",
                        j.name, j.lower, j.upper, j.gain
                    )));
                }
            }
            if let Some(c) = &row.coupling {
                if c.terms.is_empty() {
                    return Err(invalid(format!(
                        "{at}: a coupling needs at least one joint"
                    )));
                }
                for &(j, f) in &c.terms {
                    if j >= n_joints || !f.is_finite() {
                        return Err(invalid(format!(
                            "{at}: coupling term (joint {}, factor {f}) names no joint of the {n_joints} or is not finite",
                            j + 1
                        )));
                    }
                }
            }
            let kind = row
                .joint
                .as_ref()
                .map(|j| j.kind)
                .or(row.coupling.as_ref().map(|c| c.kind));
            let t = &row.terms;
            if (t.nonlinear.is_some() || t.backlash.is_some()) && row.joint.is_none() {
                return Err(invalid(format!(
                    "{at}: non-linearity and backlash need a joint of the row's own"
                )));
            }
            if t.compliance.is_some() && kind != Some(JointKind::Revolute) {
                return Err(invalid(format!(
                    "{at}: compliance needs a revolute (or coupled revolute) joint"
                )));
            }
        }
        for (b, br) in self.branches.iter().enumerate() {
            if br.from_row > self.rows.len() || br.rows.is_empty() {
                return Err(invalid(format!(
                    "branch {} '{}': attaches after row {} of a main chain of {} rows and needs rows",
                    b + 1,
                    br.name,
                    br.from_row,
                    self.rows.len()
                )));
            }
        }
        if !self.statics.gravity.iter().all(|g| g.is_finite()) {
            return Err(invalid("gravity must be finite".into()));
        }
        for id in self.params() {
            let v = self.get(id).unwrap_or(f64::NAN);
            let max = match id.kind() {
                ParamKind::Length => MAX_LENGTH_M,
                ParamKind::Angle => MAX_ANGLE_RAD,
                ParamKind::Scale => *GAIN_RANGE.end(),
            };
            if !v.is_finite() || v.abs() > max {
                return Err(invalid(format!(
                    "parameter {} is {v} (at most ±{max})",
                    id.name()
                )));
            }
        }
        Ok(())
    }

    fn row_params(row: usize, r: &Row, out: &mut Vec<ParamId>) {
        match &r.geometry {
            RowGeometry::Dh(dh) => {
                for field in [DhField::A, DhField::D, DhField::Alpha, DhField::Theta] {
                    out.push(ParamId::Dh { row, field });
                }
                if dh.beta.is_some() {
                    out.push(ParamId::Dh {
                        row,
                        field: DhField::Beta,
                    });
                }
            }
            RowGeometry::Rigid(_) => {
                out.extend(
                    PoseField::ALL
                        .iter()
                        .map(|&field| ParamId::Rigid { row, field }),
                );
            }
        }
        if r.joint.is_some() {
            out.push(ParamId::Gain { row });
        }
        let t = &r.terms;
        if t.nonlinear.is_some() {
            out.push(ParamId::Nonlinear {
                row,
                term: NonlinearTerm::Sin,
            });
            out.push(ParamId::Nonlinear {
                row,
                term: NonlinearTerm::Cos,
            });
        }
        if t.backlash.is_some() {
            out.push(ParamId::Backlash { row });
        }
        if let Some(c) = &t.compliance {
            out.push(ParamId::Compliance {
                row,
                axis: ComplianceAxis::Joint,
            });
            if c.transversal.is_some() {
                for axis in [ComplianceAxis::X, ComplianceAxis::Y] {
                    out.push(ParamId::Compliance { row, axis });
                }
            }
        }
        if t.mass.is_some() {
            for field in [MassField::Kg, MassField::X, MassField::Y, MassField::Z] {
                out.push(ParamId::Mass { row, field });
            }
        }
    }

    /// Every parameter of the model in canonical order: rows of the whole tree (a, d, α, θ, then β if
    /// present, or x…yaw; then the gain if a joint drives the row; then its non-geometric terms:
    /// nl_sin, nl_cos, backlash, compliance, compliance_x, compliance_y, mass, mass_x, mass_y, mass_z),
    /// then base (6), then tool (3 or 6), then each branch's tool.
    pub fn params(&self) -> Vec<ParamId> {
        let mut out = Vec::new();
        for (row, r) in self.all_rows().enumerate() {
            Self::row_params(row, r, &mut out);
        }
        out.extend(PoseField::ALL.iter().map(|&f| ParamId::Base(f)));
        out.extend(tool_fields(&self.tool).iter().map(|&f| ParamId::Tool(f)));
        for (branch, b) in self.branches.iter().enumerate() {
            out.extend(
                tool_fields(&b.tool)
                    .iter()
                    .map(|&field| ParamId::BranchTool { branch, field }),
            );
        }
        out
    }

    /// The value of a parameter, or `None` if the model has no such parameter.
    pub fn get(&self, id: ParamId) -> Option<f64> {
        match id {
            ParamId::Dh { row, field } => match &self.row(row)?.geometry {
                RowGeometry::Dh(dh) => match field {
                    DhField::A => Some(dh.a),
                    DhField::D => Some(dh.d),
                    DhField::Alpha => Some(dh.alpha),
                    DhField::Theta => Some(dh.theta),
                    DhField::Beta => dh.beta,
                },
                RowGeometry::Rigid(_) => None,
            },
            ParamId::Rigid { row, field } => match &self.row(row)?.geometry {
                RowGeometry::Rigid(p) => Some(p.get(field)),
                RowGeometry::Dh(_) => None,
            },
            ParamId::Gain { row } => self.row(row)?.joint.as_ref().map(|j| j.gain),
            ParamId::Base(f) => Some(self.world_from_base.get(f)),
            ParamId::Tool(f) => tool_get(&self.tool, f),
            ParamId::BranchTool { branch, field } => {
                tool_get(&self.branches.get(branch)?.tool, field)
            }
            ParamId::Nonlinear { row, term } => {
                let nl = self.row(row)?.terms.nonlinear?;
                Some(match term {
                    NonlinearTerm::Sin => nl[0],
                    NonlinearTerm::Cos => nl[1],
                })
            }
            ParamId::Backlash { row } => self.row(row)?.terms.backlash,
            ParamId::Compliance { row, axis } => {
                let c = self.row(row)?.terms.compliance?;
                match axis {
                    ComplianceAxis::Joint => Some(c.joint),
                    ComplianceAxis::X => c.transversal.map(|t| t[0]),
                    ComplianceAxis::Y => c.transversal.map(|t| t[1]),
                }
            }
            ParamId::Mass { row, field } => {
                let m = self.row(row)?.terms.mass?;
                Some(match field {
                    MassField::Kg => m.kg,
                    MassField::X => m.position[0],
                    MassField::Y => m.position[1],
                    MassField::Z => m.position[2],
                })
            }
        }
    }

    /// Sets a parameter; an error if the model has no such parameter.
    pub fn set(&mut self, id: ParamId, v: f64) -> Result<(), KinError> {
        let missing = || KinError::NoSuchParameter { name: id.name() };
        match id {
            ParamId::Dh { row, field } => {
                let r = self.row_mut(row).ok_or_else(missing)?;
                let RowGeometry::Dh(dh) = &mut r.geometry else {
                    return Err(missing());
                };
                match field {
                    DhField::A => dh.a = v,
                    DhField::D => dh.d = v,
                    DhField::Alpha => dh.alpha = v,
                    DhField::Theta => dh.theta = v,
                    DhField::Beta => match &mut dh.beta {
                        Some(b) => *b = v,
                        None => return Err(missing()),
                    },
                }
            }
            ParamId::Rigid { row, field } => {
                let r = self.row_mut(row).ok_or_else(missing)?;
                let RowGeometry::Rigid(p) = &mut r.geometry else {
                    return Err(missing());
                };
                p.set(field, v);
            }
            ParamId::Gain { row } => {
                let j = self
                    .row_mut(row)
                    .and_then(|r| r.joint.as_mut())
                    .ok_or_else(missing)?;
                j.gain = v;
            }
            ParamId::Base(f) => self.world_from_base.set(f, v),
            ParamId::Tool(f) => {
                if !tool_set(&mut self.tool, f, v) {
                    return Err(missing());
                }
            }
            ParamId::BranchTool { branch, field } => {
                let b = self.branches.get_mut(branch).ok_or_else(missing)?;
                if !tool_set(&mut b.tool, field, v) {
                    return Err(missing());
                }
            }
            ParamId::Nonlinear { row, term } => {
                let t = &mut self.row_mut(row).ok_or_else(missing)?.terms;
                let nl = t.nonlinear.as_mut().ok_or_else(missing)?;
                nl[usize::from(term == NonlinearTerm::Cos)] = v;
            }
            ParamId::Backlash { row } => {
                let t = &mut self.row_mut(row).ok_or_else(missing)?.terms;
                *t.backlash.as_mut().ok_or_else(missing)? = v;
            }
            ParamId::Compliance { row, axis } => {
                let t = &mut self.row_mut(row).ok_or_else(missing)?.terms;
                let c = t.compliance.as_mut().ok_or_else(missing)?;
                match axis {
                    ComplianceAxis::Joint => c.joint = v,
                    ComplianceAxis::X | ComplianceAxis::Y => {
                        let tr = c.transversal.as_mut().ok_or_else(missing)?;
                        tr[usize::from(axis == ComplianceAxis::Y)] = v;
                    }
                }
            }
            ParamId::Mass { row, field } => {
                let t = &mut self.row_mut(row).ok_or_else(missing)?.terms;
                let m = t.mass.as_mut().ok_or_else(missing)?;
                match field {
                    MassField::Kg => m.kg = v,
                    MassField::X => m.position[0] = v,
                    MassField::Y => m.position[1] = v,
                    MassField::Z => m.position[2] = v,
                }
            }
        }
        Ok(())
    }

    /// All parameter values in the order of [`Model::params`].
    pub fn param_values(&self) -> Vec<f64> {
        self.params()
            .iter()
            .map(|&id| self.get(id).unwrap_or(0.0))
            .collect()
    }

    /// Sets all parameter values in the order of [`Model::params`].
    pub fn set_param_values(&mut self, values: &[f64]) -> Result<(), KinError> {
        let ids = self.params();
        if ids.len() != values.len() {
            return Err(KinError::ParameterCount {
                expected: ids.len(),
                got: values.len(),
            });
        }
        for (id, &v) in ids.iter().zip(values) {
            self.set(*id, v)?;
        }
        Ok(())
    }

    /// Gives every DH row whose output axis z_i is nearly parallel to its input axis z_{i-1}
    /// (|sin α| below `sin(max_angle_rad)`) a Hayati β parameter, β = 0 so the kinematics do not change.
    /// Returns the rows (0-based, global) that got one.
    ///
    /// Between nearly parallel axes a small tilt of z_i about the row's y axis is no α (a tilt about x):
    /// it moves the common normal far along the axes, so d is ill-conditioned (in modified DH the
    /// previous row's d with it). A rotation β about that y axis takes the tilt instead. Both
    /// conventions get it next to their α: standard rows as `Tz(d)·Rz(θ)·Tx(a)·Rx(α)·Ry(β)`, modified
    /// (Craig) rows as `Rx(α)·Ry(β)·Tx(a)·Rz(θ)·Tz(d)`.
    pub fn add_hayati_beta_where_parallel(&mut self, max_angle_rad: f64) -> Vec<usize> {
        let mut added = Vec::new();
        for i in 0..self.row_count() {
            let Some(row) = self.row_mut(i) else { continue };
            if let RowGeometry::Dh(dh) = &mut row.geometry {
                let parallel = dh.alpha.sin().abs() < max_angle_rad.sin();
                if parallel && dh.beta.is_none() {
                    dh.beta = Some(0.0);
                    added.push(i);
                }
            }
        }
        added
    }
}
