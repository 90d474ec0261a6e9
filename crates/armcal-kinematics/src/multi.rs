//! Several tools (the branches of a kinematic tree), approach directions (backlash) and joint
//! deflections: the parts of [`Kinematics`] beyond one tool of a serial chain.

use nalgebra::{DMatrix, Isometry3, Point3};

use crate::chain::{Kinematics, Scratch, ToolJacobians};
use crate::error::KinError;
use crate::model::ParamId;
use crate::tree::Tree;

impl Kinematics {
    /// Whether the model is a geometric serial chain (no branches, coupled joints or non-geometric terms).
    pub fn is_geometric_chain(&self) -> bool {
        self.tree.is_none()
    }

    /// Number of tools: 1 plus one per branch.
    pub fn n_tools(&self) -> usize {
        1 + self.model().branches.len()
    }

    pub(crate) fn check_dirs(&self, dirs: Option<&[f64]>) -> Result<(), KinError> {
        if let Some(d) = dirs {
            if d.len() != self.n_joints {
                return Err(KinError::JointCount {
                    expected: self.n_joints,
                    got: d.len(),
                });
            }
            if let Some(bad) = d.iter().find(|v| !v.is_finite()) {
                return Err(KinError::Unsupported {
                    operation: "approach directions".into(),
                    reason: format!("{bad} is not a finite direction"),
                });
            }
        }
        Ok(())
    }

    /// Every tool's pose in the world (main tool first, then each branch's), with the joints' approach
    /// directions (`dirs[j]` = +1 / −1 when joint j last moved in the positive / negative direction, 0 or
    /// `None` when unknown; only backlash uses them).
    pub fn tool_poses(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
    ) -> Result<Vec<Isometry3<f64>>, KinError> {
        self.check_joints(q)?;
        self.check_dirs(dirs)?;
        match &self.tree {
            None => Ok(vec![self.tool_pose(q)?]),
            Some(t) => {
                let ev = t.eval(&self.values, q, dirs, false)?;
                Ok(t.tools.iter().map(|&e| Tree::pose_after(&ev, e)).collect())
            }
        }
    }

    fn check_tool(&self, tool: usize) -> Result<(), KinError> {
        if tool >= self.n_tools() {
            return Err(KinError::Unsupported {
                operation: format!("tool {tool}"),
                reason: format!(
                    "the model has {} tool(s): 0 the main tool, 1.. its branches' tools",
                    self.n_tools()
                ),
            });
        }
        Ok(())
    }

    /// Position of one tool (0 the main tool, `k` the `k`-th branch's), with approach directions as in
    /// [`Kinematics::tool_poses`].
    pub fn tool_position_of(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
        tool: usize,
    ) -> Result<Point3<f64>, KinError> {
        self.check_tool(tool)?;
        match &self.tree {
            Some(t) if tool > 0 => {
                self.check_joints(q)?;
                self.check_dirs(dirs)?;
                let ev = t.eval(&self.values, q, dirs, false)?;
                Ok(Point3::from(
                    Tree::pose_after(&ev, t.tools[tool]).translation.vector,
                ))
            }
            _ => self.tool_position_at(q, dirs),
        }
    }

    /// [`Kinematics::tool_position_of`] with reusable memory (a hot loop keeps one `scratch` for all
    /// its states): the same position.
    pub fn tool_position_with(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
        tool: usize,
        scratch: &mut Scratch,
    ) -> Result<Point3<f64>, KinError> {
        self.check_tool(tool)?;
        let Some(t) = &self.tree else {
            return self.tool_position_at(q, dirs);
        };
        self.check_joints(q)?;
        self.check_dirs(dirs)?;
        let ev = &mut scratch.tree;
        t.eval_into(&self.values, q, dirs, false, ev)?;
        Ok(Point3::from(Tree::position_after(ev, t.tools[tool])))
    }

    /// [`Kinematics::position_and_jacobian_at`] for one tool (0 the main tool, `k` the `k`-th
    /// branch's): its position, ∂position/∂parameters into `jac` and optionally ∂position/∂joints into
    /// `jac_q`, laid out alike.
    pub fn position_and_jacobian_of(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
        tool: usize,
        scratch: &mut Scratch,
        jac: &mut [f64],
        jac_q: Option<&mut [f64]>,
    ) -> Result<Point3<f64>, KinError> {
        self.check_tool(tool)?;
        let Some(t) = self.tree.as_ref().filter(|_| tool > 0) else {
            return self.position_and_jacobian_at(q, dirs, scratch, jac, jac_q);
        };
        self.check_joints(q)?;
        self.check_dirs(dirs)?;
        self.check_position_jacobian_buffers(jac, jac_q.as_deref())?;
        let ev = &mut scratch.tree;
        t.eval_into(&self.values, q, dirs, true, ev)?;
        t.position_jacobian(ev, t.tools[tool], jac, jac_q);
        Ok(Point3::from(Tree::position_after(ev, t.tools[tool])))
    }

    /// Full Jacobians of every tool (main first, then each branch's) with respect to every parameter and
    /// joint, with approach directions as in [`Kinematics::tool_poses`].
    pub fn tool_jacobians(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
    ) -> Result<Vec<ToolJacobians>, KinError> {
        self.check_joints(q)?;
        self.check_dirs(dirs)?;
        let Some(t) = &self.tree else {
            return Ok(vec![self.jacobians(q)?]);
        };
        let ev = t.eval(&self.values, q, dirs, true)?;
        let (np, nq) = (self.ids.len(), self.n_joints);
        Ok(t.tools
            .iter()
            .map(|&e| {
                let (jp, jr) = t.jacobian(&ev, e);
                let split = |m: &DMatrix<f64>| {
                    (
                        m.columns(0, np).into_owned(),
                        m.columns(np, nq).into_owned(),
                    )
                };
                let (pp, pq) = split(&jp);
                let (rp, rq) = split(&jr);
                ToolJacobians {
                    world_from_tool: Tree::pose_after(&ev, e),
                    d_position_d_params: pp,
                    d_orientation_d_params: rp,
                    d_position_d_joints: pq,
                    d_orientation_d_joints: rq,
                }
            })
            .collect())
    }

    /// The gravity deflection of every compliance at a joint state, rad, named by its compliance
    /// parameter (empty without compliance).
    pub fn deflections(
        &self,
        q: &[f64],
        dirs: Option<&[f64]>,
    ) -> Result<Vec<(ParamId, f64)>, KinError> {
        self.check_joints(q)?;
        self.check_dirs(dirs)?;
        let Some(t) = &self.tree else {
            return Ok(Vec::new());
        };
        let ev = t.eval(&self.values, q, dirs, false)?;
        Ok(t.compliance_params()
            .zip(ev.deflections.iter())
            .map(|(c, &d)| (self.ids[c], d))
            .collect())
    }
}
