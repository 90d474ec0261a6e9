//! LeRobot's SO-100/SO-101 calibration JSON: joint zero corrections as servo homing offsets.
//!
//! The file maps each motor name to `{"id", "drive_mode", "homing_offset", "range_min", "range_max"}`,
//! all integers (`MotorCalibration` in LeRobot's `src/lerobot/motors/motors_bus.py`). What the numbers
//! mean, from that file and `src/lerobot/motors/feetech/feetech.py` (huggingface/lerobot, read through
//! the project's code search):
//! - the STS3215 servo reports `Present_Position = Actual_Position − Homing_Offset` (feetech.py,
//!   `_get_half_turn_homings`), in ticks of 4096 per turn; LeRobot writes `homing_offset` into the
//!   servo's `Homing_Offset` register (sign-magnitude, sign bit 11: at most ±2047) and
//!   `range_min`/`range_max` into its position limits (`write_calibration`);
//! - in `MotorNormMode.DEGREES` (the SO-101 follower's arm joints with `use_degrees`), `_normalize`
//!   gives `degrees = (Present_Position − mid)·360/max_res` with `mid = (range_min + range_max)/2` and
//!   `max_res = 4096 − 1`, unclamped; `drive_mode` is not used in that mode. In
//!   `MotorNormMode.RANGE_M100_100` (without `use_degrees`) the value is
//!   `((clamp(Present_Position) − range_min)/(range_max − range_min))·200 − 100`, negated for
//!   `drive_mode` 1: its zero is the same `mid`, so a homing offset change moves both modes' zero alike.
//!   The gripper is `RANGE_0_100` and not a joint of the arm's model.
//!
//! armcal reads the joint value as those degrees in radians: `q = (Present_Position − mid)·2π/4095`.
//! A joint zero correction `Δθ` (`θ = θ₀ + Δθ + g·q`) is exported by changing the homing offset by
//! `δ = −Δθ/(g·2π/4095)` ticks (rounded to an integer: LeRobot's fields are integers, so up to half a
//! tick, 0.044°, is left over and reported per joint), keeping `range_min`/`range_max` (so the
//! servo's position limits move with the new zero by δ ticks, reported in
//! [`LerobotExport::shift_ticks`]). The format has no place for other geometric corrections (link
//! lengths, twists, base, tool) nor for a gain change: those are not exported and are listed in
//! [`LerobotExport::not_exported`]. Motors that are not joints of the model (the gripper) are passed
//! through unchanged.
//!
//! A full calibration is *not* what to pass here as `calibrated`: inside each identifiability group the
//! calibration keeps one representative, often not the joint zero (`row1.yaw`, `row2.beta`), so its θ
//! corrections alone miss most of the arm's zero errors. Refit the joint zeros alone first
//! (`armcal_calib::fit_subset` over `ParamGroup::JointZeros`, from the nominal model, to the calibrated
//! model's predictions), as `armcal export --format lerobot` does through `armcal_pipeline::export`,
//! and pass that model.

use std::fmt::Write as _;
use std::path::Path;

use armcal_kinematics::{DhField, JointKind, KinError, Model, ParamId, RowGeometry};
use serde::Deserialize;
use serde::de::{Deserializer, MapAccess, Visitor};

use super::paired_rows;
use crate::DriverError;
use crate::mapping::TickScale;

/// The operation named in this export's errors.
const OPERATION: &str = "LeRobot calibration export";

/// Ticks per revolution of the STS3215 servo.
pub const STS3215_TICKS_PER_TURN: i64 = 4096;
/// The joint value per tick LeRobot's degree mode implies: 360° per `max_res` = 4095 ticks.
pub const LEROBOT_RAD_PER_TICK: f64 =
    2.0 * std::f64::consts::PI / (STS3215_TICKS_PER_TURN - 1) as f64;
/// The STS3215 homing offset is sign-magnitude with 11 magnitude bits.
pub const MAX_HOMING_OFFSET_TICKS: i64 = 2047;
/// Parameters differing by less than this (m or rad) count as unchanged for `not_exported`.
const UNCHANGED: f64 = 1e-12;

/// LeRobot's degree mode as a scale: `q = (Present_Position − mid)·2π/4095` (the zero does not
/// matter for homing offset changes).
const LEROBOT_SCALE: TickScale = TickScale {
    zero_ticks: 0.0,
    rad_per_tick: LEROBOT_RAD_PER_TICK,
};

/// One motor's entry.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
pub struct LerobotMotor {
    /// Servo bus id.
    pub id: i64,
    /// Direction flag (used by LeRobot's range modes only).
    pub drive_mode: i64,
    /// `Homing_Offset` register value (ticks).
    pub homing_offset: i64,
    /// Lowest position (ticks, after the homing offset).
    pub range_min: i64,
    /// Highest position (ticks, after the homing offset).
    pub range_max: i64,
}

/// A calibration file: motors in file order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LerobotCalibration {
    /// `(motor name, entry)` in the order of the file.
    pub motors: Vec<(String, LerobotMotor)>,
}

impl LerobotCalibration {
    /// The entry of a motor.
    pub fn motor(&self, name: &str) -> Option<&LerobotMotor> {
        self.motors.iter().find(|(n, _)| n == name).map(|(_, m)| m)
    }
}

impl<'de> Deserialize<'de> for LerobotCalibration {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Ordered;
        impl<'de> Visitor<'de> for Ordered {
            type Value = LerobotCalibration;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an object of motor name → calibration")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut motors = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, LerobotMotor>()? {
                    motors.push((k, v));
                }
                Ok(LerobotCalibration { motors })
            }
        }
        d.deserialize_map(Ordered)
    }
}

/// Parses a LeRobot calibration JSON; `path` names the source in errors.
pub fn lerobot_from_json(text: &str, path: &Path) -> Result<LerobotCalibration, DriverError> {
    serde_json::from_str(text).map_err(|e| {
        KinError::ModelFile {
            path: path.to_path_buf(),
            message: format!("LeRobot calibration JSON: {e}"),
        }
        .into()
    })
}

/// The calibration as JSON, laid out as LeRobot writes it (`json.dump(…, indent=4)`).
pub fn lerobot_to_json(c: &LerobotCalibration) -> String {
    let mut out = String::from("{\n");
    for (i, (name, m)) in c.motors.iter().enumerate() {
        let key = serde_json::to_string(name).unwrap_or_else(|_| format!("\"{name}\""));
        let _ = write!(
            out,
            "    {key}: {{\n        \"id\": {},\n        \"drive_mode\": {},\n        \"homing_offset\": {},\n        \
             \"range_min\": {},\n        \"range_max\": {}\n    }}",
            m.id, m.drive_mode, m.homing_offset, m.range_min, m.range_max
        );
        out += if i + 1 < c.motors.len() { ",\n" } else { "\n" };
    }
    out += "}\n";
    out
}

/// The result of [`lerobot_calibration`].
#[derive(Debug, Clone, PartialEq)]
pub struct LerobotExport {
    /// The new calibration (the existing one with new homing offsets).
    pub calibration: LerobotCalibration,
    /// Per joint: the part of Δθ the integer offset could not carry (rad), `(joint name, residual)`.
    pub residual_rad: Vec<(String, f64)>,
    /// Parameters that differ between the models but have no place in the format.
    pub not_exported: Vec<String>,
    /// Per joint: how far the homing offset moved (ticks), so how far the servo's position limits move
    /// with the new zero, `(joint name, δ)`.
    pub shift_ticks: Vec<(String, i64)>,
}

/// New homing offsets on top of `existing` that carry the joint zero corrections from `nominal` to
/// `calibrated` (joints matched to motors by name).
pub fn lerobot_calibration(
    nominal: &Model,
    calibrated: &Model,
    existing: &LerobotCalibration,
) -> Result<LerobotExport, DriverError> {
    let rows = paired_rows("LeRobot calibration export", nominal, calibrated)?;
    let mut out = existing.clone();
    let mut residual_rad = Vec::new();
    let mut shift_ticks = Vec::new();
    for (i, (row, dh)) in rows.into_iter().enumerate() {
        let (Some(j), Some((n, c))) = (&row.joint, dh) else {
            continue;
        };
        if j.kind != JointKind::Revolute {
            return Err(super::unsupported(
                OPERATION,
                format!("joint {}: only rotation joints", j.name),
            ));
        }
        let (_, m) = out
            .motors
            .iter_mut()
            .find(|(name, _)| *name == j.name)
            .ok_or_else(|| {
                super::unsupported(
                    OPERATION,
                    format!("joint {} has no motor in the calibration", j.name),
                )
            })?;
        let d_theta = c.theta - n.theta;
        let ticks = LEROBOT_SCALE.zero_shift_ticks(d_theta, j.gain);
        let delta = ticks.round();
        let h = m.homing_offset + delta as i64;
        if h.abs() > MAX_HOMING_OFFSET_TICKS {
            return Err(super::unsupported(
                OPERATION,
                format!(
                    "joint {} (row {}): homing offset {h} exceeds ±{MAX_HOMING_OFFSET_TICKS} ticks",
                    j.name,
                    i + 1
                ),
            ));
        }
        m.homing_offset = h;
        shift_ticks.push((j.name.clone(), delta as i64));
        residual_rad.push((
            j.name.clone(),
            LEROBOT_SCALE.row_angle_of_ticks(delta - ticks, j.gain),
        ));
    }
    let mut not_exported = Vec::new();
    for id in nominal.params() {
        if matches!(id, ParamId::Dh { field: DhField::Theta, row } if nominal.rows[row].joint.is_some())
        {
            continue;
        }
        let (a, b) = (nominal.get(id), calibrated.get(id));
        let changed = match (a, b) {
            (Some(a), Some(b)) => (a - b).abs() > UNCHANGED,
            _ => true,
        };
        if changed {
            not_exported.push(id.name());
        }
    }
    Ok(LerobotExport {
        calibration: out,
        residual_rad,
        not_exported,
        shift_ticks,
    })
}

/// The model LeRobot's joint values mean after switching from the `reference` calibration (the one
/// the nominal model's joint values were read with) to `new`: each joint's zero moves by
/// `−gain·(h_new − h_ref)·2π/4095`.
pub fn apply_lerobot_calibration(
    nominal: &Model,
    reference: &LerobotCalibration,
    new: &LerobotCalibration,
) -> Result<Model, DriverError> {
    let mut model = nominal.clone();
    for row in &mut model.rows {
        let (Some(j), RowGeometry::Dh(dh)) = (&row.joint, &mut row.geometry) else {
            continue;
        };
        let (Some(r), Some(n)) = (reference.motor(&j.name), new.motor(&j.name)) else {
            return Err(super::unsupported(
                OPERATION,
                format!("joint {} has no motor in both calibrations", j.name),
            ));
        };
        if r.range_min != n.range_min || r.range_max != n.range_max {
            return Err(super::unsupported(
                OPERATION,
                format!(
                    "joint {}: the ranges differ, so the degree zero moved with them",
                    j.name
                ),
            ));
        }
        dh.theta -=
            LEROBOT_SCALE.row_angle_of_ticks((n.homing_offset - r.homing_offset) as f64, j.gain);
    }
    model.validate()?;
    Ok(model)
}
