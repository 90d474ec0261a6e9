//! # armcal-pipeline (skeleton)
