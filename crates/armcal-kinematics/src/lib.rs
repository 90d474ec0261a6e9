//! # armcal-kinematics (skeleton)
