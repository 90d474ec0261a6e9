//! A real rig described in a TOML file: the servo bus and its joint mapping, the camera, and the
//! vision files (intrinsics, table board, sphere pattern), so that `armcal capture --rig real` can
//! open it. Paths in the file are relative to the file. Every driver field is checked when the file
//! is read ([`RigFile::load`]): an error names the file, the line and the field.
//!
//! An SO-101 (Feetech STS3215 servos, 4096 ticks a turn, so 4096/2π ≈ 651.9 ticks per radian):
//! ```toml
//! max_speed_rad_s = 0.5         # top joint speed commanded (default; at most 30), also written into
//!                               # the servos' own speed registers
//! max_accel_rad_s2 = 2.0        # written into the servos' acceleration registers (default; at most 100)
//!
//! [bus]
//! protocol = "feetech"          # feetech (SO-100/SO-101), dynamixel (OpenManipulator-X), openservo (Manus, I²C)
//! port = "/dev/ttyUSB0"
//! baud = 1000000                # a rate of the bus (Feetech: 38400…1000000; Dynamixel: 9600…4500000)
//! family = "sts"                # feetech only: sts or scs
//!
//! [camera]
//! device = "/dev/video0"        # a V4L2 webcam (or `index = 0`; `armcal camera list` shows them), or:
//! # stream_dir = "stream"      # replay a raw stream recorded by `armcal camera record`, or:
//! # frames_dir = "frames"      # replay the image files of a folder in name order
//! width_px = 640
//! height_px = 480
//! fps = 30
//! # format = "mjpeg"           # or "yuyv"; default: MJPEG if the webcam offers it
//!
//! [vision]
//! intrinsics = "camera.yaml"
//! board = "board.toml"
//! pattern = "pattern.toml"
//!
//! [bench]                       # optional (default: the arm's built-in bench, e.g. so101): where the
//! name = "my-so101"             # camera stands and looks, the board lies, the pattern is mounted, with
//! home_deg = [0.0, -90.0, 0.0, 90.0, 0.0]   # the keys of a bench file (armcal_sim::bench); or
//! [bench.camera]                # `bench = "so101"` / `bench = "my-bench.toml"`. Its intrinsics, board
//! eye_mm = [200.0, -600.0, 450.0]            # and pattern are replaced by the [vision] files'.
//! look_at_mm = [200.0, 0.0, 100.0]
//! # …[bench.camera.intrinsics], [bench.board], [bench.pattern] as in a bench file
//!
//! [gripper]                     # optional: one more servo (armcal grasp --rig real)
//! id = 6
//! open_ticks = 2600
//! closed_ticks = 1900
//!
//! [[joints]]                    # one per joint, in joint order
//! id = 1
//! map = { zero_ticks = 2048.0, direction = "forward", ticks_per_rad = 651.9, min_ticks = 0, max_ticks = 4095 }
//! ```
//!
//! A Manus arm (OpenServo boards on I²C, 12-bit positions, about 0.00094 rad a tick: 1/0.0009380807 ≈
//! 1066 ticks per radian): the servo table is Manus's own `servos.yaml`
//! (`motors: [{id, min, max, center, factor}]`, see [`crate::openservo::servo_table_from_manus_yaml`]),
//! given instead of `[[joints]]`. At start the boards' `seek.min`/`seek.max` are read and must equal
//! the table's `min`/`max`; `write_seek_limits = true` writes them (and saves them to the boards' EEPROM).
//! ```toml
//! servo_table = "servos.yaml"
//!
//! [bus]
//! protocol = "openservo"
//! port = "/dev/i2c-1"
//! write_seek_limits = false
//!
//! # …[camera] and [vision] as above. Inline joints work too, e.g. for the servo at 0x11:
//! # [[joints]]
//! # id = 0x11
//! # map = { zero_ticks = 2264.0, direction = "forward", ticks_per_rad = 1066.007, min_ticks = 164, max_ticks = 3920 }
//! ```

use std::path::{Path, PathBuf};

use armcal_hw::{Camera, Frame, GripperArm, HwError};
use serde::{Deserialize, Serialize};

use crate::feetech::Family;
use crate::openservo::OpenServoBus;
use crate::webcam::{StreamRequest, Webcam};
use crate::{ArmMapping, DriverError, I2cBus, ServoArm, ServoBus, ServoJoint};

mod check;
pub mod lerobot;

pub use check::{MAX_ACCEL_RAD_S2, MAX_SPEED_RAD_S};

/// Which servo protocol the bus speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BusProtocol {
    /// Feetech STS/SCS on a serial port.
    Feetech,
    /// Dynamixel Protocol 2.0 on a serial port.
    Dynamixel,
    /// OpenServo boards on Linux I²C.
    Openservo,
}

/// Feetech servo family in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FamilyName {
    /// STS series.
    Sts,
    /// SCS series.
    Scs,
}

/// The servo bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    /// Protocol.
    pub protocol: BusProtocol,
    /// Serial port or I²C device.
    pub port: String,
    /// Baud rate (serial buses; default 1 000 000).
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// Feetech family (default sts).
    #[serde(default)]
    pub family: Option<FamilyName>,
    /// OpenServo only: write the servo table's `min`/`max` into boards whose seek limits differ
    /// (default: refuse to start).
    #[serde(default)]
    pub write_seek_limits: bool,
}

fn default_baud() -> u32 {
    1_000_000
}

/// The camera: one of `device`, `index`, `stream_dir` or `frames_dir`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// A V4L2 webcam's node (`/dev/video0`).
    pub device: Option<PathBuf>,
    /// `/dev/videoN`'s N (the same as `device = "/dev/videoN"`).
    pub index: Option<u32>,
    /// A raw stream recorded by `armcal camera record`, replayed through the webcam's decoding.
    pub stream_dir: Option<PathBuf>,
    /// A folder of frames to replay in name order instead of a webcam.
    pub frames_dir: Option<PathBuf>,
    /// Requested width, pixels (default 640).
    pub width_px: u32,
    /// Requested height, pixels (default 480).
    pub height_px: u32,
    /// Requested frame rate (default 30).
    pub fps: u32,
    /// Pixel format to ask the webcam for (default: MJPEG if offered, else YUYV).
    pub format: Option<crate::webcam::PixelFormat>,
}

impl Default for CameraConfig {
    /// No camera chosen yet; VGA at 30 frames a second, what every webcam offers.
    fn default() -> Self {
        Self {
            device: None,
            index: None,
            stream_dir: None,
            frames_dir: None,
            width_px: 640,
            height_px: 480,
            fps: 30,
            format: None,
        }
    }
}

/// The files the vision stage needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionFiles {
    /// Camera intrinsics (OpenCV YAML/XML, ROS, Manus).
    pub intrinsics: PathBuf,
    /// Table board description.
    pub board: PathBuf,
    /// Sphere pattern description.
    pub pattern: PathBuf,
}

/// The rig's bench (where the camera stands and looks, where the board lies, how the pattern is
/// mounted): a built-in bench's name or a bench file (`bench = "so101"`, `bench = "my-bench.toml"`),
/// or the bench written out in the rig file (`[bench]` with the keys of a bench file, see
/// `armcal_sim::bench`). The drivers keep it as written; the pipeline reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum BenchEntry {
    /// A built-in bench's name or a bench file's path (relative to the rig file).
    Named(String),
    /// The bench file's keys.
    Inline(toml::Table),
}

/// A rig file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigFile {
    /// The servo bus.
    pub bus: BusConfig,
    /// The camera.
    pub camera: CameraConfig,
    /// The vision files (relative paths are resolved against the rig file's folder by [`Self::load`]).
    pub vision: VisionFiles,
    /// The servos, in joint order (filled from `servo_table` when the file names one).
    #[serde(default)]
    pub joints: Vec<ServoJoint>,
    /// A Manus servo table (`servos.yaml`) instead of `[[joints]]` (OpenServo buses).
    #[serde(default)]
    pub servo_table: Option<PathBuf>,
    /// The gripper servo, if the arm has one (`armcal grasp --rig real` needs it).
    #[serde(default)]
    pub gripper: Option<crate::servo_arm::GripperServo>,
    /// Top joint speed commanded, rad/s (default 0.5: slow enough to stop a hobby arm by hand);
    /// also the servos' own speed cap.
    #[serde(default = "default_speed")]
    pub max_speed_rad_s: f64,
    /// Top joint acceleration, rad/s², written into the servos' own acceleration caps (default 2:
    /// the default top speed in a quarter of a second).
    #[serde(default = "default_accel")]
    pub max_accel_rad_s2: f64,
    /// The bench (default: the arm's built-in one); its camera, board and pattern are replaced by the
    /// `[vision]` files.
    #[serde(default)]
    pub bench: Option<BenchEntry>,
}

fn default_speed() -> f64 {
    0.5
}
fn default_accel() -> f64 {
    2.0
}

impl RigFile {
    /// Reads and checks a rig file; relative paths in it become relative to its folder.
    pub fn load(path: &Path) -> Result<Self, DriverError> {
        let err = |reason: String| DriverError::RigFile {
            path: path.to_owned(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let mut rig: RigFile = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        let dir = path.parent().unwrap_or_else(|| Path::new("."));
        let resolve = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        };
        match (&mut rig.servo_table, rig.joints.is_empty()) {
            (Some(table), true) => {
                resolve(table);
                let yaml = std::fs::read_to_string(&*table).map_err(|e| DriverError::RigFile {
                    path: table.clone(),
                    reason: e.to_string(),
                })?;
                rig.joints = crate::openservo::servo_table_from_manus_yaml(&yaml, table)?;
            }
            (None, false) => {}
            (Some(_), false) => {
                let line = check::line_of(&text, &[check::Key::Name("servo_table")]);
                return Err(err(format!(
                    "line {line}: servo_table: give either a servo table or [[joints]], not both"
                )));
            }
            (None, true) => {
                return Err(err(
                    "no servos: give [[joints]] or servo_table = \"servos.yaml\"".into(),
                ));
            }
        }
        check::check(&rig, &text)
            .map_err(|(line, reason)| err(format!("line {line}: {reason}")))?;
        ArmMapping {
            joints: rig.joints.clone(),
        }
        .validate()
        .map_err(|e| err(format!("joints: {e}")))?;
        let c = &rig.camera;
        let given = [
            c.device.is_some(),
            c.index.is_some(),
            c.stream_dir.is_some(),
            c.frames_dir.is_some(),
        ];
        match given.iter().filter(|&&g| g).count() {
            0 => {
                return Err(err(
                    "camera: give `device` (a webcam, e.g. \"/dev/video0\"), `index`, `stream_dir` or `frames_dir`".into(),
                ));
            }
            1 => {}
            _ => {
                return Err(err(
                    "camera: give only one of `device`, `index`, `stream_dir` and `frames_dir`"
                        .into(),
                ));
            }
        }
        resolve(&mut rig.vision.intrinsics);
        resolve(&mut rig.vision.board);
        resolve(&mut rig.vision.pattern);
        if let Some(f) = rig.camera.frames_dir.as_mut() {
            resolve(f);
        }
        if let Some(f) = rig.camera.stream_dir.as_mut() {
            resolve(f);
        }
        Ok(rig)
    }

    /// The joint mapping.
    pub fn mapping(&self) -> ArmMapping {
        ArmMapping {
            joints: self.joints.clone(),
        }
    }

    /// Opens the arm, with its gripper if the file names one, and sets it up
    /// ([`Self::set_up`], [`Self::set_up_openservo`]). Wrap it in [`armcal_hw::Limited`] before
    /// commanding it.
    pub fn open_arm(&self) -> Result<Box<dyn GripperArm + Send>, DriverError> {
        let b = &self.bus;
        Ok(match b.protocol {
            BusProtocol::Feetech => {
                let family = match b.family {
                    Some(FamilyName::Scs) => Family::Scs,
                    _ => Family::Sts,
                };
                let arm = ServoArm::open_feetech(&b.port, b.baud, family, self.mapping())?;
                Box::new(self.set_up(arm)?)
            }
            BusProtocol::Dynamixel => {
                Box::new(self.set_up(ServoArm::open_dynamixel(&b.port, b.baud, self.mapping())?)?)
            }
            BusProtocol::Openservo => {
                Box::new(self.set_up_openservo(ServoArm::open_openservo(&b.port, self.mapping())?)?)
            }
        })
    }

    /// The rig's set-up of an opened arm: the gripper, and the servos' own speed and acceleration
    /// caps from `max_speed_rad_s` and `max_accel_rad_s2` (where the servos have such registers).
    pub fn set_up<B: ServoBus>(&self, mut arm: ServoArm<B>) -> Result<ServoArm<B>, DriverError> {
        let n = self.joints.len();
        let caps = [
            arm.limit_speeds(&vec![self.max_speed_rad_s; n]),
            arm.limit_accelerations(&vec![self.max_accel_rad_s2; n]),
        ];
        for r in caps {
            match r {
                Ok(()) | Err(DriverError::Unsupported { .. }) => {}
                Err(e) => return Err(e),
            }
        }
        match self.gripper {
            Some(g) => arm.with_gripper(g),
            None => Ok(arm),
        }
    }

    /// [`Self::set_up`] for OpenServo boards, after checking (or, with `write_seek_limits`,
    /// writing) their seek limits against the servo table.
    pub fn set_up_openservo<I: I2cBus>(
        &self,
        mut arm: ServoArm<OpenServoBus<I>>,
    ) -> Result<ServoArm<OpenServoBus<I>>, DriverError> {
        arm.check_seek_limits(self.bus.write_seek_limits)?;
        self.set_up(arm)
    }

    /// Opens the camera: the replayed folder or recorded stream if given, else the webcam (not
    /// `Send`: V4L2 handles stay on the thread that opened them).
    pub fn open_camera(&self) -> Result<Box<dyn Camera>, DriverError> {
        let c = &self.camera;
        if let Some(dir) = &c.frames_dir {
            return Ok(Box::new(ReplayCamera::open(dir)?));
        }
        if let Some(dir) = &c.stream_dir {
            return Ok(Box::new(Webcam::replay(dir)?));
        }
        let device = c
            .device
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("/dev/video{}", c.index.unwrap_or(0))));
        let request = StreamRequest {
            width_px: c.width_px,
            height_px: c.height_px,
            fps: c.fps,
            format: c.format,
        };
        Ok(Box::new(Webcam::open(&device, &request)?))
    }
}

/// A camera that replays the image files (PNG/JPEG) of a folder in name order, round and round:
/// for dry runs of a rig without a webcam, and for tests.
pub struct ReplayCamera {
    files: Vec<PathBuf>,
    next: usize,
    grabbed: u64,
}

impl ReplayCamera {
    /// The image files of `dir`.
    pub fn open(dir: &Path) -> Result<Self, DriverError> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| DriverError::RigFile {
                path: dir.to_owned(),
                reason: e.to_string(),
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg")
                })
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(DriverError::RigFile {
                path: dir.to_owned(),
                reason: "no PNG or JPEG frames to replay".into(),
            });
        }
        Ok(Self {
            files,
            next: 0,
            grabbed: 0,
        })
    }
}

impl Camera for ReplayCamera {
    fn grab(&mut self) -> Result<Frame, HwError> {
        let Some(path) = self.files.get(self.next % self.files.len().max(1)) else {
            return Err(HwError::Device {
                source: Box::new(DriverError::Unsupported {
                    what: "replaying an empty folder".into(),
                }),
            });
        };
        self.next = (self.next + 1) % self.files.len();
        let unreadable = |reason: String| HwError::Device {
            source: Box::new(DriverError::RigFile {
                path: path.clone(),
                reason,
            }),
        };
        let bytes = std::fs::read(path).map_err(|e| unreadable(e.to_string()))?;
        let (image, chroma) =
            armcal_vision::decode::decode_rgb_with_chroma(&bytes).map_err(unreadable)?;
        let (w, h) = image.dimensions();
        self.grabbed += 1;
        let (across, down) = chroma.factors();
        let frame = Frame::new(w, h, image.into_raw(), self.grabbed as f64)?
            .with_chroma_subsampling(across, down);
        Ok(if bytes.starts_with(&[0xFF, 0xD8]) {
            frame.with_jpeg(bytes)
        } else {
            frame
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    pub(super) const RIG: &str = r#"
[bus]
protocol = "feetech"
port = "/dev/ttyUSB0"

[camera]
frames_dir = "frames"

[vision]
intrinsics = "camera.yaml"
board = "/abs/board.toml"
pattern = "pattern.toml"

[[joints]]
id = 1
map = { zero_ticks = 2048.0, direction = "forward", ticks_per_rad = 651.9, min_ticks = 0, max_ticks = 4095 }

[[joints]]
id = 2
map = { zero_ticks = 2048.0, direction = "reverse", ticks_per_rad = 651.9, min_ticks = 0, max_ticks = 4095 }
"#;

    #[test]
    fn a_rig_file_loads_with_paths_relative_to_it() {
        let dir = std::env::temp_dir().join(format!("armcal-rig-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("frames")).unwrap();
        let path = dir.join("rig.toml");
        std::fs::write(&path, RIG).unwrap();
        let rig = RigFile::load(&path).unwrap();
        assert_eq!(rig.bus.baud, 1_000_000);
        assert_eq!(rig.joints.len(), 2);
        assert_eq!(rig.vision.intrinsics, dir.join("camera.yaml"));
        assert_eq!(rig.vision.board, PathBuf::from("/abs/board.toml"));
        assert_eq!(rig.camera.frames_dir, Some(dir.join("frames")));
        // An empty frames folder is refused when the camera is opened, naming it.
        let e = rig.open_camera().err().unwrap().to_string();
        assert!(e.contains("frames") && e.contains("no PNG"), "{e}");
        image::RgbImage::new(4, 3)
            .save(dir.join("frames/a.png"))
            .unwrap();
        image::RgbImage::new(16, 8)
            .save(dir.join("frames/b.jpg"))
            .unwrap();
        let mut cam = rig.open_camera().unwrap();
        let f = cam.grab().unwrap();
        assert_eq!((f.width(), f.height()), (4, 3));
        assert_eq!((f.jpeg(), f.chroma_subsampling()), (None, (1, 1)));
        // A JPEG file is replayed with itself and its header's chroma (the image crate: 4:4:4).
        let f = cam.grab().unwrap();
        assert_eq!((f.width(), f.height()), (16, 8));
        assert!(f.jpeg().is_some_and(|j| j.starts_with(&[0xFF, 0xD8])));
        assert_eq!(f.chroma_subsampling(), (1, 1));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_rig_files_name_the_line_and_field() {
        let dir = std::env::temp_dir().join(format!("armcal-rig-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rig.toml");
        std::fs::write(
            &path,
            RIG.replace("protocol = \"feetech\"", "protocol = \"canbus\""),
        )
        .unwrap();
        let e = RigFile::load(&path).err().unwrap().to_string();
        assert!(
            e.contains("rig.toml") && e.contains("line 3") && e.contains("canbus"),
            "{e}"
        );
        std::fs::write(&path, RIG.replace("id = 2", "id = 1")).unwrap();
        let e = RigFile::load(&path).err().unwrap().to_string();
        assert!(e.contains("used twice"), "{e}");
        std::fs::write(&path, RIG.replace("frames_dir = \"frames\"", "")).unwrap();
        let e = RigFile::load(&path).err().unwrap().to_string();
        assert!(e.contains("camera"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
