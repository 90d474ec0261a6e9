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
