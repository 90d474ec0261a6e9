//! [`ServoArm`]: an [`armcal_hw::Arm`] over any servo bus and a joint mapping.

use armcal_hw::{Arm, HwError};

use crate::bus::{Framing, SerialBus};
use crate::dynamixel::DynamixelBus;
use crate::feetech::{Family, FeetechBus};
use crate::openservo::OpenServoBus;
use crate::{ArmMapping, DriverError, I2cBus, LinuxI2c, SerialTransport, Transport};

/// What [`ServoArm`] needs from a bus: positions in ticks, torque on and off, the servos' own limits.
pub trait ServoBus {
    /// Command goal positions.
    fn write_goals_ticks(&mut self, goals: &[(u8, i32)]) -> Result<(), DriverError>;
    /// Read present positions, in the order of `ids`.
    fn read_positions_ticks(&mut self, ids: &[u8]) -> Result<Vec<i32>, DriverError>;
    /// Switch torque on or off.
    fn set_torque(&mut self, ids: &[u8], on: bool) -> Result<(), DriverError>;
    /// Cap the servo's own speed (a second safety layer under [`armcal_hw::Limited`]'s step splitting).
    /// Never writes the register value that means "unlimited"; [`DriverError::Unsupported`] where
    /// the servo has no such register.
    fn set_max_speed(&mut self, id: u8, ticks_per_sec: f64) -> Result<(), DriverError>;
    /// Cap the servo's own acceleration, likewise.
    fn set_max_acceleration(&mut self, id: u8, ticks_per_sec2: f64) -> Result<(), DriverError>;
}

/// Every serial bus (Feetech, Dynamixel) through its control table.
impl<T: Transport, F: Framing> ServoBus for SerialBus<T, F> {
    fn write_goals_ticks(&mut self, goals: &[(u8, i32)]) -> Result<(), DriverError> {
        self.sync_write_goal_positions_ticks(goals)
    }
    fn read_positions_ticks(&mut self, ids: &[u8]) -> Result<Vec<i32>, DriverError> {
        self.present_positions_ticks(ids)
    }
    fn set_torque(&mut self, ids: &[u8], on: bool) -> Result<(), DriverError> {
        ids.iter()
            .try_for_each(|&id| SerialBus::set_torque(self, id, on))
    }
    fn set_max_speed(&mut self, id: u8, ticks_per_sec: f64) -> Result<(), DriverError> {
        self.limit_speed(id, ticks_per_sec)
    }
    fn set_max_acceleration(&mut self, id: u8, ticks_per_sec2: f64) -> Result<(), DriverError> {
        self.limit_acceleration(id, ticks_per_sec2)
    }
}

/// OpenServo boards: every reading is the median of several samples (it steers the next move, the
/// hold goal of a safe stop, or is recorded).
impl<I: I2cBus> ServoBus for OpenServoBus<I> {
    fn write_goals_ticks(&mut self, goals: &[(u8, i32)]) -> Result<(), DriverError> {
        for &(addr, t) in goals {
            let ticks = u16::try_from(t).map_err(|_| DriverError::Encode {
                reason: format!("servo {addr:#04x}: {t} ticks beyond the 12-bit range"),
            })?;
            self.seek_position_ticks(addr, ticks)?;
        }
        Ok(())
    }
    fn read_positions_ticks(&mut self, ids: &[u8]) -> Result<Vec<i32>, DriverError> {
        ids.iter()
            .map(|&a| self.position_median_ticks(a).map(i32::from))
            .collect()
    }
    fn set_torque(&mut self, ids: &[u8], on: bool) -> Result<(), DriverError> {
        ids.iter().try_for_each(|&a| self.set_pwm(a, on))
    }
    fn set_max_speed(&mut self, _id: u8, _ticks_per_sec: f64) -> Result<(), DriverError> {
        Err(DriverError::Unsupported {
            what: "speed limit on OpenServo (seek velocity unit not known here)".into(),
        })
    }
    fn set_max_acceleration(&mut self, _id: u8, _ticks_per_sec2: f64) -> Result<(), DriverError> {
        Err(DriverError::Unsupported {
            what: "acceleration limit on OpenServo (no such register)".into(),
        })
    }
}

/// A real arm: servos on a bus, joint values through an [`ArmMapping`]. Refuses any target whose ticks fall
/// outside a joint's tick range. Wrap it in [`armcal_hw::Limited`] for the joint-limit, table and speed checks.
pub struct ServoArm<B: ServoBus> {
    bus: B,
    mapping: ArmMapping,
    ids: Vec<u8>,
    torque_on: bool,
    gripper: Option<GripperServo>,
}

/// A gripper driven by one more servo on the bus: two tick positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperServo {
    /// Bus id (not one of the joints').
    pub id: u8,
    /// Ticks with the fingers open.
    pub open_ticks: i32,
    /// Ticks with the fingers closed on a 20 mm cube (the servo stalls on it; pick a value just past).
    pub closed_ticks: i32,
}

impl<B: ServoBus> ServoArm<B> {
    /// An arm over `bus`; the torque state is unknown until the first command.
    pub fn new(bus: B, mapping: ArmMapping) -> Result<Self, DriverError> {
        mapping.validate()?;
        let ids = mapping.ids();
        Ok(Self {
            bus,
            mapping,
            ids,
            torque_on: false,
            gripper: None,
        })
    }

    /// The arm with a gripper servo (its id must not be a joint's).
    pub fn with_gripper(mut self, gripper: GripperServo) -> Result<Self, DriverError> {
        if self.ids.contains(&gripper.id) {
            return Err(DriverError::Mapping {
                reason: format!("gripper servo id {} is also a joint's", gripper.id),
            });
        }
        self.gripper = Some(gripper);
        Ok(self)
    }

    /// The joint mapping.
    pub fn mapping(&self) -> &ArmMapping {
        &self.mapping
    }

    /// Replace the joint mapping (e.g. after a calibration: [`ArmMapping::corrected`]); the ids must not change.
    pub fn set_mapping(&mut self, mapping: ArmMapping) -> Result<(), DriverError> {
        mapping.validate()?;
        if mapping.ids() != self.ids {
            return Err(DriverError::Mapping {
                reason: "new mapping names other servos".into(),
            });
        }
        self.mapping = mapping;
        Ok(())
    }

    /// The bus.
    pub fn bus(&self) -> &B {
        &self.bus
    }

    /// The bus, mutably (servo set-up such as speed registers).
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.bus
    }

    /// Cap each servo's own speed at the joint's top speed (rad/s), e.g. from [`armcal_hw::JointLimits`].
    pub fn limit_speeds(&mut self, max_speed_rad_s: &[f64]) -> Result<(), DriverError> {
        self.each_joint(max_speed_rad_s, |bus, id, ticks| {
            bus.set_max_speed(id, ticks)
        })
    }

    /// Cap each servo's own acceleration at the joint's top acceleration (rad/s²).
    pub fn limit_accelerations(&mut self, max_accel_rad_s2: &[f64]) -> Result<(), DriverError> {
        self.each_joint(max_accel_rad_s2, |bus, id, ticks| {
            bus.set_max_acceleration(id, ticks)
        })
    }

    /// `write(bus, id, v · ticks_per_rad)` for each joint's value `v` (rad/s or rad/s²).
    fn each_joint(
        &mut self,
        per_joint: &[f64],
        mut write: impl FnMut(&mut B, u8, f64) -> Result<(), DriverError>,
    ) -> Result<(), DriverError> {
        if per_joint.len() != self.ids.len() {
            return Err(DriverError::WrongJointCount {
                expected: self.ids.len(),
                got: per_joint.len(),
            });
        }
        for (j, &v) in self.mapping.joints.iter().zip(per_joint) {
            write(&mut self.bus, j.id, v * j.map.ticks_per_rad)?;
        }
        Ok(())
    }

    fn goals(&self, q: &[f64]) -> Result<Vec<(u8, i32)>, DriverError> {
        if q.len() != self.ids.len() {
            return Err(DriverError::WrongJointCount {
                expected: self.ids.len(),
                got: q.len(),
            });
        }
        self.mapping
            .joints
            .iter()
            .zip(q)
            .enumerate()
            .map(|(i, (j, &v))| Ok((j.id, j.map.ticks_from_rad(i, v)?)))
            .collect()
    }
}

impl ServoArm<FeetechBus<SerialTransport>> {
    /// Feetech servos (SO-100/SO-101: `Family::Sts`, 1 000 000 baud) on a serial port.
    pub fn open_feetech(
        path: &str,
        baud: u32,
        family: Family,
        mapping: ArmMapping,
    ) -> Result<Self, DriverError> {
        Self::new(
            FeetechBus::new(SerialTransport::open(path, baud)?, family),
            mapping,
        )
    }
}

impl ServoArm<DynamixelBus<SerialTransport>> {
    /// Dynamixel 2.0 servos (OpenManipulator-X: 1 000 000 baud) on a serial port.
    pub fn open_dynamixel(path: &str, baud: u32, mapping: ArmMapping) -> Result<Self, DriverError> {
        Self::new(
            DynamixelBus::new(SerialTransport::open(path, baud)?),
            mapping,
        )
    }
}

impl ServoArm<OpenServoBus<LinuxI2c>> {
    /// OpenServo boards (the Manus arm) on a Linux I²C bus such as `/dev/i2c-1`; ids are the I²C addresses.
    pub fn open_openservo(i2c_path: &str, mapping: ArmMapping) -> Result<Self, DriverError> {
        Self::new(OpenServoBus::new(LinuxI2c::open(i2c_path)?), mapping)
    }
}

impl<I: I2cBus> ServoArm<OpenServoBus<I>> {
    /// Read every board's `seek.min`/`seek.max` (the firmware clamps every seek into them) and check
    /// them against the mapping's tick ranges. A board that differs is an error naming both ranges,
    /// unless `write` is set: then the mapping's range is written (write-enable, limits, write-disable,
    /// save to EEPROM, as Manus does) and read back.
    pub fn check_seek_limits(&mut self, write: bool) -> Result<(), DriverError> {
        for (i, j) in self.mapping.joints.iter().enumerate() {
            let want = (j.map.min_ticks, j.map.max_ticks);
            let (lo, hi) = self.bus.seek_limits_ticks(j.id)?;
            let got = (i32::from(lo), i32::from(hi));
            if got == want {
                continue;
            }
            let (Ok(min), Ok(max)) = (u16::try_from(want.0), u16::try_from(want.1)) else {
                return Err(DriverError::SeekLimits {
                    joint: i,
                    id: j.id,
                    servo: got,
                    rig: want,
                });
            };
            if !write {
                return Err(DriverError::SeekLimits {
                    joint: i,
                    id: j.id,
                    servo: got,
                    rig: want,
                });
            }
            self.bus.write_seek_limits_ticks(j.id, min, max)?;
            let (lo, hi) = self.bus.seek_limits_ticks(j.id)?;
            if (i32::from(lo), i32::from(hi)) != want {
                return Err(DriverError::SeekLimits {
                    joint: i,
                    id: j.id,
                    servo: (i32::from(lo), i32::from(hi)),
                    rig: want,
                });
            }
        }
        Ok(())
    }
}

impl<B: ServoBus> armcal_hw::Gripper for ServoArm<B> {
    fn grip(&mut self, grip: armcal_hw::Grip) -> Result<(), HwError> {
        let g = self.gripper.ok_or(HwError::NoGripper)?;
        let ticks = match grip {
            armcal_hw::Grip::Open => g.open_ticks,
            armcal_hw::Grip::Closed => g.closed_ticks,
        };
        self.bus.write_goals_ticks(&[(g.id, ticks)])?;
        self.bus.set_torque(&[g.id], true)?;
        Ok(())
    }
}

impl<B: ServoBus> Arm for ServoArm<B> {
    fn n_joints(&self) -> usize {
        self.ids.len()
    }

    /// Each servo's tick range through its joint mapping: [`armcal_hw::Limited`] refuses targets
    /// outside it before any step is sent.
    fn joint_ranges(&self) -> Option<Vec<(f64, f64)>> {
        Some(
            self.mapping
                .joints
                .iter()
                .map(|j| j.map.range_rad())
                .collect(),
        )
    }

    fn move_to(&mut self, q: &[f64]) -> Result<(), HwError> {
        let goals = self.goals(q)?;
        if !self.torque_on {
            // Goal first, then torque: the servo must not jump to a stale goal.
            self.bus.write_goals_ticks(&goals)?;
            self.bus.set_torque(&self.ids, true)?;
            self.torque_on = true;
        }
        self.bus.write_goals_ticks(&goals)?;
        Ok(())
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, HwError> {
        let ticks = self.bus.read_positions_ticks(&self.ids)?;
        Ok(self
            .mapping
            .joints
            .iter()
            .zip(ticks)
            .map(|(j, t)| j.map.rad_from_ticks(t))
            .collect())
    }

    fn relax(&mut self) -> Result<(), HwError> {
        self.torque_on = false;
        self.bus.set_torque(&self.ids, false)?;
        Ok(())
    }

    /// Sets the goal to the present position, then switches the torque on (ticks outside the
    /// mapping's range are held as read: holding must not be refused).
    fn hold(&mut self) -> Result<(), HwError> {
        let ticks = self.bus.read_positions_ticks(&self.ids)?;
        let goals: Vec<_> = self.ids.iter().copied().zip(ticks).collect();
        self.bus.write_goals_ticks(&goals)?;
        self.bus.set_torque(&self.ids, true)?;
        self.torque_on = true;
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::ServoJoint;
    use crate::openservo::{OpenServoEmulator, ServoTable};

    fn manus() -> ServoArm<OpenServoBus<OpenServoEmulator>> {
        let t = ServoTable {
            min_ticks: 100,
            max_ticks: 900,
            center_ticks: 500,
            factor_rad_per_tick: 0.00094,
        };
        let joints = [0x10, 0x11]
            .iter()
            .map(|&id| ServoJoint {
                id,
                map: t.to_joint_map().unwrap(),
            })
            .collect();
        let mut emu = OpenServoEmulator::new(&[0x10, 0x11]);
        emu.set_position_ticks(0x10, 500);
        emu.set_position_ticks(0x11, 400);
        ServoArm::new(OpenServoBus::new(emu), ArmMapping { joints }).unwrap()
    }

    #[test]
    fn openservo_arm_moves_reads_relaxes() {
        let mut arm = manus();
        let q = arm.read_joints().unwrap();
        assert!((q[1] - (-0.094)).abs() < 1e-12);
        arm.move_to(&[0.094, 0.0]).unwrap();
        assert_eq!(arm.bus().i2c().pwm_on(0x10), Some(true));
        let q = arm.read_joints().unwrap();
        assert!((q[0] - 0.094).abs() < 1e-12 && q[1].abs() < 1e-12);
        arm.relax().unwrap();
        assert_eq!(arm.bus().i2c().pwm_on(0x11), Some(false));
    }

    #[test]
    fn refuses_targets_outside_the_tick_range_without_writing() {
        let mut arm = manus();
        let before = arm.bus().i2c().log().len();
        assert!(arm.move_to(&[0.0, 1.0]).is_err());
        assert!(arm.move_to(&[0.0]).is_err());
        assert_eq!(arm.bus().i2c().log().len(), before);
    }

    #[test]
    fn set_mapping_refuses_other_ids() {
        let mut arm = manus();
        let mut m = arm.mapping().clone();
        m.joints[0].id = 0x20;
        assert!(arm.set_mapping(m).is_err());
        let c = arm.mapping().corrected(&[0.01, 0.0], &[1.0, 1.02]).unwrap();
        assert!(arm.set_mapping(c).is_ok());
    }
}
