//! Colour segmentation (HSV) and connected components.

use image::RgbImage;

use crate::pattern::HsvRange;

/// Blobs smaller than this are noise or specks (a 20 mm sphere at 1.5 m covers ≈ 60 px).
pub const MIN_BLOB_AREA_PX: usize = 30;

/// Hue (degrees), saturation and value (0..1) of an 8-bit RGB colour.
pub fn rgb_to_hsv(r: u8, g: u8, b: u8) -> (f64, f64, f64) {
    let (r, g, b) = (
        f64::from(r) / 255.0,
        f64::from(g) / 255.0,
        f64::from(b) / 255.0,
    );
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    let s = if max > 0.0 { delta / max } else { 0.0 };
    if delta <= 0.0 {
        return (0.0, s, max);
    }
    let h = if max == r {
        60.0 * ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / delta + 2.0)
    } else {
        60.0 * ((r - g) / delta + 4.0)
    };
    (h, s, max)
}

/// A connected region of pattern-coloured pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Pixel count.
    pub area_px: usize,
    /// Centroid, pixels.
    pub centroid: [f64; 2],
    /// Second central moments `[μxx, μxy, μyy]`, pixels².
    pub moments: [f64; 3],
    /// Bounding box `[x0, y0, x1, y1]`, inclusive.
    pub bbox: [u32; 4],
    /// Whether the blob touches the image border.
    pub touches_border: bool,
}

impl Blob {
    /// Ratio of the major to the minor axis of the moment ellipse (1 for a disc).
    pub fn elongation(&self) -> f64 {
        let [a, b, c] = self.moments;
        let tr = a + c;
        let disc = ((a - c) * (a - c) + 4.0 * b * b).sqrt();
        let (l1, l2) = ((tr + disc) / 2.0, (tr - disc) / 2.0);
        if l2 <= 1e-12 {
            f64::INFINITY
        } else {
            (l1 / l2).sqrt()
        }
    }

    /// Radius of the disc of the same area, pixels.
    pub fn equivalent_radius(&self) -> f64 {
        (self.area_px as f64 / std::f64::consts::PI).sqrt()
    }
}

/// Fraction of the (unclipped) pixels, brightest luma first, taken as the scene's white: on armcal's
/// frames the board's white squares cover 5–10 % of the image, the spheres' highlights well under 1 %.
const WHITE_FRACTION: f64 = 0.03;
/// Pixels with a channel at or above this level are clipped and say nothing about the light's colour.
const CLIPPED_LEVEL: u8 = 250;
/// Gains within this fraction of 1 are left alone (the frame is taken as white-balanced).
const BALANCED_WITHIN: f64 = 0.03;
/// Largest correction of a channel (a gain in `[1/MAX_GAIN, MAX_GAIN]`).
const MAX_GAIN: f64 = 2.0;
/// Sampling step (both directions) of the white estimate.
const WHITE_SAMPLE_STEP: usize = 3;

/// Per-channel gains `[r, g, b]` (green 1) that make the brightest unclipped pixels of the image grey:
/// a white-patch estimate of the light's colour, so a warm or cold cast (a webcam's white balance off,
/// tungsten light) does not turn a grey table orange. `[1, 1, 1]` when the frame is already balanced
/// within 3 % or has too few unclipped bright pixels.
pub fn white_balance_gains(image: &RgbImage) -> [f64; 3] {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let raw = image.as_raw();
    let mut histogram = [0usize; 256];
    let mut sums = [[0u64; 3]; 256];
    for y in (0..h).step_by(WHITE_SAMPLE_STEP) {
        for x in (0..w).step_by(WHITE_SAMPLE_STEP) {
            let i = 3 * (y * w + x);
            let (r, g, b) = (raw[i], raw[i + 1], raw[i + 2]);
            if r.max(g).max(b) >= CLIPPED_LEVEL {
                continue;
            }
            let luma = ((2 * u32::from(r) + 5 * u32::from(g) + u32::from(b)) / 8) as usize;
            histogram[luma] += 1;
            for (s, v) in sums[luma].iter_mut().zip([r, g, b]) {
                *s += u64::from(v);
            }
        }
    }
    let total: usize = histogram.iter().sum();
    let wanted = ((total as f64 * WHITE_FRACTION) as usize).max(1);
    let (mut n, mut rgb) = (0usize, [0u64; 3]);
    for level in (0..256).rev() {
        if n >= wanted {
            break;
        }
        n += histogram[level];
        for (a, s) in rgb.iter_mut().zip(sums[level]) {
            *a += s;
        }
    }
    if n < 50 || rgb.contains(&0) {
        return [1.0; 3];
    }
    let g = rgb[1] as f64;
    let gains = [
        (g / rgb[0] as f64).clamp(1.0 / MAX_GAIN, MAX_GAIN),
        1.0,
        (g / rgb[2] as f64).clamp(1.0 / MAX_GAIN, MAX_GAIN),
    ];
    if gains.iter().all(|k| (k - 1.0).abs() <= BALANCED_WITHIN) {
        [1.0; 3]
    } else {
        gains
    }
}

/// The mask of pixels in the colour range: exactly [`rgb_to_hsv`] followed by
/// [`HsvRange::contains`], after a conservative integer pre-test of value and saturation (with a
/// margin of one level) that rejects most pixels of a scene (grey, black, white) without floating
/// point.
pub fn colour_mask(image: &RgbImage, range: &HsvRange) -> Vec<bool> {
    colour_mask_with_gains(image, range, [1.0; 3])
}

/// [`colour_mask`] after the white balance of [`white_balance_gains`]: the colour test a frame from a
/// webcam with its white balance off needs.
pub fn colour_mask_balanced(image: &RgbImage, range: &HsvRange) -> Vec<bool> {
    colour_mask_with_gains(image, range, white_balance_gains(image))
}

/// [`colour_mask`] on the colours multiplied by per-channel `gains` (rounded, clamped to 255).
pub fn colour_mask_with_gains(image: &RgbImage, range: &HsvRange, gains: [f64; 3]) -> Vec<bool> {
    let lut = |k: f64| -> [u8; 256] {
        let mut t = [0u8; 256];
        for (v, o) in t.iter_mut().enumerate() {
            *o = (v as f64 * k).round().clamp(0.0, 255.0) as u8;
        }
        t
    };
    let identity = gains == [1.0; 3];
    let (lr, lg, lb) = (lut(gains[0]), lut(gains[1]), lut(gains[2]));
    // max < v_floor means v < value_min; delta·1024 < s_num·max − 1024 means s < saturation_min.
    let v_floor = (range.value_min * 255.0 - 1.0).floor().max(0.0) as i32;
    let s_num = (range.saturation_min * 1024.0).floor().max(0.0) as i32;
    let raw = image.as_raw();
    let mut mask = vec![false; raw.len() / 3];
    for (m, p) in mask.iter_mut().zip(raw.chunks_exact(3)) {
        let (r, g, b) = if identity {
            (p[0], p[1], p[2])
        } else {
            (
                lr[usize::from(p[0])],
                lg[usize::from(p[1])],
                lb[usize::from(p[2])],
            )
        };
        let max = i32::from(r.max(g).max(b));
        let min = i32::from(r.min(g).min(b));
        if max < v_floor || (max - min) * 1024 < s_num * max - 1024 {
            continue;
        }
        let (h, s, v) = rgb_to_hsv(r, g, b);
        *m = range.contains(h, s, v);
    }
    mask
}

/// 8-connected components of the mask with at least `min_area` pixels, largest first.
pub fn connected_components(mask: &[bool], width: u32, height: u32, min_area: usize) -> Vec<Blob> {
    let (w, h) = (width as usize, height as usize);
    let mut seen = vec![false; mask.len()];
    let mut stack = Vec::new();
    let mut blobs = Vec::new();
    for start in 0..mask.len().min(w * h) {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut syy) = (0usize, 0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            let (fx, fy) = (x as f64, y as f64);
            n += 1;
            sx += fx;
            sy += fy;
            sxx += fx * fx;
            sxy += fx * fy;
            syy += fy * fy;
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if mask[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if n < min_area {
            continue;
        }
        let nf = n as f64;
        let (mx, my) = (sx / nf, sy / nf);
        blobs.push(Blob {
            area_px: n,
            centroid: [mx, my],
            moments: [sxx / nf - mx * mx, sxy / nf - mx * my, syy / nf - my * my],
            bbox: [x0 as u32, y0 as u32, x1 as u32, y1 as u32],
            touches_border: x0 == 0 || y0 == 0 || x1 + 1 == w || y1 + 1 == h,
        });
    }
    blobs.sort_by_key(|b| std::cmp::Reverse(b.area_px));
    blobs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hsv_of_primaries_and_orange() {
        assert_eq!(rgb_to_hsv(255, 0, 0), (0.0, 1.0, 1.0));
        let (h, s, v) = rgb_to_hsv(0, 0, 255);
        assert!((h - 240.0).abs() < 1e-9 && s == 1.0 && v == 1.0);
        let (h, s, _) = rgb_to_hsv(240, 110, 15);
        assert!(HsvRange::orange().contains(h, s, 0.9), "h={h} s={s}");
        let (_, s, _) = rgb_to_hsv(128, 120, 110);
        assert!(s < HsvRange::orange().saturation_min);
    }

    #[test]
    fn fast_mask_equals_the_plain_definition_on_every_colour_step() {
        let mut image = RgbImage::new(64, 64 * 16);
        for (i, p) in image.pixels_mut().enumerate() {
            let (r, g, b) = (i % 64 * 4, i / 64 % 64 * 4, i / 4096 * 17);
            *p = image::Rgb([r as u8, g as u8, (b.min(255)) as u8]);
        }
        for range in [
            HsvRange::orange(),
            HsvRange {
                hue_min_deg: 340.0,
                hue_max_deg: 20.0,
                saturation_min: 0.0,
                value_min: 0.0,
            },
        ] {
            let plain: Vec<bool> = image
                .pixels()
                .map(|p| {
                    let (h, s, v) = rgb_to_hsv(p[0], p[1], p[2]);
                    range.contains(h, s, v)
                })
                .collect();
            assert_eq!(colour_mask(&image, &range), plain);
        }
    }

    #[test]
    fn a_warm_cast_is_balanced_and_a_neutral_frame_left_alone() {
        // A grey table, a white board patch and an orange sphere, then the same under a warm cast.
        let scene = |cast: [f64; 3]| {
            let mut image = RgbImage::new(90, 90);
            for (x, y, p) in image.enumerate_pixels_mut() {
                let base = if x < 30 && y < 30 {
                    [190.0, 190.0, 190.0]
                } else if (f64::from(x) - 60.0).hypot(f64::from(y) - 60.0) < 10.0 {
                    [180.0, 90.0, 20.0]
                } else {
                    [118.0, 110.0, 100.0]
                };
                let c = |k: usize| (base[k] * cast[k]).round().clamp(0.0, 249.0) as u8;
                *p = image::Rgb([c(0), c(1), c(2)]);
            }
            image
        };
        assert_eq!(white_balance_gains(&scene([1.0, 1.0, 1.0])), [1.0; 3]);
        let warm = scene([1.25, 1.0, 0.7]);
        let gains = white_balance_gains(&warm);
        assert!(
            (gains[0] - 1.0 / 1.25).abs() < 0.02 && (gains[2] - 1.0 / 0.7).abs() < 0.03,
            "{gains:?}"
        );
        let range = HsvRange::orange();
        let plain = colour_mask(&warm, &range).iter().filter(|m| **m).count();
        let balanced = colour_mask_balanced(&warm, &range)
            .iter()
            .filter(|m| **m)
            .count();
        let sphere = colour_mask(&scene([1.0; 3]), &range)
            .iter()
            .filter(|m| **m)
            .count();
        assert!(
            plain > 5 * sphere,
            "the cast table is not orange without balance: {plain} vs {sphere}"
        );
        assert!(
            balanced.abs_diff(sphere) <= sphere / 50,
            "{balanced} vs {sphere}"
        );
    }

    #[test]
    fn two_discs_give_two_components_with_their_centroids() {
        let (w, h) = (60u32, 30u32);
        let mut mask = vec![false; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (f64::from(x), f64::from(y));
                if (fx - 12.0).hypot(fy - 15.0) < 8.0 || (fx - 44.0).hypot(fy - 14.0) < 6.0 {
                    mask[(y * w + x) as usize] = true;
                }
            }
        }
        let blobs = connected_components(&mask, w, h, 10);
        assert_eq!(blobs.len(), 2);
        assert!(
            (blobs[0].centroid[0] - 12.0).abs() < 1e-9
                && (blobs[0].centroid[1] - 15.0).abs() < 1e-9
        );
        assert!((blobs[1].centroid[0] - 44.0).abs() < 1e-9);
        assert!(blobs[0].elongation() < 1.05);
    }
}
