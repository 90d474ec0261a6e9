//! # armcal-vision
//!
//! From a webcam frame to a measured tool pose: camera model and intrinsics files, camera calibration,
//! the table board (→ `camera_from_base`, the seed's W), the sphere pattern (→ `camera_from_pattern`, G),
//! and the measured tool pose `M = W⁻¹·G`.
//!
//! ## Conventions
//! - f64, SI units (metres) and radians inside; pixels are named `_px`.
//! - Pixel convention: the centre of the top-left pixel is (0, 0), as OpenCV. Adapters convert at the edge.
//! - Transforms are `nalgebra::Isometry3<f64>` named `a_from_b` (`camera_from_base * p_in_base = p_in_camera`).
//! - Camera frame: x right, y down, z forward (OpenCV).
//! - Pose steps and pose covariances are in the least-squares core's increment `(δt [m], δω [rad])`,
//!   `t ← t + δt`, `R ← exp(δω)·R` in the camera frame ([`armcal_lsq::pose`]); every solver loop (PnP, the
//!   pattern pose, camera calibration) is a problem of that core.
//! - Errors are [`VisionError`]; a rejected frame is a result with a reason, never an error.
//! - Result types ([`measure::FrameResult`] and what it holds) are serde-serialisable: poses as
//!   `{translation_m, quaternion_wxyz}`, covariances as rows, pixels as `[x, y]` ([`serde_fields`]).
//!
//! ## Main entry points
//! - [`pnp::solve_pnp`] (closed-form start: homography, EPnP, P3P; then LM on the least-squares core
//!   [`armcal_lsq`], covariance) and [`pnp::p3p`] (up to 4 closed-form poses).
//! - [`board::BoardSpec`] (TOML), [`board::board_intensity_at`], [`board::detect_board`] → `camera_from_base`,
//!   [`board::board_svg`], [`board::board_sheet_svg`] (A4 / US Letter), [`board::render_board`].
//! - [`intrinsics::load_intrinsics`] / [`intrinsics::save_intrinsics`] (OpenCV YAML/XML, Manus, ROS).
//! - [`overlay::draw_overlay`]: what a frame's detection found, drawn over it.
//! - [`pattern::PatternSpec`] (TOML) and [`pattern_scad::pattern_openscad_parts`]: the printable pattern as a
//!   plate part and a spheres part (pegs and seats), with a mount ([`pattern_scad::PatternMount`]).
//! - [`camcal::calibrate_camera`] from [`camcal::CalibrationView`]s (e.g. [`board::detect_corners`] per image).

pub mod board;
pub mod camcal;
pub mod camera;
pub mod decode;
pub mod error;
pub mod intrinsics;
pub mod measure;
pub mod object;
pub mod overlay;
pub mod pattern;
pub mod pattern_scad;
pub mod pnp;
pub mod serde_fields;
pub mod spheres;

pub use camera::CameraModel;
pub use error::VisionError;
