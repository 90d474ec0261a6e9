//! An in-process servo-bus emulator on a pseudo-terminal: a Feetech or a Dynamixel bus (a register table
//! per servo id) that speaks the real protocol, so the real serial code ([`crate::SerialTransport`], opened by
//! the pty's path) is tested byte for byte. Faults can be injected into its replies.
//!
//! Behaviour: a goal position write moves the present position there at once (Dynamixel: only while torque
//! is on; Feetech: and switches torque on, as the STS does). Sync writes get no reply; a sync read (Dynamixel,
//! Feetech STS; an SCS bus ignores it) gets one status per listed servo, in order.

use std::collections::{BTreeMap, VecDeque};
use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use serialport::{SerialPort, TTYPort};

use crate::feetech::{self, Family};
use crate::{DriverError, dynamixel};

/// How long the emulator thread blocks on a read: short, so that dropping the emulator is quick.
const POLL: Duration = Duration::from_millis(2);
/// Size of each servo's register table: covers both families' control tables.
const TABLE_BYTES: usize = 256;
/// Model number answered by emulated Dynamixels (XM430-W350).
pub const DXL_MODEL: u16 = 1020;
/// Firmware version answered by emulated Dynamixels.
pub const DXL_FIRMWARE: u8 = 52;
/// Feetech status error bit for an unknown instruction.
const FEETECH_INSTRUCTION_ERROR: u8 = 0x40;
/// Dynamixel status error number for an unknown instruction.
const DXL_INSTRUCTION_ERROR: u8 = 0x02;

/// Which protocol the bus speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// Feetech STS (little-endian) or SCS (big-endian).
    Feetech(Family),
    /// Dynamixel Protocol 2.0.
    Dynamixel,
}

/// A fault applied to the next reply packet (one fault per packet, in the order injected).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// Send nothing.
    NoReply,
    /// Flip the bits of the last checksum/CRC byte.
    CorruptChecksum,
    /// Send only the first `keep` bytes.
    Truncate {
        /// Bytes sent.
        keep: usize,
    },
    /// Answer with this error byte in the status.
    ErrorByte(u8),
    /// Answer as servo id + 1.
    WrongId,
    /// Send a few noise bytes before the reply.
    LeadingNoise,
    /// Send the reply this late (the emulator answers nothing meanwhile), e.g. after the client's
    /// timeout, so that it arrives while the client waits for its next request's reply.
    Late {
        /// Delay, milliseconds.
        ms: u64,
    },
    /// Send the reply correctly (a placeholder, to fault a later packet of a sync read).
    None,
}

#[derive(Debug)]
struct Shared {
    protocol: Protocol,
    servos: BTreeMap<u8, Vec<u8>>,
    faults: VecDeque<Fault>,
    requests: usize,
    bad_requests: usize,
    replies_sent: usize,
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A running emulated bus. Open [`BusEmulator::path`] with [`crate::SerialTransport::open`].
/// The thread stops when this value is dropped.
pub struct BusEmulator {
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    path: String,
}

impl BusEmulator {
    /// Start a bus with servos `ids` (registers all zero, Dynamixel model and firmware filled in).
    pub fn start(protocol: Protocol, ids: &[u8]) -> Result<Self, DriverError> {
        let serial = |source| DriverError::Serial {
            port: "pty".into(),
            source,
        };
        let (mut master, slave) = TTYPort::pair().map_err(serial)?;
        master.set_timeout(POLL).map_err(serial)?;
        let path = slave.name().ok_or_else(|| DriverError::Malformed {
            reason: "pty has no name".into(),
        })?;
        // Close our end of the slave, whose lock would keep the client (opening by path) out.
        drop(slave);
        let mut servos = BTreeMap::new();
        for &id in ids {
            let mut t = vec![0u8; TABLE_BYTES];
            if protocol == Protocol::Dynamixel {
                t[0..2].copy_from_slice(&DXL_MODEL.to_le_bytes());
                t[usize::from(dynamixel::reg::FIRMWARE_VERSION)] = DXL_FIRMWARE;
            }
            servos.insert(id, t);
        }
        let shared = Arc::new(Mutex::new(Shared {
            protocol,
            servos,
            faults: VecDeque::new(),
            requests: 0,
            bad_requests: 0,
            replies_sent: 0,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (Arc::clone(&shared), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("armcal-bus-emulator".into())
            .spawn(move || run(&mut master, &s, &st))
            .map_err(|source| DriverError::Io {
                context: "starting the emulator thread".into(),
                source,
            })?;
        Ok(Self {
            shared,
            stop,
            thread: Some(thread),
            path,
        })
    }

    /// The pty's path (`/dev/pts/N`).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Apply `fault` to the next reply packet not yet faulted.
    pub fn inject(&self, fault: Fault) {
        lock(&self.shared).faults.push_back(fault);
    }

    /// Faults not yet used.
    pub fn pending_faults(&self) -> usize {
        lock(&self.shared).faults.len()
    }

    /// Well-formed instruction packets received so far (retries included).
    pub fn requests(&self) -> usize {
        lock(&self.shared).requests
    }

    /// Instruction packets received with a bad checksum or malformed.
    pub fn bad_requests(&self) -> usize {
        lock(&self.shared).bad_requests
    }

    /// Reply packets sent (faulted ones included, dropped ones not).
    pub fn replies_sent(&self) -> usize {
        lock(&self.shared).replies_sent
    }

    /// `len` register bytes of servo `id` from `addr`.
    pub fn registers(&self, id: u8, addr: usize, len: usize) -> Option<Vec<u8>> {
        lock(&self.shared)
            .servos
            .get(&id)
            .and_then(|t| t.get(addr..addr + len))
            .map(<[u8]>::to_vec)
    }

    /// Set register bytes of servo `id` (e.g. a present position).
    pub fn set_registers(&self, id: u8, addr: usize, bytes: &[u8]) {
        if let Some(dst) = lock(&self.shared)
            .servos
            .get_mut(&id)
            .and_then(|t| t.get_mut(addr..addr + bytes.len()))
        {
            dst.copy_from_slice(bytes);
        }
    }
}

impl Drop for BusEmulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A reply before encoding: servo id, error byte, data.
type Reply = (u8, u8, Vec<u8>);

fn run(master: &mut TTYPort, shared: &Mutex<Shared>, stop: &AtomicBool) {
    let mut rx: Vec<u8> = Vec::new();
    let mut buf = [0u8; 512];
    while !stop.load(Ordering::SeqCst) {
        match master.read(&mut buf) {
            Ok(n) => rx.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::Interrupted => {}
            Err(_) => std::thread::sleep(POLL),
        }
        loop {
            let protocol = lock(shared).protocol;
            let decoded = match protocol {
                Protocol::Feetech(_) => {
                    feetech::decode(&rx).map(|o| o.map(|(p, n)| ((p.id, p.code, p.params), n)))
                }
                Protocol::Dynamixel => {
                    dynamixel::decode(&rx).map(|o| o.map(|(p, n)| ((p.id, p.instr, p.params), n)))
                }
            };
            match decoded {
                Ok(Some(((id, code, params), used))) => {
                    rx.drain(..used);
                    let (out, delay) = {
                        let mut s = lock(shared);
                        s.requests += 1;
                        let replies = match protocol {
                            Protocol::Feetech(_) => feetech_handle(&mut s, id, code, &params),
                            Protocol::Dynamixel => dynamixel_handle(&mut s, id, code, &params),
                        };
                        encode_with_faults(&mut s, protocol, replies)
                    };
                    if let Some(delay) = delay {
                        std::thread::sleep(delay);
                    }
                    if !out.is_empty() {
                        let _ = master.write_all(&out);
                        let _ = master.flush();
                    }
                }
                Ok(None) => break,
                Err(_) => {
                    lock(shared).bad_requests += 1;
                    // Resynchronise after the start of the bad packet.
                    let skip = rx
                        .iter()
                        .position(|&b| b == 0xFF)
                        .map_or(rx.len(), |p| p + 1);
                    rx.drain(..skip);
                }
            }
        }
    }
}

/// The reply bytes, and how long to wait before sending them.
fn encode_with_faults(
    s: &mut Shared,
    protocol: Protocol,
    replies: Vec<Reply>,
) -> (Vec<u8>, Option<Duration>) {
    let mut out = Vec::new();
    let mut delay = None;
    for (id, err, data) in replies {
        let fault = s.faults.pop_front().unwrap_or(Fault::None);
        let (id, err) = match fault {
            Fault::ErrorByte(e) => (id, e),
            Fault::WrongId => (id.wrapping_add(1), err),
            _ => (id, err),
        };
        let packet = match protocol {
            Protocol::Feetech(_) => feetech::encode(id, err, &data),
            Protocol::Dynamixel => {
                let mut p = vec![err];
                p.extend_from_slice(&data);
                dynamixel::encode(id, dynamixel::instr::STATUS, &p)
            }
        };
        let Ok(mut packet) = packet else { continue };
        match fault {
            Fault::NoReply => continue,
            Fault::CorruptChecksum => {
                if let Some(last) = packet.last_mut() {
                    *last = !*last;
                }
            }
            Fault::Truncate { keep } => packet.truncate(keep),
            Fault::LeadingNoise => out.extend_from_slice(&[0x00, 0x5A, 0xFF, 0x13]),
            Fault::Late { ms } => delay = Some(Duration::from_millis(ms)),
            Fault::ErrorByte(_) | Fault::WrongId | Fault::None => {}
        }
        s.replies_sent += 1;
        out.extend_from_slice(&packet);
    }
    (out, delay)
}

/// Write `data` at `addr` of a register table, ignoring bytes past its end.
fn store(table: &mut [u8], addr: usize, data: &[u8]) {
    for (k, &b) in data.iter().enumerate() {
        if let Some(r) = table.get_mut(addr + k) {
            *r = b;
        }
    }
}

fn load(table: &[u8], addr: usize, len: usize) -> Option<Vec<u8>> {
    table.get(addr..addr + len).map(<[u8]>::to_vec)
}

fn feetech_write(table: &mut [u8], addr: usize, data: &[u8]) {
    store(table, addr, data);
    let goal = usize::from(feetech::reg::GOAL_POSITION);
    if addr <= goal && addr + data.len() >= goal + 2 {
        let g = [table[goal], table[goal + 1]];
        store(table, usize::from(feetech::reg::PRESENT_POSITION), &g);
        table[usize::from(feetech::STS3215.torque_enable.addr)] = 1;
    }
}

fn feetech_handle(s: &mut Shared, id: u8, code: u8, params: &[u8]) -> Vec<Reply> {
    if id == feetech::BROADCAST_ID {
        return match (code, params) {
            (feetech::instr::SYNC_WRITE, [addr, len, items @ ..]) => {
                let len = usize::from(*len);
                for item in items.chunks_exact(len + 1) {
                    if let Some(t) = s.servos.get_mut(&item[0]) {
                        feetech_write(t, usize::from(*addr), &item[1..]);
                    }
                }
                vec![]
            }
            (feetech::instr::SYNC_READ, [addr, len, ids @ ..])
                if s.protocol == Protocol::Feetech(Family::Sts) =>
            {
                ids.iter()
                    .filter_map(|i| {
                        s.servos
                            .get(i)
                            .and_then(|t| load(t, usize::from(*addr), usize::from(*len)))
                            .map(|d| (*i, 0, d))
                    })
                    .collect()
            }
            _ => vec![],
        };
    }
    let Some(t) = s.servos.get_mut(&id) else {
        return vec![];
    };
    let reply = match (code, params) {
        (feetech::instr::PING, _) => Some(vec![]),
        (feetech::instr::READ, [addr, len]) => load(t, usize::from(*addr), usize::from(*len)),
        (feetech::instr::WRITE, [addr, data @ ..]) => {
            feetech_write(t, usize::from(*addr), data);
            Some(vec![])
        }
        _ => None,
    };
    match reply {
        Some(d) => vec![(id, 0, d)],
        None => vec![(id, FEETECH_INSTRUCTION_ERROR, vec![])],
    }
}

fn dxl_write(table: &mut [u8], addr: usize, data: &[u8]) {
    store(table, addr, data);
    let goal = usize::from(dynamixel::XM430.goal_position.addr);
    let torque_on = table.get(usize::from(dynamixel::XM430.torque_enable.addr)) == Some(&1);
    if torque_on && addr <= goal && addr + data.len() >= goal + 4 {
        let g = [
            table[goal],
            table[goal + 1],
            table[goal + 2],
            table[goal + 3],
        ];
        store(
            table,
            usize::from(dynamixel::XM430.present_position.addr),
            &g,
        );
    }
}

fn dynamixel_handle(s: &mut Shared, id: u8, code: u8, params: &[u8]) -> Vec<Reply> {
    use dynamixel::instr;
    let word = |a: u8, b: u8| usize::from(u16::from_le_bytes([a, b]));
    if id == dynamixel::BROADCAST_ID {
        match (code, params) {
            (instr::SYNC_WRITE, [a0, a1, l0, l1, items @ ..]) => {
                let (addr, len) = (word(*a0, *a1), word(*l0, *l1));
                for item in items.chunks_exact(len + 1) {
                    if let Some(t) = s.servos.get_mut(&item[0]) {
                        dxl_write(t, addr, &item[1..]);
                    }
                }
                vec![]
            }
            (instr::SYNC_READ, [a0, a1, l0, l1, ids @ ..]) => {
                let (addr, len) = (word(*a0, *a1), word(*l0, *l1));
                ids.iter()
                    .filter_map(|i| {
                        s.servos
                            .get(i)
                            .and_then(|t| load(t, addr, len))
                            .map(|d| (*i, 0, d))
                    })
                    .collect()
            }
            _ => vec![],
        }
    } else {
        let Some(t) = s.servos.get_mut(&id) else {
            return vec![];
        };
        let reply = match (code, params) {
            (instr::PING, _) => load(t, 0, 2).map(|mut d| {
                d.push(DXL_FIRMWARE);
                d
            }),
            (instr::READ, [a0, a1, l0, l1]) => load(t, word(*a0, *a1), word(*l0, *l1)),
            (instr::WRITE, [a0, a1, data @ ..]) => {
                dxl_write(t, word(*a0, *a1), data);
                Some(vec![])
            }
            _ => None,
        };
        match reply {
            Some(d) => vec![(id, 0, d)],
            None => vec![(id, DXL_INSTRUCTION_ERROR, vec![])],
        }
    }
}
