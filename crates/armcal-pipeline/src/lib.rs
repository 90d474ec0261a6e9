//! # armcal-pipeline
//!
//! The stages of armcal, each a function on the previous stage's saved value:
//!
//! ```text
//! simulate ─► calibrate ─► evaluate ─► report
//! ```
//! (`plan → capture → detect → measure` join as the hardware and vision stages land.)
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
