//! The byte transport the servo protocols are written against, and a scripted in-memory one for tests.

use std::collections::VecDeque;
use std::time::Duration;

use crate::DriverError;

/// A half-duplex byte link to a servo bus (a serial port, a pty, a script).
pub trait Transport {
    /// Send all bytes.
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), DriverError>;
    /// Read until `buf` is full or `timeout` has passed; returns the number of bytes read
    /// (less than `buf.len()` only on timeout). Never an error for a timeout.
    fn read_exact_timeout(
        &mut self,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, DriverError>;
    /// Drop every byte received and not yet read (stale or half replies before a retry).
    fn flush_input(&mut self) -> Result<(), DriverError>;
}

/// Anything that derefs to a transport is one (`&mut T`, `Box<dyn Transport>`).
impl<P> Transport for P
where
    P: std::ops::DerefMut,
    P::Target: Transport,
{
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), DriverError> {
        (**self).write_all(bytes)
    }
    fn read_exact_timeout(
        &mut self,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, DriverError> {
        (**self).read_exact_timeout(buf, timeout)
    }
    fn flush_input(&mut self) -> Result<(), DriverError> {
        (**self).flush_input()
    }
}

/// A scripted transport: each `write_all` makes the next queued reply (possibly none) readable.
/// Records every byte written.
#[derive(Debug, Clone, Default)]
pub struct MemoryTransport {
    written: Vec<u8>,
    writes: Vec<Vec<u8>>,
    replies: VecDeque<Vec<u8>>,
    rx: VecDeque<u8>,
}

impl MemoryTransport {
    /// An empty script.
    pub fn new() -> Self {
        Self::default()
    }

    /// Queue the reply to the next write (an empty vector: no reply).
    pub fn push_reply(&mut self, bytes: impl Into<Vec<u8>>) {
        self.replies.push_back(bytes.into());
    }

    /// Every byte written, in order.
    pub fn written(&self) -> &[u8] {
        &self.written
    }

    /// Each write, separately.
    pub fn writes(&self) -> &[Vec<u8>] {
        &self.writes
    }

    /// Replies still queued.
    pub fn pending_replies(&self) -> usize {
        self.replies.len()
    }
}

impl Transport for MemoryTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), DriverError> {
        self.written.extend_from_slice(bytes);
        self.writes.push(bytes.to_vec());
        if let Some(r) = self.replies.pop_front() {
            self.rx.extend(r);
        }
        Ok(())
    }

    fn read_exact_timeout(
        &mut self,
        buf: &mut [u8],
        _timeout: Duration,
    ) -> Result<usize, DriverError> {
        let mut n = 0;
        for b in buf.iter_mut() {
            match self.rx.pop_front() {
                Some(x) => {
                    *b = x;
                    n += 1;
                }
                None => break,
            }
        }
        Ok(n)
    }

    fn flush_input(&mut self) -> Result<(), DriverError> {
        self.rx.clear();
        Ok(())
    }
}

/// One deadline for a whole reply.
pub struct Deadline {
    end: std::time::Instant,
}

impl Deadline {
    /// `timeout` from now.
    pub fn after(timeout: Duration) -> Self {
        Self {
            end: std::time::Instant::now() + timeout,
        }
    }

    /// Time left (zero once passed).
    pub fn remaining(&self) -> Duration {
        self.end
            .saturating_duration_since(std::time::Instant::now())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn memory_transport_releases_one_reply_per_write() {
        let mut t = MemoryTransport::new();
        t.push_reply(vec![1, 2, 3]);
        t.push_reply(vec![]);
        let mut buf = [0u8; 4];
        assert_eq!(t.read_exact_timeout(&mut buf, Duration::ZERO).unwrap(), 0);
        t.write_all(&[9]).unwrap();
        assert_eq!(t.read_exact_timeout(&mut buf, Duration::ZERO).unwrap(), 3);
        assert_eq!(&buf[..3], &[1, 2, 3]);
        t.write_all(&[8]).unwrap();
        assert_eq!(t.read_exact_timeout(&mut buf, Duration::ZERO).unwrap(), 0);
        assert_eq!(t.written(), &[9, 8]);
    }
}
