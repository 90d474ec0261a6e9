//! Dynamixel Protocol 2.0 (OpenManipulator-X; XM430): the framing; the request/reply engine is
//! [`crate::bus`].
//!
//! Packet: `FF FF FD 00 ID LEN_L LEN_H INSTR PARAMS… CRC_L CRC_H`, `LEN = instruction + params + 2`
//! (after byte stuffing), CRC-16 with polynomial 0x8005 (the ROBOTIS table) over everything before it.
//! Byte stuffing: in the instruction and parameters, `FF FF FD` becomes `FF FF FD FD`.
//! A status packet has instruction 0x55, then the error byte, then the data.

use crate::bus::{Decoded, Expect, Framing, SerialBus, Status, need_for_header};
use crate::{DriverError, Transport};

pub use crate::bus::{BROADCAST_ID, DEFAULT_ATTEMPTS, DEFAULT_TIMEOUT};

/// Instruction codes: those shared with Feetech, and the status.
pub mod instr {
    pub use crate::bus::instr::*;
    /// Status (a reply).
    pub const STATUS: u8 = 0x55;
}

/// Control-table addresses of the X series (XM430-W350).
pub mod reg {
    /// Model number, 2 bytes.
    pub const MODEL_NUMBER: u16 = 0;
    /// Firmware version, 1 byte.
    pub const FIRMWARE_VERSION: u16 = 6;
    /// Torque enable, 1 byte.
    pub const TORQUE_ENABLE: u16 = 64;
    /// Profile acceleration, 4 bytes (214.577 rev/min² units, 0 = no limit).
    pub const PROFILE_ACCELERATION: u16 = 108;
    /// Profile velocity, 4 bytes (0.229 rpm units, 0 = no limit).
    pub const PROFILE_VELOCITY: u16 = 112;
    /// Goal position, 4 bytes (signed).
    pub const GOAL_POSITION: u16 = 116;
    /// Present position, 4 bytes (signed).
    pub const PRESENT_POSITION: u16 = 132;
}

/// The packet header.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// Bytes read while looking for one packet before giving up: noise (more than a whole stale reply)
/// and the longest reply armcal asks for.
const MAX_READ_BYTES: usize = 128 + 1024;

const fn crc_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x8005
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

/// The ROBOTIS CRC table (polynomial 0x8005, MSB first), built at compile time.
pub const CRC_TABLE: [u16; 256] = crc_table();

/// CRC-16 as in the ROBOTIS SDK's `updateCRC` (initial value 0).
pub fn crc16(data: &[u8]) -> u16 {
    data.iter().fold(0u16, |crc, &b| {
        let i = usize::from(((crc >> 8) as u8) ^ b);
        (crc << 8) ^ CRC_TABLE[i]
    })
}

/// Insert `FD` after every `FF FF FD`.
pub fn stuff(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len() + 4);
    for &b in bytes {
        out.push(b);
        if out.ends_with(&[0xFF, 0xFF, 0xFD]) {
            out.push(0xFD);
        }
    }
    out
}

/// Remove the `FD` after every `FF FF FD`.
pub fn unstuff(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        out.push(bytes[i]);
        if out.ends_with(&[0xFF, 0xFF, 0xFD]) && bytes.get(i + 1) == Some(&0xFD) {
            i += 1;
        }
        i += 1;
    }
    out
}

/// One packet, unstuffed: an instruction, or a status (`instr` = 0x55, `params[0]` = error byte).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// Servo id.
    pub id: u8,
    /// Instruction.
    pub instr: u8,
    /// Parameters (for a status: error byte, then data).
    pub params: Vec<u8>,
}

/// Encode a packet (stuffing and CRC included).
pub fn encode(id: u8, instr: u8, params: &[u8]) -> Result<Vec<u8>, DriverError> {
    let mut payload = vec![instr];
    payload.extend_from_slice(params);
    let payload = stuff(&payload);
    let len = u16::try_from(payload.len() + 2).map_err(|_| DriverError::Encode {
        reason: format!("{} parameter bytes do not fit one packet", params.len()),
    })?;
    let mut p = HEADER.to_vec();
    p.push(id);
    p.extend_from_slice(&len.to_le_bytes());
    p.extend_from_slice(&payload);
    let crc = crc16(&p);
    p.extend_from_slice(&crc.to_le_bytes());
    Ok(p)
}

/// Check the CRC of a whole frame (header to CRC) and unstuff it.
fn finish(frame: &[u8]) -> Result<Packet, DriverError> {
    let id = frame.get(4).copied().unwrap_or(0);
    let n = frame.len();
    if n < 10 {
        return Err(DriverError::Malformed {
            reason: format!("{n} bytes is too short for a packet"),
        });
    }
    let expected = crc16(&frame[..n - 2]);
    let got = u16::from_le_bytes([frame[n - 2], frame[n - 1]]);
    if expected != got {
        return Err(DriverError::Checksum { id, expected, got });
    }
    let payload = unstuff(&frame[7..n - 2]);
    Ok(Packet {
        id,
        instr: payload[0],
        params: payload[1..].to_vec(),
    })
}

/// The first packet in `bytes` (leading noise skipped), or how many bytes it still needs.
pub fn decode_stream(bytes: &[u8]) -> Result<Decoded<Packet>, DriverError> {
    let Some(start) = bytes.windows(4).position(|w| w == HEADER) else {
        return Ok(Decoded::Need(need_for_header(bytes, &HEADER, 3)));
    };
    let Some(len) = bytes
        .get(start + 5..start + 7)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
    else {
        return Ok(Decoded::Need(start + 7 - bytes.len()));
    };
    if len < 3 {
        return Err(DriverError::Malformed {
            reason: format!("length {len} < 3"),
        });
    }
    let end = start + 7 + len as usize;
    if bytes.len() < end {
        return Ok(Decoded::Need(end - bytes.len()));
    }
    Ok(Decoded::Packet(finish(&bytes[start..end])?, end))
}

/// Decode the first packet in `bytes`: `Ok(None)` while incomplete, else the packet and the bytes consumed.
pub fn decode(bytes: &[u8]) -> Result<Option<(Packet, usize)>, DriverError> {
    Ok(match decode_stream(bytes)? {
        Decoded::Packet(p, used) => Some((p, used)),
        Decoded::Need(_) => None,
    })
}

/// The Dynamixel 2.0 framing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Dynamixel;

impl Framing for Dynamixel {
    type Packet = Packet;
    const MIN_PACKET_BYTES: usize = 10;
    const MAX_READ_BYTES: usize = MAX_READ_BYTES;
    fn encode(&self, id: u8, instr: u8, params: &[u8]) -> Result<Vec<u8>, DriverError> {
        encode(id, instr, params)
    }
    fn decode(&self, bytes: &[u8]) -> Result<Decoded<Packet>, DriverError> {
        decode_stream(bytes)
    }
    /// A status has instruction 0x55 and the error byte first; anything else (an echoed
    /// instruction) is no status.
    fn status(&self, p: Packet) -> Option<Status> {
        match (p.instr, p.params.split_first()) {
            (instr::STATUS, Some((&error, data))) => Some(Status {
                id: p.id,
                error,
                data: data.to_vec(),
            }),
            _ => None,
        }
    }
}

/// A Dynamixel 2.0 bus over a transport.
pub type DynamixelBus<T> = SerialBus<T, Dynamixel>;

impl<T: Transport> SerialBus<T, Dynamixel> {
    /// A bus with the default timeout and attempts.
    pub fn new(transport: T) -> Self {
        Self::with_framing(transport, Dynamixel)
    }

    /// One request to servo `id` and its reply of `data_len` bytes.
    fn one(
        &mut self,
        id: u8,
        code: u8,
        params: &[u8],
        data_len: usize,
    ) -> Result<Vec<u8>, DriverError> {
        let want = Expect { id, data_len };
        Ok(self.transact(id, code, params, &[want])?.concat())
    }

    /// Ping servo `id`: its model number and firmware version.
    pub fn ping(&mut self, id: u8) -> Result<(u16, u8), DriverError> {
        let d = self.one(id, instr::PING, &[], 3)?;
        Ok((u16::from_le_bytes([d[0], d[1]]), d[2]))
    }

    /// Read `len` bytes at `addr` of servo `id`.
    pub fn read(&mut self, id: u8, addr: u16, len: u16) -> Result<Vec<u8>, DriverError> {
        let [a0, a1] = addr.to_le_bytes();
        let [l0, l1] = len.to_le_bytes();
        self.one(id, instr::READ, &[a0, a1, l0, l1], len.into())
    }

    /// Write `data` at `addr` of servo `id` and wait for its status.
    pub fn write(&mut self, id: u8, addr: u16, data: &[u8]) -> Result<(), DriverError> {
        let mut params = addr.to_le_bytes().to_vec();
        params.extend_from_slice(data);
        self.one(id, instr::WRITE, &params, 0).map(|_| ())
    }

    /// Write `len` bytes at `addr` of several servos in one packet (no reply).
    pub fn sync_write(
        &mut self,
        addr: u16,
        len: u16,
        items: &[(u8, Vec<u8>)],
    ) -> Result<(), DriverError> {
        let mut params = addr.to_le_bytes().to_vec();
        params.extend_from_slice(&len.to_le_bytes());
        for (id, data) in items {
            if data.len() != len as usize {
                return Err(DriverError::Encode {
                    reason: format!("servo {id}: {} bytes, not {len}", data.len()),
                });
            }
            params.push(*id);
            params.extend_from_slice(data);
        }
        self.send(BROADCAST_ID, instr::SYNC_WRITE, &params)
    }

    /// Read `len` bytes at `addr` of several servos in one request.
    pub fn sync_read(
        &mut self,
        addr: u16,
        len: u16,
        ids: &[u8],
    ) -> Result<Vec<Vec<u8>>, DriverError> {
        let mut params = addr.to_le_bytes().to_vec();
        params.extend_from_slice(&len.to_le_bytes());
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

    /// Switch the torque of servo `id` on or off.
    pub fn set_torque(&mut self, id: u8, on: bool) -> Result<(), DriverError> {
        self.write(id, reg::TORQUE_ENABLE, &[u8::from(on)])
    }

    /// Profile velocity of servo `id` (raw units of 0.229 rpm; 0 = unlimited).
    pub fn write_profile_velocity_raw(&mut self, id: u8, v: u32) -> Result<(), DriverError> {
        self.write(id, reg::PROFILE_VELOCITY, &v.to_le_bytes())
    }

    /// Profile acceleration of servo `id` (raw units of 214.577 rev/min²; 0 = unlimited).
    pub fn write_profile_acceleration_raw(&mut self, id: u8, a: u32) -> Result<(), DriverError> {
        self.write(id, reg::PROFILE_ACCELERATION, &a.to_le_bytes())
    }

    /// Goal positions of several servos in one sync write.
    pub fn sync_write_goal_positions_ticks(
        &mut self,
        goals: &[(u8, i32)],
    ) -> Result<(), DriverError> {
        let items: Vec<_> = goals
            .iter()
            .map(|&(id, t)| (id, t.to_le_bytes().to_vec()))
            .collect();
        self.sync_write(reg::GOAL_POSITION, 4, &items)
    }

    /// Present positions of several servos in one sync read.
    pub fn sync_read_present_positions_ticks(
        &mut self,
        ids: &[u8],
    ) -> Result<Vec<i32>, DriverError> {
        let out = self.sync_read(reg::PRESENT_POSITION, 4, ids)?;
        Ok(out
            .iter()
            .map(|d| i32::from_le_bytes([d[0], d[1], d[2], d[3]]))
            .collect())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use std::time::Duration;

    use super::*;
    use crate::MemoryTransport;

    // Golden vectors from the ROBOTIS e-Manual, Protocol 2.0 examples.
    const PING_1: [u8; 10] = [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E];
    /// Status to ping: model 1030 (0x0406), firmware 0x26.
    const PING_STATUS_1: [u8; 14] = [
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x55, 0x00, 0x06, 0x04, 0x26, 0x65, 0x5D,
    ];
    /// Read 4 bytes at 132 (present position) of id 1.
    const READ_1: [u8; 14] = [
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x02, 0x84, 0x00, 0x04, 0x00, 0x1D, 0x15,
    ];
    /// Its status: position 166.
    const READ_STATUS_1: [u8; 15] = [
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x08, 0x00, 0x55, 0x00, 0xA6, 0x00, 0x00, 0x00, 0x8C, 0xC0,
    ];
    /// Write 512 at 116 (goal position) of id 1.
    const WRITE_1: [u8; 16] = [
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x09, 0x00, 0x03, 0x74, 0x00, 0x00, 0x02, 0x00, 0x00, 0xCA,
        0x89,
    ];
    const WRITE_STATUS_1: [u8; 11] = [
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x04, 0x00, 0x55, 0x00, 0xA1, 0x0C,
    ];
    /// Sync write goal position: id 1 ← 150, id 2 ← 170.
    const SYNC_WRITE: [u8; 24] = [
        0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x11, 0x00, 0x83, 0x74, 0x00, 0x04, 0x00, 0x01, 0x96, 0x00,
        0x00, 0x00, 0x02, 0xAA, 0x00, 0x00, 0x00, 0x82, 0x87,
    ];
    /// Sync read present position of ids 1 and 2.
    const SYNC_READ: [u8; 16] = [
        0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x09, 0x00, 0x82, 0x84, 0x00, 0x04, 0x00, 0x01, 0x02, 0xCE,
        0xFA,
    ];

    #[test]
    fn crc_table_starts_as_robotis() {
        assert_eq!(
            &CRC_TABLE[..8],
            &[
                0x0000, 0x8005, 0x800F, 0x000A, 0x801B, 0x001E, 0x0014, 0x8011
            ]
        );
        assert_eq!(CRC_TABLE[255], 0x0202);
    }

    #[test]
    fn golden_instruction_packets() {
        assert_eq!(encode(1, instr::PING, &[]).unwrap(), PING_1);
        assert_eq!(
            encode(1, instr::READ, &[0x84, 0x00, 0x04, 0x00]).unwrap(),
            READ_1
        );
        assert_eq!(
            encode(1, instr::WRITE, &[0x74, 0x00, 0x00, 0x02, 0x00, 0x00]).unwrap(),
            WRITE_1
        );
        let mut bus = DynamixelBus::new(MemoryTransport::new());
        bus.sync_write_goal_positions_ticks(&[(1, 150), (2, 170)])
            .unwrap();
        assert_eq!(bus.transport().written(), SYNC_WRITE);
    }

    #[test]
    fn golden_status_packets_decode() {
        for (bytes, want) in [
            (&PING_STATUS_1[..], vec![0x00, 0x06, 0x04, 0x26]),
            (&READ_STATUS_1[..], vec![0x00, 0xA6, 0x00, 0x00, 0x00]),
            (&WRITE_STATUS_1[..], vec![0x00]),
        ] {
            let (p, used) = decode(bytes).unwrap().unwrap();
            assert_eq!(
                (p.id, p.instr, p.params, used),
                (1, instr::STATUS, want, bytes.len())
            );
        }
    }

    #[test]
    fn bus_ping_read_write_sync_read_on_scripted_bytes() {
        let mut t = MemoryTransport::new();
        t.push_reply(PING_STATUS_1.to_vec());
        t.push_reply(READ_STATUS_1.to_vec());
        t.push_reply(WRITE_STATUS_1.to_vec());
        let mut two = READ_STATUS_1.to_vec();
        two.extend(encode(2, instr::STATUS, &[0x00, 0xFF, 0xFF, 0xFF, 0xFF]).unwrap());
        t.push_reply(two);
        let mut bus = DynamixelBus::new(t);
        assert_eq!(bus.ping(1).unwrap(), (1030, 0x26));
        assert_eq!(
            bus.read(1, reg::PRESENT_POSITION, 4).unwrap(),
            vec![0xA6, 0, 0, 0]
        );
        bus.write(1, reg::GOAL_POSITION, &512i32.to_le_bytes())
            .unwrap();
        assert_eq!(
            bus.sync_read_present_positions_ticks(&[1, 2]).unwrap(),
            vec![166, -1]
        );
        let w = bus.transport().writes();
        assert_eq!(
            (&w[0][..], &w[1][..], &w[2][..], &w[3][..]),
            (&PING_1[..], &READ_1[..], &WRITE_1[..], &SYNC_READ[..])
        );
    }

    #[test]
    fn byte_stuffing_round_trips_and_counts_in_length() {
        let raw = [0x03, 0x10, 0x00, 0xFF, 0xFF, 0xFD, 0x01];
        let stuffed = stuff(&raw);
        assert_eq!(
            stuffed,
            vec![0x03, 0x10, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0x01]
        );
        assert_eq!(unstuff(&stuffed), raw);
        let p = encode(1, raw[0], &raw[1..]).unwrap();
        assert_eq!(u16::from_le_bytes([p[5], p[6]]), 10);
        let (back, _) = decode(&p).unwrap().unwrap();
        assert_eq!(back.params, raw[1..].to_vec());
    }

    #[test]
    fn corrupted_crc_is_an_error_and_is_retried() {
        let mut bad = WRITE_STATUS_1.to_vec();
        bad[9] ^= 0x01;
        assert!(matches!(
            decode(&bad),
            Err(DriverError::Checksum { id: 1, .. })
        ));
        let mut t = MemoryTransport::new();
        t.push_reply(bad);
        t.push_reply(WRITE_STATUS_1.to_vec());
        let mut bus = DynamixelBus::new(t).with_timing(Duration::from_millis(5), 3);
        bus.set_torque(1, true).unwrap();
        assert_eq!(bus.transport().writes().len(), 2);
    }

    #[test]
    fn servo_error_is_not_retried() {
        let mut t = MemoryTransport::new();
        t.push_reply(encode(1, instr::STATUS, &[0x80]).unwrap());
        let mut bus = DynamixelBus::new(t);
        assert!(matches!(
            bus.set_torque(1, true),
            Err(DriverError::ServoStatus { id: 1, error: 0x80 })
        ));
        assert_eq!(bus.transport().writes().len(), 1);
    }

    #[test]
    fn an_echoed_request_and_a_late_reply_are_discarded() {
        // The adapter echoes the request; then servo 2's late status; then servo 1's answer.
        let mut t = MemoryTransport::new();
        let mut bytes = READ_1.to_vec();
        bytes.extend(encode(2, instr::STATUS, &[0x00, 1, 2, 3, 4]).unwrap());
        bytes.extend(READ_STATUS_1);
        t.push_reply(bytes);
        let mut bus = DynamixelBus::new(t).with_timing(Duration::from_millis(5), 3);
        assert_eq!(
            bus.read(1, reg::PRESENT_POSITION, 4).unwrap(),
            vec![0xA6, 0, 0, 0]
        );
        assert_eq!(bus.transport().writes().len(), 1);
    }
}
