//! # armcal-kinematics
//!
//! Robot models for calibration: a serial chain of rows (standard DH `Tz(d)·Rz(θ)·Tx(a)·Rx(α)`,
//! modified DH `Rx(α)·Tx(a)·Rz(θ)·Tz(d)`, or a fixed rigid transform), revolute and prismatic joints with a
//! per-joint zero offset and gain (`θ = θ₀ + gain·q`), optional Hayati β (`Ry(β)`), a base transform and a
//! tool point or frame; forward kinematics and analytic Jacobians with respect to every parameter and
//! joint; model files (armcal TOML, Manus YAML import); measurement datasets (CSV); random joint
//! states within the limits ([`JointSampler`]).
//!
//! Beyond geometry (each optional, each a named parameter with analytic Jacobians, see [`terms`]): servo
//! non-linearity, backlash by approach direction, joint and transversal compliance under gravity from point
//! masses (first-order or iterated static equilibrium), coupled joints, and kinematic trees whose branches
//! end in further tools ([`Kinematics::tool_poses`], [`Kinematics::tool_jacobians`]). A model without them
//! keeps the fast serial path; the single-tool API answers for the main tool of a tree.
//!
//! ## Conventions
//! - f64 everywhere; SI units (metres) and radians inside. Millimetres and degrees exist only in files,
//!   with the unit in the key name (`a_mm`, `alpha_deg`).
//! - Transforms are `nalgebra::Isometry3<f64>` named `a_from_b`: `world_from_base * p_in_base = p_in_world`.
//!   The world is the frame the measurements live in; the model stores `world_from_base`
//!   (its inverse is [`Model::base_from_world`]).
//! - Rigid transforms ([`Pose6`]) are `Tx·Ty·Tz·Rz(yaw)·Ry(pitch)·Rx(roll)`, as URDF's `xyz rpy`.
//! - Orientation Jacobians are angular velocities in the world frame.
//! - Errors are [`KinError`]; file errors carry the path and, for CSV, the line and column.

pub mod builtin;
pub mod chain;
pub mod dataset;
pub mod dataset_extras;
pub mod error;
mod frame;
pub mod ik;
pub mod manus_yaml;
pub mod model;
pub mod model_file;
mod model_file_terms;
pub mod multi;
pub mod params;
pub mod sample;
pub mod terms;
mod tree;
mod tree_grad;
pub mod urdf;
pub mod urdf_source;

pub use builtin::{BUILTIN_NAMES, WAM_LINK_MASSES, builtin};
pub use chain::{Kinematics, MotionInfo, Scratch, ToolJacobians};
pub use dataset::{
    Dataset, Measurement, covariance_from_array, covariance_to_array, dataset_to_csv,
    parse_dataset, parse_joint_states, read_dataset, read_joint_states, write_dataset,
};
pub use dataset_extras::{
    DatasetWithExtras, MeasurementExtras, parse_dataset_with_extras, read_dataset_with_extras,
};
pub use error::KinError;
pub use ik::{IkOptions, IkSolution, IkStatus, IkTarget, solve_ik};
pub use model::{
    DhConvention, DhField, DhRow, Joint, JointKind, Model, ParamId, ParamKind, Pose6, PoseField,
    Row, RowGeometry, Tool,
};
pub use model_file::{
    load_model, load_model_file, load_model_file_to_tip, load_model_to_tip, model_from_toml,
    model_to_toml, save_model,
};
pub use sample::JointSampler;
pub use terms::{
    APPROACH_MIN_MOVE_RAD, ApproachTracker, Branch, Compliance, ComplianceAxis, Coupling,
    LumpedMasses, MassField, NonlinearTerm, PointMass, RowTerms, StaticSolve, Statics,
};
pub use urdf::{load_urdf, model_from_urdf, model_to_urdf, save_urdf};
