//! The one engine of the serial servo buses ([`crate::feetech`], [`crate::dynamixel`]): send a request,
//! read the status replies it asks for, match each reply to its request, retry.
//!
//! A protocol supplies only its [`Framing`]: how a packet is built (header, length, checksum or CRC),
//! how the bytes received so far decode, how addresses and register values are written, and its
//! [`ControlTable`]. Everything else is here, once:
//! - **timing**: one deadline per reply ([`SerialBus::with_timing`]), a bounded number of attempts;
//! - **matching**: a reply is taken as the answer only if it comes from the servo asked and has the
//!   shape the instruction gives (its data length). A late reply to an earlier request, a reply of
//!   another servo, or our own request echoed back by a half-duplex adapter is discarded, and the
//!   engine reads on until the deadline;
//! - **retry**: a lost, truncated, corrupted or unmatched reply repeats the whole exchange (the input is
//!   flushed first, so stale bytes are dropped); a servo's own error status and an I/O error end it
//!   at once. Errors name the servo whose reply failed, never the broadcast id;
//! - **registers**: reads, writes, sync reads and writes, and the control table's torque, goal,
//!   position, speed and acceleration registers, for every protocol alike.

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

impl<P> Decoded<P> {
    /// The packet and the bytes it used, or `None` while more bytes are needed.
    pub fn packet(self) -> Option<(P, usize)> {
        match self {
            Decoded::Packet(p, used) => Some((p, used)),
            Decoded::Need(_) => None,
        }
    }
}

/// A register: its address and width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Register {
    /// Address in the control table.
    pub addr: u16,
    /// Width in bytes.
    pub bytes: u8,
}

/// A register that caps a motion: the raw value is ticks per second (or per second²) divided by
/// `ticks_per_unit`, rounded down, between 1 and `max_raw`. Raw 0 means "no limit" on every family
/// armcal knows, so it is never written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cap {
    /// The register.
    pub reg: Register,
    /// Ticks per second (speed) or per second² (acceleration) of one raw unit.
    pub ticks_per_unit: f64,
    /// Largest raw value.
    pub max_raw: u32,
}

impl Register {
    /// The register at `addr`, `bytes` wide.
    pub const fn new(addr: u16, bytes: u8) -> Self {
        Self { addr, bytes }
    }
}

impl Cap {
    /// A cap in `reg`, `ticks_per_unit` ticks/s (or /s²) a unit, at most `max_raw`.
    pub const fn new(reg: Register, ticks_per_unit: f64, max_raw: u32) -> Self {
        Self {
            reg,
            ticks_per_unit,
            max_raw,
        }
    }

    /// The raw value for `ticks_per_s` (or per s²): rounded down (slower), at least 1.
    pub fn raw(&self, id: u8, ticks_per_s: f64) -> Result<i32, DriverError> {
        if !(ticks_per_s.is_finite() && ticks_per_s > 0.0) {
            return Err(DriverError::Encode {
                reason: format!("servo {id}: limit {ticks_per_s} ticks/s must be positive"),
            });
        }
        let raw = (ticks_per_s / self.ticks_per_unit)
            .floor()
            .clamp(1.0, f64::from(self.max_raw));
        Ok(raw as i32)
    }
}

/// Where a servo family keeps what armcal reads and commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlTable {
    /// Torque on (1) or off (0).
    pub torque_enable: Register,
    /// Goal position (ticks).
    pub goal_position: Register,
    /// Present position (ticks).
    pub present_position: Register,
    /// The servo's own speed cap, if the family has one armcal knows the unit of.
    pub speed: Option<Cap>,
    /// The servo's own acceleration cap, likewise.
    pub acceleration: Option<Cap>,
    /// Whether the servos answer one sync read together (SCS servos do not).
    pub sync_read: bool,
    /// Data bytes of a status to a ping.
    pub ping_bytes: usize,
}

/// A protocol's packet functions.
#[derive(Debug, Clone, Copy)]
pub struct Codec<P> {
    /// An instruction packet: `(id, instruction, parameters)`.
    pub encode: fn(u8, u8, &[u8]) -> Result<Vec<u8>, DriverError>,
    /// The first packet in the bytes received so far, or how many more bytes it needs; a bad
    /// checksum is an error.
    pub decode: fn(&[u8]) -> Result<Decoded<P>, DriverError>,
}

/// A serial servo protocol: its framing and register encoding, the only part of a bus that differs
/// between protocols.
pub trait Framing {
    /// A decoded packet (instruction or status).
    type Packet;
    /// Bytes of the shortest packet (what is read first).
    const MIN_PACKET_BYTES: usize;
    /// Bytes read for one packet, noise included, before the reply counts as malformed.
    const MAX_READ_BYTES: usize;
    /// Packet building and parsing.
    const CODEC: Codec<Self::Packet>;
    /// The status a packet carries (`None`: the packet is no status, e.g. an instruction).
    fn status(&self, packet: Self::Packet) -> Option<Status>;
    /// A register address (or a length) as instruction parameters.
    fn word(&self, v: u16) -> Result<Vec<u8>, DriverError>;
    /// A register value as its bytes.
    fn value_bytes(&self, reg: Register, value: i32) -> Result<Vec<u8>, DriverError>;
    /// A register value from its bytes (`bytes.len() == reg.bytes`).
    fn value_from(&self, reg: Register, bytes: &[u8]) -> i32;
    /// The control table.
    fn table(&self) -> ControlTable;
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
    _framing: &F,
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
        match (F::CODEC.decode)(&buf)? {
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
        let packet = (F::CODEC.encode)(id, instr, params)?;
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
        let request = (F::CODEC.encode)(id, instr, params)?;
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

    /// One request to servo `id` and its reply of `data_len` bytes.
    fn one(
        &mut self,
        id: u8,
        instr: u8,
        params: &[u8],
        data_len: usize,
    ) -> Result<Vec<u8>, DriverError> {
        let want = Expect { id, data_len };
        Ok(self.transact(id, instr, params, &[want])?.concat())
    }

    /// Ping servo `id`; returns the ping's data (Dynamixel: model number and firmware version).
    pub fn ping(&mut self, id: u8) -> Result<Vec<u8>, DriverError> {
        let n = self.framing.table().ping_bytes;
        self.one(id, instr::PING, &[], n)
    }

    /// Read `len` bytes at `addr` of servo `id`.
    pub fn read(&mut self, id: u8, addr: u16, len: u16) -> Result<Vec<u8>, DriverError> {
        let mut params = self.framing.word(addr)?;
        params.extend(self.framing.word(len)?);
        self.one(id, instr::READ, &params, len.into())
    }

    /// Write `data` at `addr` of servo `id` and wait for its status.
    pub fn write(&mut self, id: u8, addr: u16, data: &[u8]) -> Result<(), DriverError> {
        let mut params = self.framing.word(addr)?;
        params.extend_from_slice(data);
        self.one(id, instr::WRITE, &params, 0).map(|_| ())
    }

    /// Read `len` bytes at `addr` of several servos in one request; each replies in turn.
    pub fn sync_read(
        &mut self,
        addr: u16,
        len: u16,
        ids: &[u8],
    ) -> Result<Vec<Vec<u8>>, DriverError> {
        let mut params = self.framing.word(addr)?;
        params.extend(self.framing.word(len)?);
        params.extend_from_slice(ids);
        let expect: Vec<_> = ids
            .iter()
            .map(|&id| Expect {
                id,
                data_len: len.into(),
            })
            .collect();
        self.transact(BROADCAST_ID, instr::SYNC_READ, &params, &expect)
    }

    /// Write `len` bytes at `addr` of several servos in one packet (no reply).
    pub fn sync_write(
        &mut self,
        addr: u16,
        len: u16,
        items: &[(u8, Vec<u8>)],
    ) -> Result<(), DriverError> {
        let mut params = self.framing.word(addr)?;
        params.extend(self.framing.word(len)?);
        for (id, data) in items {
            if data.len() != usize::from(len) {
                return Err(DriverError::Encode {
                    reason: format!("servo {id}: {} bytes, not {len}", data.len()),
                });
            }
            params.push(*id);
            params.extend_from_slice(data);
        }
        self.send(BROADCAST_ID, instr::SYNC_WRITE, &params)
    }

    /// The value of register `reg` of servo `id`.
    pub fn read_value(&mut self, id: u8, reg: Register) -> Result<i32, DriverError> {
        let b = self.read(id, reg.addr, reg.bytes.into())?;
        Ok(self.framing.value_from(reg, &b))
    }

    /// The value of register `reg` of several servos: one sync read where the family answers it,
    /// else one read each.
    pub fn read_values(&mut self, ids: &[u8], reg: Register) -> Result<Vec<i32>, DriverError> {
        if !self.framing.table().sync_read {
            return ids.iter().map(|&id| self.read_value(id, reg)).collect();
        }
        let out = self.sync_read(reg.addr, reg.bytes.into(), ids)?;
        Ok(out
            .iter()
            .map(|d| self.framing.value_from(reg, d))
            .collect())
    }

    /// Write `value` into register `reg` of servo `id`.
    pub fn write_value(&mut self, id: u8, reg: Register, value: i32) -> Result<(), DriverError> {
        let b = self.framing.value_bytes(reg, value)?;
        self.write(id, reg.addr, &b)
    }

    /// Write a value into register `reg` of several servos in one sync write.
    pub fn sync_write_values(
        &mut self,
        reg: Register,
        items: &[(u8, i32)],
    ) -> Result<(), DriverError> {
        let items = items
            .iter()
            .map(|&(id, v)| Ok((id, self.framing.value_bytes(reg, v)?)))
            .collect::<Result<Vec<_>, DriverError>>()?;
        self.sync_write(reg.addr, reg.bytes.into(), &items)
    }

    /// Switch the torque of servo `id` on or off.
    pub fn set_torque(&mut self, id: u8, on: bool) -> Result<(), DriverError> {
        let reg = self.framing.table().torque_enable;
        self.write_value(id, reg, i32::from(on))
    }

    /// Present position of servo `id`.
    pub fn present_position_ticks(&mut self, id: u8) -> Result<i32, DriverError> {
        let reg = self.framing.table().present_position;
        self.read_value(id, reg)
    }

    /// Present positions of several servos (one sync read where the family answers it).
    pub fn present_positions_ticks(&mut self, ids: &[u8]) -> Result<Vec<i32>, DriverError> {
        let reg = self.framing.table().present_position;
        self.read_values(ids, reg)
    }

    /// Goal position of servo `id`.
    pub fn write_goal_position_ticks(&mut self, id: u8, ticks: i32) -> Result<(), DriverError> {
        let reg = self.framing.table().goal_position;
        self.write_value(id, reg, ticks)
    }

    /// Goal positions of several servos in one sync write.
    pub fn sync_write_goal_positions_ticks(
        &mut self,
        goals: &[(u8, i32)],
    ) -> Result<(), DriverError> {
        let reg = self.framing.table().goal_position;
        self.sync_write_values(reg, goals)
    }

    /// Cap servo `id`'s own speed at `ticks_per_s` ([`ControlTable::speed`]).
    pub fn limit_speed(&mut self, id: u8, ticks_per_s: f64) -> Result<(), DriverError> {
        let cap = self.framing.table().speed;
        self.write_cap(id, cap, "speed", ticks_per_s)
    }

    /// Cap servo `id`'s own acceleration at `ticks_per_s2` ([`ControlTable::acceleration`]).
    pub fn limit_acceleration(&mut self, id: u8, ticks_per_s2: f64) -> Result<(), DriverError> {
        let cap = self.framing.table().acceleration;
        self.write_cap(id, cap, "acceleration", ticks_per_s2)
    }

    fn write_cap(
        &mut self,
        id: u8,
        cap: Option<Cap>,
        what: &str,
        ticks: f64,
    ) -> Result<(), DriverError> {
        let cap = cap.ok_or_else(|| DriverError::Unsupported {
            what: format!("servo {id}: a {what} limit on this servo family (no register armcal knows the unit of)"),
        })?;
        let raw = cap.raw(id, ticks)?;
        self.write_value(id, cap.reg, raw)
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
