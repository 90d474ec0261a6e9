//! # armcal-pipeline
//!
//! The stages of armcal, each a function on the previous stage's saved value:
//!
//! ```text
//! plan::plan_poses ─► capture::run_capture (session.jsonl, each frame measured by the vision stage:
//!   capture::rendered for rendered frames, capture::camera for a real camera, capture::sim for the
//!   noise-model stand-in) ─► session.dataset() ─► calibrate::run ─► (evaluate inside: report.json)
//!   ─► grasp::grasp_trials_with (simulated rig) or grasp::real::run_real_grasp ─► report::write_report
//! ```
//! `simulate` makes datasets directly from the noise model; `demo` runs the chain on simulated arms.
//! Real hardware enters only through the `armcal-hw` traits (`Arm`, `Gripper`, `Camera`): the binary
//! opens the servo bus and the webcam.
//!
//! ## Conventions
//! - f64, SI units and radians inside; files carry units in their key names; transforms `a_from_b`.
//! - Libraries print nothing: stages return values and text tables; the binary prints.
//! - Errors are [`PipelineError`].

pub mod calibrate;
pub mod capture;
pub mod demo;
pub mod error;
pub mod grasp;
pub mod plan;
pub mod report;
pub mod session;
pub mod simulate;
pub mod tables;

pub use error::PipelineError;
