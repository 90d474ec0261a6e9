//! Calibration exports (placeholder while in progress).
