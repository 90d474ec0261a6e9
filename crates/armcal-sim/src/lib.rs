//! # armcal-sim
//!
//! Simulated robots and camera frames with exact ground truth.

pub mod render;
