//! The shipped examples of `docs/`: every example rig file loads with the real loader.

use std::path::{Path, PathBuf};

use armcal_drivers::emulator::{BusEmulator, Protocol};
use armcal_drivers::feetech::{Family, reg};
use armcal_drivers::rig::RigFile;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every shipped example rig file loads with the real loader.
#[test]
fn shipped_example_rig_files_load() {
    let dir = repo_root().join("docs/rigs");
    let mut loaded = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let rig = RigFile::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            loaded.push((
                path.file_name().unwrap().to_string_lossy().into_owned(),
                rig,
            ));
        }
    }
    loaded.sort_by(|a, b| a.0.cmp(&b.0));
    let names: Vec<&str> = loaded.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "dynamixel.toml",
            "manus-openservo.toml",
            "so101-feetech.toml"
        ]
    );
    let joints: Vec<usize> = loaded.iter().map(|(_, r)| r.joints.len()).collect();
    // OpenManipulator-X: 4 joints; Manus and SO-101: 5 (the built-in models' joint counts).
    assert_eq!(joints, [4, 5, 5]);
    // The serial ones open on an emulated bus of their protocol with the real drivers and read
    // each joint at its zero where the servos stand at their zero ticks.
    for (name, protocol) in [
        ("dynamixel.toml", Protocol::Dynamixel),
        ("so101-feetech.toml", Protocol::Feetech(Family::Sts)),
    ] {
        let mut rig = loaded.iter().find(|(n, _)| n == name).unwrap().1.clone();
        let mut ids: Vec<u8> = rig.joints.iter().map(|j| j.id).collect();
        ids.extend(rig.gripper.map(|g| g.id));
        let bus = BusEmulator::start(protocol, &ids).unwrap();
        let present = match protocol {
            Protocol::Dynamixel => {
                usize::from(armcal_drivers::dynamixel::XM430.present_position.addr)
            }
            Protocol::Feetech(_) => reg::PRESENT_POSITION as usize,
        };
        for j in &rig.joints {
            let zero = (j.map.zero_ticks.round() as u32).to_le_bytes();
            let width = if matches!(protocol, Protocol::Dynamixel) {
                4
            } else {
                2
            };
            bus.set_registers(j.id, present, &zero[..width]);
        }
        rig.bus.port = bus.path().to_owned();
        let mut arm = rig.open_arm().unwrap_or_else(|e| panic!("{name}: {e}"));
        let q = arm.read_joints().unwrap();
        assert_eq!(q.len(), rig.joints.len(), "{name}");
        assert!(q.iter().all(|v| v.abs() < 1e-3), "{name}: {q:?}");
        assert_eq!(bus.bad_requests(), 0, "{name}");
    }
}
