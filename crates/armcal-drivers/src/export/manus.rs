//! The Manus platform's files (`manus-project/manus`): the manipulator description
//! (`manipulator.yaml`) with the calibrated geometry, and the servo file (`servos.yaml`) with the
//! calibrated servo centres and factors. They are written exactly as Manus reads them:
//!
//! ```yaml
//! name: "manus"          # as<string>
//! version: 1.0           # as<float>
//! joints:                # parse_joint: millimetres and degrees, standard DH
//!   - type: rotation     # dh: {alpha, d, a}; θ is the joint value alone
//!     dh: {alpha: 90, d: 100, a: 0}
//!     min: -180
//!     max: 180
//!     safe: 0
//!   - type: fixed        # dh: {theta, alpha, d, a}
//!     dh: {theta: 90, alpha: 90, d: 0, a: 0}
//!   - type: gripper      # min, max; grip: the distance to the grip point along z
//!     min: 0
//!     max: 1
//!     grip: 0
//! ```
//! and `motors: [{id, min, max, center, factor}]` (`id`, `min`, `max`, `center` read `as<int>`,
//! `factor` `as<float>`, radians per tick: `q = (ticks − center)·factor`), one motor per row that
//! is not `fixed`, in order, the gripper's last (Manus's OpenServo driver stops with "Not enough
//! motors in calibration data" otherwise).
//!
//! The format has no base frame (the `offset` of Manus's servo file is commented out in its reader),
//! no tool frame, no θ for a rotation row, no Hayati β and no rows of another convention. The export
//! therefore writes, exactly:
//! - the base pose and the tool as fixed rows (a tool point on the flange's z axis as `grip`);
//! - each joint's zero correction `Δθ` into the servo centre, rounded to a whole tick, with the
//!   gain into the factor: `factor' = factor·gain`, `center' = round(center − Δθ/factor')`; what
//!   rounding leaves (under half a tick) and the nominal θ go into a fixed row `Rz` before the joint;
//! - a Hayati `Ry(β)` as `Rz(90°)·Rx(β)·Rz(−90°)`: a fixed row `(θ 90°, α β)` and −90° merged into
//!   the next row.
//!
//! Modified-DH rows, rigid rows, coupled joints and non-geometric terms are refused, naming the
//! formats that hold them (`--format urdf` or `toml`).

use std::fmt::Write as _;
use std::path::Path;

use armcal_kinematics::{DhConvention, JointKind, KinError, Model, Tool};
use nalgebra::{Isometry3, Vector3};
use yaml_rust2::{Yaml, YamlLoader};

use super::manus_rows::{ManusRow, fixed_rows_of, push_row, rows_fk, simplify};
use super::{num, paired_rows};
use crate::{DriverError, ServoJoint};

/// The operation named in this export's errors.
const OPERATION: &str = "Manus export";
/// What to use instead when the Manus format cannot hold a model.
const ALTERNATIVE: &str = "export it with --format urdf or --format toml instead";

/// One motor of a Manus servo file: `q = (ticks − center)·factor`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManusMotor {
    /// I²C address.
    pub id: u8,
    /// Lowest tick command.
    pub min: i32,
    /// Highest tick command.
    pub max: i32,
    /// Ticks at joint value zero.
    pub center: i32,
    /// Joint value per tick (rad, or m for a translation joint), signed.
    pub factor: f64,
}

impl ManusMotor {
    /// The motor of a servo-table entry; the centre must be a whole tick.
    pub fn from_servo(s: &ServoJoint) -> Result<Self, DriverError> {
        let c = s.map.zero_ticks;
        if c.fract() != 0.0 || c.abs() > f64::from(i32::MAX) {
            return Err(unsupported(format!(
                "servo {}: centre {c} is not a whole tick",
                s.id
            )));
        }
        Ok(Self {
            id: s.id,
            min: s.map.min_ticks,
            max: s.map.max_ticks,
            center: c as i32,
            factor: s.map.scale().rad_per_tick,
        })
    }

    /// Joint value at `ticks`.
    pub fn value(&self, ticks: f64) -> f64 {
        (ticks - f64::from(self.center)) * self.factor
    }

    /// Ticks at joint value `q`.
    pub fn ticks(&self, q: f64) -> f64 {
        f64::from(self.center) + q / self.factor
    }
}

/// The two Manus files of a calibrated arm.
#[derive(Debug, Clone, PartialEq)]
pub struct ManusFiles {
    /// `name` of the description.
    pub name: String,
    /// The rows, gripper last.
    pub rows: Vec<ManusRow>,
    /// One motor per row with a motor.
    pub motors: Vec<ManusMotor>,
    /// Per joint: the correction moved into the servo centre (ticks) and what rounding left (rad).
    pub centre_shifts: Vec<(String, i64, f64)>,
}

fn unsupported(reason: String) -> DriverError {
    super::unsupported(OPERATION, reason)
}

/// The Manus files that make Manus compute exactly the forward kinematics of `calibrated`, given
/// the arm's own servo file `servos` (the one the joint values were read with: one motor per joint
/// and the gripper's last).
pub fn manus_export(
    nominal: &Model,
    calibrated: &Model,
    servos: &[ServoJoint],
) -> Result<ManusFiles, DriverError> {
    let pairs = paired_rows(OPERATION, nominal, calibrated)?;
    let n = nominal.n_joints();
    if servos.len() != n + 1 {
        return Err(unsupported(format!(
            "the servo file has {} motors; Manus needs one per joint ({n}) and the gripper's last ({})",
            servos.len(),
            n + 1
        )));
    }
    let motors_in: Vec<ManusMotor> = servos
        .iter()
        .map(ManusMotor::from_servo)
        .collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    let mut motors = Vec::new();
    let mut shifts = Vec::new();
    // The base: fixed rows, then a rotation about z that merges into what follows.
    let (base_rows, mut pending) = fixed_rows_of(0.0, &calibrated.world_from_base.to_isometry());
    rows.extend(base_rows);
    for (i, ((row, dh), crow)) in pairs.into_iter().zip(&calibrated.rows).enumerate() {
        let at = format!("row {}", i + 1);
        let Some((dn, dc)) = dh else {
            return Err(unsupported(format!(
                "{at}: a rigid row has no Manus row; {ALTERNATIVE}"
            )));
        };
        if dc.convention != DhConvention::Standard {
            return Err(unsupported(format!(
                "{at}: Manus rows are standard DH, this row is modified DH; {ALTERNATIVE}"
            )));
        }
        if crow.coupling.is_some() || row.coupling.is_some() || !crow.terms.is_empty() {
            return Err(unsupported(format!(
                "{at}: Manus has no coupled joints nor non-geometric terms; {ALTERNATIVE}"
            )));
        }
        match (&row.joint, &crow.joint) {
            (Some(jn), Some(jc)) => {
                let m = motors_in[motors.len()];
                let factor = m.factor * jc.gain;
                let kind_offset = match jn.kind {
                    JointKind::Revolute => (dc.theta - dn.theta, dn.theta),
                    JointKind::Prismatic => (dc.d - dn.d, dn.d),
                };
                let (delta, nominal_part) = kind_offset;
                let exact = f64::from(m.center) - delta / factor;
                let center = exact.round();
                if !center.is_finite() || center.abs() > f64::from(i32::MAX) {
                    return Err(unsupported(format!(
                        "{at}: servo centre {exact} out of range"
                    )));
                }
                let left = nominal_part + factor * (center - exact);
                let motor = ManusMotor {
                    center: center as i32,
                    factor,
                    ..m
                };
                // The joint's range and rest position in the exported servo's values.
                let value = |q: f64| motor.value(m.ticks(q));
                let (lo, hi) = (value(jn.lower), value(jn.upper));
                let safe = value(0.0_f64.clamp(jn.lower, jn.upper));
                shifts.push((
                    jn.name.clone(),
                    i64::from(motor.center) - i64::from(m.center),
                    factor * (center - exact),
                ));
                motors.push(motor);
                let out = match jn.kind {
                    JointKind::Revolute => {
                        pending += left;
                        ManusRow::Rotation {
                            alpha: dc.alpha,
                            d: dc.d,
                            a: dc.a,
                            min: lo.min(hi),
                            max: lo.max(hi),
                            safe,
                        }
                    }
                    JointKind::Prismatic => {
                        push_row(
                            &mut rows,
                            &mut pending,
                            ManusRow::Fixed {
                                theta: 0.0,
                                alpha: 0.0,
                                d: left,
                                a: 0.0,
                            },
                        );
                        ManusRow::Translation {
                            theta: dc.theta,
                            alpha: dc.alpha,
                            a: dc.a,
                            min: lo.min(hi),
                            max: lo.max(hi),
                            safe,
                        }
                    }
                };
                push_row(&mut rows, &mut pending, out);
            }
            (None, None) => push_row(
                &mut rows,
                &mut pending,
                ManusRow::Fixed {
                    theta: dc.theta,
                    alpha: dc.alpha,
                    d: dc.d,
                    a: dc.a,
                },
            ),
            _ => {
                return Err(unsupported(format!(
                    "{at}: the joint differs from the nominal row"
                )));
            }
        }
        if let Some(beta) = dc.beta.filter(|b| *b != 0.0) {
            // Ry(β) = Rz(90°)·Rx(β)·Rz(−90°).
            let quarter = std::f64::consts::FRAC_PI_2;
            push_row(
                &mut rows,
                &mut pending,
                ManusRow::Fixed {
                    theta: quarter,
                    alpha: beta,
                    d: 0.0,
                    a: 0.0,
                },
            );
            pending -= quarter;
        }
    }
    let grip = match calibrated.tool {
        Tool::Point([x, y, z]) if x == 0.0 && y == 0.0 => z,
        Tool::Point(p) => {
            let row = ManusRow::Fixed {
                theta: p[1].atan2(p[0]),
                alpha: 0.0,
                d: p[2],
                a: p[0].hypot(p[1]),
            };
            push_row(&mut rows, &mut pending, row);
            0.0
        }
        Tool::Frame(f) => {
            let (tool_rows, last) = fixed_rows_of(pending, &f.to_isometry());
            pending = last;
            rows.extend(tool_rows);
            0.0
        }
    };
    push_row(
        &mut rows,
        &mut pending,
        ManusRow::Gripper {
            min: 0.0,
            max: 1.0,
            grip,
        },
    );
    motors.push(motors_in[n]);
    Ok(ManusFiles {
        name: calibrated.name.clone(),
        rows: simplify(rows),
        motors,
        centre_shifts: shifts,
    })
}

/// The calibrated model's joint values for a tick reading, through the arm's own servo file.
pub fn joint_values(servos: &[ServoJoint], ticks: &[f64]) -> Vec<f64> {
    servos
        .iter()
        .zip(ticks)
        .map(|(s, t)| s.map.scale().rad_from_ticks(*t))
        .collect()
}

/// The frame Manus computes from its files for a tick reading (one value per motor): joint values
/// `(ticks − center)·factor`, then the rows' chain.
pub fn manus_fk(rows: &[ManusRow], motors: &[ManusMotor], ticks: &[f64]) -> Option<Isometry3<f64>> {
    let with_motor = rows.iter().filter(|r| r.has_motor()).count();
    if motors.len() != with_motor || ticks.len() != with_motor {
        return None;
    }
    let q: Vec<f64> = motors.iter().zip(ticks).map(|(m, t)| m.value(*t)).collect();
    rows_fk(rows, &q)
}

/// The largest tool-point distance (m) between `calibrated` and the Manus files over tick
/// readings spread over the servos' ranges (`samples` per joint range), a self-check of the export.
pub fn max_fk_difference(
    calibrated: &Model,
    files: &ManusFiles,
    servos: &[ServoJoint],
    samples: usize,
) -> Result<f64, DriverError> {
    let k = armcal_kinematics::Kinematics::new(calibrated)?;
    let mut worst = 0.0_f64;
    for s in 0..samples {
        let f = (s as f64 + 0.5) / samples as f64;
        let ticks: Vec<f64> = servos
            .iter()
            .enumerate()
            .map(|(j, sv)| {
                let (lo, hi) = (f64::from(sv.map.min_ticks), f64::from(sv.map.max_ticks));
                // A different fraction per joint so the joints do not move in step.
                let g = (f + 0.37 * j as f64).fract();
                (lo + g * (hi - lo)).round()
            })
            .collect();
        let p = k.tool_position(&joint_values(&servos[..servos.len() - 1], &ticks))?;
        let m = manus_fk(&files.rows, &files.motors, &ticks)
            .ok_or_else(|| unsupported("the exported rows and motors do not match".into()))?;
        worst = worst.max((m.translation.vector - p.coords).norm());
    }
    Ok(worst)
}

fn deg(v: f64) -> String {
    num(v.to_degrees())
}

fn mm(v: f64) -> String {
    num(v * 1000.0)
}

/// The manipulator description as Manus reads it (millimetres, degrees).
pub fn manus_model_to_yaml(f: &ManusFiles) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# armcal calibration for Manus: millimetres and degrees, standard DH."
    );
    let _ = writeln!(
        out,
        "# Base, tool and sub-tick zero corrections are fixed rows; the servo"
    );
    let _ = writeln!(
        out,
        "# file written with it holds the calibrated centres and factors."
    );
    let _ = writeln!(out, "name: {:?}", f.name);
    let _ = writeln!(out, "version: 1.0");
    let _ = writeln!(out, "joints:");
    for r in &f.rows {
        match *r {
            ManusRow::Rotation {
                alpha,
                d,
                a,
                min,
                max,
                safe,
            } => {
                let _ = writeln!(out, "  - type: rotation");
                let _ = writeln!(
                    out,
                    "    dh: {{alpha: {}, d: {}, a: {}}}",
                    deg(alpha),
                    mm(d),
                    mm(a)
                );
                let _ = writeln!(
                    out,
                    "    min: {}\n    max: {}\n    safe: {}",
                    deg(min),
                    deg(max),
                    deg(safe)
                );
            }
            ManusRow::Translation {
                theta,
                alpha,
                a,
                min,
                max,
                safe,
            } => {
                let _ = writeln!(out, "  - type: translation");
                let _ = writeln!(
                    out,
                    "    dh: {{theta: {}, alpha: {}, a: {}}}",
                    deg(theta),
                    deg(alpha),
                    mm(a)
                );
                let _ = writeln!(
                    out,
                    "    min: {}\n    max: {}\n    safe: {}",
                    mm(min),
                    mm(max),
                    mm(safe)
                );
            }
            ManusRow::Fixed { theta, alpha, d, a } => {
                let _ = writeln!(out, "  - type: fixed");
                let _ = writeln!(
                    out,
                    "    dh: {{theta: {}, alpha: {}, d: {}, a: {}}}",
                    deg(theta),
                    deg(alpha),
                    mm(d),
                    mm(a)
                );
            }
            ManusRow::Gripper { min, max, grip } => {
                let _ = writeln!(out, "  - type: gripper");
                let _ = writeln!(
                    out,
                    "    min: {}\n    max: {}\n    grip: {}",
                    num(min),
                    num(max),
                    mm(grip)
                );
            }
        }
    }
    out
}

/// The servo file as Manus reads it (`motors:`; ticks and radians per tick).
pub fn manus_servos_to_yaml(f: &ManusFiles) -> String {
    let mut out = String::from(
        "# armcal calibration for Manus: q = (ticks - center) * factor (rad).\nmotors:\n",
    );
    for m in &f.motors {
        let _ = writeln!(
            out,
            "  - {{id: {}, min: {}, max: {}, center: {}, factor: {}}}",
            m.id,
            m.min,
            m.max,
            m.center,
            num(m.factor)
        );
    }
    out
}

/// Reads a manipulator description with Manus's own rules (`parse_description`, `parse_joint`):
/// `name`, `version` and every key a row's type reads are required; numbers may be integers or
/// reals. Returns the name and the rows; `path` names the file in errors.
pub fn manus_model_from_yaml(
    text: &str,
    path: &Path,
) -> Result<(String, Vec<ManusRow>), DriverError> {
    let err = |message: String| -> DriverError {
        KinError::ModelFile {
            path: path.to_path_buf(),
            message,
        }
        .into()
    };
    armcal_kinematics::manus_yaml::check_yaml_size(text, path)?;
    let docs = YamlLoader::load_from_str(text).map_err(|e| err(format!("YAML: {e}")))?;
    let doc = docs
        .first()
        .ok_or_else(|| err("empty YAML document".into()))?;
    let name = match &doc["name"] {
        Yaml::String(s) => s.clone(),
        other => return Err(err(format!("name: expected a string, got {other:?}"))),
    };
    number(&doc["version"]).ok_or_else(|| err("version: expected a number".into()))?;
    let list = doc["joints"]
        .as_vec()
        .ok_or_else(|| err("missing list `joints`".into()))?;
    let mut rows = Vec::new();
    for (i, e) in list.iter().enumerate() {
        let get = |y: &Yaml, key: &str| -> Result<f64, DriverError> {
            number(y).ok_or_else(|| err(format!("joints[{i}].{key}: expected a number")))
        };
        let dh = |k: &str| get(&e["dh"][k], &format!("dh.{k}"));
        let plain = |k: &str| get(&e[k], k);
        let (r, l) = (|v: f64| v.to_radians(), |v: f64| v / 1000.0);
        let row = match e["type"].as_str() {
            Some("rotation") => ManusRow::Rotation {
                alpha: r(dh("alpha")?),
                d: l(dh("d")?),
                a: l(dh("a")?),
                min: r(plain("min")?),
                max: r(plain("max")?),
                safe: r(plain("safe")?),
            },
            Some("translation") => ManusRow::Translation {
                theta: r(dh("theta")?),
                alpha: r(dh("alpha")?),
                a: l(dh("a")?),
                min: l(plain("min")?),
                max: l(plain("max")?),
                safe: l(plain("safe")?),
            },
            Some("fixed") => ManusRow::Fixed {
                theta: r(dh("theta")?),
                alpha: r(dh("alpha")?),
                d: l(dh("d")?),
                a: l(dh("a")?),
            },
            Some("gripper") => ManusRow::Gripper {
                min: plain("min")?,
                max: plain("max")?,
                grip: l(plain("grip")?),
            },
            other => {
                return Err(err(format!(
                    "joints[{i}].type: {other:?} is not rotation, translation, fixed or gripper"
                )));
            }
        };
        rows.push(row);
    }
    Ok((name, rows))
}

fn number(y: &Yaml) -> Option<f64> {
    match y {
        Yaml::Real(s) => s.parse().ok().filter(|v: &f64| v.is_finite()),
        Yaml::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// The motors of a Manus servo file (the `motors:` key Manus reads; see
/// [`crate::openservo::servo_table_from_manus_yaml`] for the checks).
pub fn manus_motors_from_yaml(text: &str, path: &Path) -> Result<Vec<ManusMotor>, DriverError> {
    crate::openservo::servo_table_from_manus_yaml(text, path)?
        .iter()
        .map(ManusMotor::from_servo)
        .collect()
}

/// A tool point's position from a Manus frame (m).
pub fn position(frame: &Isometry3<f64>) -> Vector3<f64> {
    frame.translation.vector
}
