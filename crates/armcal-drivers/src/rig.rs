//! A real rig described in a TOML file: the servo bus and its joint mapping, the camera, and the
//! vision files (intrinsics, table board, sphere pattern), so that `armcal capture --rig real` can
//! open it. Paths in the file are relative to the file.
//!
//! ```toml
//! max_speed_rad_s = 0.5         # top joint speed commanded (default; before any [table])
//!
//! [bus]
//! protocol = "feetech"          # feetech (SO-100/SO-101), dynamixel (OpenManipulator-X), openservo (Manus, I²C)
//! port = "/dev/ttyUSB0"         # or /dev/i2c-1 for openservo
//! baud = 1000000
//! family = "sts"                # feetech only: sts or scs
//!
//! [camera]
//! index = 0                     # /dev/video0 (needs the `camera` feature), or:
//! # frames_dir = "frames"      # replay the image files of a folder in name order
//! width_px = 640
//! height_px = 480
//! fps = 30
//!
//! [vision]
//! intrinsics = "camera.yaml"
//! board = "board.toml"
//! pattern = "pattern.toml"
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

use std::path::{Path, PathBuf};

use armcal_hw::{Camera, Frame, GripperArm, HwError};
use serde::{Deserialize, Serialize};

use crate::feetech::Family;
use crate::{ArmMapping, DriverError, ServoArm, ServoJoint};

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
}

fn default_baud() -> u32 {
    1_000_000
}

/// The camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// `/dev/videoN`'s N (a webcam, with the `camera` feature).
    #[serde(default)]
    pub index: Option<u32>,
    /// A folder of frames to replay in name order instead of a webcam.
    #[serde(default)]
    pub frames_dir: Option<PathBuf>,
    /// Requested width, pixels.
    #[serde(default = "default_width")]
    pub width_px: u32,
    /// Requested height, pixels.
    #[serde(default = "default_height")]
    pub height_px: u32,
    /// Requested frame rate.
    #[serde(default = "default_fps")]
    pub fps: u32,
}

fn default_width() -> u32 {
    640
}
fn default_height() -> u32 {
    480
}
fn default_fps() -> u32 {
    30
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
    /// The servos, in joint order.
    pub joints: Vec<ServoJoint>,
    /// The gripper servo, if the arm has one (`armcal grasp --rig real` needs it).
    #[serde(default)]
    pub gripper: Option<crate::servo_arm::GripperServo>,
    /// Top joint speed commanded, rad/s (default 0.5: slow enough to stop a hobby arm by hand).
    #[serde(default = "default_speed")]
    pub max_speed_rad_s: f64,
}

fn default_speed() -> f64 {
    0.5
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
        ArmMapping {
            joints: rig.joints.clone(),
        }
        .validate()
        .map_err(|e| err(format!("joints: {e}")))?;
        if !(rig.max_speed_rad_s.is_finite() && rig.max_speed_rad_s > 0.0) {
            return Err(err(format!(
                "max_speed_rad_s = {} must be positive",
                rig.max_speed_rad_s
            )));
        }
        if rig.camera.index.is_none() && rig.camera.frames_dir.is_none() {
            return Err(err("camera: give `index` (a webcam) or `frames_dir`".into()));
        }
        let dir = path.parent().unwrap_or_else(|| Path::new("."));
        let resolve = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        };
        resolve(&mut rig.vision.intrinsics);
        resolve(&mut rig.vision.board);
        resolve(&mut rig.vision.pattern);
        if let Some(f) = rig.camera.frames_dir.as_mut() {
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

    /// Opens the arm, with its gripper if the file names one (wrap it in [`armcal_hw::Limited`]
    /// before commanding it).
    pub fn open_arm(&self) -> Result<Box<dyn GripperArm + Send>, DriverError> {
        let b = &self.bus;
        Ok(match b.protocol {
            BusProtocol::Feetech => {
                let family = match b.family {
                    Some(FamilyName::Scs) => Family::Scs,
                    _ => Family::Sts,
                };
                let arm = ServoArm::open_feetech(&b.port, b.baud, family, self.mapping())?;
                Box::new(self.with_gripper(arm)?)
            }
            BusProtocol::Dynamixel => Box::new(self.with_gripper(ServoArm::open_dynamixel(
                &b.port,
                b.baud,
                self.mapping(),
            )?)?),
            BusProtocol::Openservo => {
                Box::new(self.with_gripper(ServoArm::open_openservo(&b.port, self.mapping())?)?)
            }
        })
    }

    fn with_gripper<B: crate::ServoBus>(
        &self,
        arm: ServoArm<B>,
    ) -> Result<ServoArm<B>, DriverError> {
        match self.gripper {
            Some(g) => arm.with_gripper(g),
            None => Ok(arm),
        }
    }

    /// Opens the camera: the replayed folder if given, else the webcam (not `Send`: V4L2 handles stay
    /// on the thread that opened them).
    pub fn open_camera(&self) -> Result<Box<dyn Camera>, DriverError> {
        let c = &self.camera;
        if let Some(dir) = &c.frames_dir {
            return Ok(Box::new(ReplayCamera::open(dir)?));
        }
        let index = c.index.unwrap_or(0);
        #[cfg(feature = "camera")]
        {
            Ok(Box::new(crate::webcam::Webcam::open(
                crate::webcam::WebcamConfig {
                    index,
                    width_px: c.width_px,
                    height_px: c.height_px,
                    fps: c.fps,
                },
            )?))
        }
        #[cfg(not(feature = "camera"))]
        {
            Err(DriverError::Camera {
                index,
                reason: "this build has no webcam support: run `bash install-system-deps.sh`, then build with `--features camera`".into(),
            })
        }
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
        let image = image::open(path)
            .map_err(|e| HwError::Device {
                source: Box::new(DriverError::RigFile {
                    path: path.clone(),
                    reason: e.to_string(),
                }),
            })?
            .into_rgb8();
        let (w, h) = image.dimensions();
        self.grabbed += 1;
        Frame::new(w, h, image.into_raw(), self.grabbed as f64)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const RIG: &str = r#"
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
        let mut cam = rig.open_camera().unwrap();
        let f = cam.grab().unwrap();
        assert_eq!((f.width(), f.height()), (4, 3));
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
