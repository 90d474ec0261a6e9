//! The Manus platform's calibration YAML: a base offset, and per joint a servo calibration plus
//! additive DH corrections to the nominal model.
//!
//! ```yaml
//! # millimetres and degrees; rotation = [roll, pitch, yaw], R = Rz(yaw)·Ry(pitch)·Rx(roll)
//! name: manus
//! offset: {origin: [x, y, z], rotation: [roll, pitch, yaw]}   # world_from_base
//! tool: {origin: [x, y, z]}           # armcal extension; a tool frame adds `rotation`
//! joints:                             # one entry per row of the nominal model, in order
//!   - type: rotation                  # rotation | translation | fixed
//!     servo: {id: 1, min: -3342, max: 3342, center: 0.25, factor: 0.00094}
//!     dh: {alpha: 0.01, d: -0.2, a: 0.3}
//!   - type: fixed
//!     dh: {theta: 0.1, alpha: 0, d: 0, a: 0}
//! ```
//! Rotations are extrinsic x, then y, then z (URDF `rpy`, the [`Pose6`] of the model). The servo maps
//! ticks to the joint value `q = (ticks − center)·factor` (rad, or m for a translation joint).
//!
//! The format has no θ correction for a rotation joint (nor a d correction for a translation
//! joint): it goes into the servo `center`. With the reference servo `(c, f)` the joint values were
//! read with, the calibrated model `θ = θ₀ + Δθ + g_cal·q` and the nominal gain `g_nom`, the export
//! writes `factor f' = f·g_cal/g_nom` (a gain ≠ 1 goes into the factor) and
//! `center c' = c − Δθ/(g_nom·f')`, so that the nominal row driven by `(ticks − c')·f'` turns by
//! exactly the calibrated angle: **Δcenter = −Δθ/(g_nom·factor')** (a positive Δθ lowers the
//! centre). Centres are therefore fractional ticks; `id`, `min` and `max` are passed through from the
//! reference table unchanged. Only standard DH rows without a Hayati β
//! (or β = 0) can be written; anything else is refused (`KinError::Unsupported`).

use std::fmt::Write as _;
use std::path::Path;

use armcal_kinematics::{DhConvention, JointKind, KinError, Model, Pose6, RowGeometry, Tool};
use yaml_rust2::{Yaml, YamlLoader};

use super::{num, paired_rows};
use crate::DriverError;
use crate::mapping::TickScale;

/// The operation named in this export's errors.
const OPERATION: &str = "Manus calibration export";

/// Default servo scale of the Manus arm's servos (rad per tick).
pub const DEFAULT_SERVO_FACTOR_RAD_PER_TICK: f64 = 0.00094;

/// One servo's calibration: `q = (ticks − center)·factor`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoCalib {
    /// Servo bus id.
    pub id: u32,
    /// Lowest allowed command (ticks).
    pub min: i64,
    /// Highest allowed command (ticks).
    pub max: i64,
    /// The tick value at which the joint value is zero (may be fractional after calibration).
    pub center: f64,
    /// Joint value per tick (rad, or m for a translation joint).
    pub factor: f64,
}

impl ServoCalib {
    /// The servo's ticks ↔ joint value map.
    pub fn scale(&self) -> TickScale {
        TickScale {
            zero_ticks: self.center,
            rad_per_tick: self.factor,
        }
    }

    /// The entry with another map, same id and range.
    fn with_scale(self, s: TickScale) -> Self {
        Self {
            center: s.zero_ticks,
            factor: s.rad_per_tick,
            ..self
        }
    }
}

/// A servo table for a model when none is known: ids 1…n, centre 0, the default factor, and the
/// joint limits in ticks (rounded outwards). A placeholder: use the robot's real table where known.
pub fn default_servo_table(model: &Model) -> Vec<ServoCalib> {
    let scale = TickScale {
        zero_ticks: 0.0,
        rad_per_tick: DEFAULT_SERVO_FACTOR_RAD_PER_TICK,
    };
    model
        .joints()
        .enumerate()
        .map(|(i, j)| ServoCalib {
            id: i as u32 + 1,
            min: scale.ticks_from_rad(j.lower).floor() as i64,
            max: scale.ticks_from_rad(j.upper).ceil() as i64,
            center: scale.zero_ticks,
            factor: scale.rad_per_tick,
        })
        .collect()
}

/// One entry of `joints`: SI units inside.
#[derive(Debug, Clone, PartialEq)]
pub struct ManusJoint {
    /// `None` for a fixed row.
    pub kind: Option<JointKind>,
    /// The servo of a rotation or translation joint.
    pub servo: Option<ServoCalib>,
    /// Additive θ (rad): written only for rows without a rotation joint.
    pub d_theta: f64,
    /// Additive α (rad).
    pub d_alpha: f64,
    /// Additive d (m): written only for rows without a translation joint.
    pub d_d: f64,
    /// Additive a (m).
    pub d_a: f64,
}

/// A Manus calibration file.
#[derive(Debug, Clone, PartialEq)]
pub struct ManusCalibration {
    /// Model name.
    pub name: String,
    /// `world_from_base`.
    pub offset: Pose6,
    /// The calibrated tool (armcal extension).
    pub tool: Tool,
    /// One entry per row of the nominal model.
    pub joints: Vec<ManusJoint>,
}

/// The calibration that turns `nominal` into `calibrated`, given the servo table (`servos`, one per
/// joint in chain order) the joint values were read with.
pub fn manus_calibration(
    nominal: &Model,
    calibrated: &Model,
    servos: &[ServoCalib],
) -> Result<ManusCalibration, DriverError> {
    let rows = paired_rows("Manus calibration export", nominal, calibrated)?;
    if servos.len() != nominal.n_joints() {
        return Err(KinError::JointCount {
            expected: nominal.n_joints(),
            got: servos.len(),
        }
        .into());
    }
    let mut joints = Vec::new();
    let mut k = 0;
    for (i, (row, dh)) in rows.into_iter().enumerate() {
        let Some((n, c)) = dh else {
            return Err(super::unsupported(
                OPERATION,
                format!("row {}: the format has no rigid rows", i + 1),
            ));
        };
        if n.convention != DhConvention::Standard {
            return Err(super::unsupported(
                OPERATION,
                format!("row {}: only standard DH rows", i + 1),
            ));
        }
        if n.beta.unwrap_or(0.0) != 0.0 || c.beta.unwrap_or(0.0) != 0.0 {
            return Err(super::unsupported(
                OPERATION,
                format!("row {}: the format has no Hayati β", i + 1),
            ));
        }
        let (d_theta, d_alpha, d_d, d_a) =
            (c.theta - n.theta, c.alpha - n.alpha, c.d - n.d, c.a - n.a);
        let mut entry = ManusJoint {
            kind: row.joint.as_ref().map(|j| j.kind),
            servo: None,
            d_theta,
            d_alpha,
            d_d,
            d_a,
        };
        if let Some(jn) = &row.joint {
            let gain_cal = calibrated.rows[i].joint.as_ref().map_or(1.0, |j| j.gain);
            let s = servos[k];
            k += 1;
            let offset = match jn.kind {
                JointKind::Revolute => std::mem::take(&mut entry.d_theta),
                JointKind::Prismatic => std::mem::take(&mut entry.d_d),
            };
            entry.servo = Some(s.with_scale(s.scale().corrected(offset, gain_cal, jn.gain)));
        }
        joints.push(entry);
    }
    Ok(ManusCalibration {
        name: calibrated.name.clone(),
        offset: calibrated.world_from_base,
        tool: calibrated.tool,
        joints,
    })
}

/// The calibrated model rebuilt from `nominal`, a calibration file and the reference servo table
/// the joint values are read with (the one given to [`manus_calibration`]).
pub fn apply_manus_calibration(
    nominal: &Model,
    calibration: &ManusCalibration,
    reference_servos: &[ServoCalib],
) -> Result<Model, DriverError> {
    let bad = |reason: String| super::unsupported("applying a Manus calibration", reason);
    if calibration.joints.len() != nominal.rows.len() {
        return Err(bad(format!(
            "{} joint entries for a model of {} rows",
            calibration.joints.len(),
            nominal.rows.len()
        )));
    }
    if reference_servos.len() != nominal.n_joints() {
        return Err(KinError::JointCount {
            expected: nominal.n_joints(),
            got: reference_servos.len(),
        }
        .into());
    }
    let mut model = nominal.clone();
    model.world_from_base = calibration.offset;
    model.tool = calibration.tool;
    let mut k = 0;
    for (i, (row, e)) in model.rows.iter_mut().zip(&calibration.joints).enumerate() {
        let RowGeometry::Dh(dh) = &mut row.geometry else {
            return Err(bad(format!("row {}: not a DH row", i + 1)));
        };
        if row.joint.as_ref().map(|j| j.kind) != e.kind {
            return Err(bad(format!(
                "row {}: joint type differs from the nominal model",
                i + 1
            )));
        }
        dh.theta += e.d_theta;
        dh.alpha += e.d_alpha;
        dh.d += e.d_d;
        dh.a += e.d_a;
        if let Some(j) = &mut row.joint {
            let s = e
                .servo
                .ok_or_else(|| bad(format!("row {}: a joint entry without servo", i + 1)))?;
            let r = reference_servos[k];
            k += 1;
            let (offset, gain) = s.scale().relative_to(&r.scale());
            match j.kind {
                JointKind::Revolute => dh.theta += j.gain * offset,
                JointKind::Prismatic => dh.d += j.gain * offset,
            }
            j.gain *= gain;
        }
    }
    model.validate()?;
    Ok(model)
}

fn triple(v: [f64; 3]) -> String {
    format!("[{}, {}, {}]", num(v[0]), num(v[1]), num(v[2]))
}

fn mm3(p: &Pose6) -> String {
    triple([p.x * 1000.0, p.y * 1000.0, p.z * 1000.0])
}

fn deg3(p: &Pose6) -> String {
    triple([
        p.roll.to_degrees(),
        p.pitch.to_degrees(),
        p.yaw.to_degrees(),
    ])
}

/// The calibration as YAML text (millimetres, degrees; see the module docs).
pub fn manus_calibration_to_yaml(c: &ManusCalibration) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# armcal calibration for the Manus platform: millimetres and degrees."
    );
    let _ = writeln!(
        out,
        "# rotation = [roll, pitch, yaw], R = Rz(yaw)·Ry(pitch)·Rx(roll) (extrinsic x-y-z, URDF rpy)."
    );
    let _ = writeln!(
        out,
        "# servo: q = (ticks - center) * factor; dh: additive corrections to the nominal rows."
    );
    let _ = writeln!(out, "name: {:?}", c.name);
    let _ = writeln!(
        out,
        "offset: {{origin: {}, rotation: {}}}",
        mm3(&c.offset),
        deg3(&c.offset)
    );
    match &c.tool {
        Tool::Point(p) => {
            let t = Pose6 {
                x: p[0],
                y: p[1],
                z: p[2],
                ..Pose6::IDENTITY
            };
            let _ = writeln!(out, "tool: {{origin: {}}}", mm3(&t));
        }
        Tool::Frame(p) => {
            let _ = writeln!(out, "tool: {{origin: {}, rotation: {}}}", mm3(p), deg3(p));
        }
    }
    let _ = writeln!(out, "joints:");
    for e in &c.joints {
        let ty = match e.kind {
            Some(JointKind::Revolute) => "rotation",
            Some(JointKind::Prismatic) => "translation",
            None => "fixed",
        };
        let _ = writeln!(out, "  - type: {ty}");
        if let Some(s) = &e.servo {
            let _ = writeln!(
                out,
                "    servo: {{id: {}, min: {}, max: {}, center: {}, factor: {}}}",
                s.id,
                s.min,
                s.max,
                num(s.center),
                num(s.factor)
            );
        }
        let mut dh = Vec::new();
        if e.kind != Some(JointKind::Revolute) {
            dh.push(format!("theta: {}", num(e.d_theta.to_degrees())));
        }
        dh.push(format!("alpha: {}", num(e.d_alpha.to_degrees())));
        if e.kind != Some(JointKind::Prismatic) {
            dh.push(format!("d: {}", num(e.d_d * 1000.0)));
        }
        dh.push(format!("a: {}", num(e.d_a * 1000.0)));
        let _ = writeln!(out, "    dh: {{{}}}", dh.join(", "));
    }
    out
}

fn number(y: &Yaml) -> Option<f64> {
    match y {
        Yaml::Real(s) => s.parse().ok().filter(|v: &f64| v.is_finite()),
        Yaml::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Reads [`manus_calibration_to_yaml`]'s format; `path` names the source in errors.
pub fn manus_calibration_from_yaml(
    text: &str,
    path: &Path,
) -> Result<ManusCalibration, DriverError> {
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
    let num_at =
        |y: &Yaml, at: &str| number(y).ok_or_else(|| err(format!("{at}: not a number: {y:?}")));
    let vec3 = |y: &Yaml, at: &str, scale: f64| -> Result<[f64; 3], DriverError> {
        let v = y
            .as_vec()
            .filter(|v| v.len() == 3)
            .ok_or_else(|| err(format!("{at}: expected [x, y, z]")))?;
        Ok([
            num_at(&v[0], at)? * scale,
            num_at(&v[1], at)? * scale,
            num_at(&v[2], at)? * scale,
        ])
    };
    let pose = |y: &Yaml, at: &str| -> Result<Pose6, DriverError> {
        let o = vec3(&y["origin"], &format!("{at}.origin"), 1e-3)?;
        let r = if y["rotation"].is_badvalue() {
            [0.0; 3]
        } else {
            vec3(&y["rotation"], &format!("{at}.rotation"), 1.0)?.map(f64::to_radians)
        };
        Ok(Pose6 {
            x: o[0],
            y: o[1],
            z: o[2],
            roll: r[0],
            pitch: r[1],
            yaw: r[2],
        })
    };
    let offset = pose(&doc["offset"], "offset")?;
    let tool = if doc["tool"].is_badvalue() {
        Tool::Point([0.0; 3])
    } else if doc["tool"]["rotation"].is_badvalue() {
        let p = pose(&doc["tool"], "tool")?;
        Tool::Point([p.x, p.y, p.z])
    } else {
        Tool::Frame(pose(&doc["tool"], "tool")?)
    };
    let list = doc["joints"]
        .as_vec()
        .ok_or_else(|| err("missing list 'joints'".into()))?;
    let mut joints = Vec::new();
    for (i, e) in list.iter().enumerate() {
        let at = format!("joints[{i}]");
        let kind = match e["type"].as_str() {
            Some("rotation") => Some(JointKind::Revolute),
            Some("translation") => Some(JointKind::Prismatic),
            Some("fixed") => None,
            other => {
                return Err(err(format!(
                    "{at}.type: {other:?} is not rotation, translation or fixed"
                )));
            }
        };
        let dh = |key: &str, scale: f64| -> Result<f64, DriverError> {
            let y = &e["dh"][key];
            if y.is_badvalue() {
                Ok(0.0)
            } else {
                Ok(num_at(y, &format!("{at}.dh.{key}"))? * scale)
            }
        };
        let servo = match kind {
            None => None,
            Some(_) => {
                let s = &e["servo"];
                let int = |key: &str| {
                    s[key]
                        .as_i64()
                        .ok_or_else(|| err(format!("{at}.servo.{key}: expected an integer")))
                };
                Some(ServoCalib {
                    id: u32::try_from(int("id")?)
                        .map_err(|_| err(format!("{at}.servo.id: out of range")))?,
                    min: int("min")?,
                    max: int("max")?,
                    center: num_at(&s["center"], &format!("{at}.servo.center"))?,
                    factor: num_at(&s["factor"], &format!("{at}.servo.factor"))?,
                })
            }
        };
        joints.push(ManusJoint {
            kind,
            servo,
            d_theta: dh("theta", 1.0)?.to_radians(),
            d_alpha: dh("alpha", 1.0)?.to_radians(),
            d_d: dh("d", 1e-3)?,
            d_a: dh("a", 1e-3)?,
        });
    }
    Ok(ManusCalibration {
        name: doc["name"].as_str().unwrap_or("manus").to_string(),
        offset,
        tool,
        joints,
    })
}
