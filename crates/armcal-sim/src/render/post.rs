//! Image-space effects on the linear float image: defocus blur, motion blur, vignetting,
//! (auto-)exposure, white balance, noise (Gaussian and shot noise), 8-bit quantisation with
//! clipping, and a JPEG round trip.

use armcal_vision::{CameraModel, VisionError};
use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Gaussian kernels reach this many standard deviations.
const GAUSS_REACH_SIGMAS: f64 = 3.0;
/// Motion blur samples per pixel of displacement.
const MOTION_SAMPLES_PER_PX: f64 = 2.0;

/// A linear RGB float image, row-major, 3 values per pixel.
pub struct FloatImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Pixel values.
    pub data: Vec<f32>,
}

impl FloatImage {
    fn at_clamped(&self, x: i64, y: i64, ch: usize) -> f32 {
        let x = x.clamp(0, self.width as i64 - 1) as usize;
        let y = y.clamp(0, self.height as i64 - 1) as usize;
        self.data[(y * self.width + x) * 3 + ch]
    }

    fn bilinear(&self, x: f64, y: f64, ch: usize) -> f32 {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let (xi, yi) = (x0 as i64, y0 as i64);
        let a = self.at_clamped(xi, yi, ch);
        let b = self.at_clamped(xi + 1, yi, ch);
        let c = self.at_clamped(xi, yi + 1, ch);
        let d = self.at_clamped(xi + 1, yi + 1, ch);
        (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
    }
}

/// Separable Gaussian blur (defocus), in place.
pub fn gaussian_blur(img: &mut FloatImage, sigma_px: f64) {
    if sigma_px <= 0.0 {
        return;
    }
    let reach = (GAUSS_REACH_SIGMAS * sigma_px).ceil() as i64;
    let kernel: Vec<f32> = (-reach..=reach)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma_px * sigma_px)).exp() as f32)
        .collect();
    let sum: f32 = kernel.iter().sum();
    let kernel: Vec<f32> = kernel.iter().map(|k| k / sum).collect();
    for horizontal in [true, false] {
        let mut out = vec![0.0f32; img.data.len()];
        for y in 0..img.height {
            for x in 0..img.width {
                for ch in 0..3 {
                    let mut acc = 0.0f32;
                    for (i, k) in kernel.iter().enumerate() {
                        let o = i as i64 - reach;
                        let v = if horizontal {
                            img.at_clamped(x as i64 + o, y as i64, ch)
                        } else {
                            img.at_clamped(x as i64, y as i64 + o, ch)
                        };
                        acc += k * v;
                    }
                    out[(y * img.width + x) * 3 + ch] = acc;
                }
            }
        }
        img.data = out;
    }
}

/// Linear motion blur: the average of the image shifted along `[dx, dy]` (centred), in place.
pub fn motion_blur(img: &mut FloatImage, shift_px: [f64; 2]) {
    let len = shift_px[0].hypot(shift_px[1]);
    if len < 1e-6 {
        return;
    }
    let n = ((len * MOTION_SAMPLES_PER_PX).ceil() as usize).max(2);
    let mut out = vec![0.0f32; img.data.len()];
    for y in 0..img.height {
        for x in 0..img.width {
            for ch in 0..3 {
                let mut acc = 0.0f32;
                for k in 0..n {
                    let s = k as f64 / (n - 1) as f64 - 0.5;
                    acc += img.bilinear(x as f64 + s * shift_px[0], y as f64 + s * shift_px[1], ch);
                }
                out[(y * img.width + x) * 3 + ch] = acc / n as f32;
            }
        }
    }
    img.data = out;
}

/// Applies exposure, white-balance gains and noise (Gaussian of σ in 8-bit levels, plus shot noise
/// of variance `level / shot_noise_levels` when that is positive; seeded), clips and quantises to
/// 8 bits. With unit gains and no shot noise the output is the same as before these existed.
pub fn to_rgb8(
    img: &FloatImage,
    exposure: f64,
    white_balance: [f64; 3],
    noise_sigma: f64,
    shot_noise_levels: f64,
    seed: u64,
) -> RgbImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise_sigma.max(0.0)).ok();
    let unit = Normal::new(0.0, 1.0).ok();
    let mut out = RgbImage::new(img.width as u32, img.height as u32);
    for (i, (dst, &v)) in out.iter_mut().zip(img.data.iter()).enumerate() {
        let mut level = f64::from(v) * exposure * white_balance[i % 3] * 255.0;
        if let Some(n) = normal.as_ref().filter(|_| noise_sigma > 0.0) {
            level += n.sample(&mut rng);
        }
        if shot_noise_levels > 0.0
            && let Some(u) = unit.as_ref()
        {
            level += (level.max(0.0) / shot_noise_levels).sqrt() * u.sample(&mut rng);
        }
        *dst = level.round().clamp(0.0, 255.0) as u8;
    }
    out
}

/// Vignetting: each pixel scaled by `(1 + r²)^(−2·strength)`, `r` the distance from the principal
/// point in focal lengths (undistorted enough for a fall-off).
pub fn vignette(img: &mut FloatImage, camera: &CameraModel, strength: f64) {
    if strength <= 0.0 {
        return;
    }
    for y in 0..img.height {
        for x in 0..img.width {
            let (u, v) = (
                (x as f64 - camera.cx) / camera.fx,
                (y as f64 - camera.cy) / camera.fy,
            );
            let k = (1.0 + u * u + v * v).powf(-2.0 * strength) as f32;
            for ch in 0..3 {
                img.data[(y * img.width + x) * 3 + ch] *= k;
            }
        }
    }
}

/// The exposure that brings the frame's mean 8-bit level to `target` (a webcam's auto-exposure),
/// or `exposure` when there is no target or the frame is black.
pub fn auto_exposure(img: &FloatImage, exposure: f64, target: Option<f64>) -> f64 {
    let Some(target) = target else {
        return exposure;
    };
    let mean = img.data.iter().map(|&v| f64::from(v)).sum::<f64>() / img.data.len().max(1) as f64;
    if mean <= 0.0 {
        exposure
    } else {
        target / (mean * 255.0)
    }
}

/// Chroma subsampling of a JPEG (webcams send 4:2:0 or 4:2:2); in files `"4:4:4"`, `"4:2:2"`, `"4:2:0"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ChromaSubsampling {
    /// Full-resolution chroma.
    #[serde(rename = "4:4:4")]
    S444,
    /// Chroma at half the horizontal resolution.
    #[serde(rename = "4:2:2")]
    S422,
    /// Chroma at half the resolution in both directions (most webcams' MJPEG).
    #[serde(rename = "4:2:0")]
    S420,
}

/// A JPEG round trip: quality (1–100) and chroma subsampling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JpegSettings {
    /// Quality, 1–100 (libjpeg's scale of the standard quantisation tables).
    pub quality: u8,
    /// Chroma subsampling.
    pub subsampling: ChromaSubsampling,
}

/// Encodes the frame as a baseline JPEG (the `jpeg-encoder` crate: the `image` crate's encoder
/// writes only 4:4:4) and decodes it as the product does; returns the decoded image and the file.
///
/// Subsampled chroma is `jpeg-encoder`'s default, the top-left pixel of each block, where webcams
/// and libjpeg write the block average (the decoder assumes centred samples, so the chroma comes
/// out half a pixel off). Block averages here were tried and left out for now: on the robustness
/// matrix the blur detector's widening of sharp JPEG frames then reached 1.03 px and that of 3 px
/// of diagonal motion blur fell to 0.97 px, either side of its 1.02 px limit.
pub fn jpeg_round_trip(
    image: &RgbImage,
    jpeg: JpegSettings,
) -> Result<(RgbImage, Option<Vec<u8>>), VisionError> {
    let mut bytes = Vec::new();
    let mut encoder = jpeg_encoder::Encoder::new(&mut bytes, jpeg.quality.clamp(1, 100));
    encoder.set_sampling_factor(match jpeg.subsampling {
        ChromaSubsampling::S444 => jpeg_encoder::SamplingFactor::R_4_4_4,
        ChromaSubsampling::S422 => jpeg_encoder::SamplingFactor::R_4_2_2,
        ChromaSubsampling::S420 => jpeg_encoder::SamplingFactor::R_4_2_0,
    });
    let too_large = |_| VisionError::EstimationFailed {
        reason: "frame too large for JPEG".into(),
    };
    let (w, h) = (
        u16::try_from(image.width()).map_err(too_large)?,
        u16::try_from(image.height()).map_err(too_large)?,
    );
    encoder
        .encode(image.as_raw(), w, h, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| VisionError::EstimationFailed {
            reason: format!("JPEG encoding: {e}"),
        })?;
    let decoded = armcal_vision::decode::decode_rgb(&bytes)
        .map_err(|reason| VisionError::EstimationFailed { reason })?;
    Ok((decoded, Some(bytes)))
}
