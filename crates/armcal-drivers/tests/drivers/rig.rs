//! Rig files opened against emulated buses: the servos' own speed and acceleration caps are written
//! from the rig's limits at start, and OpenServo seek limits are checked (or written when asked).

use armcal_drivers::emulator::{BusEmulator, Protocol};
use armcal_drivers::feetech::{self, Family};
use armcal_drivers::openservo::{OpenServoBus, OpenServoEmulator, cmd};
use armcal_drivers::rig::RigFile;
use armcal_drivers::{DriverError, ServoArm};

/// A rig file in a fresh folder: `head` (top-level fields), the bus table, replayed frames, joints.
fn rig_file(name: &str, head: &str, bus: &str, joints: &str) -> (std::path::PathBuf, RigFile) {
    let dir =
        std::env::temp_dir().join(format!("armcal-drivers-rig-{name}-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("frames")).unwrap();
    let text = format!(
        "{head}\n[bus]\n{bus}\n\n[camera]\nframes_dir = \"frames\"\n\n[vision]\nintrinsics = \"c.yaml\"\nboard = \"b.toml\"\npattern = \"p.toml\"\n\n{joints}"
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    let rig = RigFile::load(&path).unwrap();
    (dir, rig)
}

#[test]
fn opening_a_feetech_rig_writes_the_servos_speed_and_acceleration_caps() {
    let emu = BusEmulator::start(Protocol::Feetech(Family::Sts), &[1, 2]).unwrap();
    let joints = (1..=2)
        .map(|id| format!("[[joints]]\nid = {id}\nmap = {{ zero_ticks = 2048.0, direction = \"forward\", ticks_per_rad = 651.9, min_ticks = 0, max_ticks = 4095 }}\n"))
        .collect::<String>();
    let bus = format!("protocol = \"feetech\"\nport = \"{}\"", emu.path());
    let (dir, rig) = rig_file(
        "feetech",
        "max_speed_rad_s = 0.8\nmax_accel_rad_s2 = 3.0",
        &bus,
        &joints,
    );
    let _arm = rig.open_arm().unwrap();
    for id in [1, 2] {
        // 0.8 rad/s × 651.9 = 521.5 steps/s → 521; 3 rad/s² = 1955.7 steps/s² → 19 units of 100.
        assert_eq!(
            emu.registers(id, usize::from(feetech::STS3215.speed.unwrap().reg.addr), 2)
                .unwrap(),
            521u16.to_le_bytes()
        );
        assert_eq!(
            emu.registers(
                id,
                usize::from(feetech::STS3215.acceleration.unwrap().reg.addr),
                1
            )
            .unwrap(),
            vec![19]
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
}

const MANUS_SERVOS: &str = "motors:
  - {id: 17, min: 164, max: 3920, center: 2264, factor: 0.0009380807}
  - {id: 18, min: 540, max: 3920, center: 880, factor: 0.0009349769}
";

#[test]
fn openservo_seek_limits_are_checked_at_start_and_written_only_when_asked() {
    let bus = "protocol = \"openservo\"\nport = \"/dev/i2c-1\"";
    let make = |name: &str, write: bool| {
        let dir = std::env::temp_dir().join(format!(
            "armcal-drivers-servos-{name}-{}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("servos.yaml"), MANUS_SERVOS).unwrap();
        let bus = format!("{bus}\nwrite_seek_limits = {write}");
        let (rig_dir, rig) = rig_file(
            name,
            &format!("servo_table = \"{}\"", dir.join("servos.yaml").display()),
            &bus,
            "",
        );
        std::fs::remove_dir_all(dir).unwrap();
        std::fs::remove_dir_all(rig_dir).unwrap();
        rig
    };
    let emu = || {
        let mut e = OpenServoEmulator::new(&[0x11, 0x12]);
        e.set_seek_limits_ticks(0x11, 164, 3920);
        // Servo 0x12 still has another arm's limits.
        e.set_seek_limits_ticks(0x12, 344, 4024);
        e
    };
    let rig = make("check", false);
    let arm = ServoArm::new(OpenServoBus::new(emu()), rig.mapping()).unwrap();
    match rig.set_up_openservo(arm) {
        Err(e @ DriverError::SeekLimits { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains("q2 (servo 0x12)")
                    && text.contains("[344, 4024]")
                    && text.contains("[540, 3920]"),
                "{text}"
            );
        }
        other => panic!("{:?}", other.err()),
    }
    let rig = make("write", true);
    let arm = ServoArm::new(OpenServoBus::new(emu()), rig.mapping()).unwrap();
    let arm = rig.set_up_openservo(arm).unwrap();
    let log = arm.bus().i2c().log();
    // Only the board that differed is written, as Manus writes it, and saved to EEPROM.
    let writes_0x12: Vec<_> = log
        .iter()
        .filter(|(a, b)| *a == 0x12 && (b.len() > 1 || b[0] >= 0x80))
        .map(|(_, b)| b.clone())
        .collect();
    assert_eq!(
        writes_0x12,
        vec![
            vec![cmd::WRITE_ENABLE],
            vec![0x2C, 0x0F, 0x50],
            vec![0x2A, 0x02, 0x1C],
            vec![cmd::WRITE_DISABLE],
            vec![cmd::REGISTERS_SAVE],
        ]
    );
    assert_eq!(arm.bus().i2c().saves(0x11), Some(0));
    assert_eq!(arm.bus().i2c().saves(0x12), Some(1));
}
