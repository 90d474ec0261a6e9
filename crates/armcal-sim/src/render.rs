//! Synthetic camera frames of the calibration scene (skeleton).
