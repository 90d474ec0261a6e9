//! The robot model: a serial chain of rows, a base transform, a tool point or frame, and joints.
//!
//! Every number in the model is a named parameter ([`ParamId`]) that calibration can free or fix.

use serde::{Deserialize, Serialize};

use crate::error::KinError;

/// Largest length (or prismatic travel) of a model, metres: no arm this tool calibrates is larger.
pub const MAX_LENGTH_M: f64 = 100.0;
/// Largest angle (offset or joint limit) of a model, radians: four turns.
pub const MAX_ANGLE_RAD: f64 = 8.0 * std::f64::consts::PI;
/// Magnitudes a joint gain (servo scale) may have: a gear ratio off by more is a wrong model.
pub const GAIN_RANGE: std::ops::RangeInclusive<f64> = 0.01..=100.0;

/// A rigid transform written as `Tx(x)·Ty(y)·Tz(z)·Rz(yaw)·Ry(pitch)·Rx(roll)` (URDF's `xyz` + `rpy`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose6 {
    /// Translation along x, metres.
    pub x: f64,
    /// Translation along y, metres.
    pub y: f64,
    /// Translation along z, metres.
    pub z: f64,
    /// Rotation about the (fixed) x axis, radians.
    pub roll: f64,
    /// Rotation about the (fixed) y axis, radians.
    pub pitch: f64,
    /// Rotation about the (fixed) z axis, radians.
    pub yaw: f64,
}

impl Pose6 {
    /// The identity transform.
    pub const IDENTITY: Pose6 = Pose6 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        roll: 0.0,
        pitch: 0.0,
        yaw: 0.0,
    };

    /// Reads one field.
    pub fn get(&self, f: PoseField) -> f64 {
        match f {
            PoseField::X => self.x,
            PoseField::Y => self.y,
            PoseField::Z => self.z,
            PoseField::Roll => self.roll,
            PoseField::Pitch => self.pitch,
            PoseField::Yaw => self.yaw,
        }
    }

    /// Writes one field.
    pub fn set(&mut self, f: PoseField, v: f64) {
        match f {
            PoseField::X => self.x = v,
            PoseField::Y => self.y = v,
            PoseField::Z => self.z = v,
            PoseField::Roll => self.roll = v,
            PoseField::Pitch => self.pitch = v,
            PoseField::Yaw => self.yaw = v,
        }
    }

    /// The transform as an isometry.
    pub fn to_isometry(&self) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(self.x, self.y, self.z),
            nalgebra::UnitQuaternion::from_euler_angles(self.roll, self.pitch, self.yaw),
        )
    }

    /// The `Pose6` of an isometry (roll, pitch, yaw as nalgebra's `euler_angles`).
    pub fn from_isometry(iso: &nalgebra::Isometry3<f64>) -> Self {
        let (roll, pitch, yaw) = iso.rotation.euler_angles();
        let t = iso.translation.vector;
        Pose6 {
            x: t.x,
            y: t.y,
            z: t.z,
            roll,
            pitch,
            yaw,
        }
    }
}

/// One of the six numbers of a [`Pose6`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum PoseField {
    /// Translation x.
    X,
    /// Translation y.
    Y,
    /// Translation z.
    Z,
    /// Rotation about x.
    Roll,
    /// Rotation about y.
    Pitch,
    /// Rotation about z.
    Yaw,
}

impl PoseField {
    /// All six, in storage order.
    pub const ALL: [PoseField; 6] = [
        PoseField::X,
        PoseField::Y,
        PoseField::Z,
        PoseField::Roll,
        PoseField::Pitch,
        PoseField::Yaw,
    ];
    /// The translations only.
    pub const XYZ: [PoseField; 3] = [PoseField::X, PoseField::Y, PoseField::Z];

    /// Short name (`x`, `y`, `z`, `roll`, `pitch`, `yaw`).
    pub fn name(self) -> &'static str {
        match self {
            PoseField::X => "x",
            PoseField::Y => "y",
            PoseField::Z => "z",
            PoseField::Roll => "roll",
            PoseField::Pitch => "pitch",
            PoseField::Yaw => "yaw",
        }
    }

    /// Whether this field is an angle.
    pub fn is_angle(self) -> bool {
        matches!(self, PoseField::Roll | PoseField::Pitch | PoseField::Yaw)
    }
}

/// Which Denavit–Hartenberg convention a row uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DhConvention {
    /// Standard DH, the seed's: `A = Tz(d)·Rz(θ)·Tx(a)·Rx(α)` (then `Ry(β)` when Hayati β is used).
    Standard,
    /// Modified DH (Craig): `A = Rx(α)·Tx(a)·Rz(θ)·Tz(d)` (with `Ry(β)` right after `Rx(α)`).
    Modified,
}

/// The four (or five, with Hayati β) numbers of a DH row. Lengths in metres, angles in radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DhRow {
    /// The convention of this row.
    pub convention: DhConvention,
    /// Link length a (along x), metres.
    pub a: f64,
    /// Link offset d (along z), metres; for a prismatic joint the offset added to `gain·q`.
    pub d: f64,
    /// Link twist α (about x), radians.
    pub alpha: f64,
    /// Joint angle θ (about z), radians; for a revolute joint the joint zero offset added to `gain·q`.
    pub theta: f64,
    /// Hayati β (about y), radians; `None` when the row has no β parameter.
    pub beta: Option<f64>,
}

/// What kind of motion a joint makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum JointKind {
    /// Rotation about the row's z axis: `θ = theta + gain·q`.
    Revolute,
    /// Translation along the row's z axis: `d = d + gain·q`.
    Prismatic,
}

/// A joint variable driving one DH row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    /// Name of the joint (`q1`, `shoulder_pan`, …).
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Scale from the commanded value to the row's θ or d (1 nominally; servo scale errors move it).
    pub gain: f64,
    /// Lower limit of the commanded value (radians or metres).
    pub lower: f64,
    /// Upper limit of the commanded value (radians or metres).
    pub upper: f64,
}

impl Joint {
    /// A revolute joint with gain 1.
    pub fn revolute(name: &str, lower: f64, upper: f64) -> Self {
        Joint {
            name: name.to_string(),
            kind: JointKind::Revolute,
            gain: 1.0,
            lower,
            upper,
        }
    }
}

/// The geometry of a row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RowGeometry {
    /// A DH row (standard or modified), with or without a joint.
    Dh(DhRow),
    /// A fixed rigid transform (no joint).
    Rigid(Pose6),
}

/// One row of the serial chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Its geometry.
    pub geometry: RowGeometry,
    /// The joint that drives it, if any (only DH rows can have one).
    pub joint: Option<Joint>,
}

/// Where the tool is on the flange (the last frame of the chain).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Tool {
    /// A tool point (the centre of a sphere, an SMR, the gripper centre), metres in the flange frame.
    Point([f64; 3]),
    /// A full tool frame `flange_from_tool`.
    Frame(Pose6),
}

/// A complete kinematic model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// A name for reports.
    pub name: String,
    /// The serial chain, from the base to the flange.
    pub rows: Vec<Row>,
    /// Pose of the robot base in the world (the frame the measurements live in).
    /// `base_from_world` is its inverse ([`Model::base_from_world`]).
    pub world_from_base: Pose6,
    /// The tool point or frame on the flange (`flange_from_tool`).
    pub tool: Tool,
}

/// Which number of a DH row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum DhField {
    /// Link length a.
    A,
    /// Link offset d.
    D,
    /// Twist α.
    Alpha,
    /// Joint angle θ (joint zero for revolute rows).
    Theta,
    /// Hayati β.
    Beta,
}

impl DhField {
    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            DhField::A => "a",
            DhField::D => "d",
            DhField::Alpha => "alpha",
            DhField::Theta => "theta",
            DhField::Beta => "beta",
        }
    }
}

/// A named parameter of a model. Rows are numbered from 1 in names, from 0 in `row` fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum ParamId {
    /// A number of a DH row.
    Dh {
        /// Row index (0-based).
        row: usize,
        /// Which number.
        field: DhField,
    },
    /// A number of a rigid row.
    Rigid {
        /// Row index (0-based).
        row: usize,
        /// Which number.
        field: PoseField,
    },
    /// The gain of the joint of a row.
    Gain {
        /// Row index (0-based).
        row: usize,
    },
    /// A number of `world_from_base`.
    Base(PoseField),
    /// A number of the tool point or frame.
    Tool(PoseField),
}

/// What physical kind a parameter is, for units at the edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ParamKind {
    /// Metres (shown in mm).
    Length,
    /// Radians (shown in degrees).
    Angle,
    /// Dimensionless scale (shown in %).
    Scale,
}

impl ParamId {
    /// The name used in files and reports: `row2.a`, `row3.theta`, `row2.gain`, `base.yaw`, `tool.z`.
    pub fn name(&self) -> String {
        match self {
            ParamId::Dh { row, field } => format!("row{}.{}", row + 1, field.name()),
            ParamId::Rigid { row, field } => format!("row{}.{}", row + 1, field.name()),
            ParamId::Gain { row } => format!("row{}.gain", row + 1),
            ParamId::Base(f) => format!("base.{}", f.name()),
            ParamId::Tool(f) => format!("tool.{}", f.name()),
        }
    }

    /// Its physical kind.
    pub fn kind(&self) -> ParamKind {
        match self {
            ParamId::Dh {
                field: DhField::A | DhField::D,
                ..
            } => ParamKind::Length,
            ParamId::Dh { .. } => ParamKind::Angle,
            ParamId::Gain { .. } => ParamKind::Scale,
            ParamId::Rigid { field, .. } | ParamId::Base(field) | ParamId::Tool(field) => {
                if field.is_angle() {
                    ParamKind::Angle
                } else {
                    ParamKind::Length
                }
            }
        }
    }
}

impl Model {
    /// The joints in chain order.
    pub fn joints(&self) -> impl Iterator<Item = &Joint> {
        self.rows.iter().filter_map(|r| r.joint.as_ref())
    }

    /// Number of joint variables.
    pub fn n_joints(&self) -> usize {
        self.joints().count()
    }

    /// Joint limits `(lower, upper)` in chain order.
    pub fn joint_limits(&self) -> Vec<(f64, f64)> {
        self.joints().map(|j| (j.lower, j.upper)).collect()
    }

    /// `base_from_world`, the inverse of the stored `world_from_base`.
    pub fn base_from_world(&self) -> nalgebra::Isometry3<f64> {
        self.world_from_base.to_isometry().inverse()
    }

    /// Sets the base transform from `base_from_world`.
    pub fn set_base_from_world(&mut self, base_from_world: &nalgebra::Isometry3<f64>) {
        self.world_from_base = Pose6::from_isometry(&base_from_world.inverse());
    }

    /// Checks the model: finite numbers, joints only on DH rows, sane limits and gains.
    pub fn validate(&self) -> Result<(), KinError> {
        if self.rows.is_empty() {
            return Err(KinError::InvalidModel {
                reason: "the model has no rows".into(),
            });
        }
        for (i, row) in self.rows.iter().enumerate() {
            if let (RowGeometry::Rigid(_), Some(_)) = (&row.geometry, &row.joint) {
                return Err(KinError::InvalidModel {
                    reason: format!("row {}: a rigid row cannot carry a joint", i + 1),
                });
            }
            if let Some(j) = &row.joint {
                let ok = j.lower.is_finite() && j.upper.is_finite() && j.gain.is_finite();
                if !ok || j.lower > j.upper || j.gain == 0.0 {
                    return Err(KinError::InvalidModel {
                        reason: format!(
                            "row {} joint {}: limits {}..{} and gain {} must be finite, ordered and non-zero",
                            i + 1,
                            j.name,
                            j.lower,
                            j.upper,
                            j.gain
                        ),
                    });
                }
            }
        }
        for (i, row) in self.rows.iter().enumerate() {
            if let Some(j) = &row.joint {
                let max = match j.kind {
                    JointKind::Revolute => MAX_ANGLE_RAD,
                    JointKind::Prismatic => MAX_LENGTH_M,
                };
                if j.lower.abs() > max || j.upper.abs() > max || !GAIN_RANGE.contains(&j.gain.abs())
                {
                    return Err(KinError::InvalidModel {
                        reason: format!(
                            "row {} joint {}: limits {}..{} (at most ±{max}) or gain {} (magnitude {GAIN_RANGE:?}) out of range",
                            i + 1,
                            j.name,
                            j.lower,
                            j.upper,
                            j.gain
                        ),
                    });
                }
            }
        }
        for id in self.params() {
            let v = self.get(id).unwrap_or(f64::NAN);
            let max = match id.kind() {
                ParamKind::Length => MAX_LENGTH_M,
                ParamKind::Angle => MAX_ANGLE_RAD,
                ParamKind::Scale => *GAIN_RANGE.end(),
            };
            if !v.is_finite() || v.abs() > max {
                return Err(KinError::InvalidModel {
                    reason: format!("parameter {} is {v} (at most ±{max})", id.name()),
                });
            }
        }
        Ok(())
    }

    /// Every parameter of the model in canonical order: rows (a, d, α, θ, then β if present, or x…yaw;
    /// then the gain if a joint drives the row),
    /// then base (6), then tool (3 or 6).
    pub fn params(&self) -> Vec<ParamId> {
        let mut out = Vec::new();
        for (row, r) in self.rows.iter().enumerate() {
            match &r.geometry {
                RowGeometry::Dh(dh) => {
                    for field in [DhField::A, DhField::D, DhField::Alpha, DhField::Theta] {
                        out.push(ParamId::Dh { row, field });
                    }
                    if dh.beta.is_some() {
                        out.push(ParamId::Dh {
                            row,
                            field: DhField::Beta,
                        });
                    }
                }
                RowGeometry::Rigid(_) => {
                    out.extend(
                        PoseField::ALL
                            .iter()
                            .map(|&field| ParamId::Rigid { row, field }),
                    );
                }
            }
            if r.joint.is_some() {
                out.push(ParamId::Gain { row });
            }
        }
        out.extend(PoseField::ALL.iter().map(|&f| ParamId::Base(f)));
        match self.tool {
            Tool::Point(_) => out.extend(PoseField::XYZ.iter().map(|&f| ParamId::Tool(f))),
            Tool::Frame(_) => out.extend(PoseField::ALL.iter().map(|&f| ParamId::Tool(f))),
        }
        out
    }

    /// The value of a parameter, or `None` if the model has no such parameter.
    pub fn get(&self, id: ParamId) -> Option<f64> {
        match id {
            ParamId::Dh { row, field } => match &self.rows.get(row)?.geometry {
                RowGeometry::Dh(dh) => match field {
                    DhField::A => Some(dh.a),
                    DhField::D => Some(dh.d),
                    DhField::Alpha => Some(dh.alpha),
                    DhField::Theta => Some(dh.theta),
                    DhField::Beta => dh.beta,
                },
                RowGeometry::Rigid(_) => None,
            },
            ParamId::Rigid { row, field } => match &self.rows.get(row)?.geometry {
                RowGeometry::Rigid(p) => Some(p.get(field)),
                RowGeometry::Dh(_) => None,
            },
            ParamId::Gain { row } => self.rows.get(row)?.joint.as_ref().map(|j| j.gain),
            ParamId::Base(f) => Some(self.world_from_base.get(f)),
            ParamId::Tool(f) => match self.tool {
                Tool::Point(p) => match f {
                    PoseField::X => Some(p[0]),
                    PoseField::Y => Some(p[1]),
                    PoseField::Z => Some(p[2]),
                    _ => None,
                },
                Tool::Frame(p) => Some(p.get(f)),
            },
        }
    }

    /// Sets a parameter; an error if the model has no such parameter.
    pub fn set(&mut self, id: ParamId, v: f64) -> Result<(), KinError> {
        let missing = || KinError::NoSuchParameter { name: id.name() };
        match id {
            ParamId::Dh { row, field } => {
                let r = self.rows.get_mut(row).ok_or_else(missing)?;
                let RowGeometry::Dh(dh) = &mut r.geometry else {
                    return Err(missing());
                };
                match field {
                    DhField::A => dh.a = v,
                    DhField::D => dh.d = v,
                    DhField::Alpha => dh.alpha = v,
                    DhField::Theta => dh.theta = v,
                    DhField::Beta => match &mut dh.beta {
                        Some(b) => *b = v,
                        None => return Err(missing()),
                    },
                }
            }
            ParamId::Rigid { row, field } => {
                let r = self.rows.get_mut(row).ok_or_else(missing)?;
                let RowGeometry::Rigid(p) = &mut r.geometry else {
                    return Err(missing());
                };
                p.set(field, v);
            }
            ParamId::Gain { row } => {
                let j = self
                    .rows
                    .get_mut(row)
                    .and_then(|r| r.joint.as_mut())
                    .ok_or_else(missing)?;
                j.gain = v;
            }
            ParamId::Base(f) => self.world_from_base.set(f, v),
            ParamId::Tool(f) => match &mut self.tool {
                Tool::Point(p) => match f {
                    PoseField::X => p[0] = v,
                    PoseField::Y => p[1] = v,
                    PoseField::Z => p[2] = v,
                    _ => return Err(missing()),
                },
                Tool::Frame(p) => p.set(f, v),
            },
        }
        Ok(())
    }

    /// All parameter values in the order of [`Model::params`].
    pub fn param_values(&self) -> Vec<f64> {
        self.params()
            .iter()
            .map(|&id| self.get(id).unwrap_or(0.0))
            .collect()
    }

    /// Sets all parameter values in the order of [`Model::params`].
    pub fn set_param_values(&mut self, values: &[f64]) -> Result<(), KinError> {
        let ids = self.params();
        if ids.len() != values.len() {
            return Err(KinError::ParameterCount {
                expected: ids.len(),
                got: values.len(),
            });
        }
        for (id, &v) in ids.iter().zip(values) {
            self.set(*id, v)?;
        }
        Ok(())
    }

    /// Gives every standard DH row whose output axis z_i is nearly parallel to its input axis z_{i-1}
    /// (|sin α| below `sin(max_angle_rad)`) a Hayati β parameter, β = 0 so the kinematics do not change.
    /// Returns the rows (0-based) that got one.
    pub fn add_hayati_beta_where_parallel(&mut self, max_angle_rad: f64) -> Vec<usize> {
        let mut added = Vec::new();
        for (i, row) in self.rows.iter_mut().enumerate() {
            if let RowGeometry::Dh(dh) = &mut row.geometry {
                let parallel = dh.alpha.sin().abs() < max_angle_rad.sin();
                if dh.convention == DhConvention::Standard && parallel && dh.beta.is_none() {
                    dh.beta = Some(0.0);
                    added.push(i);
                }
            }
        }
        added
    }
}
