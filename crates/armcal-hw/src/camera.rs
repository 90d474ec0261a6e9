//! The camera trait and the frame it returns.

use crate::HwError;

/// One RGB8 image, row-major, 3 bytes a pixel, no padding; with how its source stored the colour
/// (a webcam's MJPEG and YUYV frames hold colour at less than the luma's resolution, which the
/// vision stage needs to know) and, when the source sent a JPEG, that file.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
    timestamp_secs: f64,
    chroma_subsampling: (u8, u8),
    jpeg: Option<Vec<u8>>,
}

impl Frame {
    /// A frame from its pixels; refuses a buffer whose length is not `width * height * 3`.
    pub fn new(
        width: u32,
        height: u32,
        rgb: Vec<u8>,
        timestamp_secs: f64,
    ) -> Result<Self, HwError> {
        let expected = (width as usize)
            .checked_mul(height as usize)
            .and_then(|n| n.checked_mul(3))
            .unwrap_or(usize::MAX);
        if rgb.len() != expected {
            return Err(HwError::BadFrame {
                width,
                height,
                expected,
                got: rgb.len(),
            });
        }
        Ok(Self {
            width,
            height,
            rgb,
            timestamp_secs,
            chroma_subsampling: (1, 1),
            jpeg: None,
        })
    }

    /// The frame with its colour stored at `1/across` of the luma's resolution across and
    /// `1/down` down (4:2:2, as YUYV, is `(2, 1)`; 4:2:0 `(2, 2)`; zeros count as 1).
    pub fn with_chroma_subsampling(mut self, across: u8, down: u8) -> Self {
        self.chroma_subsampling = (across.max(1), down.max(1));
        self
    }

    /// The frame with the JPEG file its source sent (complete: decodable on its own).
    pub fn with_jpeg(mut self, jpeg: Vec<u8>) -> Self {
        self.jpeg = Some(jpeg);
        self
    }

    /// Luma samples per colour sample (across, down): `(1, 1)` for colour at full resolution.
    pub fn chroma_subsampling(&self) -> (u8, u8) {
        self.chroma_subsampling
    }

    /// The JPEG file the source sent, if it sent one.
    pub fn jpeg(&self) -> Option<&[u8]> {
        self.jpeg.as_deref()
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The RGB8 bytes, row-major.
    pub fn rgb(&self) -> &[u8] {
        &self.rgb
    }

    /// Take the RGB8 bytes.
    pub fn into_rgb(self) -> Vec<u8> {
        self.rgb
    }

    /// Capture time in seconds (the source's clock; monotonic within one session).
    pub fn timestamp_secs(&self) -> f64 {
        self.timestamp_secs
    }

    /// The pixel at column `x`, row `y`, if inside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        Some([
            *self.rgb.get(i)?,
            *self.rgb.get(i + 1)?,
            *self.rgb.get(i + 2)?,
        ])
    }
}

/// A source of frames: a webcam, a simulator, a folder of images, a fake.
pub trait Camera {
    /// Grab the next frame.
    fn grab(&mut self) -> Result<Frame, HwError>;
}

impl<C: Camera + ?Sized> Camera for Box<C> {
    fn grab(&mut self) -> Result<Frame, HwError> {
        (**self).grab()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_refuses_wrong_buffer_length() {
        assert!(matches!(
            Frame::new(2, 2, vec![0; 11], 0.0),
            Err(HwError::BadFrame {
                expected: 12,
                got: 11,
                ..
            })
        ));
        let f = Frame::new(2, 1, vec![1, 2, 3, 4, 5, 6], 0.5);
        assert!(f.is_ok());
        if let Ok(f) = f {
            assert_eq!(f.pixel(1, 0), Some([4, 5, 6]));
            assert_eq!(f.pixel(2, 0), None);
            assert_eq!(f.chroma_subsampling(), (1, 1));
            assert_eq!(f.jpeg(), None);
            let f = f.with_chroma_subsampling(2, 0).with_jpeg(vec![0xFF, 0xD8]);
            assert_eq!(f.chroma_subsampling(), (2, 1));
            assert_eq!(f.jpeg(), Some(&[0xFF, 0xD8][..]));
        }
    }
}
