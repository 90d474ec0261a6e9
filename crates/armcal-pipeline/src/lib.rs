//! # armcal-pipeline
//!
//! The stages of armcal, each a function on the previous stage's saved value:
//!
//! ```text
//! plan::plan_on_bench(model, bench)                      → plan.csv, plan.json
//! rig::Rig::open(RigSpec::Sim(..) | RigSpec::File(rig.toml)) → guarded arm, sensor, vision, stop, truth
//! capture::capture_session(rig, session)                 → session.jsonl, measurements.csv
//!     each pose: move (Limited) → settle → Sensor::measure_tool
//!                (grab → process_frame → MeasureOutcome) → Record appended durably
//! detect::detect_files(vision, frames)                   → detections.jsonl (the vision result per frame)
//! calibrate::calibrate_files(job)                        → model.toml, report.json, residuals.json
//!     (evaluate::against_truth for a simulation: noise floor, error vs the noise-free truth)
//! grasp::run_grasp(rig, nominal, calibrated)             → grasp.json (Table 2)
//! report::write_report(folder)                           → report.html
//! ```
//! `export::lerobot_export` refits a calibration in the joint zeros LeRobot's file holds and says what
//! survives; `simulate` writes datasets straight from the noise model; `demo` runs the whole chain on simulated
//! arms; `predict` writes a model's tool positions. Real hardware enters only through the
//! `armcal-hw` traits (`Arm`, `Gripper`, `Camera`), opened from a rig file by [`rig::Rig::open`].
//!
//! ## Conventions
//! - f64, SI units and radians inside; files carry units in their key names; transforms `a_from_b`.
//! - Libraries print nothing: stages return values and text tables; the binary prints.
//! - Errors are [`PipelineError`]; rejected frames and refused moves are results with reasons.

pub mod atomic;
pub mod calibrate;
pub mod capture;
pub mod demo;
pub mod detect;
pub mod error;
pub mod evaluate;
pub mod export;
pub mod grasp;
pub mod plan;
pub mod predict;
pub mod report;
pub mod rig;
pub mod rig_bench;
pub mod session;
pub mod simulate;
pub mod tables;

pub use error::PipelineError;
