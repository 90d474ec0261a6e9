//! The gripper of an arm: open or closed. A separate trait, since calibration needs none; an arm
//! without one answers [`HwError::NoGripper`].

use crate::{Arm, HwError};

/// What the gripper is told to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grip {
    /// Fingers apart.
    Open,
    /// Fingers together (on the object, if any).
    Closed,
}

/// An arm's gripper.
pub trait Gripper {
    /// Opens or closes the gripper (returns once the command is sent).
    fn grip(&mut self, grip: Grip) -> Result<(), HwError>;
}

impl<G: Gripper + ?Sized> Gripper for Box<G> {
    fn grip(&mut self, grip: Grip) -> Result<(), HwError> {
        (**self).grip(grip)
    }
}

/// An arm with a gripper, as one object-safe trait.
pub trait GripperArm: Arm + Gripper {}

impl<T: Arm + Gripper + ?Sized> GripperArm for T {}
