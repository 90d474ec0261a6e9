//! A rig file started from a LeRobot calibration JSON (`armcal rig from-lerobot`): the SO-100/SO-101's
//! servos as LeRobot's degree mode reads them, so that armcal's joint values are LeRobot's
//! (see [`crate::export::lerobot`] for the arithmetic, from LeRobot's `motors_bus.py`):
//! `q = (Present_Position − mid)·2π/4095` with `mid = (range_min + range_max)/2`, i.e. per joint
//! `zero_ticks = mid`, `ticks_per_rad = 4095/2π`, direction forward (`drive_mode` does not act in
//! degree mode) and the commands limited to `range_min..=range_max`. The servos must hold the file's
//! homing offsets (LeRobot writes them into the servos when it connects with that file): armcal reads
//! `Present_Position`, which the servo computes with its `Homing_Offset`.
//!
//! The gripper motor (named `gripper`) becomes `[gripper]` with `open_ticks = range_max` and
//! `closed_ticks = range_min`; the serial port, camera and vision files are placeholders to edit.

use std::path::PathBuf;

use super::{BusConfig, BusProtocol, CameraConfig, FamilyName, RigFile, VisionFiles};
use crate::export::lerobot::{LEROBOT_RAD_PER_TICK, LerobotCalibration};
use crate::{Direction, DriverError, GripperServo, JointMap, ServoJoint};

/// The gripper motor's name in LeRobot's SO-100/SO-101 calibrations.
pub const LEROBOT_GRIPPER: &str = "gripper";

fn bad(what: String) -> DriverError {
    DriverError::Unsupported { what }
}

/// A rig for the joints `joints` (the model's joint names, in joint order) from `cal`, on the serial
/// port `port`; the camera is `/dev/video0` and the vision files `camera.yaml`, `board.toml` and
/// `pattern.toml` beside the rig file.
pub fn rig_from_lerobot(
    cal: &LerobotCalibration,
    joints: &[String],
    port: &str,
) -> Result<RigFile, DriverError> {
    let id = |name: &str, v: i64| {
        u8::try_from(v).map_err(|_| bad(format!("LeRobot motor {name}: id {v} is not a bus id")))
    };
    let ticks = |name: &str, field: &str, v: i64| {
        i32::try_from(v)
            .ok()
            .filter(|t| (0..=4095).contains(t))
            .ok_or_else(|| bad(format!("LeRobot motor {name}: {field} {v} is not in 0..=4095")))
    };
    let mut out = Vec::with_capacity(joints.len());
    for name in joints {
        let m = cal.motor(name).ok_or_else(|| {
            let have: Vec<&str> = cal.motors.iter().map(|(n, _)| n.as_str()).collect();
            bad(format!(
                "the LeRobot calibration has no motor {name} (it has {})",
                have.join(", ")
            ))
        })?;
        let (lo, hi) = (
            ticks(name, "range_min", m.range_min)?,
            ticks(name, "range_max", m.range_max)?,
        );
        if lo >= hi {
            return Err(bad(format!(
                "LeRobot motor {name}: range_min {lo} is not below range_max {hi}"
            )));
        }
        out.push(ServoJoint {
            id: id(name, m.id)?,
            map: JointMap {
                zero_ticks: 0.5 * (f64::from(lo) + f64::from(hi)),
                direction: Direction::Forward,
                ticks_per_rad: 1.0 / LEROBOT_RAD_PER_TICK,
                min_ticks: lo,
                max_ticks: hi,
            },
        });
    }
    let gripper = match cal.motor(LEROBOT_GRIPPER) {
        Some(g) => Some(GripperServo {
            id: id(LEROBOT_GRIPPER, g.id)?,
            open_ticks: ticks(LEROBOT_GRIPPER, "range_max", g.range_max)?,
            closed_ticks: ticks(LEROBOT_GRIPPER, "range_min", g.range_min)?,
        }),
        None => None,
    };
    Ok(RigFile {
        bus: BusConfig {
            protocol: BusProtocol::Feetech,
            port: port.to_string(),
            baud: 1_000_000,
            family: Some(FamilyName::Sts),
            write_seek_limits: false,
        },
        camera: CameraConfig {
            device: Some(PathBuf::from("/dev/video0")),
            ..CameraConfig::default()
        },
        vision: VisionFiles {
            intrinsics: PathBuf::from("camera.yaml"),
            board: PathBuf::from("board.toml"),
            pattern: PathBuf::from("pattern.toml"),
        },
        joints: out,
        servo_table: None,
        gripper,
        max_speed_rad_s: super::default_speed(),
        max_accel_rad_s2: super::default_accel(),
        bench: None,
    })
}

/// The rig as TOML (`RigFile::load` reads it back).
pub fn rig_to_toml(rig: &RigFile) -> Result<String, DriverError> {
    toml::to_string(rig).map_err(|e| bad(format!("rig file: {e}")))
}
