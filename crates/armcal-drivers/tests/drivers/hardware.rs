//! Tests on real hardware, ignored by default. They only read, and hold the arm where it is: they never
//! command a new position. Run one bus at a time, e.g.
//! `ARMCAL_SERIAL=/dev/ttyUSB0 cargo test -p armcal-drivers --test drivers -- --ignored feetech`
//! (optional: `ARMCAL_SERVO_IDS=1,2,3,4,5,6`, `ARMCAL_BAUD=1000000`, `ARMCAL_I2C_ADDRS=0x10,0x11`).

use std::time::Duration;

use armcal_drivers::dynamixel::DynamixelBus;
use armcal_drivers::feetech::{Family, FeetechBus};
use armcal_drivers::openservo::{MAX_POSITION_TICKS, OpenServoBus};
use armcal_drivers::{LinuxI2c, SerialTransport};

/// SO-100/SO-101 and OpenManipulator-X both ship at 1 Mbaud.
const DEFAULT_BAUD: u32 = 1_000_000;
/// A servo that answers a ping cannot sit outside its 12-bit (STS3215, XM430) position range.
const MAX_SERIAL_POSITION_TICKS: i32 = 4095;

fn env(name: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| panic!("set {name} to run this hardware test"))
}

fn list(name: &str, default: &str) -> Vec<u8> {
    let s = std::env::var(name).unwrap_or_else(|_| default.to_string());
    s.split(',')
        .map(|x| {
            let x = x.trim();
            match x.strip_prefix("0x") {
                Some(h) => u8::from_str_radix(h, 16),
                None => x.parse(),
            }
            .unwrap_or_else(|_| panic!("{name}: bad id {x:?}"))
        })
        .collect()
}

fn baud() -> u32 {
    std::env::var("ARMCAL_BAUD")
        .map(|b| b.parse().expect("ARMCAL_BAUD"))
        .unwrap_or(DEFAULT_BAUD)
}

#[test]
#[ignore = "needs hardware: set ARMCAL_SERIAL=/dev/ttyUSB0"]
fn feetech_sts_servos_answer_and_hold() {
    let mut bus = FeetechBus::new(
        SerialTransport::open(&env("ARMCAL_SERIAL"), baud()).unwrap(),
        Family::Sts,
    );
    for id in list("ARMCAL_SERVO_IDS", "1") {
        bus.ping(id).unwrap();
        let p = bus.present_position_ticks(id).unwrap();
        assert!(
            (0..=MAX_SERIAL_POSITION_TICKS).contains(&p),
            "servo {id} at {p} ticks"
        );
        // Hold where it is, then let go.
        bus.write_goal_position_ticks(id, p).unwrap();
        bus.set_torque(id, true).unwrap();
        std::thread::sleep(Duration::from_millis(200));
        let q = bus.present_position_ticks(id).unwrap();
        bus.set_torque(id, false).unwrap();
        assert!(
            (q - p).abs() < 20,
            "servo {id} moved from {p} to {q} while holding"
        );
    }
}

#[test]
#[ignore = "needs hardware: set ARMCAL_SERIAL=/dev/ttyUSB0"]
fn dynamixel_servos_answer_and_sync_read() {
    let mut bus = DynamixelBus::new(SerialTransport::open(&env("ARMCAL_SERIAL"), baud()).unwrap());
    let ids = list("ARMCAL_SERVO_IDS", "11,12,13,14,15");
    for &id in &ids {
        let (model, fw) = bus.model(id).unwrap();
        eprintln!("dynamixel {id}: model {model}, firmware {fw}");
    }
    let ticks = bus.present_positions_ticks(&ids).unwrap();
    assert_eq!(ticks.len(), ids.len());
    for (id, t) in ids.iter().zip(ticks) {
        assert!(
            (0..=MAX_SERIAL_POSITION_TICKS).contains(&t),
            "servo {id} at {t} ticks"
        );
    }
}

#[test]
#[ignore = "needs hardware: set ARMCAL_I2C=/dev/i2c-1"]
fn openservo_boards_answer() {
    let mut bus = OpenServoBus::new(LinuxI2c::open(&env("ARMCAL_I2C")).unwrap());
    for addr in list("ARMCAL_I2C_ADDRS", "0x10") {
        let p = bus.position_median_ticks(addr).unwrap();
        let v = bus.velocity_raw(addr).unwrap();
        let (lo, hi) = bus.seek_limits_ticks(addr).unwrap();
        eprintln!(
            "openservo {addr:#04x}: position {p} ticks, velocity {v}, seek limits [{lo}, {hi}]"
        );
        // The Manus boards' positions are 12-bit.
        assert!(p <= MAX_POSITION_TICKS, "position {p} beyond 12 bits");
        assert!(
            lo < hi && hi <= MAX_POSITION_TICKS,
            "seek limits [{lo}, {hi}]"
        );
    }
}

/// A real webcam: `ARMCAL_CAMERA=/dev/video0 cargo test -p armcal-drivers --test drivers -- --ignored webcam`.
#[test]
#[ignore = "needs hardware: set ARMCAL_CAMERA=/dev/video0"]
fn webcam_gives_rgb_frames_with_rising_timestamps() {
    use armcal_drivers::webcam::{StreamRequest, Webcam};
    use armcal_hw::Camera;
    let device = std::path::PathBuf::from(env("ARMCAL_CAMERA"));
    for format in [None, Some(armcal_drivers::webcam::PixelFormat::Yuyv)] {
        let request = StreamRequest {
            format,
            ..StreamRequest::default()
        };
        let mut cam = Webcam::open(&device, &request).unwrap();
        eprintln!("{}: {:?}", device.display(), cam.format());
        let a = cam.grab().unwrap();
        let b = cam.grab().unwrap();
        assert_eq!(a.rgb().len(), a.width() as usize * a.height() as usize * 3);
        assert!(b.timestamp_secs() > a.timestamp_secs());
    }
}
