//! Feetech STS/SCS serial servos (STS3215 in the SO-100 and SO-101).
//!
//! Packet: `FF FF ID LEN INSTR PARAMS… CHK`, `LEN = params + 2`, `CHK = !(ID + LEN + INSTR + Σparams) & 0xFF`.
//! A status packet has the same frame with the error byte in place of the instruction.
//! STS registers are little-endian, SCS registers big-endian.

use std::time::Duration;

use crate::transport::Deadline;
use crate::{DriverError, Transport};

/// Instruction codes.
pub mod instr {
    /// Ping.
    pub const PING: u8 = 0x01;
    /// Read registers.
    pub const READ: u8 = 0x02;
    /// Write registers.
    pub const WRITE: u8 = 0x03;
    /// Write the same registers of several servos, no reply.
    pub const SYNC_WRITE: u8 = 0x83;
}

/// Register addresses (STS3215 / SCS memory table).
pub mod reg {
    /// Torque enable, 1 byte.
    pub const TORQUE_ENABLE: u8 = 40;
    /// Goal position, 2 bytes.
    pub const GOAL_POSITION: u8 = 42;
    /// Goal time, 2 bytes.
    pub const GOAL_TIME: u8 = 44;
    /// Goal speed, 2 bytes.
    pub const GOAL_SPEED: u8 = 46;
    /// Present position, 2 bytes.
    pub const PRESENT_POSITION: u8 = 56;
}

/// The id every servo listens to; it never replies.
pub const BROADCAST_ID: u8 = 0xFE;
/// Reply timeout: the STS default return delay is 0.5 ms, but USB–serial adapters buffer up to 16 ms.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_millis(40);
/// Attempts per request: one lost or corrupted reply on a noisy half-duplex bus is common, three in a row is a fault.
pub const DEFAULT_ATTEMPTS: usize = 3;
/// Bytes skipped while looking for a header before giving up: more than a whole stale reply.
const MAX_SYNC_SKIP: usize = 64;

/// Register byte order of the servo family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// STS series (STS3215): little-endian, position sign in bit 15.
    Sts,
    /// SCS series: big-endian, unsigned positions.
    Scs,
}

impl Family {
    /// Encode a 16-bit register value.
    pub fn u16_bytes(self, v: u16) -> [u8; 2] {
        match self {
            Self::Sts => v.to_le_bytes(),
            Self::Scs => v.to_be_bytes(),
        }
    }

    /// Decode a 16-bit register value.
    pub fn u16_from(self, b: [u8; 2]) -> u16 {
        match self {
            Self::Sts => u16::from_le_bytes(b),
            Self::Scs => u16::from_be_bytes(b),
        }
    }

    /// Encode a position: STS keeps the sign in bit 15, SCS has no negative positions.
    pub fn position_bytes(self, ticks: i32) -> Result<[u8; 2], DriverError> {
        let raw = match self {
            Self::Sts if (-0x7FFF..=0x7FFF).contains(&ticks) => {
                if ticks < 0 {
                    0x8000 | (-ticks) as u16
                } else {
                    ticks as u16
                }
            }
            Self::Scs if (0..=0xFFFF).contains(&ticks) => ticks as u16,
            _ => {
                return Err(DriverError::Encode {
                    reason: format!("position {ticks} ticks out of range for {self:?}"),
                });
            }
        };
        Ok(self.u16_bytes(raw))
    }

    /// Decode a position.
    pub fn position_from(self, b: [u8; 2]) -> i32 {
        let raw = self.u16_from(b);
        match self {
            Self::Sts if raw & 0x8000 != 0 => -i32::from(raw & 0x7FFF),
            _ => i32::from(raw),
        }
    }
}

/// The checksum over `ID LEN INSTR PARAMS`.
pub fn checksum(body: &[u8]) -> u8 {
    !body.iter().fold(0u8, |s, &b| s.wrapping_add(b))
}

/// One packet: an instruction (`code` = instruction) or a status (`code` = error byte).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// Servo id.
    pub id: u8,
    /// Instruction, or error byte of a status.
    pub code: u8,
    /// Parameters.
    pub params: Vec<u8>,
}

/// Encode a packet.
pub fn encode(id: u8, code: u8, params: &[u8]) -> Result<Vec<u8>, DriverError> {
    let len = u8::try_from(params.len() + 2).map_err(|_| DriverError::Encode {
        reason: format!("{} parameter bytes do not fit one packet", params.len()),
    })?;
    let mut p = Vec::with_capacity(params.len() + 6);
    p.extend_from_slice(&[0xFF, 0xFF, id, len, code]);
    p.extend_from_slice(params);
    p.push(checksum(&p[2..]));
    Ok(p)
}

/// Decode the first packet in `bytes`: `Ok(None)` while incomplete, else the packet and the bytes consumed
/// (leading garbage included). A checksum error consumes the bad packet.
pub fn decode(bytes: &[u8]) -> Result<Option<(Packet, usize)>, DriverError> {
    let Some(start) = bytes.windows(2).position(|w| w == [0xFF, 0xFF]) else {
        return Ok(None);
    };
    // Skip extra 0xFF before the id (an id is never 0xFF).
    let mut i = start + 2;
    while bytes.get(i) == Some(&0xFF) {
        i += 1;
    }
    let (Some(&id), Some(&len)) = (bytes.get(i), bytes.get(i + 1)) else {
        return Ok(None);
    };
    if len < 2 {
        return Err(DriverError::Malformed {
            reason: format!("length byte {len} < 2"),
        });
    }
    let end = i + 2 + len as usize;
    if bytes.len() < end {
        return Ok(None);
    }
    let body = &bytes[i..end - 1];
    let (expected, got) = (checksum(body), bytes[end - 1]);
    if expected != got {
        return Err(DriverError::Checksum {
            id,
            expected: expected.into(),
            got: got.into(),
        });
    }
    Ok(Some((
        Packet {
            id,
            code: bytes[i + 2],
            params: bytes[i + 3..end - 1].to_vec(),
        },
        end,
    )))
}

/// Read one packet from the transport within `timeout`.
pub fn read_packet<T: Transport + ?Sized>(
    t: &mut T,
    id: u8,
    timeout: Duration,
) -> Result<Packet, DriverError> {
    let deadline = Deadline::after(timeout);
    let mut b = [0u8; 1];
    let mut run = 0;
    let mut skipped = 0;
    // Find FF FF, then the first byte that is not FF: the id.
    let got_id = loop {
        deadline
            .read(t, &mut b, id)
            .map_err(|_| DriverError::Timeout {
                id,
                expected: 6,
                got: 0,
            })?;
        if b[0] == 0xFF {
            run += 1;
        } else if run >= 2 {
            break b[0];
        } else {
            run = 0;
            skipped += 1;
            if skipped > MAX_SYNC_SKIP {
                return Err(DriverError::Malformed {
                    reason: format!("no header in {MAX_SYNC_SKIP} bytes"),
                });
            }
        }
    };
    deadline
        .read(t, &mut b, id)
        .map_err(|_| DriverError::Timeout {
            id,
            expected: 6,
            got: 3,
        })?;
    let len = b[0];
    let mut rest = vec![0u8; len as usize];
    let got = t.read_exact_timeout(&mut rest, deadline.remaining())?;
    if got < rest.len() {
        return Err(DriverError::Timeout {
            id,
            expected: 4 + rest.len(),
            got: 4 + got,
        });
    }
    let mut frame = vec![0xFF, 0xFF, got_id, len];
    frame.extend_from_slice(&rest);
    match decode(&frame)? {
        Some((p, _)) => Ok(p),
        None => Err(DriverError::Malformed {
            reason: "incomplete packet".into(),
        }),
    }
}

/// A Feetech bus over a transport.
pub struct FeetechBus<T: Transport> {
    transport: T,
    family: Family,
    timeout: Duration,
    attempts: usize,
}

impl<T: Transport> FeetechBus<T> {
    /// A bus with the default timeout and attempts.
    pub fn new(transport: T, family: Family) -> Self {
        Self {
            transport,
            family,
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

    /// The servo family.
    pub fn family(&self) -> Family {
        self.family
    }

    /// The transport (e.g. to inspect a script in tests).
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// Send a request and wait for the status of servo `id`, retrying lost, truncated or corrupted replies.
    /// A status whose error byte is set is returned as [`DriverError::ServoStatus`] without retrying.
    pub fn transact(&mut self, id: u8, code: u8, params: &[u8]) -> Result<Packet, DriverError> {
        let request = encode(id, code, params)?;
        let mut last = None;
        for _ in 0..self.attempts {
            self.transport.flush_input()?;
            self.transport.write_all(&request)?;
            match read_packet(&mut self.transport, id, self.timeout) {
                Ok(p) if p.id != id => {
                    last = Some(DriverError::WrongId {
                        expected: id,
                        got: p.id,
                    })
                }
                Ok(p) if p.code != 0 => return Err(DriverError::ServoStatus { id, error: p.code }),
                Ok(p) => return Ok(p),
                Err(e @ (DriverError::Io { .. } | DriverError::Serial { .. })) => return Err(e),
                Err(e) => last = Some(e),
            }
        }
        let last = last.unwrap_or(DriverError::Timeout {
            id,
            expected: 6,
            got: 0,
        });
        Err(DriverError::RetriesExhausted {
            id,
            attempts: self.attempts,
            last: Box::new(last),
        })
    }

    /// Ping servo `id`.
    pub fn ping(&mut self, id: u8) -> Result<(), DriverError> {
        self.transact(id, instr::PING, &[]).map(|_| ())
    }

    /// Read `len` bytes from `addr` of servo `id`.
    pub fn read(&mut self, id: u8, addr: u8, len: u8) -> Result<Vec<u8>, DriverError> {
        let p = self.transact(id, instr::READ, &[addr, len])?;
        if p.params.len() != len as usize {
            return Err(DriverError::Malformed {
                reason: format!("asked {len} bytes, got {}", p.params.len()),
            });
        }
        Ok(p.params)
    }

    /// Write `data` at `addr` of servo `id` and wait for its status.
    pub fn write(&mut self, id: u8, addr: u8, data: &[u8]) -> Result<(), DriverError> {
        let mut params = vec![addr];
        params.extend_from_slice(data);
        self.transact(id, instr::WRITE, &params).map(|_| ())
    }

    /// Write `data_len` bytes at `addr` of several servos in one packet (no reply).
    pub fn sync_write(
        &mut self,
        addr: u8,
        data_len: u8,
        items: &[(u8, Vec<u8>)],
    ) -> Result<(), DriverError> {
        let mut params = vec![addr, data_len];
        for (id, data) in items {
            if data.len() != data_len as usize {
                return Err(DriverError::Encode {
                    reason: format!("servo {id}: {} bytes, not {data_len}", data.len()),
                });
            }
            params.push(*id);
            params.extend_from_slice(data);
        }
        let packet = encode(BROADCAST_ID, instr::SYNC_WRITE, &params)?;
        self.transport.write_all(&packet)
    }

    /// Switch the torque of servo `id` on or off.
    pub fn set_torque(&mut self, id: u8, on: bool) -> Result<(), DriverError> {
        self.write(id, reg::TORQUE_ENABLE, &[u8::from(on)])
    }

    /// Present position of servo `id`.
    pub fn present_position_ticks(&mut self, id: u8) -> Result<i32, DriverError> {
        let b = self.read(id, reg::PRESENT_POSITION, 2)?;
        Ok(self.family.position_from([b[0], b[1]]))
    }

    /// Goal position of servo `id`.
    pub fn write_goal_position_ticks(&mut self, id: u8, ticks: i32) -> Result<(), DriverError> {
        let b = self.family.position_bytes(ticks)?;
        self.write(id, reg::GOAL_POSITION, &b)
    }

    /// Goal speed of servo `id` (raw register units: steps per second on the STS3215).
    pub fn write_goal_speed_raw(&mut self, id: u8, speed: u16) -> Result<(), DriverError> {
        let b = self.family.u16_bytes(speed);
        self.write(id, reg::GOAL_SPEED, &b)
    }

    /// Goal positions of several servos in one sync write.
    pub fn sync_write_goal_positions_ticks(
        &mut self,
        goals: &[(u8, i32)],
    ) -> Result<(), DriverError> {
        let items = goals
            .iter()
            .map(|&(id, t)| Ok((id, self.family.position_bytes(t)?.to_vec())))
            .collect::<Result<Vec<_>, DriverError>>()?;
        self.sync_write(reg::GOAL_POSITION, 2, &items)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::MemoryTransport;

    // Golden vectors, worked by hand from the frame rule above and the Feetech manual's examples.
    const PING_1: [u8; 6] = [0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB];
    const READ_POS_1: [u8; 8] = [0xFF, 0xFF, 0x01, 0x04, 0x02, 0x38, 0x02, 0xBE];
    /// Manual's example: position 2048, time 0, speed 1000 written at 0x2A.
    const WRITE_POS_TIME_SPEED_1: [u8; 13] = [
        0xFF, 0xFF, 0x01, 0x09, 0x03, 0x2A, 0x00, 0x08, 0x00, 0x00, 0xE8, 0x03, 0xD5,
    ];
    const STATUS_OK_1: [u8; 6] = [0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC];

    #[test]
    fn golden_instruction_packets() {
        assert_eq!(encode(1, instr::PING, &[]).unwrap(), PING_1);
        assert_eq!(
            encode(1, instr::READ, &[reg::PRESENT_POSITION, 2]).unwrap(),
            READ_POS_1
        );
        let params = [0x2A, 0x00, 0x08, 0x00, 0x00, 0xE8, 0x03];
        assert_eq!(
            encode(1, instr::WRITE, &params).unwrap(),
            WRITE_POS_TIME_SPEED_1
        );
    }

    #[test]
    fn golden_sync_write() {
        let mut bus = FeetechBus::new(MemoryTransport::new(), Family::Sts);
        bus.sync_write_goal_positions_ticks(&[(1, 2048), (2, 1024)])
            .unwrap();
        // LEN = (2 + 1) * 2 + 4 = 10; sum = FE+0A+83+2A+02+01+00+08+02+00+04 = 0x1C6 → !0xC6 = 0x39.
        let want = [
            0xFF, 0xFF, 0xFE, 0x0A, 0x83, 0x2A, 0x02, 0x01, 0x00, 0x08, 0x02, 0x00, 0x04, 0x39,
        ];
        assert_eq!(bus.transport().written(), want);
    }

    #[test]
    fn decodes_status_with_garbage_and_extra_ff() {
        let mut bytes = vec![0x00, 0x13, 0xFF];
        bytes.extend_from_slice(&STATUS_OK_1);
        let (p, used) = decode(&bytes).unwrap().unwrap();
        assert_eq!(
            p,
            Packet {
                id: 1,
                code: 0,
                params: vec![]
            }
        );
        assert_eq!(used, bytes.len());
        assert!(decode(&STATUS_OK_1[..5]).unwrap().is_none());
        let mut bad = STATUS_OK_1;
        bad[5] ^= 1;
        assert!(matches!(
            decode(&bad),
            Err(DriverError::Checksum { id: 1, .. })
        ));
    }

    #[test]
    fn reads_position_little_and_big_endian() {
        for (family, data) in [(Family::Sts, [0x00, 0x08]), (Family::Scs, [0x08, 0x00])] {
            let mut t = MemoryTransport::new();
            let mut params = vec![];
            params.extend_from_slice(&data);
            t.push_reply(encode(1, 0, &params).unwrap());
            let mut bus = FeetechBus::new(t, family);
            assert_eq!(bus.present_position_ticks(1).unwrap(), 2048);
            assert_eq!(bus.transport().written(), READ_POS_1);
        }
    }

    #[test]
    fn sts_position_sign_bit_round_trips_and_scs_refuses_negative() {
        assert_eq!(Family::Sts.position_bytes(-5).unwrap(), [0x05, 0x80]);
        assert_eq!(Family::Sts.position_from([0x05, 0x80]), -5);
        assert!(Family::Scs.position_bytes(-1).is_err());
        assert!(Family::Sts.position_bytes(40000).is_err());
    }

    #[test]
    fn retries_a_corrupted_reply_then_succeeds() {
        let mut t = MemoryTransport::new();
        let mut bad = STATUS_OK_1.to_vec();
        bad[5] ^= 0x55;
        t.push_reply(bad);
        t.push_reply(STATUS_OK_1.to_vec());
        let mut bus = FeetechBus::new(t, Family::Sts).with_timing(Duration::from_millis(5), 3);
        bus.ping(1).unwrap();
        assert_eq!(bus.transport().writes().len(), 2);
    }

    #[test]
    fn servo_error_byte_is_reported_without_retry() {
        let mut t = MemoryTransport::new();
        t.push_reply(encode(1, 0x20, &[]).unwrap());
        let mut bus = FeetechBus::new(t, Family::Sts);
        assert!(matches!(
            bus.ping(1),
            Err(DriverError::ServoStatus { id: 1, error: 0x20 })
        ));
        assert_eq!(bus.transport().writes().len(), 1);
    }

    #[test]
    fn gives_up_after_the_attempts() {
        let mut bus = FeetechBus::new(MemoryTransport::new(), Family::Sts)
            .with_timing(Duration::from_millis(1), 3);
        match bus.ping(7) {
            Err(DriverError::RetriesExhausted {
                id: 7,
                attempts: 3,
                last,
            }) => {
                assert!(matches!(*last, DriverError::Timeout { id: 7, .. }));
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(bus.transport().writes().len(), 3);
    }
}
