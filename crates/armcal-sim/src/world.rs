//! The simulated world as it really is: the true arm (its true kinematics and the angles its joints
//! really have), the objects on the table, and the simulated arm with its gripper, which implements the
//! same [`armcal_hw::Arm`] and [`armcal_hw::Gripper`] traits as a real arm.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use armcal_hw::{Arm, Grip, Gripper, HwError};
use armcal_kinematics::{Kinematics, Model};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::error::SimError;
use crate::render::Cuboid;
use crate::rig::{RigProbe, SimClock, SimRig};

/// The gripper closes on an object if its centre is within this horizontal distance of the object's
/// centre (fingers open to 36 mm around a 20 mm cube: 8 mm to spare on each side).
pub const GRIPPER_LATERAL_TOLERANCE_M: f64 = 0.008;
/// …and within this height of the object's centre (the fingers must hold it between its top and
/// bottom with 4 mm of finger pad on it).
pub const GRIPPER_VERTICAL_TOLERANCE_M: f64 = 0.006;

/// The true arm: its true kinematics (tool point = gripper centre or pattern tool point) and the
/// servos' true joint angles.
#[derive(Debug, Clone)]
pub struct TrueArm {
    kinematics: Kinematics,
    probe: RigProbe,
}

impl TrueArm {
    /// The arm of true model `truth` driven by the servos behind `probe`.
    pub fn new(truth: &Model, probe: RigProbe) -> Result<Self, SimError> {
        Ok(Self {
            kinematics: Kinematics::new(truth)?,
            probe,
        })
    }

    /// The true kinematics.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kinematics
    }

    /// The true model.
    pub fn model(&self) -> &Model {
        self.kinematics.model()
    }

    /// The angles the joints really have now: the servos' true angles. (Joints that give under
    /// gravity would add their deflection here.)
    pub fn joints(&self) -> Vec<f64> {
        self.probe.true_joints()
    }

    /// The direction from which each joint approached its target (for the true arm's backlash).
    pub fn approach_dirs(&self) -> Vec<f64> {
        self.probe.approach_dirs()
    }

    /// The true tool pose now (with the backlash of the joints' approach directions, if it has any).
    pub fn tool_pose(&self) -> Result<Isometry3<f64>, SimError> {
        let dirs = self.approach_dirs();
        Ok(self.kinematics.tool_pose_at(&self.joints(), Some(&dirs))?)
    }

    /// The true tool point now.
    pub fn tool_position(&self) -> Result<Point3<f64>, SimError> {
        Ok(Point3::from(self.tool_pose()?.translation.vector))
    }

    /// Whether the motors are on.
    pub fn torque_on(&self) -> bool {
        self.probe.torque_on()
    }

    /// The simulated clock.
    pub fn clock(&self) -> &SimClock {
        self.probe.clock()
    }
}

/// Where the cube is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Place {
    /// Lying on the table.
    OnTable(Isometry3<f64>),
    /// Held by the gripper, fixed to the tool frame.
    Held(Isometry3<f64>),
}

/// What the gripper found when it closed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripEvent {
    /// True gripper centre minus the cube centre when the gripper closed, metres.
    pub offset_m: Vector3<f64>,
    /// Whether the cube was caught.
    pub caught: bool,
}

#[derive(Debug, Default)]
struct TableState {
    /// The cube (its box; its pose is `place`).
    cube: Option<(Cuboid, Place)>,
    /// Every close of the gripper near the cube, in order.
    grips: Vec<GripEvent>,
}

/// The objects on the table (one cube, for the grasping experiment), shared by the simulated gripper,
/// the simulated cameras and the experimenter who puts the cube down.
#[derive(Debug, Clone, Default)]
pub struct Table(Arc<Mutex<TableState>>);

fn lock(m: &Mutex<TableState>) -> MutexGuard<'_, TableState> {
    // A poisoned lock only means another thread panicked mid-update of plain numbers: keep going.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Table {
    /// Puts `cube` on the table at its `world_from_box` (replacing any cube there or in the gripper).
    pub fn place_cube(&self, cube: Cuboid) {
        lock(&self.0).cube = Some((cube, Place::OnTable(cube.world_from_box)));
    }

    /// The cube's centre if it lies on the table.
    pub fn cube_on_table(&self) -> Option<Point3<f64>> {
        match lock(&self.0).cube {
            Some((_, Place::OnTable(p))) => Some(Point3::from(p.translation.vector)),
            _ => None,
        }
    }

    /// The cube as the camera sees it now (following the gripper when held).
    pub fn cube_now(&self, arm: &TrueArm) -> Result<Option<Cuboid>, SimError> {
        let cube = lock(&self.0).cube;
        Ok(match cube {
            None => None,
            Some((c, Place::OnTable(p))) => Some(Cuboid {
                world_from_box: p,
                ..c
            }),
            Some((c, Place::Held(tool_from_box))) => Some(Cuboid {
                world_from_box: arm.tool_pose()? * tool_from_box,
                ..c
            }),
        })
    }

    /// The closes of the gripper since the last call.
    pub fn take_grips(&self) -> Vec<GripEvent> {
        std::mem::take(&mut lock(&self.0).grips)
    }

    /// The gripper closes with its centre at `world_from_tool`: a cube within the gripper's
    /// tolerances is caught.
    fn close(&self, world_from_tool: &Isometry3<f64>) {
        let mut s = lock(&self.0);
        let Some((cube, Place::OnTable(p))) = s.cube else {
            return;
        };
        let offset_m = world_from_tool.translation.vector - p.translation.vector;
        let caught = offset_m.xy().norm() <= GRIPPER_LATERAL_TOLERANCE_M
            && offset_m.z.abs() <= GRIPPER_VERTICAL_TOLERANCE_M;
        if caught {
            s.cube = Some((cube, Place::Held(world_from_tool.inverse() * p)));
        }
        s.grips.push(GripEvent { offset_m, caught });
    }

    /// The gripper opens with its centre at `world_from_tool`: a held cube drops onto the table
    /// below where it is, turned only about the vertical.
    fn open(&self, world_from_tool: &Isometry3<f64>) {
        let mut s = lock(&self.0);
        let Some((cube, Place::Held(tool_from_box))) = s.cube else {
            return;
        };
        let now = world_from_tool * tool_from_box;
        let x = now.rotation * Vector3::x();
        let yaw = x.y.atan2(x.x);
        let t = now.translation.vector;
        let on_table = Isometry3::from_parts(
            Translation3::new(t.x, t.y, cube.half_extents_m.z),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        );
        s.cube = Some((cube, Place::OnTable(on_table)));
    }
}

/// The simulated arm: the servos ([`SimRig`]) and a gripper that catches the table's cube when the
/// true gripper centre closes near it.
#[derive(Debug)]
pub struct SimArm {
    servos: SimRig,
    arm: TrueArm,
    table: Table,
}

impl SimArm {
    /// The servos `servos` moving the true arm `arm`, its gripper acting on `table`.
    pub fn new(servos: SimRig, arm: TrueArm, table: Table) -> Self {
        Self { servos, arm, table }
    }

    /// A sleeper for [`armcal_hw::Limited::with_sleeper`] that advances the simulated clock.
    pub fn sleeper(&self) -> impl FnMut(Duration) + Send + 'static {
        self.servos.sleeper()
    }
}

impl Arm for SimArm {
    fn n_joints(&self) -> usize {
        self.servos.n_joints()
    }

    fn move_to(&mut self, q: &[f64]) -> Result<(), HwError> {
        self.servos.move_to(q)
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, HwError> {
        self.servos.read_joints()
    }

    fn relax(&mut self) -> Result<(), HwError> {
        self.servos.relax()
    }

    fn hold(&mut self) -> Result<(), HwError> {
        self.servos.hold()
    }
}

impl Gripper for SimArm {
    fn grip(&mut self, grip: Grip) -> Result<(), HwError> {
        let tool = self.arm.tool_pose().map_err(|e| HwError::Device {
            source: Box::new(e),
        })?;
        match grip {
            Grip::Closed => self.table.close(&tool),
            Grip::Open => self.table.open(&tool),
        }
        Ok(())
    }
}
