//! V4L2 devices through `linuxvideo` (pure Rust ioctls): listing and streaming.

use std::path::{Path, PathBuf};
use std::time::Instant;

use linuxvideo::format::{FrameSizes, PixFormat};
use linuxvideo::stream::ReadStream;
use linuxvideo::{BufType, CapabilityFlags, Device, Fract};

use super::{FrameSource, PixelFormat, RawFrame, StreamFormat, StreamRequest, secs_since};
use crate::DriverError;

/// Where V4L2 device nodes live.
const DEV_DIR: &str = "/dev";
/// Device nodes of video devices start so (`/dev/vbi*`, `/dev/radio*` are not cameras).
const VIDEO_PREFIX: &str = "video";

/// One pixel format a device offers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FormatInfo {
    /// The fourcc, as text (`MJPG`, `YUYV`).
    pub fourcc: String,
    /// The driver's description.
    pub description: String,
    /// Whether armcal decodes it.
    pub decodable: bool,
    /// Frame sizes offered: the discrete list, or `min` and `max` of a range.
    pub sizes: Vec<(u32, u32)>,
    /// Whether `sizes` is a continuous or stepwise range (min, max) rather than a list.
    pub range: bool,
}

/// A `/dev/video*` node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    /// The node.
    pub path: PathBuf,
    /// The card name (`HD Webcam C270`), if the device opened.
    pub name: String,
    /// The driver (`uvcvideo`).
    pub driver: String,
    /// Whether it captures video (UVC cameras also expose metadata-only nodes).
    pub captures: bool,
    /// Its capture formats.
    pub formats: Vec<FormatInfo>,
    /// Why it could not be asked (permissions, not a V4L2 device), if so.
    pub error: Option<String>,
}

/// The video devices in `/dev`, sorted by number.
pub fn list_devices() -> Result<Vec<DeviceInfo>, DriverError> {
    list_devices_in(Path::new(DEV_DIR))
}

/// The `video*` nodes of a folder, sorted by number; each asked for its name and formats (a node
/// that cannot be asked is listed with the reason).
pub fn list_devices_in(dir: &Path) -> Result<Vec<DeviceInfo>, DriverError> {
    let entries = std::fs::read_dir(dir).map_err(crate::error::io(format!(
        "listing video devices in {}",
        dir.display()
    )))?;
    let mut paths: Vec<(u64, PathBuf)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_str()?.to_owned();
            let number = name.strip_prefix(VIDEO_PREFIX)?.parse::<u64>().ok()?;
            Some((number, e.path()))
        })
        .collect();
    paths.sort();
    Ok(paths.into_iter().map(|(_, p)| describe(&p)).collect())
}

fn describe(path: &Path) -> DeviceInfo {
    let mut info = DeviceInfo {
        path: path.to_owned(),
        name: String::new(),
        driver: String::new(),
        captures: false,
        formats: Vec::new(),
        error: None,
    };
    let device = match Device::open(path) {
        Ok(d) => d,
        Err(e) => {
            info.error = Some(open_reason(&e));
            return info;
        }
    };
    match device.capabilities() {
        Ok(caps) => {
            info.name = caps.card().to_owned();
            info.driver = caps.driver().to_owned();
            info.captures = caps
                .device_capabilities()
                .contains(CapabilityFlags::VIDEO_CAPTURE);
        }
        Err(e) => info.error = Some(e.to_string()),
    }
    if info.captures {
        info.formats = formats(&device);
    }
    info
}

fn formats(device: &Device) -> Vec<FormatInfo> {
    let mut out = Vec::new();
    for desc in device.formats(BufType::VIDEO_CAPTURE).flatten() {
        let pf = desc.pixel_format();
        let fourcc = pf.as_fourcc();
        let (sizes, range) = match device.frame_sizes(pf) {
            Ok(FrameSizes::Discrete(list)) => (
                list.iter().map(|s| (s.width(), s.height())).collect(),
                false,
            ),
            Ok(FrameSizes::Stepwise(s) | FrameSizes::Continuous(s)) => (
                vec![
                    (s.min_width(), s.min_height()),
                    (s.max_width(), s.max_height()),
                ],
                true,
            ),
            Err(_) => (Vec::new(), false),
        };
        out.push(FormatInfo {
            fourcc: String::from_utf8_lossy(&fourcc).into_owned(),
            description: desc.description().to_owned(),
            decodable: PixelFormat::from_fourcc(fourcc).is_some(),
            sizes,
            range,
        });
    }
    out
}

/// The reason a node does not open, in the user's words where the cause is common.
fn open_reason(e: &std::io::Error) -> String {
    match e.raw_os_error() {
        // ENOENT: no such node.
        Some(2) => format!("{e}: no such device (`armcal camera list` shows the webcams)"),
        // ENOTTY: the node answers no V4L2 ioctl.
        Some(25) => format!("not a V4L2 device ({e})"),
        // EACCES: the user is not in the `video` group.
        Some(13) => format!(
            "{e}: add yourself to the `video` group (sudo usermod -aG video $USER) and log in again"
        ),
        _ => e.to_string(),
    }
}

/// A V4L2 device streaming raw frames (memory-mapped buffers).
pub struct V4l2Source {
    stream: ReadStream,
    format: StreamFormat,
    device: PathBuf,
    opened: Instant,
}

impl V4l2Source {
    /// Opens `device`, negotiates the requested size in the requested format (MJPEG if the device
    /// offers it and none is asked for, else YUYV) and starts streaming.
    pub fn open(device: &Path, request: &StreamRequest) -> Result<Self, DriverError> {
        let err = |reason: String| DriverError::Camera {
            device: device.display().to_string(),
            reason,
        };
        let dev = Device::open(device).map_err(|e| err(open_reason(&e)))?;
        let caps = dev.capabilities().map_err(|e| err(e.to_string()))?;
        if !caps
            .device_capabilities()
            .contains(CapabilityFlags::VIDEO_CAPTURE)
        {
            return Err(err(format!(
                "`{}` does not capture video (a metadata node? try the next /dev/video number)",
                caps.card()
            )));
        }
        let offered: Vec<[u8; 4]> = dev
            .formats(BufType::VIDEO_CAPTURE)
            .flatten()
            .map(|f| f.pixel_format().as_fourcc())
            .collect();
        let has = |f: PixelFormat| {
            offered
                .iter()
                .any(|&c| PixelFormat::from_fourcc(c) == Some(f))
        };
        let format = match request.format {
            Some(f) if has(f) => f,
            None if has(PixelFormat::Mjpeg) => PixelFormat::Mjpeg,
            None if has(PixelFormat::Yuyv) => PixelFormat::Yuyv,
            asked => {
                let names: Vec<String> = offered
                    .iter()
                    .map(|c| String::from_utf8_lossy(c).into_owned())
                    .collect();
                return Err(err(format!(
                    "offers {} but not {} (armcal decodes MJPG and YUYV)",
                    if names.is_empty() {
                        "no capture format".to_owned()
                    } else {
                        names.join(", ")
                    },
                    asked.map_or("MJPEG or YUYV", PixelFormat::name)
                )));
            }
        };
        let fourcc = offered
            .iter()
            .copied()
            .find(|&c| PixelFormat::from_fourcc(c) == Some(format))
            .unwrap_or(format.fourcc());
        let capture = dev
            .video_capture(PixFormat::new(
                request.width_px,
                request.height_px,
                linuxvideo::format::PixelFormat::from_fourcc(fourcc),
            ))
            .map_err(|e| err(format!("setting {}: {e}", format.name())))?;
        let got = capture.format();
        let (width_px, height_px, bytes_per_line) =
            (got.width(), got.height(), got.bytes_per_line());
        let got_fourcc = got.pixel_format().as_fourcc();
        if PixelFormat::from_fourcc(got_fourcc) != Some(format) {
            return Err(err(format!(
                "asked for {}, the driver chose {}",
                format.name(),
                String::from_utf8_lossy(&got_fourcc)
            )));
        }
        // The rate is a wish: a driver that cannot set it keeps its own, which does not matter
        // for still frames.
        let fps = match request.fps {
            0 => None,
            n => capture
                .set_frame_interval(Fract::new(1, n))
                .ok()
                .filter(|f| f.numerator() > 0)
                .map(|f| f64::from(f.denominator()) / f64::from(f.numerator())),
        };
        let format = StreamFormat {
            format,
            width_px,
            height_px,
            bytes_per_line: (format == PixelFormat::Yuyv).then_some(bytes_per_line),
            fps,
        };
        let stream = capture
            .into_stream()
            .map_err(|e| err(format!("starting the stream: {e}")))?;
        Ok(Self {
            stream,
            format,
            device: device.to_owned(),
            opened: Instant::now(),
        })
    }
}

impl FrameSource for V4l2Source {
    fn format(&self) -> StreamFormat {
        self.format
    }

    fn next_raw(&mut self) -> Result<RawFrame, DriverError> {
        let bytes = self
            .stream
            .dequeue(|buf| {
                if buf.is_error() {
                    return Err(std::io::Error::other(
                        "the driver flagged the frame as damaged",
                    ));
                }
                Ok(buf.to_vec())
            })
            .map_err(|e| DriverError::Camera {
                device: self.device.display().to_string(),
                reason: format!("reading a frame: {e}"),
            })?;
        Ok(RawFrame {
            bytes,
            timestamp_secs: secs_since(self.opened),
        })
    }

    fn name(&self) -> String {
        self.device.display().to_string()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_without_video_nodes_lists_nothing_and_a_fake_node_says_why() {
        let dir = std::env::temp_dir().join(format!("armcal-v4l2-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("vbi0"), b"").unwrap();
        std::fs::write(dir.join("videox"), b"").unwrap();
        assert!(list_devices_in(&dir).unwrap().is_empty());
        std::fs::write(dir.join("video10"), b"").unwrap();
        std::fs::write(dir.join("video2"), b"").unwrap();
        let list = list_devices_in(&dir).unwrap();
        let names: Vec<_> = list.iter().map(|d| d.path.file_name().unwrap()).collect();
        assert_eq!(names, ["video2", "video10"]);
        let e = list[0].error.as_deref().unwrap();
        assert!(e.contains("not a V4L2 device"), "{e}");
        let e = V4l2Source::open(&dir.join("video2"), &StreamRequest::default())
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("video2") && e.contains("not a V4L2 device"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
