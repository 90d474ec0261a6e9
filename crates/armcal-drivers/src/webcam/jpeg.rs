//! MJPEG frames: the standard Huffman tables put back where a webcam left them out, then strict
//! JPEG decoding.
//!
//! Many UVC webcams send each MJPEG frame without its DHT (Huffman table) segment: the stream's
//! format promises the tables of JPEG Annex K (K.3–K.6), so the camera saves the bytes. A plain
//! JPEG decoder then refuses the frame. [`with_huffman_tables`] inserts the Annex K tables before
//! the start of scan of a frame that has none; frames that bring their own pass unchanged.
//!
//! Decoding is strict (zune-jpeg, the decoder inside the `image` crate and the one armcal-vision
//! reads frames with): a frame cut short by the USB transfer is an error, not a grey band.

use std::borrow::Cow;

use image::RgbImage;

/// JPEG marker prefix.
const MARKER: u8 = 0xFF;
/// Start of image.
const SOI: u8 = 0xD8;
/// Start of scan.
const SOS: u8 = 0xDA;
/// Define Huffman tables.
const DHT: u8 = 0xC4;

/// Table K.3: luminance DC, code lengths 1…16 then symbols.
const DC_LUMA_BITS: [u8; 16] = [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0];
/// Table K.4: chrominance DC.
const DC_CHROMA_BITS: [u8; 16] = [0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0];
/// The twelve DC categories, in code order (K.3 and K.4 alike).
const DC_VALUES: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];
/// Table K.5: luminance AC.
const AC_LUMA_BITS: [u8; 16] = [0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7d];
const AC_LUMA_VALUES: [u8; 162] = [
    0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61, 0x07,
    0x22, 0x71, 0x14, 0x32, 0x81, 0x91, 0xa1, 0x08, 0x23, 0x42, 0xb1, 0xc1, 0x15, 0x52, 0xd1, 0xf0,
    0x24, 0x33, 0x62, 0x72, 0x82, 0x09, 0x0a, 0x16, 0x17, 0x18, 0x19, 0x1a, 0x25, 0x26, 0x27, 0x28,
    0x29, 0x2a, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49,
    0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68, 0x69,
    0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89,
    0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7,
    0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5,
    0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe1, 0xe2,
    0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf1, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8,
    0xf9, 0xfa,
];
/// Table K.6: chrominance AC.
const AC_CHROMA_BITS: [u8; 16] = [0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77];
const AC_CHROMA_VALUES: [u8; 162] = [
    0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61, 0x71,
    0x13, 0x22, 0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xa1, 0xb1, 0xc1, 0x09, 0x23, 0x33, 0x52, 0xf0,
    0x15, 0x62, 0x72, 0xd1, 0x0a, 0x16, 0x24, 0x34, 0xe1, 0x25, 0xf1, 0x17, 0x18, 0x19, 0x1a, 0x26,
    0x27, 0x28, 0x29, 0x2a, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48,
    0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68,
    0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x82, 0x83, 0x84, 0x85, 0x86, 0x87,
    0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5,
    0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3,
    0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda,
    0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8,
    0xf9, 0xfa,
];

/// The DHT segment of the four Annex K tables (marker, length, then class/id, lengths, symbols).
fn annex_k_dht() -> Vec<u8> {
    let tables: [(u8, &[u8; 16], &[u8]); 4] = [
        (0x00, &DC_LUMA_BITS, &DC_VALUES),
        (0x10, &AC_LUMA_BITS, &AC_LUMA_VALUES),
        (0x01, &DC_CHROMA_BITS, &DC_VALUES),
        (0x11, &AC_CHROMA_BITS, &AC_CHROMA_VALUES),
    ];
    let body: usize = tables.iter().map(|(_, b, v)| 1 + b.len() + v.len()).sum();
    let length = (body + 2) as u16;
    let mut out = Vec::with_capacity(body + 4);
    out.extend_from_slice(&[MARKER, DHT]);
    out.extend_from_slice(&length.to_be_bytes());
    for (class_id, bits, values) in tables {
        out.push(class_id);
        out.extend_from_slice(bits);
        out.extend_from_slice(values);
    }
    out
}

/// The frame with the Annex K Huffman tables inserted before its start of scan if it defines none
/// before it; unchanged if it has its own (or is not a JPEG the walk understands: the decoder then
/// reports what is wrong).
pub fn with_huffman_tables(bytes: &[u8]) -> Cow<'_, [u8]> {
    if bytes.len() < 4 || bytes[0] != MARKER || bytes[1] != SOI {
        return Cow::Borrowed(bytes);
    }
    let mut i = 2;
    while i + 1 < bytes.len() {
        if bytes[i] != MARKER {
            return Cow::Borrowed(bytes);
        }
        let marker = bytes[i + 1];
        match marker {
            // Fill bytes before a marker.
            MARKER => i += 1,
            DHT => return Cow::Borrowed(bytes),
            SOS => {
                let dht = annex_k_dht();
                let mut out = Vec::with_capacity(bytes.len() + dht.len());
                out.extend_from_slice(&bytes[..i]);
                out.extend_from_slice(&dht);
                out.extend_from_slice(&bytes[i..]);
                return Cow::Owned(out);
            }
            // Markers without a length (TEM, RSTn, a second SOI).
            0x01 | 0xD0..=0xD8 => i += 2,
            _ => {
                let Some(len) = bytes.get(i + 2..i + 4) else {
                    return Cow::Borrowed(bytes);
                };
                i += 2 + usize::from(u16::from_be_bytes([len[0], len[1]]));
            }
        }
    }
    Cow::Borrowed(bytes)
}

/// Decodes one MJPEG frame to RGB8, strictly: the Huffman tables supplied if missing, the whole
/// scan present up to the end-of-image marker. `Err` is what is wrong.
pub fn decode_mjpeg(bytes: &[u8]) -> Result<RgbImage, String> {
    if !bytes.starts_with(&[MARKER, SOI]) {
        return Err(format!(
            "not a JPEG frame: {} bytes that do not start with FF D8",
            bytes.len()
        ));
    }
    armcal_vision::decode::decode_jpeg(&with_huffman_tables(bytes))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn jpeg_of(img: &RgbImage) -> Vec<u8> {
        let mut out = Vec::new();
        let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 85);
        img.write_with_encoder(enc).unwrap();
        out
    }

    fn test_image() -> RgbImage {
        RgbImage::from_fn(48, 32, |x, y| {
            image::Rgb([(x * 5) as u8, (y * 7) as u8, ((x * y) % 256) as u8])
        })
    }

    /// Removes every DHT segment before the start of scan.
    fn strip_dht(bytes: &[u8]) -> Vec<u8> {
        let mut out = bytes[..2].to_vec();
        let mut i = 2;
        while bytes[i + 1] != SOS {
            let len = usize::from(u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]));
            if bytes[i + 1] != DHT {
                out.extend_from_slice(&bytes[i..i + 2 + len]);
            }
            i += 2 + len;
        }
        out.extend_from_slice(&bytes[i..]);
        out
    }

    #[test]
    fn the_annex_k_tables_have_the_sizes_the_standard_gives() {
        let count = |b: &[u8; 16]| b.iter().map(|&n| usize::from(n)).sum::<usize>();
        assert_eq!(count(&DC_LUMA_BITS), DC_VALUES.len());
        assert_eq!(count(&DC_CHROMA_BITS), DC_VALUES.len());
        assert_eq!(count(&AC_LUMA_BITS), AC_LUMA_VALUES.len());
        assert_eq!(count(&AC_CHROMA_BITS), AC_CHROMA_VALUES.len());
        // 0x1A2 = 418: the length field of the DHT segment webcam drivers insert.
        assert_eq!(annex_k_dht()[2..4], [0x01, 0xA2]);
    }

    #[test]
    fn a_frame_without_huffman_tables_decodes_as_the_frame_with_them() {
        // The image crate's encoder writes the Annex K tables, so stripping them loses nothing.
        let full = jpeg_of(&test_image());
        let stripped = strip_dht(&full);
        assert!(stripped.len() < full.len());
        // Without the tables a strict decoder cannot read the frame…
        let mut plain = zune_jpeg::JpegDecoder::new_with_options(
            zune_core::bytestream::ZCursor::new(&stripped),
            zune_core::options::DecoderOptions::default().set_strict_mode(true),
        );
        assert!(plain.decode().is_err());
        // …with them put back it reads the same pixels as the original.
        assert_eq!(
            decode_mjpeg(&stripped).unwrap(),
            decode_mjpeg(&full).unwrap()
        );
        assert!(matches!(with_huffman_tables(&full), Cow::Borrowed(_)));
    }

    #[test]
    fn truncated_and_foreign_frames_are_errors_with_a_message() {
        let full = jpeg_of(&test_image());
        let e = decode_mjpeg(&full[..full.len() / 2]).unwrap_err();
        assert!(e.contains("truncated"), "{e}");
        let e = decode_mjpeg(b"YUYVYUYV").unwrap_err();
        assert!(e.contains("not a JPEG"), "{e}");
        let mut padded = full.clone();
        padded.extend_from_slice(&[0; 100]);
        assert!(decode_mjpeg(&padded).is_ok());
    }
}
