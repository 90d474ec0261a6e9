//! # armcal-calib (skeleton)
