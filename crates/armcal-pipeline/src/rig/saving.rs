//! Frames kept on disk as a capture grabs them (`--save-frames`), for `armcal detect` later.

use std::path::{Path, PathBuf};

use armcal_hw::{Camera, Frame, HwError};
use image::RgbImage;

use crate::error::{PipelineError, io_err};

/// A camera that also keeps every frame it grabs in a folder: `frameNNNNNN.jpg`, the file itself,
/// when the camera sent a JPEG (a webcam's MJPEG; detected again with its chroma subsampling),
/// else `frameNNNNNN.png`.
pub(super) struct SavingCamera {
    pub(super) inner: Box<dyn Camera>,
    pub(super) dir: PathBuf,
    pub(super) saved: usize,
}

impl Camera for SavingCamera {
    fn grab(&mut self) -> Result<Frame, HwError> {
        let frame = self.inner.grab()?;
        self.saved += 1;
        let written = if let Some(jpeg) = frame.jpeg() {
            let path = self.dir.join(format!("frame{:06}.jpg", self.saved));
            crate::atomic::write_atomic(&path, jpeg).map_err(|e| e.to_string())
        } else {
            let path = self.dir.join(format!("frame{:06}.png", self.saved));
            match RgbImage::from_raw(frame.width(), frame.height(), frame.rgb().to_vec()) {
                Some(image) => crate::atomic::write_png(&path, &image).map_err(|e| e.to_string()),
                None => Err(format!(
                    "{}: a frame with the wrong number of bytes",
                    path.display()
                )),
            }
        };
        written.map_err(|message| HwError::Device {
            source: Box::new(std::io::Error::other(message)),
        })?;
        Ok(frame)
    }
}

/// Creates `dir` if needed and counts the PNG and JPEG frames already in it (a resumed session
/// numbers on).
pub fn count_frames(dir: &Path) -> Result<usize, PipelineError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    Ok(std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter(|e| {
            e.as_ref().is_ok_and(|e| {
                e.path()
                    .extension()
                    .is_some_and(|x| x == "png" || x == "jpg")
            })
        })
        .count())
}
