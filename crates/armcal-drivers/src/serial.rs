//! The serial port transport (USB–TTL adapters for Feetech and Dynamixel buses, and ptys).

use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

use serialport::{ClearBuffer, SerialPort};

use crate::error::io;
use crate::{DriverError, Transport};

/// Smallest read timeout handed to the OS: a zero timeout would make the port non-blocking.
const MIN_READ_TIMEOUT: Duration = Duration::from_millis(1);

/// A serial port, opened by path (`/dev/ttyUSB0`, `/dev/ttyACM0`, a pty's slave name).
pub struct SerialTransport {
    port: Box<dyn SerialPort>,
    path: String,
}

impl SerialTransport {
    /// Open `path` at `baud` (8N1, no flow control).
    pub fn open(path: &str, baud: u32) -> Result<Self, DriverError> {
        let port = serialport::new(path, baud)
            .timeout(MIN_READ_TIMEOUT)
            .open()
            .map_err(|source| DriverError::Serial {
                port: path.to_string(),
                source,
            })?;
        Ok(Self {
            port,
            path: path.to_string(),
        })
    }

    /// The path the port was opened with.
    pub fn path(&self) -> &str {
        &self.path
    }
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), DriverError> {
        let path = &self.path;
        self.port
            .write_all(bytes)
            .map_err(io(format!("writing to {path}")))?;
        self.port.flush().map_err(io(format!("flushing {path}")))
    }

    fn read_exact_timeout(
        &mut self,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, DriverError> {
        let end = Instant::now() + timeout;
        let mut n = 0;
        while n < buf.len() {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() && n > 0 {
                break;
            }
            self.port
                .set_timeout(left.max(MIN_READ_TIMEOUT))
                .map_err(|source| DriverError::Serial {
                    port: self.path.clone(),
                    source,
                })?;
            match self.port.read(&mut buf[n..]) {
                Ok(0) => {}
                Ok(k) => n += k,
                Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::Interrupted => {
                }
                Err(e) => return Err(io(format!("reading from {}", self.path))(e)),
            }
            if Instant::now() >= end {
                break;
            }
        }
        Ok(n)
    }

    fn flush_input(&mut self) -> Result<(), DriverError> {
        self.port
            .clear(ClearBuffer::Input)
            .map_err(|source| DriverError::Serial {
                port: self.path.clone(),
                source,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_a_missing_port_names_it() {
        match SerialTransport::open("/dev/armcal-no-such-port", 1_000_000) {
            Err(DriverError::Serial { port, .. }) => assert_eq!(port, "/dev/armcal-no-such-port"),
            Err(e) => unreachable!("wrong error {e}"),
            Ok(_) => unreachable!("opened a missing port"),
        }
    }
}
