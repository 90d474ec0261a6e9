//! YUYV (YUY2, 4:2:2) frames to RGB8 with ITU-R BT.601, limited range: the colour encoding UVC
//! webcams use for uncompressed video (Y in 16…235, Cb and Cr in 16…240 around 128).
//!
//! Each four bytes `Y0 U Y1 V` carry two pixels that share one chroma pair. Rows may be longer
//! than `2 * width` bytes (`bytes_per_line`, as the driver reports it).

use image::RgbImage;

/// BT.601 luma weight of red.
const KR: f64 = 0.299;
/// BT.601 luma weight of blue.
const KB: f64 = 0.114;
/// BT.601 luma weight of green.
const KG: f64 = 1.0 - KR - KB;
/// Limited range: Y spans 219 codes from 16.
const Y_SCALE: f64 = 255.0 / 219.0;
/// Limited range: Cb and Cr span 224 codes around 128.
const C_SCALE: f64 = 255.0 / 224.0;
/// R from Cr (≈ 1.596).
const R_FROM_V: f64 = C_SCALE * 2.0 * (1.0 - KR);
/// G from Cb (≈ −0.392).
const G_FROM_U: f64 = -C_SCALE * 2.0 * (1.0 - KB) * KB / KG;
/// G from Cr (≈ −0.813).
const G_FROM_V: f64 = -C_SCALE * 2.0 * (1.0 - KR) * KR / KG;
/// B from Cb (≈ 2.017).
const B_FROM_U: f64 = C_SCALE * 2.0 * (1.0 - KB);

/// One pixel: luma and the centred chroma pair to RGB8, rounded and clamped.
fn pixel(y: u8, u: f64, v: f64) -> [u8; 3] {
    let y = Y_SCALE * (f64::from(y) - 16.0);
    let to_u8 = |c: f64| c.round().clamp(0.0, 255.0) as u8;
    [
        to_u8(y + R_FROM_V * v),
        to_u8(y + G_FROM_U * u + G_FROM_V * v),
        to_u8(y + B_FROM_U * u),
    ]
}

/// Converts one YUYV frame of `width × height` pixels (rows `bytes_per_line` bytes apart) to RGB8.
/// `Err` says what does not fit (odd width, too few bytes).
pub fn decode_yuyv(
    bytes: &[u8],
    width: u32,
    height: u32,
    bytes_per_line: u32,
) -> Result<RgbImage, String> {
    if width == 0 || height == 0 || !width.is_multiple_of(2) {
        return Err(format!(
            "YUYV: {width}×{height} pixels: the width must be even and the size not zero"
        ));
    }
    let (w, h, stride) = (width as usize, height as usize, bytes_per_line as usize);
    if stride < 2 * w {
        return Err(format!(
            "YUYV: {bytes_per_line} bytes per line is less than 2 × the width {width}"
        ));
    }
    let needed = stride * (h - 1) + 2 * w;
    if bytes.len() < needed {
        return Err(format!(
            "YUYV frame truncated: {} bytes, a {width}×{height} frame with {bytes_per_line} bytes per line needs {needed}",
            bytes.len()
        ));
    }
    let mut rgb = Vec::with_capacity(w * h * 3);
    for row in bytes.chunks(stride).take(h) {
        for quad in row[..2 * w].chunks_exact(4) {
            let u = f64::from(quad[1]) - 128.0;
            let v = f64::from(quad[3]) - 128.0;
            rgb.extend_from_slice(&pixel(quad[0], u, v));
            rgb.extend_from_slice(&pixel(quad[2], u, v));
        }
    }
    RgbImage::from_raw(width, height, rgb).ok_or_else(|| "YUYV: buffer does not fit".to_owned())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_limited_range_extremes_are_black_white_and_the_primaries() {
        // Black and white: Y 16 and 235 with neutral chroma.
        let img = decode_yuyv(&[16, 128, 235, 128], 2, 1, 4).unwrap();
        assert_eq!(img.get_pixel(0, 0).0, [0, 0, 0]);
        assert_eq!(img.get_pixel(1, 0).0, [255, 255, 255]);
        // BT.601 red (255, 0, 0) is Y 81, Cb 90, Cr 240.
        let img = decode_yuyv(&[81, 90, 81, 240], 2, 1, 4).unwrap();
        let [r, g, b] = img.get_pixel(0, 0).0;
        assert!(r >= 254 && g <= 1 && b <= 1, "{r} {g} {b}");
    }

    #[test]
    fn padded_rows_are_skipped_and_short_frames_refused() {
        // Two rows of one pixel pair, each row padded to 6 bytes.
        let bytes = [16, 128, 16, 128, 9, 9, 235, 128, 235, 128];
        let img = decode_yuyv(&bytes, 2, 2, 6).unwrap();
        assert_eq!(img.get_pixel(1, 0).0, [0, 0, 0]);
        assert_eq!(img.get_pixel(0, 1).0, [255, 255, 255]);
        let e = decode_yuyv(&bytes[..8], 2, 2, 6).unwrap_err();
        assert!(e.contains("truncated") && e.contains("needs 10"), "{e}");
        assert!(decode_yuyv(&bytes, 3, 1, 6).is_err());
        assert!(decode_yuyv(&bytes, 4, 1, 6).is_err());
    }
}
