//! OpenServo boards on I²C (the Manus arm).
//!
//! 16-bit registers are big-endian. Reading: write the register address, then read. Writing: address then data.
//! Commands are single bytes written alone (PWM on 0x82, PWM off 0x83).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::mapping::{JointMap, TickScale};
use crate::{DriverError, I2cBus};

/// Registers and commands.
pub mod reg {
    /// Present position, 2 bytes.
    pub const POSITION: u8 = 0x08;
    /// Present velocity, 2 bytes.
    pub const VELOCITY: u8 = 0x0A;
    /// Seek (goal) position, 2 bytes.
    pub const SEEK_POSITION: u8 = 0x10;
    /// Seek velocity, 2 bytes.
    pub const SEEK_VELOCITY: u8 = 0x12;
    /// Command: motor PWM on.
    pub const PWM_ENABLE: u8 = 0x82;
    /// Command: motor PWM off.
    pub const PWM_DISABLE: u8 = 0x83;
}

/// The Manus per-servo table: `q = (ticks − center) · factor`, ticks limited to `min..=max`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ServoTable {
    /// Lowest allowed ticks.
    pub min_ticks: i32,
    /// Highest allowed ticks.
    pub max_ticks: i32,
    /// Ticks at joint zero.
    pub center_ticks: i32,
    /// Radians per tick (≈ 0.00094; negative for a reversed servo).
    pub factor_rad_per_tick: f64,
}

impl ServoTable {
    /// The equivalent [`JointMap`].
    pub fn to_joint_map(&self) -> Result<JointMap, DriverError> {
        let scale = TickScale {
            zero_ticks: f64::from(self.center_ticks),
            rad_per_tick: self.factor_rad_per_tick,
        };
        JointMap::from_scale(scale, self.min_ticks, self.max_ticks)
    }
}

/// OpenServo boards on one I²C bus, addressed by 7-bit address.
pub struct OpenServoBus<I: I2cBus> {
    i2c: I,
}

impl<I: I2cBus> OpenServoBus<I> {
    /// Servos on `i2c`.
    pub fn new(i2c: I) -> Self {
        Self { i2c }
    }

    /// The bus.
    pub fn i2c(&self) -> &I {
        &self.i2c
    }

    fn read_u16(&mut self, addr: u8, register: u8) -> Result<u16, DriverError> {
        let mut b = [0u8; 2];
        self.i2c.write_read(addr, &[register], &mut b)?;
        Ok(u16::from_be_bytes(b))
    }

    fn write_u16(&mut self, addr: u8, register: u8, v: u16) -> Result<(), DriverError> {
        let [hi, lo] = v.to_be_bytes();
        self.i2c.write(addr, &[register, hi, lo])
    }

    /// Present position.
    pub fn position_ticks(&mut self, addr: u8) -> Result<u16, DriverError> {
        self.read_u16(addr, reg::POSITION)
    }

    /// Present velocity (signed raw units).
    pub fn velocity_raw(&mut self, addr: u8) -> Result<i16, DriverError> {
        Ok(self.read_u16(addr, reg::VELOCITY)? as i16)
    }

    /// Seek position.
    pub fn seek_position_ticks(&mut self, addr: u8, ticks: u16) -> Result<(), DriverError> {
        self.write_u16(addr, reg::SEEK_POSITION, ticks)
    }

    /// Seek velocity (raw units).
    pub fn seek_velocity_raw(&mut self, addr: u8, v: u16) -> Result<(), DriverError> {
        self.write_u16(addr, reg::SEEK_VELOCITY, v)
    }

    /// Motor on or off.
    pub fn set_pwm(&mut self, addr: u8, on: bool) -> Result<(), DriverError> {
        self.i2c.write(
            addr,
            &[if on {
                reg::PWM_ENABLE
            } else {
                reg::PWM_DISABLE
            }],
        )
    }
}

/// An in-memory I²C bus of OpenServo boards (register files), for tests and demos. A seek moves the
/// position there at once while PWM is on. Records every transaction.
#[derive(Debug, Clone, Default)]
pub struct OpenServoEmulator {
    servos: BTreeMap<u8, ([u8; 256], bool)>,
    log: Vec<(u8, Vec<u8>)>,
}

impl OpenServoEmulator {
    /// Boards at `addrs`, position 0, PWM off.
    pub fn new(addrs: &[u8]) -> Self {
        Self {
            servos: addrs.iter().map(|&a| (a, ([0u8; 256], false))).collect(),
            log: Vec::new(),
        }
    }

    /// Set a board's present position.
    pub fn set_position_ticks(&mut self, addr: u8, ticks: u16) {
        if let Some((regs, _)) = self.servos.get_mut(&addr) {
            let [hi, lo] = ticks.to_be_bytes();
            regs[usize::from(reg::POSITION)] = hi;
            regs[usize::from(reg::POSITION) + 1] = lo;
        }
    }

    /// Whether a board's PWM is on.
    pub fn pwm_on(&self, addr: u8) -> Option<bool> {
        self.servos.get(&addr).map(|s| s.1)
    }

    /// Every write, as (address, bytes).
    pub fn log(&self) -> &[(u8, Vec<u8>)] {
        &self.log
    }
}

impl I2cBus for OpenServoEmulator {
    fn write(&mut self, addr: u8, bytes: &[u8]) -> Result<(), DriverError> {
        self.log.push((addr, bytes.to_vec()));
        let Some((regs, pwm)) = self.servos.get_mut(&addr) else {
            return Err(DriverError::Timeout {
                id: addr,
                expected: bytes.len(),
                got: 0,
            });
        };
        match bytes {
            [reg::PWM_ENABLE] => *pwm = true,
            [reg::PWM_DISABLE] => *pwm = false,
            [r, data @ ..] => {
                for (k, &b) in data.iter().enumerate() {
                    regs[(usize::from(*r) + k) & 0xFF] = b;
                }
                if *r == reg::SEEK_POSITION && data.len() == 2 && *pwm {
                    regs[usize::from(reg::POSITION)] = data[0];
                    regs[usize::from(reg::POSITION) + 1] = data[1];
                }
            }
            [] => {}
        }
        Ok(())
    }

    fn write_read(&mut self, addr: u8, bytes: &[u8], buf: &mut [u8]) -> Result<(), DriverError> {
        self.write(addr, bytes)?;
        let start = bytes.first().copied().unwrap_or(0);
        let Some((regs, _)) = self.servos.get(&addr) else {
            return Err(DriverError::Timeout {
                id: addr,
                expected: buf.len(),
                got: 0,
            });
        };
        for (k, b) in buf.iter_mut().enumerate() {
            *b = regs[(usize::from(start) + k) & 0xFF];
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn registers_are_big_endian_and_commands_single_bytes() {
        let mut bus = OpenServoBus::new(OpenServoEmulator::new(&[0x10]));
        bus.set_pwm(0x10, true).unwrap();
        bus.seek_position_ticks(0x10, 0x0123).unwrap();
        bus.seek_velocity_raw(0x10, 0x0456).unwrap();
        assert_eq!(bus.position_ticks(0x10).unwrap(), 0x0123);
        bus.set_pwm(0x10, false).unwrap();
        let log: Vec<_> = bus.i2c().log().iter().map(|(_, b)| b.clone()).collect();
        assert_eq!(
            log,
            vec![
                vec![0x82],
                vec![0x10, 0x01, 0x23],
                vec![0x12, 0x04, 0x56],
                vec![0x08],
                vec![0x83]
            ]
        );
        assert!(bus.position_ticks(0x11).is_err());
    }

    #[test]
    fn manus_table_maps_center_and_refuses_outside() {
        let t = ServoTable {
            min_ticks: 100,
            max_ticks: 900,
            center_ticks: 500,
            factor_rad_per_tick: -0.00094,
        };
        let m = t.to_joint_map().unwrap();
        assert_eq!(m.rad_from_ticks(500), 0.0);
        assert!((m.rad_from_ticks(600) - (-0.094)).abs() < 1e-12);
        assert_eq!(m.ticks_from_rad(0, -0.094).unwrap(), 600);
        assert!(m.ticks_from_rad(0, 1.0).is_err());
        let bad = ServoTable {
            factor_rad_per_tick: 0.0,
            ..t
        };
        assert!(bad.to_joint_map().is_err());
    }
}
