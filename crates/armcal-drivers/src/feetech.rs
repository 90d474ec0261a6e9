//! Feetech STS/SCS serial servos (STS3215 in the SO-100 and SO-101): the framing and the register
//! encoding; the request/reply engine is [`crate::bus`].
//!
//! Packet: `FF FF ID LEN INSTR PARAMS… CHK`, `LEN = params + 2`, `CHK = !(ID + LEN + INSTR + Σparams) & 0xFF`.
//! A status packet has the same frame with the error byte in place of the instruction.
//! STS registers are little-endian, SCS registers big-endian.

use crate::bus::{
    Cap, Codec, ControlTable, Decoded, Framing, Register, SerialBus, Status, need_for_header,
};
use crate::{DriverError, Transport};

pub use crate::bus::{BROADCAST_ID, DEFAULT_ATTEMPTS, DEFAULT_TIMEOUT, instr};

/// Register addresses other code names; every register armcal uses, with its width and unit, is
/// in the control tables [`STS3215`] and [`SCS`].
pub mod reg {
    /// Goal position, 2 bytes.
    pub const GOAL_POSITION: u16 = 42;
    /// Present position, 2 bytes.
    pub const PRESENT_POSITION: u16 = 56;
}

/// The STS3215's control table (STS memory table).
pub const STS3215: ControlTable = ControlTable {
    torque_enable: Register::new(40, 1),
    goal_position: Register::new(reg::GOAL_POSITION, 2),
    present_position: Register::new(reg::PRESENT_POSITION, 2),
    // Goal speed (46): steps per second, 15 magnitude bits (bit 15 is the sign); 0 = no limit.
    speed: Some(Cap::new(Register::new(46, 2), 1.0, 0x7FFF)),
    // Acceleration (41): 100 steps/s² (8.7°/s²) a unit, at most 254; 0 = no limit.
    acceleration: Some(Cap::new(Register::new(41, 1), 100.0, 254)),
    sync_read: true,
    ping_bytes: 0,
};

/// SCS servos: the same addresses (big-endian), no sync read, and speed units armcal does not know.
pub const SCS: ControlTable = ControlTable {
    speed: None,
    acceleration: None,
    sync_read: false,
    ..STS3215
};

/// Bytes read while looking for one packet before giving up: more than a whole stale reply.
const MAX_READ_BYTES: usize = 64 + 2 + 255;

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

/// The first packet in `bytes` (leading noise and extra `FF` skipped), or how many bytes it still
/// needs. A checksum error is an error.
pub fn decode_stream(bytes: &[u8]) -> Result<Decoded<Packet>, DriverError> {
    const HEADER: [u8; 2] = [0xFF, 0xFF];
    let Some(start) = bytes.windows(2).position(|w| w == HEADER) else {
        return Ok(Decoded::Need(need_for_header(bytes, &HEADER, 2)));
    };
    // Skip extra 0xFF before the id (an id is never 0xFF).
    let mut i = start + 2;
    while bytes.get(i) == Some(&0xFF) {
        i += 1;
    }
    let (Some(&id), Some(&len)) = (bytes.get(i), bytes.get(i + 1)) else {
        return Ok(Decoded::Need(i + 2 - bytes.len()));
    };
    if len < 2 {
        return Err(DriverError::Malformed {
            reason: format!("length byte {len} < 2"),
        });
    }
    let end = i + 2 + len as usize;
    if bytes.len() < end {
        return Ok(Decoded::Need(end - bytes.len()));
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
    let packet = Packet {
        id,
        code: bytes[i + 2],
        params: bytes[i + 3..end - 1].to_vec(),
    };
    Ok(Decoded::Packet(packet, end))
}

/// Decode the first packet in `bytes`: `Ok(None)` while incomplete, else the packet and the bytes consumed
/// (leading garbage included). A checksum error consumes the bad packet.
pub fn decode(bytes: &[u8]) -> Result<Option<(Packet, usize)>, DriverError> {
    Ok(decode_stream(bytes)?.packet())
}

/// The Feetech framing, with the servo family (register byte order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Feetech {
    /// STS or SCS.
    pub family: Family,
}

impl Framing for Feetech {
    type Packet = Packet;
    const MIN_PACKET_BYTES: usize = 6;
    const MAX_READ_BYTES: usize = MAX_READ_BYTES;
    const CODEC: Codec<Packet> = Codec {
        encode,
        decode: decode_stream,
    };
    /// Every Feetech packet reads as a status (the engine discards our own request echoed back).
    fn status(&self, p: Packet) -> Option<Status> {
        Some(Status {
            id: p.id,
            error: p.code,
            data: p.params,
        })
    }
    /// Addresses and lengths are one byte.
    fn word(&self, v: u16) -> Result<Vec<u8>, DriverError> {
        u8::try_from(v)
            .map(|b| vec![b])
            .map_err(|_| DriverError::Encode {
                reason: format!("address or length {v} does not fit one byte"),
            })
    }
    /// Two-byte registers in the family's byte order, with the STS sign in bit 15.
    fn value_bytes(&self, reg: Register, value: i32) -> Result<Vec<u8>, DriverError> {
        match reg.bytes {
            2 => Ok(self.family.position_bytes(value)?.to_vec()),
            _ => u8::try_from(value)
                .map(|b| vec![b])
                .map_err(|_| DriverError::Encode {
                    reason: format!("{value} does not fit the 1-byte register {}", reg.addr),
                }),
        }
    }
    fn value_from(&self, reg: Register, bytes: &[u8]) -> i32 {
        match (reg.bytes, bytes) {
            (2, [a, b, ..]) => self.family.position_from([*a, *b]),
            (_, [a, ..]) => i32::from(*a),
            _ => 0,
        }
    }
    fn table(&self) -> ControlTable {
        match self.family {
            Family::Sts => STS3215,
            Family::Scs => SCS,
        }
    }
}

/// A Feetech bus over a transport.
pub type FeetechBus<T> = SerialBus<T, Feetech>;

impl<T: Transport> SerialBus<T, Feetech> {
    /// A bus with the default timeout and attempts.
    pub fn new(transport: T, family: Family) -> Self {
        Self::with_framing(transport, Feetech { family })
    }

    /// The servo family.
    pub fn family(&self) -> Family {
        self.framing().family
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use std::time::Duration;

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
        assert_eq!(encode(1, instr::READ, &[0x38, 2]).unwrap(), READ_POS_1);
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
    fn golden_sync_read_and_replies_in_order() {
        let mut t = MemoryTransport::new();
        let mut replies = encode(1, 0, &[0x00, 0x08]).unwrap();
        replies.extend(encode(2, 0, &[0x05, 0x80]).unwrap());
        t.push_reply(replies);
        let mut bus = FeetechBus::new(t, Family::Sts);
        assert_eq!(
            bus.present_positions_ticks(&[1, 2]).unwrap(),
            vec![2048, -5]
        );
        // LEN = 2 ids + 4 = 6; sum = FE+06+82+38+02+01+02 = 0x1C3 → !0xC3 = 0x3C.
        assert_eq!(
            bus.transport().written(),
            [0xFF, 0xFF, 0xFE, 0x06, 0x82, 0x38, 0x02, 0x01, 0x02, 0x3C]
        );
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

    #[test]
    fn a_late_reply_of_another_servo_or_request_is_discarded_not_taken() {
        let mut t = MemoryTransport::new();
        // Waiting for servo 1's write status: a late status of servo 2, then a late 2-byte read reply of
        // servo 1 (another instruction's shape), then the real status.
        let mut bytes = encode(2, 0, &[]).unwrap();
        bytes.extend(encode(1, 0, &[0x00, 0x08]).unwrap());
        bytes.extend(STATUS_OK_1);
        t.push_reply(bytes);
        let mut bus = FeetechBus::new(t, Family::Sts).with_timing(Duration::from_millis(5), 3);
        bus.set_torque(1, true).unwrap();
        assert_eq!(bus.transport().writes().len(), 1, "no retry needed");
    }

    #[test]
    fn our_own_request_echoed_back_is_not_a_servo_error() {
        // A half-duplex adapter without echo suppression: the request comes back before the reply.
        // Read as a status it would be servo 1 reporting error byte 0x02.
        let mut t = MemoryTransport::new();
        let mut bytes = READ_POS_1.to_vec();
        bytes.extend(encode(1, 0, &[0x00, 0x08]).unwrap());
        t.push_reply(bytes);
        let mut bus = FeetechBus::new(t, Family::Sts);
        assert_eq!(bus.present_position_ticks(1).unwrap(), 2048);
    }

    #[test]
    fn a_failed_sync_read_names_the_servo_not_the_broadcast_id() {
        let mut t = MemoryTransport::new();
        for _ in 0..2 {
            // Servo 1 answers, servo 2 never does.
            t.push_reply(encode(1, 0, &[0x00, 0x08]).unwrap());
        }
        let mut bus = FeetechBus::new(t, Family::Sts).with_timing(Duration::from_millis(1), 2);
        let e = bus.present_positions_ticks(&[1, 2]).unwrap_err();
        assert!(
            matches!(
                &e,
                DriverError::RetriesExhausted {
                    id: 2,
                    attempts: 2,
                    ..
                }
            ),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(text.contains("servo 2") && !text.contains("254"), "{text}");
    }

    #[test]
    fn only_foreign_replies_end_in_an_unmatched_error_naming_both_servos() {
        let mut t = MemoryTransport::new();
        t.push_reply(encode(3, 0, &[]).unwrap());
        let mut bus = FeetechBus::new(t, Family::Sts).with_timing(Duration::from_millis(1), 1);
        match bus.ping(1) {
            Err(DriverError::RetriesExhausted { id: 1, last, .. }) => {
                assert!(
                    matches!(
                        *last,
                        DriverError::Unmatched {
                            id: 1,
                            discarded: 1,
                            last_id: 3,
                            last_len: 0
                        }
                    ),
                    "{last:?}"
                );
            }
            other => panic!("{other:?}"),
        }
    }
}
