//! The error type of the drivers crate.

/// Everything that can go wrong on a servo bus.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// An operating-system I/O error.
    #[error("{context}: {source}")]
    Io {
        /// What we were doing, naming the device.
        context: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The serial port could not be opened or configured.
    #[error("serial port {port}: {source}")]
    Serial {
        /// The port path.
        port: String,
        /// The cause.
        source: serialport::Error,
    },
    /// A reply did not come, or came incomplete, within the timeout.
    #[error("servo {id}: timeout, got {got} of {expected} bytes")]
    Timeout {
        /// The servo asked.
        id: u8,
        /// Bytes expected (as far as known).
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// A reply whose checksum or CRC does not match.
    #[error("servo {id}: checksum {got:#06x}, expected {expected:#06x}")]
    Checksum {
        /// The id in the reply.
        id: u8,
        /// Computed over the bytes received.
        expected: u16,
        /// Found in the packet.
        got: u16,
    },
    /// A reply that does not parse.
    #[error("malformed packet: {reason}")]
    Malformed {
        /// What is wrong.
        reason: String,
    },
    /// Replies came, but none from the servo asked with the shape its instruction gives (late replies
    /// to earlier requests, other servos' replies): all were discarded.
    #[error(
        "servo {id}: no matching reply ({discarded} other replies discarded, the last from servo {last_id} with {last_len} data bytes)"
    )]
    Unmatched {
        /// The servo asked.
        id: u8,
        /// Replies discarded.
        discarded: usize,
        /// The servo of the last reply discarded.
        last_id: u8,
        /// Its data bytes.
        last_len: usize,
    },
    /// The servo reported an error in its status packet.
    #[error("servo {id} reports error {error:#04x}")]
    ServoStatus {
        /// The servo.
        id: u8,
        /// The error byte (Feetech: bit flags; Dynamixel: alert bit 7 and error number).
        error: u8,
    },
    /// Every attempt failed.
    #[error("servo {id}: {attempts} attempts failed, last: {last}")]
    RetriesExhausted {
        /// The servo asked.
        id: u8,
        /// Attempts made.
        attempts: usize,
        /// The last attempt's error.
        last: Box<DriverError>,
    },
    /// A request that cannot be encoded (too long, value out of the register's range).
    #[error("cannot encode request: {reason}")]
    Encode {
        /// What is wrong.
        reason: String,
    },
    /// A joint target whose ticks fall outside the servo's allowed range (joints numbered q1…qN).
    #[error("q{n}: {ticks} ticks outside [{min_ticks}, {max_ticks}]", n = .joint + 1)]
    TicksOutOfRange {
        /// Index of the joint (0-based; the message says q1…qN).
        joint: usize,
        /// The ticks asked for.
        ticks: f64,
        /// Lowest allowed.
        min_ticks: i32,
        /// Highest allowed.
        max_ticks: i32,
    },
    /// An OpenServo board's own seek limits differ from the rig's tick range (the firmware would clamp
    /// goals the rig allows, or allow goals it does not).
    #[error(
        "q{n} (servo {id:#04x}): its seek limits are [{}, {}] ticks, the rig's range is [{}, {}]: fix the servo table, or set `write_seek_limits = true` under [bus] to write the rig's range into the servo", servo.0, servo.1, rig.0, rig.1, n = .joint + 1
    )]
    SeekLimits {
        /// Index of the joint (0-based).
        joint: usize,
        /// The board's I²C address.
        id: u8,
        /// `(seek.min, seek.max)` read from the board.
        servo: (i32, i32),
        /// `(min_ticks, max_ticks)` of the rig.
        rig: (i32, i32),
    },
    /// An invalid joint mapping or correction.
    #[error("invalid joint mapping: {reason}")]
    Mapping {
        /// What is wrong.
        reason: String,
    },
    /// The bus or servo cannot do this.
    #[error("unsupported: {what}")]
    Unsupported {
        /// What was asked.
        what: String,
    },
    /// A webcam could not be opened or did not give a frame.
    #[error("camera {device}: {reason}")]
    Camera {
        /// The device (`/dev/video0`).
        device: String,
        /// What went wrong.
        reason: String,
    },
    /// A raw camera frame that does not decode (truncated, damaged, not the stream's format).
    #[error("{source_name}: {reason}")]
    Frame {
        /// Where the frame came from: the device, or the recorded stream's frame file.
        source_name: String,
        /// The decoder's message.
        reason: String,
    },
    /// A rig file that cannot be read or is wrong (the message names the line and the field).
    #[error("{path}: {reason}")]
    RigFile {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong, with the line and column where known.
        reason: String,
    },
    /// A model error (invalid model, joint counts, an export's model or file), from the kinematics.
    #[error(transparent)]
    Kinematics(#[from] armcal_kinematics::KinError),
    /// A joint vector of the wrong length.
    #[error("expected {expected} joint values, got {got}")]
    WrongJointCount {
        /// Joints of the arm.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

impl From<DriverError> for armcal_hw::HwError {
    fn from(e: DriverError) -> Self {
        match e {
            DriverError::WrongJointCount { expected, got } => {
                Self::WrongJointCount { expected, got }
            }
            other => Self::Device {
                source: Box::new(other),
            },
        }
    }
}

/// Wrap an I/O error with its context.
pub(crate) fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> DriverError {
    move |source| DriverError::Io {
        context: context.into(),
        source,
    }
}
