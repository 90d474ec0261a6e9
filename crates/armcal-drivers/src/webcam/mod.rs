//! Webcams: V4L2 capture in pure Rust (no system packages), and recorded streams that replay
//! through the same decoding.
//!
//! - [`FrameSource`]: raw frames exactly as a device delivers them, with their [`StreamFormat`]
//!   (pixel format, size, row stride). Two sources: [`V4l2Source`] (a `/dev/video*` device through
//!   the `linuxvideo` crate, MJPEG preferred, YUYV as fallback) and [`RecordedStream`] (a folder
//!   of raw frames and a `stream.toml`, written by `armcal camera record`).
//! - [`Webcam`]: any source as an [`armcal_hw::Camera`]; every frame goes through [`decode`]:
//!   MJPEG with the Annex K Huffman tables inserted when the camera left them out, then strict
//!   JPEG decoding ([`jpeg`]); YUYV with BT.601 limited range ([`yuyv`]).
//! - [`list_devices`]: the `/dev/video*` devices with their names and formats.
//!
//! So a stream recorded on one machine decodes on another byte for byte as it did from the camera,
//! and the tests decode recorded frames where no device exists.

use std::path::Path;
use std::time::Instant;

use armcal_hw::{Camera, Frame, HwError};
use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::DriverError;

pub mod jpeg;
mod recorded;
mod v4l2;
pub mod yuyv;

pub use recorded::{RecordedStream, STREAM_FILE, frame_file_name};
pub use v4l2::{DeviceInfo, FormatInfo, V4l2Source, list_devices, list_devices_in};

/// The pixel formats armcal decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFormat {
    /// Motion JPEG: one JPEG per frame (fourcc `MJPG`), often without Huffman tables.
    Mjpeg,
    /// YUYV 4:2:2 (fourcc `YUYV`), BT.601 limited range.
    Yuyv,
}

impl PixelFormat {
    /// The V4L2 fourcc.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            Self::Mjpeg => *b"MJPG",
            Self::Yuyv => *b"YUYV",
        }
    }

    /// The format of a V4L2 fourcc, if armcal decodes it (`JPEG` is MJPEG under another name).
    pub fn from_fourcc(fourcc: [u8; 4]) -> Option<Self> {
        match &fourcc {
            b"MJPG" | b"JPEG" => Some(Self::Mjpeg),
            b"YUYV" | b"YUY2" => Some(Self::Yuyv),
            _ => None,
        }
    }

    /// The name in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mjpeg => "mjpeg",
            Self::Yuyv => "yuyv",
        }
    }
}

/// What a stream's raw frames are: the metadata a recorded stream keeps in its `stream.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamFormat {
    /// Pixel format of the raw frames.
    pub format: PixelFormat,
    /// Frame width, pixels.
    pub width_px: u32,
    /// Frame height, pixels.
    pub height_px: u32,
    /// Bytes from one row to the next (YUYV; default `2 * width_px`; ignored for MJPEG).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bytes_per_line: Option<u32>,
    /// Frames a second the device streams at, if known (recorded streams replay one frame every
    /// `1 / fps` seconds of timestamp, or every second without it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<f64>,
}

/// One raw frame as the device delivered it.
#[derive(Debug, Clone, PartialEq)]
pub struct RawFrame {
    /// The bytes.
    pub bytes: Vec<u8>,
    /// Capture time, seconds (the source's clock, rising).
    pub timestamp_secs: f64,
}

/// A source of raw frames: a V4L2 device or a recorded stream.
pub trait FrameSource {
    /// The format of every frame.
    fn format(&self) -> StreamFormat;
    /// The next raw frame.
    fn next_raw(&mut self) -> Result<RawFrame, DriverError>;
    /// Where the frames come from, for messages (`/dev/video0`, a folder).
    fn name(&self) -> String;
}

/// Decodes one raw frame of `format` to RGB8. MJPEG frames must have the size the stream says.
pub fn decode(format: &StreamFormat, bytes: &[u8]) -> Result<RgbImage, String> {
    let (w, h) = (format.width_px, format.height_px);
    match format.format {
        PixelFormat::Mjpeg => {
            let img = jpeg::decode_mjpeg(bytes)?;
            if img.dimensions() != (w, h) {
                return Err(format!(
                    "MJPEG frame of {}×{} pixels in a {w}×{h} stream",
                    img.width(),
                    img.height()
                ));
            }
            Ok(img)
        }
        PixelFormat::Yuyv => {
            let stride = format.bytes_per_line.unwrap_or(w.saturating_mul(2));
            yuyv::decode_yuyv(bytes, w, h, stride)
        }
    }
}

/// The resolution, format and rate to ask a device for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamRequest {
    /// Requested width, pixels (the driver picks the closest it offers).
    pub width_px: u32,
    /// Requested height, pixels.
    pub height_px: u32,
    /// Requested frames a second.
    pub fps: u32,
    /// The pixel format; `None`: MJPEG if the device offers it, else YUYV.
    pub format: Option<PixelFormat>,
}

impl Default for StreamRequest {
    /// VGA at 30 frames a second (what every UVC webcam offers), MJPEG preferred.
    fn default() -> Self {
        Self {
            width_px: 640,
            height_px: 480,
            fps: 30,
            format: None,
        }
    }
}

/// A frame source as an [`armcal_hw::Camera`]: each raw frame decoded to RGB8.
pub struct Webcam<S: FrameSource> {
    source: S,
}

impl Webcam<V4l2Source> {
    /// Opens a V4L2 device (`/dev/video0`) and starts streaming.
    pub fn open(device: &Path, request: &StreamRequest) -> Result<Self, DriverError> {
        Ok(Self::new(V4l2Source::open(device, request)?))
    }
}

impl Webcam<RecordedStream> {
    /// Replays a recorded stream (a folder with `stream.toml` and raw frames).
    pub fn replay(dir: &Path) -> Result<Self, DriverError> {
        Ok(Self::new(RecordedStream::open(dir)?))
    }
}

impl<S: FrameSource> Webcam<S> {
    /// Any source.
    pub fn new(source: S) -> Self {
        Self { source }
    }

    /// The stream's format.
    pub fn format(&self) -> StreamFormat {
        self.source.format()
    }

    /// The source, for its raw frames (recording).
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// The next frame, decoded.
    pub fn grab_image(&mut self) -> Result<(RgbImage, f64), DriverError> {
        let raw = self.source.next_raw()?;
        let image = self.decode_raw(&raw)?;
        Ok((image, raw.timestamp_secs))
    }

    /// Decodes the raw frame the source gave last (the error names it: the device, or the frame
    /// file of a recorded stream).
    pub fn decode_raw(&self, raw: &RawFrame) -> Result<RgbImage, DriverError> {
        decode(&self.source.format(), &raw.bytes).map_err(|reason| DriverError::Frame {
            source_name: self.source.name(),
            reason,
        })
    }
}

impl<S: FrameSource> Camera for Webcam<S> {
    /// The next frame, with how its colour was stored: an MJPEG frame carries its JPEG file
    /// (Huffman tables completed) and the subsampling of its header, a YUYV frame is 4:2:2.
    fn grab(&mut self) -> Result<Frame, HwError> {
        let mut raw = self.source.next_raw()?;
        let format = self.source.format().format;
        // An MJPEG frame's Huffman tables are supplied once: the frame is decoded from that file
        // and carries it.
        if format == PixelFormat::Mjpeg {
            let completed = match jpeg::with_huffman_tables(&raw.bytes) {
                std::borrow::Cow::Owned(bytes) => Some(bytes),
                std::borrow::Cow::Borrowed(_) => None,
            };
            if let Some(bytes) = completed {
                raw.bytes = bytes;
            }
        }
        let image = self.decode_raw(&raw)?;
        let (w, h) = image.dimensions();
        let frame = Frame::new(w, h, image.into_raw(), raw.timestamp_secs)?;
        Ok(match format {
            PixelFormat::Mjpeg => {
                let (across, down) = armcal_vision::decode::chroma_sampling(&raw.bytes).factors();
                frame
                    .with_chroma_subsampling(across, down)
                    .with_jpeg(raw.bytes)
            }
            PixelFormat::Yuyv => frame.with_chroma_subsampling(2, 1),
        })
    }
}

/// Seconds since `start`.
pub(crate) fn secs_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64()
}
