//! Recorded streams: the raw frames of a device in a folder, replayed through the same decoding.
//!
//! A folder holds `stream.toml` (the [`StreamFormat`]: `format = "mjpeg"` or `"yuyv"`,
//! `width_px`, `height_px`, and optionally `bytes_per_line` and `fps`) and the frames as the device
//! delivered them, one file each, `frame000000.raw`, `frame000001.raw`, … (replayed in name order,
//! round and round). `armcal camera record` writes such folders.

use std::path::{Path, PathBuf};

use super::{FrameSource, PixelFormat, RawFrame, StreamFormat};
use crate::DriverError;

/// The metadata file of a recorded stream.
pub const STREAM_FILE: &str = "stream.toml";
/// Extension of the raw frame files.
const FRAME_EXT: &str = "raw";
/// Largest frame file read (a 4K YUYV frame is 16.6 MB): a bigger file is not a frame.
const MAX_FRAME_BYTES: u64 = 64 << 20;
/// Largest frame side accepted from a metadata file (V4L2 sizes are far below).
const MAX_SIDE_PX: u32 = 16384;
/// Highest frame rate accepted from a metadata file (high-speed USB cameras stop near 1000 fps).
const MAX_FPS: f64 = 10_000.0;

/// The file name of frame `i` in a recorded stream.
pub fn frame_file_name(i: usize) -> String {
    format!("frame{i:06}.{FRAME_EXT}")
}

/// A recorded stream being replayed.
pub struct RecordedStream {
    dir: PathBuf,
    format: StreamFormat,
    files: Vec<PathBuf>,
    next: usize,
    served: u64,
}

impl StreamFormat {
    /// Reads and checks a `stream.toml`; errors name the file, and the line where TOML knows it.
    pub fn load(path: &Path) -> Result<Self, DriverError> {
        let err = |reason: String| DriverError::RigFile {
            path: path.to_owned(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let format: StreamFormat = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        format.check().map_err(err)?;
        Ok(format)
    }

    /// The `stream.toml` text.
    pub fn to_toml_string(&self) -> Result<String, DriverError> {
        toml::to_string(self).map_err(|e| DriverError::Encode {
            reason: e.to_string(),
        })
    }

    fn check(&self) -> Result<(), String> {
        for (name, v) in [("width_px", self.width_px), ("height_px", self.height_px)] {
            if v == 0 || v > MAX_SIDE_PX {
                return Err(format!("{name} = {v}: give 1…{MAX_SIDE_PX} pixels"));
            }
        }
        if self.format == PixelFormat::Yuyv {
            if !self.width_px.is_multiple_of(2) {
                return Err(format!(
                    "width_px = {}: YUYV frames have an even width",
                    self.width_px
                ));
            }
            if let Some(b) = self.bytes_per_line {
                if u64::from(b) < 2 * u64::from(self.width_px) || b > 4 * MAX_SIDE_PX {
                    return Err(format!(
                        "bytes_per_line = {b}: a YUYV row of {} pixels has {}…{} bytes",
                        self.width_px,
                        2 * u64::from(self.width_px),
                        4 * MAX_SIDE_PX
                    ));
                }
            }
        }
        if let Some(f) = self.fps {
            if !(f.is_finite() && f > 0.0 && f <= MAX_FPS) {
                return Err(format!("fps = {f}: give a rate in (0, {MAX_FPS}]"));
            }
        }
        Ok(())
    }
}

impl RecordedStream {
    /// Opens a recorded stream folder.
    pub fn open(dir: &Path) -> Result<Self, DriverError> {
        let format = StreamFormat::load(&dir.join(STREAM_FILE))?;
        let entries = std::fs::read_dir(dir).map_err(|e| DriverError::RigFile {
            path: dir.to_owned(),
            reason: e.to_string(),
        })?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().and_then(|e| e.to_str()) == Some(FRAME_EXT))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(DriverError::RigFile {
                path: dir.to_owned(),
                reason: format!("no raw frames (frame000000.{FRAME_EXT}, …) to replay"),
            });
        }
        Ok(Self {
            dir: dir.to_owned(),
            format,
            files,
            next: 0,
            served: 0,
        })
    }

    /// The frame files, in replay order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

impl FrameSource for RecordedStream {
    fn format(&self) -> StreamFormat {
        self.format
    }

    fn next_raw(&mut self) -> Result<RawFrame, DriverError> {
        let Some(path) = self.files.get(self.next) else {
            return Err(DriverError::Unsupported {
                what: "replaying an empty stream".into(),
            });
        };
        let err = |reason: String| DriverError::RigFile {
            path: path.clone(),
            reason,
        };
        let len = std::fs::metadata(path)
            .map_err(|e| err(e.to_string()))?
            .len();
        if len > MAX_FRAME_BYTES {
            return Err(err(format!(
                "{len} bytes: larger than any frame ({MAX_FRAME_BYTES} bytes at most)"
            )));
        }
        let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        self.next = (self.next + 1) % self.files.len();
        let period = self.format.fps.map_or(1.0, |f| 1.0 / f);
        let timestamp_secs = self.served as f64 * period;
        self.served += 1;
        Ok(RawFrame {
            bytes,
            timestamp_secs,
        })
    }

    fn name(&self) -> String {
        // The frame just served (the one a decoding error is about).
        let i = (self.next + self.files.len() - 1) % self.files.len().max(1);
        self.files.get(i).map_or_else(
            || self.dir.display().to_string(),
            |p| p.display().to_string(),
        )
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn stream_files_round_trip_and_bad_ones_name_the_field() {
        let dir = std::env::temp_dir().join(format!("armcal-stream-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = StreamFormat {
            format: PixelFormat::Yuyv,
            width_px: 4,
            height_px: 2,
            bytes_per_line: None,
            fps: Some(30.0),
        };
        let path = dir.join(STREAM_FILE);
        std::fs::write(&path, f.to_toml_string().unwrap()).unwrap();
        assert_eq!(StreamFormat::load(&path).unwrap(), f);
        let e = RecordedStream::open(&dir).err().unwrap().to_string();
        assert!(e.contains("no raw frames"), "{e}");
        for (text, needle) in [
            ("format = \"rgb\"\nwidth_px = 4\nheight_px = 2\n", "rgb"),
            ("format = \"yuyv\"\nwidth_px = 3\nheight_px = 2\n", "even"),
            (
                "format = \"mjpeg\"\nwidth_px = 0\nheight_px = 2\n",
                "width_px = 0",
            ),
            (
                "format = \"mjpeg\"\nwidth_px = 4\nheight_px = 2\nfps = -1.0\n",
                "fps",
            ),
            (
                "format = \"mjpeg\"\nwidth_px = 4\nheight_px = 2\ncolour = 1\n",
                "colour",
            ),
        ] {
            std::fs::write(&path, text).unwrap();
            let e = StreamFormat::load(&path).err().unwrap().to_string();
            assert!(e.contains(STREAM_FILE) && e.contains(needle), "{e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
