//! Frame decoding that tells a damaged file from a picture.
//!
//! Webcams send MJPEG; a frame cut short by the USB transfer or the disk still decodes with a
//! lenient decoder (the missing blocks come out grey), and a grey band then reads as anything
//! from blur to a missing board. So JPEG is decoded strictly (zune-jpeg's strict mode, the
//! decoder the `image` crate uses, with the same colour conversion) and must end with its
//! end-of-image marker; every other format goes through the `image` crate. Any failure is the
//! decoder's message. (A stream cut short and then given a new end marker still decodes: the
//! decoder reads the missing bits as zeros and cannot tell.)

use image::RgbImage;
use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;

/// JPEG start-of-image marker.
const JPEG_SOI: [u8; 2] = [0xFF, 0xD8];
/// JPEG end-of-image marker.
const JPEG_EOI: [u8; 2] = [0xFF, 0xD9];
/// Bytes after the end-of-image marker that are still a complete file (some cameras pad frames).
const MAX_TRAILING_PADDING: usize = 4096;

/// Decodes an image file's bytes (PNG, JPEG, …) to 8-bit RGB; `Err` is the decoder's message.
pub fn decode_rgb(bytes: &[u8]) -> Result<RgbImage, String> {
    if bytes.starts_with(&JPEG_SOI) {
        return decode_jpeg(bytes);
    }
    image::load_from_memory(bytes)
        .map(image::DynamicImage::into_rgb8)
        .map_err(|e| e.to_string())
}

/// Strict JPEG decoding: the whole entropy-coded data must be there, up to the end-of-image marker
/// (webcam MJPEG frames, once their Huffman tables are supplied, go through here too).
pub fn decode_jpeg(bytes: &[u8]) -> Result<RgbImage, String> {
    check_jpeg_end(bytes)?;
    let options = DecoderOptions::default()
        .set_strict_mode(true)
        .set_max_width(usize::from(u16::MAX))
        .set_max_height(usize::from(u16::MAX))
        .jpeg_set_out_colorspace(ColorSpace::RGB);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    let data = decoder.decode().map_err(|e| format!("JPEG: {e:?}"))?;
    let (w, h) = decoder
        .dimensions()
        .ok_or_else(|| "JPEG: no dimensions after decoding".to_owned())?;
    let (w, h) = (
        u32::try_from(w).map_err(|e| e.to_string())?,
        u32::try_from(h).map_err(|e| e.to_string())?,
    );
    let expected = w as usize * h as usize * 3;
    if data.len() != expected {
        return Err(format!(
            "JPEG: decoded {} bytes, a {w}×{h} RGB image has {expected}",
            data.len()
        ));
    }
    RgbImage::from_raw(w, h, data).ok_or_else(|| "JPEG: buffer does not fit the size".to_owned())
}

/// How a frame's colour was stored: at the resolution of its luma, or subsampled (a JPEG's 4:2:2
/// or 4:2:0, most webcams' MJPEG). A subsampled frame's colour edges are blurred over two pixels
/// and, depending on the encoder's chroma siting, shifted by up to half a pixel, while its luma
/// stays at full resolution: the sphere detector then locates boundaries on luma where it can.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChromaSampling {
    /// Colour at full resolution (PNG, a 4:4:4 JPEG, a grey JPEG, any image not from a file).
    #[default]
    Full,
    /// Colour at `1/horizontal` of the luma's resolution across and `1/vertical` down
    /// (4:2:2 is 2×1, 4:2:0 is 2×2).
    Subsampled {
        /// Luma samples per chroma sample across.
        horizontal: u8,
        /// Luma samples per chroma sample down.
        vertical: u8,
    },
}

impl ChromaSampling {
    /// From luma samples per colour sample across and down (`(1, 1)`, or a zero, is full
    /// resolution in that direction; YUYV is `(2, 1)`).
    pub fn from_factors(horizontal: u8, vertical: u8) -> Self {
        let (horizontal, vertical) = (horizontal.max(1), vertical.max(1));
        if horizontal == 1 && vertical == 1 {
            Self::Full
        } else {
            Self::Subsampled {
                horizontal,
                vertical,
            }
        }
    }

    /// Luma samples per colour sample (across, down): `(1, 1)` for [`ChromaSampling::Full`].
    pub fn factors(self) -> (u8, u8) {
        match self {
            Self::Full => (1, 1),
            Self::Subsampled {
                horizontal,
                vertical,
            } => (horizontal, vertical),
        }
    }
}

/// Decodes an image file's bytes as [`decode_rgb`] does, and says how its colour was stored.
pub fn decode_rgb_with_chroma(bytes: &[u8]) -> Result<(RgbImage, ChromaSampling), String> {
    let image = decode_rgb(bytes)?;
    Ok((image, chroma_sampling(bytes)))
}

/// The chroma sampling of an image file: a JPEG's from its frame header (the largest sampling
/// factors over the smallest of the colour components), [`ChromaSampling::Full`] for any other
/// format, a grey JPEG or a header that cannot be read.
///
/// The header is read here rather than taken from the decoder: zune-jpeg (0.5) keeps each
/// component's sampling factors private and reports only `ImageInfo::sample_ratio`, the largest
/// factors over all components, which is not the chroma's resolution against the luma's (a
/// frame whose three components are all sampled 2×2 has full-resolution chroma, and reads as
/// 4:2:0 there). A header that cannot be read is no error here: [`decode_rgb`] reports it, with
/// the decoder's message.
pub fn chroma_sampling(bytes: &[u8]) -> ChromaSampling {
    if !bytes.starts_with(&JPEG_SOI) {
        return ChromaSampling::Full;
    }
    let Some(factors) = jpeg_sampling_factors(bytes) else {
        return ChromaSampling::Full;
    };
    let (Some(h_max), Some(v_max)) = (
        factors.iter().map(|f| f.0).max(),
        factors.iter().map(|f| f.1).max(),
    ) else {
        return ChromaSampling::Full;
    };
    // The chroma components are those after the first (luma); the coarsest one decides.
    let chroma = factors.get(1..).unwrap_or(&[]);
    let (Some(h_min), Some(v_min)) = (
        chroma.iter().map(|f| f.0).min(),
        chroma.iter().map(|f| f.1).min(),
    ) else {
        return ChromaSampling::Full;
    };
    let (horizontal, vertical) = (h_max / h_min.max(1), v_max / v_min.max(1));
    if horizontal <= 1 && vertical <= 1 {
        ChromaSampling::Full
    } else {
        ChromaSampling::Subsampled {
            horizontal: horizontal.max(1),
            vertical: vertical.max(1),
        }
    }
}

/// The (horizontal, vertical) sampling factors of each component in a JPEG's frame header
/// (SOF0–SOF15 but DHT, JPG and DAC), in header order; `None` when no frame header is found
/// before the scan.
fn jpeg_sampling_factors(bytes: &[u8]) -> Option<Vec<(u8, u8)>> {
    let mut i = 2;
    loop {
        // Markers may be padded with any number of FF bytes.
        while *bytes.get(i)? == 0xFF && *bytes.get(i + 1)? == 0xFF {
            i += 1;
        }
        if *bytes.get(i)? != 0xFF {
            return None;
        }
        let marker = *bytes.get(i + 1)?;
        let length = usize::from(u16::from_be_bytes([*bytes.get(i + 2)?, *bytes.get(i + 3)?]));
        let segment = bytes.get(i + 4..i + 2 + length)?;
        match marker {
            0xC0..=0xCF if !matches!(marker, 0xC4 | 0xC8 | 0xCC) => {
                // Precision (1), height (2), width (2), component count (1), then per component
                // its id (1), sampling factors (1: horizontal << 4 | vertical) and table (1).
                let count = usize::from(*segment.get(5)?);
                return (0..count)
                    .map(|k| {
                        let f = *segment.get(6 + 3 * k + 1)?;
                        Some((f >> 4, f & 0x0F))
                    })
                    .collect();
            }
            0xDA | 0xD9 => return None,
            _ => i += 2 + length,
        }
    }
}

/// A complete JPEG ends with FF D9 (padding bytes of zero allowed after it).
fn check_jpeg_end(bytes: &[u8]) -> Result<(), String> {
    let end = bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    let trailing = bytes.len() - end;
    if end >= 2 && bytes[end - 2..end] == JPEG_EOI && trailing <= MAX_TRAILING_PADDING {
        return Ok(());
    }
    Err(format!(
        "JPEG truncated: no end-of-image marker (FF D9) at the end of {} bytes",
        bytes.len()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jpeg_of(img: &RgbImage) -> Vec<u8> {
        let mut out = Vec::new();
        let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 85);
        img.write_with_encoder(enc).ok();
        out
    }

    fn test_image() -> RgbImage {
        RgbImage::from_fn(96, 64, |x, y| {
            image::Rgb([(x * 2) as u8, (y * 3) as u8, ((x + y) % 256) as u8])
        })
    }

    #[test]
    fn a_complete_jpeg_decodes_as_the_image_crate_does() {
        let bytes = jpeg_of(&test_image());
        let ours = decode_rgb(&bytes);
        let theirs = image::load_from_memory(&bytes).map(image::DynamicImage::into_rgb8);
        assert!(matches!((&ours, &theirs), (Ok(a), Ok(b)) if a == b));
    }

    fn jpeg_sampled(img: &RgbImage, sampling: jpeg_encoder::SamplingFactor) -> Vec<u8> {
        let mut out = Vec::new();
        let mut enc = jpeg_encoder::Encoder::new(&mut out, 85);
        enc.set_sampling_factor(sampling);
        enc.encode(img.as_raw(), 96, 64, jpeg_encoder::ColorType::Rgb)
            .ok();
        out
    }

    #[test]
    fn the_chroma_sampling_is_read_from_the_frame_header() {
        use jpeg_encoder::SamplingFactor as F;
        let img = test_image();
        let sub = |horizontal, vertical| ChromaSampling::Subsampled {
            horizontal,
            vertical,
        };
        for (factor, expected) in [
            (F::R_4_4_4, ChromaSampling::Full),
            (F::R_4_2_2, sub(2, 1)),
            (F::R_4_2_0, sub(2, 2)),
        ] {
            let bytes = jpeg_sampled(&img, factor);
            let decoded = decode_rgb_with_chroma(&bytes);
            assert!(
                matches!(&decoded, Ok((_, c)) if *c == expected),
                "{factor:?}: {:?}",
                decoded.map(|d| d.1)
            );
        }
        // The image crate writes 4:4:4; a PNG has no subsampling; garbage reads as full.
        assert_eq!(chroma_sampling(&jpeg_of(&img)), ChromaSampling::Full);
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .ok();
        assert_eq!(chroma_sampling(&png), ChromaSampling::Full);
        assert_eq!(chroma_sampling(&[0xFF, 0xD8, 0xFF]), ChromaSampling::Full);
    }

    #[test]
    fn chroma_sampling_factors_round_trip() {
        for (h, v) in [(1, 1), (2, 1), (1, 2), (2, 2), (4, 1)] {
            assert_eq!(ChromaSampling::from_factors(h, v).factors(), (h, v));
        }
        assert_eq!(ChromaSampling::from_factors(0, 0), ChromaSampling::Full);
        assert_eq!(ChromaSampling::from_factors(1, 1), ChromaSampling::Full);
    }

    #[test]
    fn chroma_sampled_as_finely_as_luma_is_full_whatever_the_factors() -> Result<(), String> {
        // A 4:4:4 frame header rewritten with every component sampled 2×2: the chroma has the
        // luma's resolution, though the decoder's own summary (the largest factors) says 2×2.
        let mut bytes = jpeg_sampled(&test_image(), jpeg_encoder::SamplingFactor::R_4_4_4);
        let sof = bytes
            .windows(2)
            .position(|w| w == [0xFF, 0xC0])
            .ok_or("no baseline frame header")?;
        for k in 0..3 {
            if let Some(f) = bytes.get_mut(sof + 11 + 3 * k) {
                *f = 0x22;
            }
        }
        assert_eq!(chroma_sampling(&bytes), ChromaSampling::Full);
        let mut decoder = zune_jpeg::JpegDecoder::new(ZCursor::new(&bytes[..]));
        assert!(decoder.decode_headers().is_ok());
        let ratio = decoder.info().map(|i| i.sample_ratio);
        assert_eq!(ratio, Some(zune_jpeg::SampleRatios::HV));
        Ok(())
    }

    #[test]
    fn truncated_and_damaged_jpegs_are_errors_with_a_message() {
        let bytes = jpeg_of(&test_image());
        for cut in [bytes.len() - 2, bytes.len() / 2, 700] {
            let r = decode_rgb(&bytes[..cut]);
            assert!(matches!(&r, Err(m) if !m.is_empty()), "cut at {cut}: {r:?}");
        }
        // Bytes flipped inside the scan: the strict decoder reports a bad Huffman code or marker.
        let mut damaged = bytes.clone();
        let mid = damaged.len() / 2;
        for b in &mut damaged[mid..mid + 32] {
            *b = 0xFF;
        }
        assert!(decode_rgb(&damaged).is_err());
    }
}
