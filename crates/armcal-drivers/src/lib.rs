//! # armcal-drivers
//!
//! Real hardware for armcal. Servo protocols are written against a byte [`Transport`] (or an addressed
//! [`I2cBus`]), so every packet is unit-tested on scripted bytes, and the real serial code is tested byte for
//! byte against an in-process servo-bus [`emulator`] on a pseudo-terminal, faults included.
//! - [`bus`]: the one engine of the serial servo buses ([`bus::SerialBus`]: retry, timing, replies
//!   matched to their request by servo id and data shape, registers through each family's
//!   [`bus::ControlTable`]); [`feetech`]: Feetech STS/SCS (SO-100, SO-101; STS3215) and
//!   [`dynamixel`]: Dynamixel Protocol 2.0 (OpenManipulator-X; XM430) supply only their framing and
//!   control tables. A new serial protocol is one more [`bus::Framing`];
//! - [`openservo`]: OpenServo boards on I²C (the Manus arm), driven as Manus's own library does
//!   (12-bit positions, median readings, retried NACKs, seek limits checked at start);
//! - [`serial`]: the serial port ([`SerialTransport`]); [`i2c`]: Linux `/dev/i2c-N` ([`LinuxI2c`]);
//! - [`mapping`]: servo ticks ↔ joint radians per joint ([`mapping::TickScale`], the one place this is
//!   computed), serialisable, with calibrated corrections;
//! - [`export`]: the calibration as the servo files of other platforms (Manus YAML, LeRobot JSON);
//! - [`servo_arm`]: [`ServoArm`], an [`armcal_hw::Arm`] over any of the buses; it reports each servo's
//!   tick range as a joint range, so [`armcal_hw::Limited`] (wrap it before commanding it) refuses a
//!   target a servo cannot reach before any step.
//! - [`rig`]: a real rig in a TOML file (bus, joint mapping or a Manus servo table, camera or replayed
//!   frames, vision files), checked field by field and opened as a boxed [`armcal_hw::Arm`] (the
//!   servos' own speed and acceleration caps written) and [`armcal_hw::Camera`];
//! - [`webcam`]: V4L2 webcams in pure Rust (no system packages): device listing, MJPEG (Huffman
//!   tables supplied where the camera leaves them out) and YUYV (BT.601) decoding, and recorded raw
//!   streams that replay through the same decoding; [`webcam::Webcam`] is an [`armcal_hw::Camera`].
//!
//! ## Conventions
//! - f64, SI units and radians inside. Servo ticks exist only here, with the unit in the name (`_ticks`);
//!   durations are `std::time::Duration` (or `_secs` in files).
//! - Errors are [`DriverError`], with fields; they convert into [`armcal_hw::HwError::Device`].
//! - No unwrap, expect or panic in library code. Timeouts and retry counts are named consts with a reason.
//! - The only `unsafe` is the `I2C_SLAVE` ioctl in `i2c::sys`, with a SAFETY comment (the V4L2 ioctls
//!   are the `linuxvideo` crate's).

pub mod bus;
pub mod dynamixel;
pub mod emulator;
pub mod error;
pub mod export;
pub mod feetech;
pub mod i2c;
pub mod mapping;
pub mod openservo;
pub mod rig;
pub mod serial;
pub mod servo_arm;
pub mod transport;
pub mod webcam;

pub use error::DriverError;
pub use i2c::{I2cBus, LinuxI2c};
pub use mapping::{ArmMapping, Direction, JointMap, ServoJoint};
pub use serial::SerialTransport;
pub use servo_arm::{GripperServo, ServoArm, ServoBus};
pub use transport::{MemoryTransport, Transport};
