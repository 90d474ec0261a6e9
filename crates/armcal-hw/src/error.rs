//! The error type of the hardware crate.

use std::time::Duration;

/// Everything that can go wrong when talking to an arm or a camera, real or fake.
#[derive(Debug, thiserror::Error)]
pub enum HwError {
    /// A joint vector of the wrong length.
    #[error("expected {expected} joint values, got {got}")]
    WrongJointCount {
        /// Joints of the arm.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A joint value that is NaN or infinite (joints numbered q1…qN in the message).
    #[error("q{n} value is not finite", n = .joint + 1)]
    NotFinite {
        /// Index of the joint (0-based).
        joint: usize,
    },
    /// A target outside the joint limits (after the safety margin): the intersection of the model's
    /// limits and the range the arm's servos allow. Joints numbered q1…qN in the message.
    #[error(
        "q{n} target {value_rad} rad is outside the allowed range [{min_rad}, {max_rad}] rad", n = .joint + 1
    )]
    OutsideLimits {
        /// Index of the joint (0-based).
        joint: usize,
        /// The refused value.
        value_rad: f64,
        /// Lowest allowed value, margin included.
        min_rad: f64,
        /// Highest allowed value, margin included.
        max_rad: f64,
    },
    /// A body point of the arm would come too close to, or below, the table plane.
    #[error(
        "body point {point} would be at z = {z_m} m, below the allowed {min_z_m} m (table plus margin)"
    )]
    BelowTable {
        /// Index of the body point (as returned by the body model).
        point: usize,
        /// Its height.
        z_m: f64,
        /// The lowest allowed height.
        min_z_m: f64,
    },
    /// A body point of the arm would leave the workspace box.
    #[error("body point {point} at ({x_m}, {y_m}, {z_m}) m would leave the workspace box")]
    OutsideWorkspace {
        /// Index of the body point.
        point: usize,
        /// x of the point.
        x_m: f64,
        /// y of the point.
        y_m: f64,
        /// z of the point.
        z_m: f64,
    },
    /// The body model could not place the arm's points.
    #[error("body model failed: {reason}")]
    BodyModel {
        /// What went wrong.
        reason: String,
    },
    /// Invalid joint limits or safety settings.
    #[error("invalid safety configuration: {reason}")]
    InvalidConfig {
        /// What is wrong.
        reason: String,
    },
    /// The stop flag was raised (e.g. by the caller's Ctrl-C handler); the arm was held or relaxed.
    #[error("stopped on request")]
    Stopped,
    /// The arm did not reach its target in time.
    #[error("not settled after {timeout:?}: largest joint error {max_error_rad} rad")]
    NotSettled {
        /// How long we waited.
        timeout: Duration,
        /// The largest remaining joint error.
        max_error_rad: f64,
    },
    /// A frame whose pixel buffer does not match its size.
    #[error("frame of {width}x{height} RGB8 needs {expected} bytes, got {got}")]
    BadFrame {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// Bytes needed.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// The camera has no frame to give.
    #[error("camera has no frame")]
    NoFrame,
    /// A failure injected into a fake, for tests.
    #[error("injected failure in {operation} (call {call})")]
    Injected {
        /// The faked operation.
        operation: &'static str,
        /// Which call of that operation failed (0-based).
        call: usize,
    },
    /// The arm has no gripper.
    #[error("this arm has no gripper")]
    NoGripper,
    /// A device (driver) error, kept as its source.
    #[error("device error: {source}")]
    Device {
        /// The driver's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// An error, after which holding or relaxing the arm failed too.
    #[error("{original}; then putting the arm into a safe state failed: {safe_stop}")]
    SafeStopFailed {
        /// The first error.
        original: Box<HwError>,
        /// The error of the hold or relax that followed.
        safe_stop: Box<HwError>,
    },
}
