//! V4L2 webcams through `nokhwa` (feature `camera`, off by default).

use std::time::Instant;

use armcal_hw::{Camera, Frame, HwError};
use nokhwa::pixel_format::RgbFormat;
use nokhwa::utils::{CameraFormat, CameraIndex, FrameFormat, RequestedFormat, RequestedFormatType};

use crate::DriverError;

/// Which webcam, and the mode to ask for (the closest mode the camera offers is used).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WebcamConfig {
    /// `/dev/videoN`'s N.
    pub index: u32,
    /// Requested width.
    pub width_px: u32,
    /// Requested height.
    pub height_px: u32,
    /// Requested frame rate (frames per second).
    pub fps: u32,
}

/// A webcam streaming MJPEG, decoded to RGB8 frames. Timestamps are seconds since the stream opened.
pub struct Webcam {
    camera: nokhwa::Camera,
    opened: Instant,
    index: u32,
}

fn camera_error(index: u32) -> impl Fn(nokhwa::NokhwaError) -> DriverError {
    move |e| DriverError::Camera {
        index,
        reason: e.to_string(),
    }
}

impl Webcam {
    /// Open the webcam and start streaming.
    pub fn open(config: WebcamConfig) -> Result<Self, DriverError> {
        let err = camera_error(config.index);
        let format = CameraFormat::new_from(
            config.width_px,
            config.height_px,
            FrameFormat::MJPEG,
            config.fps,
        );
        let requested = RequestedFormat::new::<RgbFormat>(RequestedFormatType::Closest(format));
        let mut camera =
            nokhwa::Camera::new(CameraIndex::Index(config.index), requested).map_err(&err)?;
        camera.open_stream().map_err(&err)?;
        Ok(Self {
            camera,
            opened: Instant::now(),
            index: config.index,
        })
    }

    /// The mode actually streaming: (width, height, fps).
    pub fn mode(&self) -> (u32, u32, u32) {
        let f = self.camera.camera_format();
        (f.width(), f.height(), f.frame_rate())
    }
}

impl Camera for Webcam {
    fn grab(&mut self) -> Result<Frame, HwError> {
        let err = camera_error(self.index);
        let buffer = self.camera.frame().map_err(&err)?;
        let timestamp_secs = self.opened.elapsed().as_secs_f64();
        let rgb = buffer.decode_image::<RgbFormat>().map_err(&err)?;
        let (w, h) = (rgb.width(), rgb.height());
        Frame::new(w, h, rgb.into_raw(), timestamp_secs)
    }
}
