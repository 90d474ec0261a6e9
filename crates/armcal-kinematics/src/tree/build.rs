//! Compiling a model into the tree of elementary motions: the base, each row's motions (with their
//! parameters, drives, non-linearity, backlash, compliance and point masses), the tools and the branches.

use nalgebra::Vector3;

use super::{Drive, TElem, TMass, Tree};
use crate::chain::{Motion, pose_motions};
use crate::error::KinError;
use crate::model::{DhField, JointKind, Model, ParamId, PoseField, Row, RowGeometry, Tool};
use crate::terms::{ComplianceAxis, MassField, NonlinearTerm};

struct Builder<'a> {
    ids: &'a [ParamId],
    elems: Vec<TElem>,
    masses: Vec<TMass>,
    compliant: Vec<(usize, usize)>,
    n_joints: usize,
}

impl Builder<'_> {
    fn index(&self, id: ParamId) -> Result<usize, KinError> {
        self.ids
            .iter()
            .position(|&x| x == id)
            .ok_or(KinError::NoSuchParameter { name: id.name() })
    }

    fn push(&mut self, motion: Motion, param: Option<usize>, parent: Option<usize>) -> usize {
        self.elems.push(TElem {
            motion,
            param,
            drive: Drive::None,
            nonlinear: None,
            backlash: None,
            compliant: None,
            parent,
        });
        self.elems.len() - 1
    }

    fn pose(
        &mut self,
        id: impl Fn(PoseField) -> ParamId,
        fields: &[(PoseField, Motion)],
        mut last: Option<usize>,
    ) -> Result<Option<usize>, KinError> {
        for &(f, m) in fields {
            let p = self.index(id(f))?;
            last = Some(self.push(m, Some(p), last));
        }
        Ok(last)
    }

    fn tool(
        &mut self,
        tool: &Tool,
        id: impl Fn(PoseField) -> ParamId,
        last: Option<usize>,
    ) -> Result<Option<usize>, KinError> {
        let all = pose_motions();
        let fields: &[(PoseField, Motion)] = match tool {
            Tool::Point(_) => &all[..3],
            Tool::Frame(_) => &all,
        };
        self.pose(id, fields, last)
    }

    fn row(&mut self, row: usize, r: &Row, last: Option<usize>) -> Result<usize, KinError> {
        let mut last = last;
        match &r.geometry {
            RowGeometry::Rigid(_) => {
                last = self.pose(|field| ParamId::Rigid { row, field }, &pose_motions(), last)?;
            }
            RowGeometry::Dh(dh) => {
                let p = |b: &Self, field| b.index(ParamId::Dh { row, field });
                let kind = r
                    .joint
                    .as_ref()
                    .map(|j| j.kind)
                    .or(r.coupling.as_ref().map(|c| c.kind));
                let drive = match (&r.joint, &r.coupling) {
                    (Some(_), _) => {
                        let gain = self.index(ParamId::Gain { row })?;
                        self.n_joints += 1;
                        Drive::Joint {
                            joint: self.n_joints - 1,
                            gain,
                        }
                    }
                    (None, Some(c)) => Drive::Coupled(c.terms.clone()),
                    (None, None) => Drive::None,
                };
                let tz = (Motion::Trans(2), p(self, DhField::D)?);
                let rz = (Motion::Rot(2), p(self, DhField::Theta)?);
                let tx = (Motion::Trans(0), p(self, DhField::A)?);
                let rx = (Motion::Rot(0), p(self, DhField::Alpha)?);
                let ry = match dh.beta {
                    Some(_) => Some((Motion::Rot(1), p(self, DhField::Beta)?)),
                    None => None,
                };
                let order = crate::chain::dh_order(dh.convention, [tz, rz, tx, rx], ry);
                let driven = if kind == Some(JointKind::Prismatic) {
                    Motion::Trans(2)
                } else {
                    Motion::Rot(2)
                };
                let mut drive = Some(drive);
                for (m, param) in order {
                    let e = self.push(m, Some(param), last);
                    last = Some(e);
                    if m != driven || kind.is_none() {
                        continue;
                    }
                    self.elems[e].drive = drive.take().unwrap_or(Drive::None);
                    let t = &r.terms;
                    if t.nonlinear.is_some() {
                        let s = self.index(ParamId::Nonlinear {
                            row,
                            term: NonlinearTerm::Sin,
                        })?;
                        let c = self.index(ParamId::Nonlinear {
                            row,
                            term: NonlinearTerm::Cos,
                        })?;
                        self.elems[e].nonlinear = Some((s, c));
                    }
                    if t.backlash.is_some() {
                        self.elems[e].backlash = Some(self.index(ParamId::Backlash { row })?);
                    }
                    if let Some(c) = &t.compliance {
                        let cp = self.index(ParamId::Compliance {
                            row,
                            axis: ComplianceAxis::Joint,
                        })?;
                        self.elems[e].compliant = Some(self.compliant.len());
                        self.compliant.push((e, cp));
                        if c.transversal.is_some() {
                            for (axis, k) in [(ComplianceAxis::X, 0), (ComplianceAxis::Y, 1)] {
                                let cp = self.index(ParamId::Compliance { row, axis })?;
                                let t = self.push(Motion::Rot(k), None, last);
                                self.elems[t].compliant = Some(self.compliant.len());
                                self.compliant.push((t, cp));
                                last = Some(t);
                            }
                        }
                    }
                }
            }
        }
        let end = last.ok_or_else(|| KinError::InvalidModel {
            reason: format!("row {} has no motion", row + 1),
        })?;
        if r.terms.mass.is_some() {
            let f = |b: &Self, field| b.index(ParamId::Mass { row, field });
            self.masses.push(TMass {
                elem: end,
                kg: f(self, MassField::Kg)?,
                pos: [
                    f(self, MassField::X)?,
                    f(self, MassField::Y)?,
                    f(self, MassField::Z)?,
                ],
            });
        }
        Ok(end)
    }
}

impl Tree {
    /// Compiles a (validated) model; `ids` are its parameters in canonical order.
    pub(crate) fn new(model: &Model, ids: &[ParamId]) -> Result<Self, KinError> {
        let mut b = Builder {
            ids,
            elems: Vec::new(),
            masses: Vec::new(),
            compliant: Vec::new(),
            n_joints: 0,
        };
        let base = b.pose(ParamId::Base, &pose_motions(), None)?;
        let mut main_frames = vec![base.unwrap_or(0)];
        let mut last = base;
        for (row, r) in model.rows.iter().enumerate() {
            let end = b.row(row, r, last)?;
            main_frames.push(end);
            last = Some(end);
        }
        let mut tools = vec![b.tool(&model.tool, ParamId::Tool, last)?.unwrap_or(0)];
        let mut row = model.rows.len();
        for (branch, br) in model.branches.iter().enumerate() {
            let mut last = main_frames.get(br.from_row).copied();
            for r in &br.rows {
                last = Some(b.row(row, r, last)?);
                row += 1;
            }
            let id = |field| ParamId::BranchTool { branch, field };
            tools.push(b.tool(&br.tool, id, last)?.unwrap_or(0));
        }
        let n = b.elems.len();
        let mut anc = vec![false; n * n];
        for e in 0..n {
            let mut a = Some(e);
            while let Some(x) = a {
                anc[x * n + e] = true;
                a = b.elems[x].parent;
            }
        }
        let moment_needed = (0..n)
            .map(|e| b.compliant.iter().any(|&(c, _)| anc[c * n + e]))
            .collect();
        let g = model.statics.gravity;
        let mut tree = Tree {
            elems: b.elems,
            masses: b.masses,
            compliant: b.compliant,
            tools,
            main_frames,
            anc,
            n_params: ids.len(),
            n_joints: b.n_joints,
            gravity: Vector3::new(g[0], g[1], g[2]),
            solve: model.statics.solve,
            moment_needed,
            fixed_trig: Vec::new(),
        };
        tree.refresh(&model.param_values());
        Ok(tree)
    }
}
