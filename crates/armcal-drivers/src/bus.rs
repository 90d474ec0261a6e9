//! The one engine of the serial servo buses ([`crate::feetech`], [`crate::dynamixel`]): send a request,
//! read the status replies it asks for, match each reply to its request, retry.
//!
//! A protocol supplies only its [`Framing`]: how a packet is built (header, length, checksum or CRC)
//! and how the bytes received so far decode. Everything else is here, once:
//! - **timing**: one deadline per reply ([`SerialBus::with_timing`]), a bounded number of attempts;
//! - **matching**: a reply is taken as the answer only if it comes from the servo asked and has the
//!   shape the instruction gives (its data length). A late reply to an earlier request, a reply of
//!   another servo, or our own request echoed back by a half-duplex adapter is discarded, and the
//!   engine reads on until the deadline;
//! - **retry**: a lost, truncated, corrupted or unmatched reply repeats the whole exchange (the input is
//!   flushed first, so stale bytes are dropped); a servo's own error status and an I/O error end it
//!   at once. Errors name the servo whose reply failed, never the broadcast id.

use std::time::Duration;

use crate::transport::Deadline;
use crate::{DriverError, Transport};

/// Instruction codes shared by Feetech STS/SCS and Dynamixel 2.0 (Feetech's protocol follows
/// Dynamixel's here).
pub mod instr {
    /// Ping.
    pub const PING: u8 = 0x01;
    /// Read registers.
    pub const READ: u8 = 0x02;
    /// Write registers.
    pub const WRITE: u8 = 0x03;
    /// Read the same registers of several servos; each replies in turn.
    pub const SYNC_READ: u8 = 0x82;
    /// Write the same registers of several servos; no reply.
    pub const SYNC_WRITE: u8 = 0x83;
}

/// The id every servo listens to (both protocols); it is never answered.
pub const BROADCAST_ID: u8 = 0xFE;
/// Reply timeout: servos answer within 0.5 ms by default, but USB–serial adapters (the Feetech
/// boards, the U2D2's FTDI latency timer) buffer up to 16 ms.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_millis(40);
/// Attempts per request: one lost or corrupted reply on a noisy half-duplex bus is common, three in a
/// row is a fault.
pub const DEFAULT_ATTEMPTS: usize = 3;

/// A status reply, decoded: who answered, its error byte, its data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Status {
    /// The servo that answered.
    pub id: u8,
    /// Its error byte (0: no error).
    pub error: u8,
    /// The data (register bytes of a read, model and firmware of a Dynamixel ping).
    pub data: Vec<u8>,
}

/// What the bytes received so far decode to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decoded<P> {
    /// A whole packet, ending at this byte index (noise before it included).
    Packet(P, usize),
    /// At least this many more bytes are needed.
    Need(usize),
}

/// A serial servo protocol's framing: the only part of a bus that differs between protocols.
pub trait Framing {
    /// A decoded packet (instruction or status).
    type Packet;
    /// Bytes of the shortest packet (what is read first).
    const MIN_PACKET_BYTES: usize;
    /// Bytes read for one packet, noise included, before the reply counts as malformed.
    const MAX_READ_BYTES: usize;
    /// An instruction packet.
    fn encode(&self, id: u8, instr: u8, params: &[u8]) -> Result<Vec<u8>, DriverError>;
    /// The first packet in `bytes`, or how many more bytes it needs. A bad checksum is an error.
    fn decode(&self, bytes: &[u8]) -> Result<Decoded<Self::Packet>, DriverError>;
    /// The status a packet carries (`None`: the packet is no status, e.g. an instruction).
    fn status(&self, packet: Self::Packet) -> Option<Status>;
}

/// One reply a request waits for: the servo, and the data length its instruction gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Expect {
    /// The servo that must answer.
    pub id: u8,
    /// Data bytes of its status (an error status may carry fewer).
    pub data_len: usize,
}

/// A serial servo bus: a transport, a protocol's framing, the reply timeout and attempts.
pub struct SerialBus<T: Transport, F: Framing> {
    transport: T,
    framing: F,
    timeout: Duration,
    attempts: usize,
}

/// Read one packet of `framing` from `t` by `deadline`; returns it with its bytes. A timeout names
/// `waiting_for`.
pub fn read_packet<T: Transport + ?Sized, F: Framing>(
    framing: &F,
    t: &mut T,
    waiting_for: u8,
    deadline: &Deadline,
) -> Result<(F::Packet, Vec<u8>), DriverError> {
    let mut buf = Vec::with_capacity(2 * F::MIN_PACKET_BYTES);
    let mut need = F::MIN_PACKET_BYTES;
    loop {
        let at = buf.len();
        if at + need > F::MAX_READ_BYTES {
            return Err(DriverError::Malformed {
                reason: format!("servo {waiting_for}: no packet in {at} bytes"),
            });
        }
        buf.resize(at + need, 0);
        let got = t.read_exact_timeout(&mut buf[at..], deadline.remaining())?;
        if got < need {
            return Err(DriverError::Timeout {
                id: waiting_for,
                expected: at + need,
                got: at + got,
            });
        }
        match framing.decode(&buf)? {
            Decoded::Packet(p, end) => {
                buf.truncate(end);
                return Ok((p, buf));
            }
            Decoded::Need(n) => need = n.max(1),
        }
    }
}

impl<T: Transport, F: Framing> SerialBus<T, F> {
    /// A bus speaking `framing` over `transport`, with the default timeout and attempts.
    pub fn with_framing(transport: T, framing: F) -> Self {
        Self {
            transport,
            framing,
            timeout: DEFAULT_TIMEOUT,
            attempts: DEFAULT_ATTEMPTS,
        }
    }

    /// Change the reply timeout and the attempts per request (at least one).
    pub fn with_timing(mut self, timeout: Duration, attempts: usize) -> Self {
        self.timeout = timeout;
        self.attempts = attempts.max(1);
        self
    }

    /// The transport (e.g. to inspect a script in tests).
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The protocol's framing.
    pub fn framing(&self) -> &F {
        &self.framing
    }

    /// Send an instruction that gets no reply (a sync write, a broadcast).
    pub fn send(&mut self, id: u8, instr: u8, params: &[u8]) -> Result<(), DriverError> {
        let packet = self.framing.encode(id, instr, params)?;
        self.transport.write_all(&packet)
    }

    /// Send an instruction and read the replies `expect` names, in order; returns their data.
    /// Retries the whole exchange on a lost, truncated, corrupted or unmatched reply; a servo's error
    /// status ([`DriverError::ServoStatus`]) and I/O errors end it at once.
    pub fn transact(
        &mut self,
        id: u8,
        instr: u8,
        params: &[u8],
        expect: &[Expect],
    ) -> Result<Vec<Vec<u8>>, DriverError> {
        let request = self.framing.encode(id, instr, params)?;
        let mut last = None;
        'attempt: for _ in 0..self.attempts {
            self.transport.flush_input()?;
            self.transport.write_all(&request)?;
            let mut out = Vec::with_capacity(expect.len());
            for &want in expect {
                match self.reply(&request, want) {
                    Ok(data) => out.push(data),
                    Err(e) if is_final(&e) => return Err(e),
                    Err(e) => {
                        last = Some((want.id, e));
                        continue 'attempt;
                    }
                }
            }
            return Ok(out);
        }
        let (id, last) = last.unwrap_or((
            expect.first().map_or(id, |e| e.id),
            DriverError::Timeout {
                id,
                expected: F::MIN_PACKET_BYTES,
                got: 0,
            },
        ));
        Err(DriverError::RetriesExhausted {
            id,
            attempts: self.attempts,
            last: Box::new(last),
        })
    }

    /// The data of `want`'s reply to `request`, discarding every packet that does not match it.
    fn reply(&mut self, request: &[u8], want: Expect) -> Result<Vec<u8>, DriverError> {
        let deadline = Deadline::after(self.timeout);
        let mut discarded = 0;
        let mut last_discarded = None;
        loop {
            let (packet, bytes) =
                match read_packet(&self.framing, &mut self.transport, want.id, &deadline) {
                    Ok(p) => p,
                    Err(DriverError::Timeout { .. }) if discarded > 0 => {
                        let (last_id, last_len) = last_discarded.unwrap_or((want.id, 0));
                        return Err(DriverError::Unmatched {
                            id: want.id,
                            discarded,
                            last_id,
                            last_len,
                        });
                    }
                    Err(e) => return Err(e),
                };
            let Some(s) = self.framing.status(packet) else {
                continue;
            };
            let mine = s.id == want.id && bytes != request;
            if mine && s.error != 0 {
                return Err(DriverError::ServoStatus {
                    id: s.id,
                    error: s.error,
                });
            }
            if mine && s.data.len() == want.data_len {
                return Ok(s.data);
            }
            discarded += 1;
            last_discarded = Some((s.id, s.data.len()));
        }
    }
}

/// Errors after which another attempt cannot help.
fn is_final(e: &DriverError) -> bool {
    matches!(
        e,
        DriverError::ServoStatus { .. } | DriverError::Io { .. } | DriverError::Serial { .. }
    )
}

/// How many bytes of `pattern` a packet still needs when no whole header is in `bytes`: the rest of
/// the header (a partial header may end `bytes`) plus `after` bytes.
pub(crate) fn need_for_header(bytes: &[u8], pattern: &[u8], after: usize) -> usize {
    let partial = (1..pattern.len())
        .rev()
        .find(|&k| bytes.ends_with(&pattern[..k]))
        .unwrap_or(0);
    pattern.len() - partial + after
}
