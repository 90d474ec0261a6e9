//! Dynamixel Protocol 2.0 (OpenManipulator-X; XM430): the framing; the request/reply engine is
//! [`crate::bus`].
//!
//! Packet: `FF FF FD 00 ID LEN_L LEN_H INSTR PARAMS… CRC_L CRC_H`, `LEN = instruction + params + 2`
//! (after byte stuffing), CRC-16 with polynomial 0x8005 (the ROBOTIS table) over everything before it.
//! Byte stuffing: in the instruction and parameters, `FF FF FD` becomes `FF FF FD FD`.
//! A status packet has instruction 0x55, then the error byte, then the data.

use crate::bus::{
    Cap, Codec, ControlTable, Decoded, Framing, Register, SerialBus, Status, need_for_header,
};
use crate::{DriverError, Transport};

pub use crate::bus::{BROADCAST_ID, DEFAULT_ATTEMPTS, DEFAULT_TIMEOUT};

/// Instruction codes: those shared with Feetech, and the status.
pub mod instr {
    pub use crate::bus::instr::*;
    /// Status (a reply).
    pub const STATUS: u8 = 0x55;
}

/// Control-table addresses other code names; the registers armcal commands, with their widths
/// and units, are in [`XM430`].
pub mod reg {
    /// Model number, 2 bytes.
    pub const MODEL_NUMBER: u16 = 0;
    /// Firmware version, 1 byte.
    pub const FIRMWARE_VERSION: u16 = 6;
}

/// Ticks per revolution of the X series.
const TICKS_PER_REV: f64 = 4096.0;
/// Profile velocity unit: 0.229 rev/min, in ticks per second.
const VELOCITY_TICKS_PER_UNIT: f64 = 0.229 * TICKS_PER_REV / 60.0;
/// Profile acceleration unit: 214.577 rev/min², in ticks per second².
const ACCELERATION_TICKS_PER_UNIT: f64 = 214.577 * TICKS_PER_REV / 3600.0;
/// Largest profile velocity and acceleration (the X series' range).
const MAX_PROFILE_RAW: u32 = 32_767;

/// The X series' control table (XM430-W350): positions signed, 4 bytes, little-endian.
pub const XM430: ControlTable = ControlTable {
    torque_enable: Register::new(64, 1),
    goal_position: Register::new(116, 4),
    present_position: Register::new(132, 4),
    // Profile velocity (112): 0.229 rev/min a unit; 0 = no limit.
    speed: Some(Cap::new(
        Register::new(112, 4),
        VELOCITY_TICKS_PER_UNIT,
        MAX_PROFILE_RAW,
    )),
    // Profile acceleration (108): 214.577 rev/min² a unit; 0 = no limit.
    acceleration: Some(Cap::new(
        Register::new(108, 4),
        ACCELERATION_TICKS_PER_UNIT,
        MAX_PROFILE_RAW,
    )),
    sync_read: true,
    ping_bytes: 3,
};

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
    Ok(decode_stream(bytes)?.packet())
}

/// The Dynamixel 2.0 framing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Dynamixel;

impl Framing for Dynamixel {
    type Packet = Packet;
    const MIN_PACKET_BYTES: usize = 10;
    const MAX_READ_BYTES: usize = MAX_READ_BYTES;
    const CODEC: Codec<Packet> = Codec {
        encode,
        decode: decode_stream,
    };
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
    /// Addresses and lengths are two bytes, little-endian.
    fn word(&self, v: u16) -> Result<Vec<u8>, DriverError> {
        Ok(v.to_le_bytes().to_vec())
    }
    /// Little-endian, two's complement.
    fn value_bytes(&self, reg: Register, value: i32) -> Result<Vec<u8>, DriverError> {
        let out_of_range = || DriverError::Encode {
            reason: format!(
                "{value} does not fit the {}-byte register {}",
                reg.bytes, reg.addr
            ),
        };
        match reg.bytes {
            1 => u8::try_from(value)
                .map(|b| vec![b])
                .map_err(|_| out_of_range()),
            2 => i16::try_from(value)
                .map(|v| v.to_le_bytes().to_vec())
                .map_err(|_| out_of_range()),
            _ => Ok(value.to_le_bytes().to_vec()),
        }
    }
    fn value_from(&self, _reg: Register, bytes: &[u8]) -> i32 {
        match bytes {
            [a] => i32::from(*a),
            [a, b] => i32::from(i16::from_le_bytes([*a, *b])),
            [a, b, c, d, ..] => i32::from_le_bytes([*a, *b, *c, *d]),
            _ => 0,
        }
    }
    fn table(&self) -> ControlTable {
        XM430
    }
}

/// A Dynamixel 2.0 bus over a transport.
pub type DynamixelBus<T> = SerialBus<T, Dynamixel>;

impl<T: Transport> SerialBus<T, Dynamixel> {
    /// A bus with the default timeout and attempts.
    pub fn new(transport: T) -> Self {
        Self::with_framing(transport, Dynamixel)
    }

    /// Ping servo `id`: its model number and firmware version.
    pub fn model(&mut self, id: u8) -> Result<(u16, u8), DriverError> {
        let d = self.ping(id)?;
        Ok((u16::from_le_bytes([d[0], d[1]]), d[2]))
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
        assert_eq!(bus.model(1).unwrap(), (1030, 0x26));
        assert_eq!(
            bus.read(1, XM430.present_position.addr, 4).unwrap(),
            vec![0xA6, 0, 0, 0]
        );
        bus.write(1, XM430.goal_position.addr, &512i32.to_le_bytes())
            .unwrap();
        assert_eq!(bus.present_positions_ticks(&[1, 2]).unwrap(), vec![166, -1]);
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
            bus.read(1, XM430.present_position.addr, 4).unwrap(),
            vec![0xA6, 0, 0, 0]
        );
        assert_eq!(bus.transport().writes().len(), 1);
    }
}
