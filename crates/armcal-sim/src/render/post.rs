//! Image-space effects on the linear float image: defocus blur, motion blur, exposure, noise,
//! and 8-bit quantisation with clipping.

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

/// Applies exposure and Gaussian noise (σ in 8-bit levels, seeded), clips and quantises to 8 bits.
pub fn to_rgb8(img: &FloatImage, exposure: f64, noise_sigma: f64, seed: u64) -> RgbImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise_sigma.max(0.0)).ok();
    let mut out = RgbImage::new(img.width as u32, img.height as u32);
    for (dst, &v) in out.iter_mut().zip(img.data.iter()) {
        let mut level = f64::from(v) * exposure * 255.0;
        if let Some(n) = normal.as_ref().filter(|_| noise_sigma > 0.0) {
            level += n.sample(&mut rng);
        }
        *dst = level.round().clamp(0.0, 255.0) as u8;
    }
    out
}
