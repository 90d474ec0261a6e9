//! # armcal-sim
//!
//! Simulated robots, measurements and camera frames with exact ground truth:
//! - [`measure`]: "true" robots perturbed from a nominal model, joint states in the visible workspace,
//!   servo dead band, anisotropic camera noise and outliers, as datasets with noise-free truth;
//! - [`render`]: synthetic camera frames of the calibration scene.
//!
//! ## Conventions
//! - f64, SI units (metres) and radians inside; transforms `a_from_b`; the world frame is where
//!   measurements live (the robot base frame unless the model's `world_from_base` says otherwise), z up,
//!   the table at z = 0.
//! - Everything is deterministic for a seed (`rand_chacha`).

pub mod error;
pub mod measure;
pub mod render;
pub mod rig;

pub use error::SimError;
pub use measure::{
    NoiseModel, SimConfig, SimulatedRobot, Tolerances, Workspace, perturb, simulate_robot,
};
