//! Non-geometric terms of a model and its tree structure: joint compliance under gravity (with lumped
//! point masses), backlash, servo non-linearity, coupled joints and branches.
//!
//! Every number here is a named parameter ([`crate::ParamId`]) like the geometric ones:
//! - `rowN.nl_sin`, `rowN.nl_cos` (rad): servo non-linearity, `θ += nl_sin·sin q + nl_cos·(cos q − 1)`;
//! - `rowN.backlash` (rad): `θ += backlash·dir`, `dir` = +1 / −1 when the joint last moved in the positive /
//!   negative direction before the pose, 0 when unknown;
//! - `rowN.compliance` (rad per N·m): deflection about the joint axis per N·m of gravity torque;
//!   `rowN.compliance_x`, `rowN.compliance_y` (rad per N·m): transversal (link) compliance about the joint
//!   frame's x and y axes at the joint;
//! - `rowN.mass` (kg), `rowN.mass_x`, `rowN.mass_y`, `rowN.mass_z` (m): a point mass fixed to the output
//!   frame of row N (a link's or the payload's lumped mass), at that position in that frame;
//! - `branchB.tool.x` …: the tool of branch B.
//!
//! ## Which combinations the data can identify
//! A deflection is `compliance × torque`, and a torque is linear in the masses: scaling every compliance by
//! λ and every mass by 1/λ leaves the kinematics unchanged, so at least one of them (usually every mass,
//! from the CAD or a scale) must be fixed. With the masses fixed, each joint's compliance is identifiable
//! when its gravity torque varies over the data; a point mass's position along the axis of every joint
//! that carries it never changes a torque, and the payload's mass and a distal link's mass are only
//! identifiable together with their positions' first moments (`mass·position`). The calibration's
//! identifiability analysis works on the Jacobian columns of these parameters and removes such directions.
//!
//! ## Statics
//! Gravity is a vector in the world frame ([`Statics::gravity`], default `(0, 0, −9.81)` m/s²). The
//! deflections solve the static equilibrium `δ = C·τ(q + δ)`; [`StaticSolve::FirstOrder`] takes
//! `δ = C·τ(q)` (the torque in the undeflected pose), whose relative error is of the order of the
//! deflection itself in radians times the torque's sensitivity to it — below 2 % of the deflection for
//! 1° at full reach (tested), i.e. about 0.1 mm at 300 mm; [`StaticSolve::Equilibrium`] iterates to the
//! fixed point.

use serde::{Deserialize, Serialize};

use crate::model::{JointKind, Row, Tool};

/// Gravity acceleration used by default, m/s².
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// How the static equilibrium of the compliant joints is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum StaticSolve {
    /// `δ = C·τ(q)`: the torques of the undeflected pose (one extra pass; accurate to second order).
    #[default]
    FirstOrder,
    /// `δ = C·τ(q + δ)`, iterated to the fixed point (exact derivative by the implicit function theorem).
    Equilibrium,
}

/// Gravity and how compliant joints settle under it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Statics {
    /// Gravity acceleration in the world frame, m/s².
    pub gravity: [f64; 3],
    /// First-order or iterated equilibrium.
    pub solve: StaticSolve,
}

impl Default for Statics {
    fn default() -> Self {
        Statics {
            gravity: [0.0, 0.0, -STANDARD_GRAVITY],
            solve: StaticSolve::FirstOrder,
        }
    }
}

/// Compliance of a revolute joint: deflection = compliance × gravity torque, rad per N·m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Compliance {
    /// About the joint axis (the row's z axis at the joint).
    pub joint: f64,
    /// About the joint frame's x and y axes at the joint (transversal, link or bearing compliance), if modelled.
    pub transversal: Option<[f64; 2]>,
}

/// A lumped point mass fixed to a row's output frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct PointMass {
    /// Mass, kg.
    pub kg: f64,
    /// Position in the row's output frame, m.
    pub position: [f64; 3],
}

/// The optional non-geometric terms of one row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct RowTerms {
    /// Servo non-linearity `[nl_sin, nl_cos]`, rad: `θ += nl_sin·sin q + nl_cos·(cos q − 1)` (joint rows).
    pub nonlinear: Option<[f64; 2]>,
    /// Backlash, rad: `θ += backlash·dir` (joint rows).
    pub backlash: Option<f64>,
    /// Joint (and transversal) compliance under gravity (revolute joint or coupled rows).
    pub compliance: Option<Compliance>,
    /// A point mass on this row's output frame.
    pub mass: Option<PointMass>,
}

impl RowTerms {
    /// Whether no term is present.
    pub fn is_empty(&self) -> bool {
        *self == RowTerms::default()
    }
}

/// A row whose joint value is a fixed linear combination of independent joints (DLR's Agile Justin torso:
/// `q4 = −(q2 + q3)`): `θ = theta + Σ factor·q[joint]` (or `d` for prismatic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Coupling {
    /// Rotation about or translation along the row's z axis.
    pub kind: JointKind,
    /// `(joint index, 0-based over all independent joints; factor)`.
    pub terms: Vec<(usize, f64)>,
}

/// A branch of a kinematic tree: rows attached after a row of the main chain, ending in their own tool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Branch {
    /// Its name (used in dataset columns `x_<name>, y_<name>, z_<name>`).
    pub name: String,
    /// Attached after this many rows of the main chain (0: at the base).
    pub from_row: usize,
    /// Its rows. Their joints are numbered after the main chain's (and earlier branches').
    pub rows: Vec<Row>,
    /// Its tool point or frame.
    pub tool: Tool,
}

/// Which compliance of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum ComplianceAxis {
    /// About the joint axis.
    Joint,
    /// About the joint frame's x axis (transversal).
    X,
    /// About the joint frame's y axis (transversal).
    Y,
}

/// Which number of a point mass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum MassField {
    /// The mass, kg.
    Kg,
    /// Position x in the row's output frame.
    X,
    /// Position y.
    Y,
    /// Position z.
    Z,
}

/// Which servo non-linearity term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum NonlinearTerm {
    /// Coefficient of `sin q`.
    Sin,
    /// Coefficient of `cos q − 1`.
    Cos,
}

/// A nominal lumped mass model of a hobby servo arm: one point mass per joint servo (with half of the
/// printed links next to it) at the output frame of the row before it, and the payload (pattern, gripper)
/// at the tool point. Only ratios of masses matter to a calibration that fits the compliances (a common
/// scale of every mass is absorbed by them), so rough numbers are enough.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LumpedMasses {
    /// Mass of a servo and its share of the links, kg.
    pub servo_kg: f64,
    /// Mass at the tool point, kg.
    pub payload_kg: f64,
}

impl Default for LumpedMasses {
    /// An STS3215-class servo (55 g) with about 25 g of printed parts; 120 g of pattern and gripper.
    fn default() -> Self {
        LumpedMasses {
            servo_kg: 0.08,
            payload_kg: 0.12,
        }
    }
}

impl crate::model::Model {
    /// Whether any row of the main chain carries a point mass.
    pub fn has_masses(&self) -> bool {
        self.rows.iter().any(|r| r.terms.mass.is_some())
    }

    /// Adds the lumped masses of `m` to the main chain where no row has a mass yet: the payload on the last
    /// row at the tool point, a servo mass on the output frame of every other row that drives a joint; and
    /// points gravity along the robot base's −z (an arm standing upright on its table), in the world frame.
    /// A model that already has masses is left as it is.
    pub fn with_lumped_masses(&self, m: &LumpedMasses) -> crate::model::Model {
        let mut out = self.clone();
        if out.has_masses() || out.rows.is_empty() {
            return out;
        }
        let last = out.rows.len() - 1;
        for row in &mut out.rows[..last] {
            if row.joint.is_some() || row.coupling.is_some() {
                row.terms.mass = Some(PointMass {
                    kg: m.servo_kg,
                    position: [0.0; 3],
                });
            }
        }
        let tool = match out.tool {
            Tool::Point(p) => p,
            Tool::Frame(f) => [f.x, f.y, f.z],
        };
        out.rows[last].terms.mass = Some(PointMass {
            kg: m.payload_kg,
            position: tool,
        });
        let g = out.world_from_base.to_isometry().rotation
            * nalgebra::Vector3::new(0.0, 0.0, -STANDARD_GRAVITY);
        out.statics.gravity = [g.x, g.y, g.z];
        out
    }

    /// Gives every revolute joint row of the main chain a joint compliance (0: the kinematics do not
    /// change) where it has none; returns the rows (0-based) that got one.
    pub fn add_joint_compliance(&mut self) -> Vec<usize> {
        self.add_to_revolute_rows(|t| {
            t.compliance.is_none().then(|| {
                t.compliance = Some(Compliance::default());
            })
        })
    }

    /// Gives every revolute joint row of the main chain servo non-linearity terms (0) where it has none;
    /// returns the rows (0-based) that got them.
    pub fn add_servo_nonlinearity(&mut self) -> Vec<usize> {
        self.add_to_revolute_rows(|t| {
            t.nonlinear.is_none().then(|| {
                t.nonlinear = Some([0.0; 2]);
            })
        })
    }

    /// Gives every revolute joint row of the main chain a backlash term (0) where it has none; returns
    /// the rows (0-based) that got one.
    pub fn add_backlash(&mut self) -> Vec<usize> {
        self.add_to_revolute_rows(|t| {
            t.backlash.is_none().then(|| {
                t.backlash = Some(0.0);
            })
        })
    }

    /// The largest gravity torque (N·m, absolute) each row's joint carries over the joint `states`, with
    /// this model's masses and gravity (0 for rows without a revolute joint). A compliance can only show
    /// on a joint whose torque varies over the data.
    pub fn gravity_torque_peaks<'a>(
        &self,
        states: impl IntoIterator<Item = &'a [f64]>,
    ) -> Result<Vec<f64>, crate::error::KinError> {
        // With every compliance 1 rad/(N·m), the first-order deflections are the gravity torques.
        let mut unit = self.clone();
        unit.statics.solve = StaticSolve::FirstOrder;
        let rows = unit.add_to_revolute_rows(|t| {
            t.compliance = Some(Compliance {
                joint: 1.0,
                transversal: None,
            });
            Some(())
        });
        let k = crate::chain::Kinematics::new(&unit)?;
        let mut peak = vec![0.0f64; self.rows.len()];
        if rows.is_empty() {
            return Ok(peak);
        }
        for q in states {
            for (id, tau) in k.deflections(q, None)? {
                if let crate::model::ParamId::Compliance {
                    row,
                    axis: ComplianceAxis::Joint,
                } = id
                {
                    if let Some(p) = peak.get_mut(row) {
                        *p = p.max(tau.abs());
                    }
                }
            }
        }
        Ok(peak)
    }

    fn add_to_revolute_rows(
        &mut self,
        mut add: impl FnMut(&mut RowTerms) -> Option<()>,
    ) -> Vec<usize> {
        let mut rows = Vec::new();
        for (i, row) in self.rows.iter_mut().enumerate() {
            let revolute = row
                .joint
                .as_ref()
                .is_some_and(|j| j.kind == JointKind::Revolute);
            if revolute && add(&mut row.terms).is_some() {
                rows.push(i);
            }
        }
        rows
    }
}

/// Follows the direction from which each joint approached its state over a sequence of commanded
/// states (the order the arm visits them), the way backlash does: a joint that reverses by no more than
/// [`APPROACH_MIN_MOVE_RAD`] keeps its side (a servo within its dead band does not move, and a small
/// reversal does not take up the play); one that has not moved yet is 0 (unknown). Steps of a split
/// move give the same directions as the move itself.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ApproachTracker {
    /// Per joint: where its direction was last confirmed, and the direction.
    anchor: Vec<f64>,
    dirs: Vec<f64>,
    started: bool,
}

/// A joint must move back by more than this (rad or m) to change its approach side.
pub const APPROACH_MIN_MOVE_RAD: f64 = 0.0175;

impl ApproachTracker {
    /// A tracker that starts at `q0` (e.g. where the arm rests), or at the first state with `None`.
    pub fn new(q0: Option<Vec<f64>>) -> Self {
        match q0 {
            Some(q) => ApproachTracker {
                dirs: vec![0.0; q.len()],
                anchor: q,
                started: true,
            },
            None => ApproachTracker::default(),
        }
    }

    /// The directions now.
    pub fn dirs(&self) -> &[f64] {
        &self.dirs
    }

    /// Records a move to `q` and returns each joint's approach direction there.
    pub fn move_to(&mut self, q: &[f64]) -> Vec<f64> {
        if !self.started || self.anchor.len() != q.len() {
            *self = ApproachTracker::new(Some(q.to_vec()));
            return self.dirs.clone();
        }
        for ((a, d), &v) in self.anchor.iter_mut().zip(self.dirs.iter_mut()).zip(q) {
            let step = v - *a;
            if *d != 0.0 && step * *d >= 0.0 {
                *a = v;
            } else if step.abs() > APPROACH_MIN_MOVE_RAD {
                *d = step.signum();
                *a = v;
            }
        }
        self.dirs.clone()
    }
}

#[cfg(test)]
mod approach_tests {
    use super::*;

    #[test]
    fn directions_follow_moves_with_play() {
        let mut t = ApproachTracker::new(Some(vec![0.0, 0.0]));
        assert_eq!(t.move_to(&[0.005, 0.3]), vec![0.0, 1.0]);
        // Joint 2 comes back by less than the play: still from below; then by more: from above.
        assert_eq!(t.move_to(&[0.005, 0.29]), vec![0.0, 1.0]);
        assert_eq!(t.move_to(&[-0.2, 0.2]), vec![-1.0, -1.0]);
        // A move split into small steps gives the direction of the move.
        for k in 1..=20 {
            t.move_to(&[-0.2 + 0.02 * k as f64, 0.2]);
        }
        assert_eq!(t.dirs(), &[1.0, -1.0]);
        let mut fresh = ApproachTracker::new(None);
        assert_eq!(fresh.move_to(&[1.0]), vec![0.0]);
        assert_eq!(fresh.move_to(&[0.5]), vec![-1.0]);
    }
}
