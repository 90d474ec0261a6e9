//! # armcal-sim
//!
//! The complete simulated rig, with exact ground truth:
//! - [`mod@bench`]: the one [`Bench`] — camera intrinsics and `world_from_camera`, the table board, the
//!   sphere pattern and its mount, the arm's body, the servos, the camera-noise model, the view, the
//!   renderer's settings — read from a TOML file or built in, used by planning, rendering, the noise
//!   model and the visibility checks alike;
//! - [`rig`]: the simulated servos on a simulated clock ([`armcal_hw::Arm`]);
//! - [`world`]: the true arm, the table's objects, and [`SimArm`] (servos plus a gripper:
//!   [`armcal_hw::Arm`] + [`armcal_hw::Gripper`]);
//! - [`camera`]: [`SimCamera`] ([`armcal_hw::Camera`]: renders where the arm really is) and the
//!   camera-less [`NoiseSensor`];
//! - [`measure`]: "true" robots perturbed from a nominal model and datasets with noise-free truth;
//! - [`physics`]: real-arm physics of the simulated arms (gravity compliance, servo scale and
//!   non-linearity);
//! - [`render`]: synthetic camera frames of a scene.
//!
//! ## Conventions
//! - f64, SI units (metres) and radians inside; millimetres and degrees only in the bench file, with
//!   the unit in the key; transforms `a_from_b`; the world frame is where measurements live (the robot
//!   base frame unless the model's `world_from_base` says otherwise), z up, the table at z = 0.
//! - Everything is deterministic for a seed (`rand_chacha`).
//! - Errors are [`SimError`].

pub mod bench;
pub mod camera;
pub mod error;
pub mod measure;
pub mod physics;
pub mod render;
pub mod rig;
pub mod world;

pub use bench::{
    ArmBody, Bench, GraspSetup, GripperAxis, NoiseModel, ServoModel, ViewCone, ViewLimits,
};
pub use camera::{NoiseSensor, SimCamera, ToolReading};
pub use error::SimError;
pub use measure::{SimConfig, SimulatedRobot, Tolerances, perturb, simulate_robot};
pub use physics::{Physics, apply_physics};
pub use world::{SimArm, Table, TrueArm};
