//! # armcal-hw
//!
//! The small, object-safe hardware traits every armcal stage talks to, and what keeps a real arm safe:
//! - [`Arm`] (command joints, read joints, wait until settled, relax, hold) and [`Camera`] (grab a [`Frame`]);
//! - [`JointLimits`] and the safety decorator [`Limited`], which refuses targets outside the joint limits
//!   (with a margin; the model's limits narrowed to the arm's own ranges, [`Arm::joint_ranges`]), below the table or outside the workspace box (through a [`BodyModel`]), limits the
//!   joint speed by splitting long moves, and holds or relaxes the arm on any error or when a [`StopFlag`]
//!   is raised (the caller's Ctrl-C handler sets it; this crate installs no signal handler);
//! - [`Gripper`] (open or close; [`GripperArm`] is an arm with one), passed through [`Limited`] unless stopped;
//! - in-memory fakes: [`FakeArm`] (records every command, injects failures), [`FakeCamera`] (queued frames),
//!   [`FakeBody`] (a toy yaw–pitch–pitch body model for tests).
//!
//! ## Example
//! ```
//! use armcal_hw::*;
//! use nalgebra::Point3;
//!
//! # fn main() -> Result<(), HwError> {
//! let limits = JointLimits::new(vec![JointLimit { min_rad: -2.0, max_rad: 2.0, max_speed_rad_s: 1.0 }; 3])?;
//! let body = FakeBody { shoulder_height_m: 0.1, upper_arm_m: 0.12, forearm_m: 0.12 };
//! let workspace = Workspace { min_m: Point3::new(-0.5, -0.5, -0.1), max_m: Point3::new(0.5, 0.5, 0.5) };
//! let stop = StopFlag::new(); // give a clone to the binary's Ctrl-C handler
//! let mut arm = Limited::new(
//!     FakeArm::new(vec![0.0, 1.0, 0.0]),
//!     limits,
//!     Box::new(body),
//!     SafetyConfig::new(0.0, workspace),
//!     stop.clone(),
//! )?
//! .with_sleeper(|_| {}); // real arms keep the default `std::thread::sleep`
//! arm.move_to(&[0.2, 1.0, 0.0])?; // 10 steps of 20 ms at 1 rad/s
//! assert!(matches!(arm.move_to(&[0.0, -1.5, 0.0]), Err(HwError::BelowTable { .. })));
//! # Ok(())
//! # }
//! ```
//!
//! ## Conventions
//! - f64, SI units (metres, seconds) and radians inside. Servo ticks and degrees exist only in the driver
//!   crate, at the edge, with the unit in the name (`_ticks`, `_deg`, `timeout_secs`).
//! - Points are `nalgebra::Point3<f64>` in the robot base frame, z up; the table plane is `z = table_z_m`.
//! - Errors are [`HwError`], with fields. No unwrap, expect or panic in library code. Joint fields are
//!   0-based indices; messages number joints as the user does, q1…qN.
//! - Thresholds are named consts with a one-line reason.

pub mod arm;
pub mod body;
pub mod camera;
pub mod error;
pub mod fake;
pub mod gripper;
pub mod limited;
pub mod limits;
pub mod stop;

pub use arm::{Arm, BodyModel};
pub use camera::{Camera, Frame};
pub use error::HwError;
pub use fake::{ArmCommand, FakeArm, FakeBody, FakeCamera};
pub use gripper::{Grip, Gripper, GripperArm};
pub use limited::{Limited, OnFault, SafetyConfig, Workspace};
pub use limits::{JointLimit, JointLimits};
pub use stop::StopFlag;
