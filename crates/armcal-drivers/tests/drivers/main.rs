//! The integration tests of armcal-drivers: the emulated buses on a pty, the servo-file exports, and
//! the recorded webcam streams against OpenCV's
//! decoding, and the hardware tests (ignored).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod emulator;
mod exports;
mod hardware;
mod manus;
mod rig;
mod webcam;
