//! An in-memory I²C bus of OpenServo boards that behaves as the firmware does where armcal relies on
//! it: read-only, read/write and write-protected register ranges, the write-enable and save commands,
//! seeks clamped into `seek.min`…`seek.max`, 12-bit positions, and injected faults (NACKs, glitched
//! readings). For tests and demos.

use std::collections::{BTreeMap, VecDeque};

use super::{MAX_POSITION_TICKS, cmd, reg};
use crate::{DriverError, I2cBus};

/// Registers up to this address are read-only (status: position, velocity, power, PWM).
const MAX_READ_ONLY_REGISTER: usize = 0x0F;
/// Registers up to this address are read/write (seek, seek velocity, voltage, curve).
const MAX_READ_WRITE_REGISTER: usize = 0x1F;
/// Registers up to this address are write-protected (address, PID, seek limits, …).
const MAX_WRITE_PROTECT_REGISTER: usize = 0x35;

#[derive(Debug, Clone)]
struct Board {
    regs: [u8; 256],
    pwm: bool,
    write_enabled: bool,
    saves: usize,
    glitches: VecDeque<u16>,
}

impl Board {
    fn new() -> Self {
        let mut b = Self {
            regs: [0u8; 256],
            pwm: false,
            write_enabled: false,
            saves: 0,
            glitches: VecDeque::new(),
        };
        b.set_u16(reg::MAX_SEEK, MAX_POSITION_TICKS);
        b
    }

    fn u16_at(&self, register: u8) -> u16 {
        let r = usize::from(register);
        u16::from_be_bytes([self.regs[r], self.regs[r + 1]])
    }

    fn set_u16(&mut self, register: u8, v: u16) {
        let r = usize::from(register);
        let [hi, lo] = v.to_be_bytes();
        self.regs[r] = hi;
        self.regs[r + 1] = lo;
    }

    /// With the motor on, the servo goes to its seek, clamped into the seek limits and 12 bits.
    fn follow_seek(&mut self) {
        if self.pwm {
            let (lo, hi) = (self.u16_at(reg::MIN_SEEK), self.u16_at(reg::MAX_SEEK));
            let goal = self
                .u16_at(reg::SEEK_POSITION)
                .clamp(lo, hi.max(lo))
                .min(MAX_POSITION_TICKS);
            self.set_u16(reg::POSITION, goal);
        }
    }

    fn write(&mut self, bytes: &[u8]) {
        match bytes {
            [c, ..] if *c >= 0x80 => match *c {
                cmd::PWM_ENABLE => {
                    self.pwm = true;
                    self.follow_seek();
                }
                cmd::PWM_DISABLE => self.pwm = false,
                cmd::WRITE_ENABLE => self.write_enabled = true,
                cmd::WRITE_DISABLE => self.write_enabled = false,
                cmd::REGISTERS_SAVE => self.saves += 1,
                _ => {}
            },
            [r, data @ ..] => {
                let start = usize::from(*r & 0x7F);
                for (k, &b) in data.iter().enumerate() {
                    let a = start + k;
                    let writable = a > MAX_READ_ONLY_REGISTER
                        && (a <= MAX_READ_WRITE_REGISTER
                            || (self.write_enabled && a <= MAX_WRITE_PROTECT_REGISTER));
                    if writable {
                        self.regs[a] = b;
                    }
                }
                if start <= usize::from(reg::SEEK_POSITION) + 1 && start + data.len() > 0x10 {
                    self.follow_seek();
                }
            }
            [] => {}
        }
    }
}

/// The emulated bus. Records every transaction's written bytes.
#[derive(Debug, Clone, Default)]
pub struct OpenServoEmulator {
    boards: BTreeMap<u8, Board>,
    log: Vec<(u8, Vec<u8>)>,
    nacks: usize,
    nack_period: Option<usize>,
    transactions: usize,
    nacked: usize,
}

impl OpenServoEmulator {
    /// Boards at `addrs`: position 0, PWM off, seek limits 0…4095.
    pub fn new(addrs: &[u8]) -> Self {
        Self {
            boards: addrs.iter().map(|&a| (a, Board::new())).collect(),
            log: Vec::new(),
            nacks: 0,
            nack_period: None,
            transactions: 0,
            nacked: 0,
        }
    }

    /// Set a board's present position (at most 4095: the ADC is 12-bit).
    pub fn set_position_ticks(&mut self, addr: u8, ticks: u16) {
        if let Some(b) = self.boards.get_mut(&addr) {
            b.set_u16(reg::POSITION, ticks.min(MAX_POSITION_TICKS));
        }
    }

    /// Set a board's seek limits as they sit in its EEPROM.
    pub fn set_seek_limits_ticks(&mut self, addr: u8, min_ticks: u16, max_ticks: u16) {
        if let Some(b) = self.boards.get_mut(&addr) {
            b.set_u16(reg::MIN_SEEK, min_ticks);
            b.set_u16(reg::MAX_SEEK, max_ticks);
        }
    }

    /// A board's present position.
    pub fn position_ticks(&self, addr: u8) -> Option<u16> {
        self.boards.get(&addr).map(|b| b.u16_at(reg::POSITION))
    }

    /// A board's seek register.
    pub fn seek_ticks(&self, addr: u8) -> Option<u16> {
        self.boards.get(&addr).map(|b| b.u16_at(reg::SEEK_POSITION))
    }

    /// The next position readings of a board give these values instead (one each).
    pub fn glitch_next_readings(&mut self, addr: u8, values: &[u16]) {
        if let Some(b) = self.boards.get_mut(&addr) {
            b.glitches.extend(values);
        }
    }

    /// The next `n` transactions, to any board, are not acknowledged.
    pub fn nack_next(&mut self, n: usize) {
        self.nacks = n;
    }

    /// Sporadic faults: every `period`-th transaction (counted from now) is not acknowledged.
    pub fn nack_every(&mut self, period: usize) {
        self.nack_period = Some(period.max(2));
        self.transactions = 0;
    }

    /// Transactions not acknowledged so far (injected).
    pub fn nacked(&self) -> usize {
        self.nacked
    }

    /// Whether a board's PWM is on.
    pub fn pwm_on(&self, addr: u8) -> Option<bool> {
        self.boards.get(&addr).map(|b| b.pwm)
    }

    /// How often a board was told to save its registers to EEPROM.
    pub fn saves(&self, addr: u8) -> Option<usize> {
        self.boards.get(&addr).map(|b| b.saves)
    }

    /// Every acknowledged transaction's written bytes, as (address, bytes).
    pub fn log(&self) -> &[(u8, Vec<u8>)] {
        &self.log
    }

    /// The board at `addr`, or a NACK (as the kernel reports a missing or busy slave).
    fn board(&mut self, addr: u8) -> Result<&mut Board, DriverError> {
        let nack = || DriverError::Io {
            context: format!("I2C address {addr:#04x}: no acknowledge (emulated)"),
            source: std::io::Error::other("NACK"),
        };
        self.transactions += 1;
        let sporadic = self
            .nack_period
            .is_some_and(|p| self.transactions.is_multiple_of(p));
        if self.nacks > 0 || sporadic {
            self.nacks = self.nacks.saturating_sub(1);
            self.nacked += 1;
            return Err(nack());
        }
        self.boards.get_mut(&addr).ok_or_else(nack)
    }
}

impl I2cBus for OpenServoEmulator {
    fn write(&mut self, addr: u8, bytes: &[u8]) -> Result<(), DriverError> {
        self.board(addr)?.write(bytes);
        self.log.push((addr, bytes.to_vec()));
        Ok(())
    }

    fn write_read(&mut self, addr: u8, bytes: &[u8], buf: &mut [u8]) -> Result<(), DriverError> {
        let board = self.board(addr)?;
        board.write(bytes);
        let start = usize::from(bytes.first().copied().unwrap_or(0) & 0x7F);
        for (k, b) in buf.iter_mut().enumerate() {
            *b = board.regs[(start + k) & 0xFF];
        }
        if start == usize::from(reg::POSITION) && buf.len() >= 2 {
            if let Some(g) = board.glitches.pop_front() {
                buf[..2].copy_from_slice(&g.to_be_bytes());
            }
        }
        self.log.push((addr, bytes.to_vec()));
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn seeks_are_clamped_into_the_seek_limits_and_protected_registers_need_write_enable() {
        let mut emu = OpenServoEmulator::new(&[0x11]);
        // Protected: ignored while writes are disabled, as the firmware does.
        emu.write(0x11, &[reg::MIN_SEEK, 0x01, 0x00]).unwrap();
        assert_eq!(emu.boards[&0x11].u16_at(reg::MIN_SEEK), 0);
        emu.write(0x11, &[cmd::WRITE_ENABLE]).unwrap();
        emu.write(0x11, &[reg::MIN_SEEK, 0x00, 0xA4, 0x0F, 0x50])
            .unwrap();
        emu.write(0x11, &[cmd::WRITE_DISABLE]).unwrap();
        emu.write(0x11, &[cmd::PWM_ENABLE]).unwrap();
        emu.write(0x11, &[reg::SEEK_POSITION, 0x0F, 0xF0]).unwrap();
        assert_eq!(emu.position_ticks(0x11), Some(3920));
        emu.write(0x11, &[reg::SEEK_POSITION, 0x00, 0x10]).unwrap();
        assert_eq!(emu.position_ticks(0x11), Some(164));
        // Read-only registers ignore writes.
        emu.write(0x11, &[reg::POSITION, 0, 0]).unwrap();
        assert_eq!(emu.position_ticks(0x11), Some(164));
        // Positions reach 4095 and no further.
        emu.set_position_ticks(0x11, 5000);
        assert_eq!(emu.position_ticks(0x11), Some(4095));
    }

    #[test]
    fn injected_nacks_fail_whole_transactions_and_are_not_logged() {
        let mut emu = OpenServoEmulator::new(&[0x10]);
        emu.nack_next(1);
        let mut b = [0u8; 2];
        assert!(emu.write_read(0x10, &[reg::POSITION], &mut b).is_err());
        assert!(emu.write_read(0x10, &[reg::POSITION], &mut b).is_ok());
        assert!(emu.write(0x13, &[cmd::PWM_ENABLE]).is_err());
        assert_eq!(emu.log().len(), 1);
    }
}
