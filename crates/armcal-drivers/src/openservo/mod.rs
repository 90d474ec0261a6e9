//! OpenServo boards on I²C (the Manus arm), driven as the Manus platform's own OpenServo library
//! (`manus-project/openservo`, `manus-project/manus-openservo`) drives them.
//!
//! The wire protocol (the library's `defines.h`, the firmware's `registers.h`):
//! - 16-bit registers are big-endian (high byte at the lower address). Reading: write the register
//!   address (bit 7 clear), then read; writing: the address, then the data.
//! - Commands are one byte with bit 7 set, written alone: PWM on `0x82`, off `0x83`, write-enable of
//!   the protected registers `0x84`, write-disable `0x85`, save the protected registers to EEPROM `0x86`.
//! - Positions are 12-bit ADC readings, 0…4095 (Manus's calibration keeps seek limits in 16…4080).
//! - `seek.min` / `seek.max` (0x2A / 0x2C) are protected registers: the firmware clamps every seek into
//!   them, so they are read at start and checked against the rig's tick ranges
//!   ([`crate::ServoArm::check_seek_limits`]), and written only when asked, as Manus writes them:
//!   write-enable, `seek.max`, `seek.min`, write-disable, save.
//!
//! Readings that steer a move or are recorded are the median of [`POSITION_SAMPLES`] back-to-back
//! samples (Manus keeps a rolling median of 20 at 30 Hz: one glitch must not move the start of a path,
//! the hold goal of a safe stop or a recorded joint). Sporadic I²C errors (a NACK: "apparently they
//! happen sometimes", Manus logs and goes on) are retried up to [`I2C_ATTEMPTS`] times before the
//! error stops the arm cleanly.

mod emulator;
mod manus_yaml;

use serde::{Deserialize, Serialize};

use crate::mapping::{JointMap, TickScale};
use crate::{DriverError, I2cBus};

pub use emulator::OpenServoEmulator;
pub use manus_yaml::servo_table_from_manus_yaml;

/// Register addresses (the Manus library's `defines.h`).
pub mod reg {
    /// Present position, 2 bytes (12-bit ADC).
    pub const POSITION: u8 = 0x08;
    /// Present velocity, 2 bytes.
    pub const VELOCITY: u8 = 0x0A;
    /// Seek (goal) position, 2 bytes.
    pub const SEEK_POSITION: u8 = 0x10;
    /// Seek velocity, 2 bytes.
    pub const SEEK_VELOCITY: u8 = 0x12;
    /// Lowest seek position the firmware allows, 2 bytes (protected).
    pub const MIN_SEEK: u8 = 0x2A;
    /// Highest seek position the firmware allows, 2 bytes (protected).
    pub const MAX_SEEK: u8 = 0x2C;
}

/// Commands: one byte, bit 7 set, written alone.
pub mod cmd {
    /// Motor PWM on.
    pub const PWM_ENABLE: u8 = 0x82;
    /// Motor PWM off.
    pub const PWM_DISABLE: u8 = 0x83;
    /// Allow writes to the protected registers (seek limits, PID, address).
    pub const WRITE_ENABLE: u8 = 0x84;
    /// Forbid writes to the protected registers again.
    pub const WRITE_DISABLE: u8 = 0x85;
    /// Save the protected registers to EEPROM.
    pub const REGISTERS_SAVE: u8 = 0x86;
}

/// Highest position: the boards' ADC is 12-bit.
pub const MAX_POSITION_TICKS: u16 = 4095;
/// Samples per robust reading: the median of five rejects up to two glitches, and five back-to-back
/// reads of one board take about 2.5 ms at 100 kHz.
pub const POSITION_SAMPLES: usize = 5;
/// Attempts per I²C transaction: a sporadic NACK is normal on the Manus bus, three in a row is a fault.
pub const I2C_ATTEMPTS: usize = 3;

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
    attempts: usize,
}

/// Whether another attempt at an I²C transaction can help (a NACK, a bus error), as opposed to a
/// request that cannot be encoded.
fn is_transient(e: &DriverError) -> bool {
    matches!(e, DriverError::Io { .. } | DriverError::Timeout { .. })
}

impl<I: I2cBus> OpenServoBus<I> {
    /// Servos on `i2c`, [`I2C_ATTEMPTS`] attempts per transaction.
    pub fn new(i2c: I) -> Self {
        Self {
            i2c,
            attempts: I2C_ATTEMPTS,
        }
    }

    /// Change the attempts per transaction (at least one).
    pub fn with_attempts(mut self, attempts: usize) -> Self {
        self.attempts = attempts.max(1);
        self
    }

    /// The bus.
    pub fn i2c(&self) -> &I {
        &self.i2c
    }

    /// The bus, mutably (e.g. to inject faults into an emulator).
    pub fn i2c_mut(&mut self) -> &mut I {
        &mut self.i2c
    }

    /// `f` on the bus, retried on transient errors; the last error names the board.
    fn retry<T>(
        &mut self,
        addr: u8,
        mut f: impl FnMut(&mut I) -> Result<T, DriverError>,
    ) -> Result<T, DriverError> {
        let mut last = None;
        for _ in 0..self.attempts {
            match f(&mut self.i2c) {
                Ok(v) => return Ok(v),
                Err(e) if is_transient(&e) => last = Some(e),
                Err(e) => return Err(e),
            }
        }
        Err(DriverError::RetriesExhausted {
            id: addr,
            attempts: self.attempts,
            last: Box::new(last.unwrap_or(DriverError::Timeout {
                id: addr,
                expected: 0,
                got: 0,
            })),
        })
    }

    fn read_bytes<const N: usize>(
        &mut self,
        addr: u8,
        register: u8,
    ) -> Result<[u8; N], DriverError> {
        self.retry(addr, |i2c| {
            let mut b = [0u8; N];
            i2c.write_read(addr, &[register], &mut b)?;
            Ok(b)
        })
    }

    fn write_u16(&mut self, addr: u8, register: u8, v: u16) -> Result<(), DriverError> {
        let [hi, lo] = v.to_be_bytes();
        self.retry(addr, |i2c| i2c.write(addr, &[register, hi, lo]))
    }

    /// Send a one-byte command.
    pub fn command(&mut self, addr: u8, command: u8) -> Result<(), DriverError> {
        self.retry(addr, |i2c| i2c.write(addr, &[command]))
    }

    /// One sample of the present position.
    pub fn position_ticks(&mut self, addr: u8) -> Result<u16, DriverError> {
        Ok(u16::from_be_bytes(self.read_bytes(addr, reg::POSITION)?))
    }

    /// The present position, robustly: the median of [`POSITION_SAMPLES`] samples read back to back.
    pub fn position_median_ticks(&mut self, addr: u8) -> Result<u16, DriverError> {
        let mut samples = [0u16; POSITION_SAMPLES];
        for s in &mut samples {
            *s = self.position_ticks(addr)?;
        }
        samples.sort_unstable();
        Ok(samples[POSITION_SAMPLES / 2])
    }

    /// Present velocity (signed raw units).
    pub fn velocity_raw(&mut self, addr: u8) -> Result<i16, DriverError> {
        Ok(i16::from_be_bytes(self.read_bytes(addr, reg::VELOCITY)?))
    }

    /// Seek position (0…[`MAX_POSITION_TICKS`]).
    pub fn seek_position_ticks(&mut self, addr: u8, ticks: u16) -> Result<(), DriverError> {
        if ticks > MAX_POSITION_TICKS {
            return Err(DriverError::Encode {
                reason: format!(
                    "servo {addr:#04x}: {ticks} ticks beyond the 12-bit range 0..={MAX_POSITION_TICKS}"
                ),
            });
        }
        self.write_u16(addr, reg::SEEK_POSITION, ticks)
    }

    /// Seek velocity (raw units).
    pub fn seek_velocity_raw(&mut self, addr: u8, v: u16) -> Result<(), DriverError> {
        self.write_u16(addr, reg::SEEK_VELOCITY, v)
    }

    /// The firmware's seek limits `(seek.min, seek.max)`, read in one transaction.
    pub fn seek_limits_ticks(&mut self, addr: u8) -> Result<(u16, u16), DriverError> {
        let [a, b, c, d] = self.read_bytes(addr, reg::MIN_SEEK)?;
        Ok((u16::from_be_bytes([a, b]), u16::from_be_bytes([c, d])))
    }

    /// Write the firmware's seek limits and save them to EEPROM, as Manus does: write-enable,
    /// `seek.max`, `seek.min`, write-disable, save.
    pub fn write_seek_limits_ticks(
        &mut self,
        addr: u8,
        min_ticks: u16,
        max_ticks: u16,
    ) -> Result<(), DriverError> {
        if !(min_ticks < max_ticks && max_ticks <= MAX_POSITION_TICKS) {
            return Err(DriverError::Encode {
                reason: format!(
                    "servo {addr:#04x}: seek limits [{min_ticks}, {max_ticks}] are empty or beyond 0..={MAX_POSITION_TICKS}"
                ),
            });
        }
        self.command(addr, cmd::WRITE_ENABLE)?;
        self.write_u16(addr, reg::MAX_SEEK, max_ticks)?;
        self.write_u16(addr, reg::MIN_SEEK, min_ticks)?;
        self.command(addr, cmd::WRITE_DISABLE)?;
        self.command(addr, cmd::REGISTERS_SAVE)
    }

    /// Motor on or off.
    pub fn set_pwm(&mut self, addr: u8, on: bool) -> Result<(), DriverError> {
        self.command(
            addr,
            if on {
                cmd::PWM_ENABLE
            } else {
                cmd::PWM_DISABLE
            },
        )
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The first servo of a published Manus table (`openservorobot.cpp`): address 0x11,
    /// 164…3920 ticks, centre 2264, factor 0.0009380807 rad/tick.
    const MANUS_Q1: ServoTable = ServoTable {
        min_ticks: 164,
        max_ticks: 3920,
        center_ticks: 2264,
        factor_rad_per_tick: 0.0009380807,
    };

    fn writes(bus: &OpenServoBus<OpenServoEmulator>) -> Vec<(u8, Vec<u8>)> {
        bus.i2c().log().to_vec()
    }

    #[test]
    fn a_seek_of_servo_0x11_to_2797_ticks_writes_the_manus_bytes() {
        let mut bus = OpenServoBus::new(OpenServoEmulator::new(&[0x11]));
        bus.seek_position_ticks(0x11, 2797).unwrap();
        assert_eq!(writes(&bus), vec![(0x11, vec![0x10, 0x0A, 0xED])]);
        // 12-bit: 4095 is the highest seek, 4096 is refused before anything is written.
        bus.seek_position_ticks(0x11, 4095).unwrap();
        assert_eq!(writes(&bus)[1], (0x11, vec![0x10, 0x0F, 0xFF]));
        assert!(bus.seek_position_ticks(0x11, 4096).is_err());
        assert_eq!(writes(&bus).len(), 2);
    }

    #[test]
    fn half_a_radian_is_2797_ticks_on_the_manus_table_and_back() {
        let m = MANUS_Q1.to_joint_map().unwrap();
        assert_eq!(m.ticks_from_rad(0, 0.5).unwrap(), 2797);
        assert!((m.rad_from_ticks(2797) - 0.5).abs() < 0.5 * 0.0009380807);
        assert_eq!(m.ticks_from_rad(0, 0.0).unwrap(), 2264);
        let (lo, hi) = m.range_rad();
        assert!(
            (lo + 1.97).abs() < 0.001 && (hi - 1.5535).abs() < 0.001,
            "{lo} {hi}"
        );
    }

    #[test]
    fn registers_are_big_endian_and_commands_single_bytes() {
        let mut emu = OpenServoEmulator::new(&[0x10]);
        emu.set_position_ticks(0x10, 0x0ABC);
        let mut bus = OpenServoBus::new(emu);
        assert_eq!(bus.position_ticks(0x10).unwrap(), 0x0ABC);
        bus.set_pwm(0x10, true).unwrap();
        bus.seek_velocity_raw(0x10, 0x0456).unwrap();
        bus.set_pwm(0x10, false).unwrap();
        assert_eq!(
            writes(&bus),
            vec![
                (0x10, vec![0x08]),
                (0x10, vec![0x82]),
                (0x10, vec![0x12, 0x04, 0x56]),
                (0x10, vec![0x83])
            ]
        );
        assert!(bus.position_ticks(0x11).is_err());
    }

    #[test]
    fn seek_limits_are_read_in_one_transaction_and_written_as_manus_writes_them() {
        let mut bus = OpenServoBus::new(OpenServoEmulator::new(&[0x11]));
        bus.write_seek_limits_ticks(0x11, 164, 3920).unwrap();
        assert_eq!(
            writes(&bus),
            vec![
                (0x11, vec![0x84]),
                (0x11, vec![0x2C, 0x0F, 0x50]),
                (0x11, vec![0x2A, 0x00, 0xA4]),
                (0x11, vec![0x85]),
                (0x11, vec![0x86]),
            ]
        );
        assert_eq!(bus.i2c().saves(0x11), Some(1));
        assert_eq!(bus.seek_limits_ticks(0x11).unwrap(), (164, 3920));
        assert_eq!(writes(&bus).last(), Some(&(0x11, vec![0x2A])));
        assert!(bus.write_seek_limits_ticks(0x11, 100, 4096).is_err());
    }

    #[test]
    fn the_median_reading_ignores_two_glitches_of_five() {
        let mut emu = OpenServoEmulator::new(&[0x10]);
        emu.set_position_ticks(0x10, 2000);
        emu.glitch_next_readings(0x10, &[4095, 0]);
        let mut bus = OpenServoBus::new(emu);
        assert_eq!(bus.position_median_ticks(0x10).unwrap(), 2000);
        let reads = writes(&bus).iter().filter(|(_, b)| b == &[0x08]).count();
        assert_eq!(reads, POSITION_SAMPLES);
    }

    #[test]
    fn sporadic_nacks_are_retried_and_persistent_ones_stop_with_the_board_named() {
        let mut emu = OpenServoEmulator::new(&[0x12]);
        emu.set_position_ticks(0x12, 1234);
        emu.nack_next(2);
        let mut bus = OpenServoBus::new(emu);
        assert_eq!(bus.position_ticks(0x12).unwrap(), 1234);
        bus.i2c_mut().nack_next(I2C_ATTEMPTS);
        match bus.seek_position_ticks(0x12, 1500) {
            Err(DriverError::RetriesExhausted {
                id: 0x12, attempts, ..
            }) => {
                assert_eq!(attempts, I2C_ATTEMPTS);
            }
            other => unreachable!("{other:?}"),
        }
        // An unencodable request is not retried.
        assert!(matches!(
            bus.seek_position_ticks(0x12, 5000),
            Err(DriverError::Encode { .. })
        ));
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
