//! In-memory fakes: an arm that records commands and fails on demand, a camera of queued frames,
//! and a toy body model.

use std::collections::VecDeque;

use nalgebra::Point3;

use crate::{Arm, BodyModel, Camera, Frame, HwError};

/// A command that reached a [`FakeArm`].
#[derive(Debug, Clone, PartialEq)]
pub enum ArmCommand {
    /// `move_to` with this target.
    MoveTo(Vec<f64>),
    /// `relax`.
    Relax,
    /// `hold`.
    Hold,
    /// `grip`.
    Grip(crate::Grip),
}

/// The fake arm has a gripper that records its commands.
impl crate::Gripper for FakeArm {
    fn grip(&mut self, grip: crate::Grip) -> Result<(), HwError> {
        self.commands.push(ArmCommand::Grip(grip));
        Ok(())
    }
}

/// An arm that moves instantly to every target, records every command, and can fail on a chosen call.
#[derive(Debug, Clone)]
pub struct FakeArm {
    q: Vec<f64>,
    torque_on: bool,
    commands: Vec<ArmCommand>,
    moves: usize,
    reads: usize,
    fail_move_on: Option<usize>,
    fail_read_on: Option<usize>,
    fail_hold: bool,
    ranges: Option<Vec<(f64, f64)>>,
}

impl FakeArm {
    /// An arm at joint values `q`, motors on.
    pub fn new(q: Vec<f64>) -> Self {
        Self {
            q,
            torque_on: true,
            commands: Vec::new(),
            moves: 0,
            reads: 0,
            fail_move_on: None,
            fail_read_on: None,
            fail_hold: false,
            ranges: None,
        }
    }

    /// The arm reports these joint ranges ([`Arm::joint_ranges`]), as a servo arm reports its tick
    /// ranges; it does not enforce them itself.
    pub fn with_joint_ranges(mut self, ranges: Vec<(f64, f64)>) -> Self {
        self.ranges = Some(ranges);
        self
    }

    /// Make the `n`-th call (0-based, counted from the start) of `move_to` fail.
    pub fn fail_move_on_call(&mut self, n: usize) {
        self.fail_move_on = Some(n);
    }

    /// Make the `n`-th call (0-based) of `read_joints` fail.
    pub fn fail_read_on_call(&mut self, n: usize) {
        self.fail_read_on = Some(n);
    }

    /// Make every `hold` fail.
    pub fn fail_every_hold(&mut self) {
        self.fail_hold = true;
    }

    /// Every command received, in order (failed calls are not recorded).
    pub fn commands(&self) -> &[ArmCommand] {
        &self.commands
    }

    /// The targets of all `move_to` calls received, in order.
    pub fn move_targets(&self) -> Vec<&[f64]> {
        self.commands
            .iter()
            .filter_map(|c| match c {
                ArmCommand::MoveTo(q) => Some(q.as_slice()),
                _ => None,
            })
            .collect()
    }

    /// The present joint values.
    pub fn position(&self) -> &[f64] {
        &self.q
    }

    /// Whether the motors are on.
    pub fn torque_on(&self) -> bool {
        self.torque_on
    }
}

/// Counts one call of `operation`; the call numbered `fail_on` (0-based) fails.
fn count_call(
    calls: &mut usize,
    fail_on: Option<usize>,
    operation: &'static str,
) -> Result<(), HwError> {
    let call = *calls;
    *calls += 1;
    if fail_on == Some(call) {
        return Err(HwError::Injected { operation, call });
    }
    Ok(())
}

impl Arm for FakeArm {
    fn n_joints(&self) -> usize {
        self.q.len()
    }

    fn joint_ranges(&self) -> Option<Vec<(f64, f64)>> {
        self.ranges.clone()
    }

    fn move_to(&mut self, q: &[f64]) -> Result<(), HwError> {
        count_call(&mut self.moves, self.fail_move_on, "move_to")?;
        if q.len() != self.q.len() {
            return Err(HwError::WrongJointCount {
                expected: self.q.len(),
                got: q.len(),
            });
        }
        self.commands.push(ArmCommand::MoveTo(q.to_vec()));
        self.q = q.to_vec();
        self.torque_on = true;
        Ok(())
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, HwError> {
        count_call(&mut self.reads, self.fail_read_on, "read_joints")?;
        Ok(self.q.clone())
    }

    fn relax(&mut self) -> Result<(), HwError> {
        self.commands.push(ArmCommand::Relax);
        self.torque_on = false;
        Ok(())
    }

    fn hold(&mut self) -> Result<(), HwError> {
        if self.fail_hold {
            return Err(HwError::Injected {
                operation: "hold",
                call: 0,
            });
        }
        self.commands.push(ArmCommand::Hold);
        self.torque_on = true;
        Ok(())
    }
}

/// A camera that returns queued frames, then [`HwError::NoFrame`].
#[derive(Debug, Clone, Default)]
pub struct FakeCamera {
    frames: VecDeque<Frame>,
}

impl FakeCamera {
    /// A camera that will return `frames` in order.
    pub fn new(frames: impl IntoIterator<Item = Frame>) -> Self {
        Self {
            frames: frames.into_iter().collect(),
        }
    }

    /// Queue one more frame.
    pub fn push(&mut self, frame: Frame) {
        self.frames.push_back(frame);
    }

    /// Frames still queued.
    pub fn remaining(&self) -> usize {
        self.frames.len()
    }
}

impl Camera for FakeCamera {
    fn grab(&mut self) -> Result<Frame, HwError> {
        self.frames.pop_front().ok_or(HwError::NoFrame)
    }
}

/// A toy three-joint body: base yaw `q0` about z, then shoulder pitch `q1` and elbow pitch `q2`
/// (0 = horizontal, positive = up). Points: elbow and tool tip (the shoulder is fixed to the base).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FakeBody {
    /// Height of the shoulder above the base origin (m).
    pub shoulder_height_m: f64,
    /// Shoulder to elbow (m).
    pub upper_arm_m: f64,
    /// Elbow to tool tip (m).
    pub forearm_m: f64,
}

impl BodyModel for FakeBody {
    fn body_points(&self, q: &[f64]) -> Result<Vec<Point3<f64>>, HwError> {
        let [yaw, pitch1, pitch2] = q else {
            return Err(HwError::WrongJointCount {
                expected: 3,
                got: q.len(),
            });
        };
        let (s0, c0) = yaw.sin_cos();
        let r1 = self.upper_arm_m * pitch1.cos();
        let z1 = self.shoulder_height_m + self.upper_arm_m * pitch1.sin();
        let r2 = r1 + self.forearm_m * (pitch1 + pitch2).cos();
        let z2 = z1 + self.forearm_m * (pitch1 + pitch2).sin();
        Ok(vec![
            Point3::new(r1 * c0, r1 * s0, z1),
            Point3::new(r2 * c0, r2 * s0, z2),
        ])
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn fake_arm_records_and_fails_on_the_chosen_call() {
        let mut arm = FakeArm::new(vec![0.0, 0.0]);
        arm.fail_move_on_call(1);
        assert!(arm.move_to(&[0.1, 0.2]).is_ok());
        assert!(matches!(
            arm.move_to(&[0.3, 0.2]),
            Err(HwError::Injected { call: 1, .. })
        ));
        assert!(arm.move_to(&[0.5, 0.2]).is_ok());
        arm.relax().unwrap();
        assert_eq!(arm.move_targets(), vec![&[0.1, 0.2][..], &[0.5, 0.2][..]]);
        assert_eq!(arm.commands().last(), Some(&ArmCommand::Relax));
        assert!(!arm.torque_on());
    }

    #[test]
    fn fake_camera_returns_frames_then_no_frame() {
        let f = Frame::new(1, 1, vec![9, 8, 7], 1.0).unwrap();
        let mut cam = FakeCamera::new([f.clone()]);
        assert_eq!(cam.grab().unwrap(), f);
        assert!(matches!(cam.grab(), Err(HwError::NoFrame)));
    }

    #[test]
    fn fake_body_straight_up_and_level() {
        let b = FakeBody {
            shoulder_height_m: 0.1,
            upper_arm_m: 0.2,
            forearm_m: 0.3,
        };
        let up = b
            .body_points(&[0.0, std::f64::consts::FRAC_PI_2, 0.0])
            .unwrap();
        assert!((up[1].z - 0.6).abs() < 1e-12 && up[1].x.abs() < 1e-12);
        let level = b
            .body_points(&[std::f64::consts::FRAC_PI_2, 0.0, 0.0])
            .unwrap();
        assert!((level[1].y - 0.5).abs() < 1e-12 && (level[1].z - 0.1).abs() < 1e-12);
    }
}
