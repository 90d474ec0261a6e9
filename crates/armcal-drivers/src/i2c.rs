//! Addressed I²C transactions, and Linux `/dev/i2c-N`.
//!
//! I²C is not a byte stream: every transaction names a 7-bit slave address, so the OpenServo driver is
//! written against [`I2cBus`] rather than [`crate::Transport`].

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::fd::AsRawFd;

use crate::DriverError;
use crate::error::io;

/// An I²C master.
pub trait I2cBus {
    /// Write `bytes` to the slave at `addr`.
    fn write(&mut self, addr: u8, bytes: &[u8]) -> Result<(), DriverError>;
    /// Write `bytes` (e.g. a register pointer), then read `buf.len()` bytes from the same slave.
    fn write_read(&mut self, addr: u8, bytes: &[u8], buf: &mut [u8]) -> Result<(), DriverError>;
}

impl<B: I2cBus + ?Sized> I2cBus for &mut B {
    fn write(&mut self, addr: u8, bytes: &[u8]) -> Result<(), DriverError> {
        (**self).write(addr, bytes)
    }
    fn write_read(&mut self, addr: u8, bytes: &[u8], buf: &mut [u8]) -> Result<(), DriverError> {
        (**self).write_read(addr, bytes, buf)
    }
}

/// A Linux i2c-dev bus (`/dev/i2c-1` on a Raspberry Pi). The write and the read of [`I2cBus::write_read`]
/// are two transactions (stop, then start), which the OpenServo firmware accepts.
pub struct LinuxI2c {
    file: File,
    path: String,
    addr: Option<u8>,
}

impl LinuxI2c {
    /// Open the bus device.
    pub fn open(path: &str) -> Result<Self, DriverError> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(io(format!("opening {path}")))?;
        Ok(Self {
            file,
            path: path.to_string(),
            addr: None,
        })
    }

    fn select(&mut self, addr: u8) -> Result<(), DriverError> {
        if addr > 0x7F {
            return Err(DriverError::Encode {
                reason: format!("I2C address {addr:#04x} is not 7-bit"),
            });
        }
        if self.addr != Some(addr) {
            sys::set_slave(self.file.as_raw_fd(), addr).map_err(|e| {
                io(format!("selecting address {addr:#04x} on {}", self.path))(e.into())
            })?;
            self.addr = Some(addr);
        }
        Ok(())
    }
}

impl I2cBus for LinuxI2c {
    fn write(&mut self, addr: u8, bytes: &[u8]) -> Result<(), DriverError> {
        self.select(addr)?;
        let path = &self.path;
        self.file
            .write_all(bytes)
            .map_err(io(format!("writing to {addr:#04x} on {path}")))
    }

    fn write_read(&mut self, addr: u8, bytes: &[u8], buf: &mut [u8]) -> Result<(), DriverError> {
        self.write(addr, bytes)?;
        let path = &self.path;
        self.file
            .read_exact(buf)
            .map_err(io(format!("reading from {addr:#04x} on {path}")))
    }
}

/// The one ioctl this crate needs.
#[allow(unsafe_code)]
mod sys {
    use std::os::fd::RawFd;

    /// `I2C_SLAVE` from `<linux/i2c-dev.h>`: select the slave address for later reads and writes.
    const I2C_SLAVE: u16 = 0x0703;

    nix::ioctl_write_int_bad!(i2c_set_slave, I2C_SLAVE);

    /// Select the 7-bit slave address on an open i2c-dev file descriptor.
    pub(super) fn set_slave(fd: RawFd, addr: u8) -> nix::Result<()> {
        // SAFETY: `I2C_SLAVE` takes its argument by value (an int), not through a pointer, so no memory is
        // read or written by the kernel on our behalf; `fd` is borrowed from a `File` that outlives the call.
        unsafe { i2c_set_slave(fd, i32::from(addr)) }.map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_a_missing_bus_names_it() {
        let r = LinuxI2c::open("/dev/armcal-no-such-i2c");
        assert!(
            matches!(&r, Err(DriverError::Io { context, .. }) if context.contains("armcal-no-such-i2c"))
        );
    }
}
