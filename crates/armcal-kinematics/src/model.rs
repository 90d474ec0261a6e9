//! The robot model: a serial chain of rows, a base transform, a tool point or frame, and joints.
//!
//! Every number in the model is a named parameter ([`ParamId`]) that calibration can free or fix.

use serde::{Deserialize, Serialize};

use crate::terms::{Branch, ComplianceAxis, Coupling, MassField, NonlinearTerm, RowTerms, Statics};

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
        Pose6::from_xyz_rpy([t.x, t.y, t.z], [roll, pitch, yaw])
    }

    /// The `Pose6` of a translation `xyz` (metres) and fixed-axis angles `rpy` (radians).
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        let ([x, y, z], [roll, pitch, yaw]) = (xyz, rpy);
        Pose6 {
            x,
            y,
            z,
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
    /// Instead of a joint of its own: a fixed linear combination of independent joints (DH rows only).
    #[serde(default)]
    pub coupling: Option<Coupling>,
    /// Optional non-geometric terms (compliance, backlash, non-linearity, point mass).
    #[serde(default)]
    pub terms: RowTerms,
}

impl Row {
    /// A row with no coupling and no non-geometric terms.
    pub fn new(geometry: RowGeometry, joint: Option<Joint>) -> Self {
        Row {
            geometry,
            joint,
            coupling: None,
            terms: RowTerms::default(),
        }
    }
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
    /// Further branches of a kinematic tree, each with its own tool (empty for a serial chain).
    #[serde(default)]
    pub branches: Vec<Branch>,
    /// Gravity and the static equilibrium of compliant joints (used only when a row has compliance).
    #[serde(default)]
    pub statics: Statics,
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
    /// A servo non-linearity coefficient of the joint of a row (radians).
    Nonlinear {
        /// Row index (0-based, over the main chain then each branch).
        row: usize,
        /// Which term.
        term: NonlinearTerm,
    },
    /// The backlash of the joint of a row (radians, times the approach direction).
    Backlash {
        /// Row index (0-based).
        row: usize,
    },
    /// A compliance of a row (radians per N·m).
    Compliance {
        /// Row index (0-based).
        row: usize,
        /// About which axis.
        axis: ComplianceAxis,
    },
    /// A number of the point mass on a row's output frame (kg, or metres).
    Mass {
        /// Row index (0-based).
        row: usize,
        /// Which number.
        field: MassField,
    },
    /// A number of a branch's tool point or frame.
    BranchTool {
        /// Branch index (0-based; named from 1).
        branch: usize,
        /// Which number.
        field: PoseField,
    },
}

/// What physical kind a parameter is, for units at the edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ParamKind {
    /// Metres (shown in mm).
    Length,
    /// Radians (shown in degrees).
    Angle,
    /// Dimensionless scale (shown in %). Point masses (`rowN.mass`) are of this kind too, in kilograms:
    /// [`ParamId::si_unit`] names the exact unit of every parameter.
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
            ParamId::Nonlinear { row, term } => match term {
                NonlinearTerm::Sin => format!("row{}.nl_sin", row + 1),
                NonlinearTerm::Cos => format!("row{}.nl_cos", row + 1),
            },
            ParamId::Backlash { row } => format!("row{}.backlash", row + 1),
            ParamId::Compliance { row, axis } => match axis {
                ComplianceAxis::Joint => format!("row{}.compliance", row + 1),
                ComplianceAxis::X => format!("row{}.compliance_x", row + 1),
                ComplianceAxis::Y => format!("row{}.compliance_y", row + 1),
            },
            ParamId::Mass { row, field } => match field {
                MassField::Kg => format!("row{}.mass", row + 1),
                MassField::X => format!("row{}.mass_x", row + 1),
                MassField::Y => format!("row{}.mass_y", row + 1),
                MassField::Z => format!("row{}.mass_z", row + 1),
            },
            ParamId::BranchTool { branch, field } => {
                format!("branch{}.tool.{}", branch + 1, field.name())
            }
        }
    }

    /// Whether this is one of the non-geometric terms (non-linearity, backlash, compliance, mass).
    pub fn is_non_geometric(&self) -> bool {
        matches!(
            self,
            ParamId::Nonlinear { .. }
                | ParamId::Backlash { .. }
                | ParamId::Compliance { .. }
                | ParamId::Mass { .. }
        )
    }

    /// The SI unit of the value: `m`, `rad`, `1`, `rad/(N·m)` or `kg`.
    pub fn si_unit(&self) -> &'static str {
        match self {
            ParamId::Compliance { .. } => "rad/(N·m)",
            ParamId::Mass {
                field: MassField::Kg,
                ..
            } => "kg",
            _ => match self.kind() {
                ParamKind::Length => "m",
                ParamKind::Angle => "rad",
                ParamKind::Scale => "1",
            },
        }
    }

    /// Its physical kind. Compliances are [`ParamKind::Angle`] (radians per N·m: the deflection under one
    /// N·m), masses [`ParamKind::Scale`] (kilograms), mass positions [`ParamKind::Length`].
    pub fn kind(&self) -> ParamKind {
        match self {
            ParamId::Nonlinear { .. } | ParamId::Backlash { .. } | ParamId::Compliance { .. } => {
                ParamKind::Angle
            }
            ParamId::Mass {
                field: MassField::Kg,
                ..
            } => ParamKind::Scale,
            ParamId::Mass { .. } => ParamKind::Length,
            ParamId::BranchTool { field, .. } => {
                if field.is_angle() {
                    ParamKind::Angle
                } else {
                    ParamKind::Length
                }
            }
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
