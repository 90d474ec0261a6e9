//! Sub-pixel boundary points of a blob, along rays from its centroid.
//!
//! The edge signal is red minus blue: about zero on the board (black or white), the grey arm and
//! the table, and large on orange. Along each ray a coarse search from outside finds the blob, a
//! low threshold crossing between the local outside and inside levels brackets the boundary, and
//! the boundary is the steepest descent of the signal there (sub-pixel by a parabola). The gradient
//! peak, unlike a threshold crossing, barely moves when the sphere's limb is darker on one side
//! (Lambert shading under directional light): thresholds gave 0.17 px RMS centre errors under a
//! harsh light where the gradient peak gives 0.05 px.
//!
//! Red minus blue is pure chroma, and a JPEG with subsampled chroma (4:2:0, 4:2:2: most webcams'
//! MJPEG) holds chroma at half the resolution: the colour edge is blurred over about two pixels
//! (so on a shaded sphere its steepest point moves inwards on the dark side) and, with an encoder
//! that takes each block's top-left sample, shifted by half a pixel. Only on such frames
//! ([`edge_points_with`]), each point is moved to the fit of a blurred step on a ramp
//! ([`super::step_fit`]), and the luma boundary is located within [`LUMA_LOCATE_PX`] of it
//! where the sphere differs from its background in luma ([`EdgePoint::luma_px`]: luma is the
//! channel JPEG keeps at full resolution). Frames with full-resolution colour take the steepest
//! colour change alone, as before.

use image::RgbImage;
use nalgebra::Point2;

use super::segment::Blob;

/// Rays near the image border start this far inside it, pixels (room for the level samples).
const BORDER_KEEP_PX: f64 = 0.5;
/// Rays per blob (every 5°): enough points to average noise, few enough to stay fast.
pub const RAYS_PER_BLOB: usize = 72;
/// Rays reach this multiple of the blob's equivalent radius (plus `RAY_EXTRA_PX`).
const RAY_REACH: f64 = 1.5;
/// Extra reach of the rays, pixels (blur, small blobs).
const RAY_EXTRA_PX: f64 = 4.0;
/// Step of the coarse search along a ray, pixels.
const COARSE_STEP_PX: f64 = 0.25;
/// Step of the fine search along a ray, pixels.
const FINE_STEP_PX: f64 = 0.05;
/// Distance from the coarse edge at which the inside and outside levels are read, pixels.
const LEVEL_OFFSET_PX: f64 = 2.5;
/// Distance inside the coarse edge at which the inside level is read, pixels (close: the shading
/// of a sphere changes fast near its limb).
const INSIDE_OFFSET_PX: f64 = 1.5;
/// Edges with less red-minus-blue contrast than this (8-bit levels) are too weak to locate.
const MIN_CONTRAST: f32 = 25.0;
/// The gradient search starts where the signal has risen this fraction from the outside to the
/// inside level: low, since a lit sphere darkens towards its limb, unevenly round it.
const EDGE_FRACTION: f32 = 0.25;

/// JPEG's luma weights (BT.601): the channel a webcam's MJPEG keeps at full resolution.
const LUMA_WEIGHTS: [f32; 3] = [0.299, 0.587, 0.114];
/// The luma boundary point is the steepest luma change within this distance of the colour
/// boundary, pixels: subsampled chroma puts the colour boundary up to about a pixel off (half a
/// chroma sample of siting, plus the smoothing of upsampling and quantisation).
pub const LUMA_LOCATE_PX: f64 = 1.5;
/// The luma levels that tell the sign and size of the sphere's luma step are read this far inside
/// and outside the colour boundary, pixels: past a sharp edge's ramp with the colour boundary a
/// pixel off.
const LUMA_LEVEL_OFFSET_PX: f64 = 3.0;
/// The luma change over one pixel at the boundary point must be at least this fraction of the
/// step between the levels: a step blurred by the most defocus accepted (σ ≈ 1 px) keeps 38 % of
/// it within a pixel, while the shading of the sphere or its background, spread over many pixels,
/// keeps far less.
const MIN_LUMA_PEAK_FRACTION: f32 = 0.25;
/// The luma step must be at least this fraction of the colour (red-minus-blue) step on the same
/// ray: the shading of the sphere near its limb scales with its brightness, as its colour step
/// does, and a luma step small beside it has its steepest point pulled into the shading (on
/// rendered frames, luma steps under 0.3 of the colour step were 0.2–0.8 px off the true boundary,
/// those above 0.4 of it 0.03 px).
const MIN_LUMA_TO_COLOUR_STEP: f32 = 0.3;
/// An edge's luma change is concentrated at its boundary: this far to either side of the steepest
/// point, pixels, the change per pixel must have fallen…
const LUMA_SHOULDER_PX: f64 = 1.5;
/// …to at most this fraction of its peak (a step blurred by σ ≤ 1 px falls to under a third), where
/// the shading of a lit sphere whose limb has about the background's luma changes as fast a pixel
/// away as at the boundary.
const MAX_LUMA_SHOULDER_FRACTION: f64 = 0.5;
/// The flat outside luma level is read this far past the luma boundary, pixels: past a sharp
/// edge's ramp and past the outer half of 6 px of motion blur…
const LUMA_OUTSIDE_FROM_PX: f64 = 3.5;
/// …to this far, pixels (before most neighbouring board squares).
const LUMA_OUTSIDE_TO_PX: f64 = 6.0;
/// A luma step from the boundary to the outside level smaller than this (8-bit levels) says
/// nothing about sharpness (an orange sphere can have the luma of its background).
const MIN_LUMA_STEP: f32 = 16.0;
/// The outside luma must be flat within this fraction of the step (else a board square, the arm or
/// a shadow edge lies next to the sphere and would be taken for the edge's ramp).
const MAX_OUTSIDE_SPREAD: f32 = 0.35;

/// Red minus blue of an RGB image, sampled bilinearly where the rays need it (only a few
/// thousand samples per blob, so no whole-image copy is made).
pub struct ScoreImage<'a> {
    image: &'a RgbImage,
    width: usize,
    height: usize,
    /// White-balance gains of the channels (see [`super::segment::white_balance_gains`]).
    gains: [f32; 3],
}

impl<'a> ScoreImage<'a> {
    /// The score of `image`.
    pub fn new(image: &'a RgbImage) -> Self {
        Self::with_gains(image, [1.0; 3])
    }

    /// The score of `image` with its channels multiplied by `gains` (its white balance corrected).
    pub fn with_gains(image: &'a RgbImage, gains: [f64; 3]) -> Self {
        Self {
            image,
            width: image.width() as usize,
            height: image.height() as usize,
            gains: gains.map(|g| g as f32),
        }
    }

    fn at(&self, x: usize, y: usize) -> f32 {
        let i = 3 * (y * self.width + x);
        let raw = self.image.as_raw();
        match (raw.get(i), raw.get(i + 2)) {
            (Some(&r), Some(&b)) => self.gains[0] * f32::from(r) - self.gains[2] * f32::from(b),
            _ => 0.0,
        }
    }

    fn luma_at(&self, x: usize, y: usize) -> f32 {
        let i = 3 * (y * self.width + x);
        match self.image.as_raw().get(i..i + 3) {
            Some(p) => {
                LUMA_WEIGHTS[0] * self.gains[0] * f32::from(p[0])
                    + LUMA_WEIGHTS[1] * self.gains[1] * f32::from(p[1])
                    + LUMA_WEIGHTS[2] * self.gains[2] * f32::from(p[2])
            }
            None => 0.0,
        }
    }

    /// How far the ray from `(x, y)` along the unit `(ux, uy)` stays inside the image, pixels.
    pub fn reach_inside(&self, x: f64, y: f64, ux: f64, uy: f64) -> f64 {
        let (w, h) = (
            (self.width as f64 - 1.0).max(0.0),
            (self.height as f64 - 1.0).max(0.0),
        );
        let along = |p: f64, u: f64, hi: f64| {
            if u > 1e-12 {
                (hi - p) / u
            } else if u < -1e-12 {
                -p / u
            } else {
                f64::INFINITY
            }
        };
        along(x, ux, w).min(along(y, uy, h)).max(0.0)
    }

    /// Bilinear sample of the luma (JPEG's Y); `None` outside the image.
    pub fn sample_luma(&self, x: f64, y: f64) -> Option<f32> {
        self.bilinear(x, y, Self::luma_at)
    }

    /// Bilinear sample; `None` outside the image.
    pub fn sample(&self, x: f64, y: f64) -> Option<f32> {
        self.bilinear(x, y, Self::at)
    }

    fn bilinear(&self, x: f64, y: f64, at: fn(&Self, usize, usize) -> f32) -> Option<f32> {
        if self.width == 0
            || self.height == 0
            || x < 0.0
            || y < 0.0
            || x > (self.width - 1) as f64
            || y > (self.height - 1) as f64
        {
            return None;
        }
        // x, y ≥ 0 here, so truncation is the floor (and needs no libm call).
        let (x0, y0) = (x as usize, y as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        Some(
            (at(self, x0, y0) * (1.0 - fx) + at(self, x1, y0) * fx) * (1.0 - fy)
                + (at(self, x0, y1) * (1.0 - fx) + at(self, x1, y1) * fx) * fy,
        )
    }
}

/// Half-span of the central differences of the boundary gradient, pixels.
const GRADIENT_STEP_PX: f64 = 0.5;
/// Spacing of the gradient samples, pixels.
const GRADIENT_SAMPLE_PX: f64 = 0.25;
/// The gradient peak is searched this far on both sides of the threshold crossing, pixels.
const GRADIENT_SEARCH_PX: f64 = 2.0;
/// Reach of the slope search on both sides of the coarse edge, pixels (covers strong blur).
const SLOPE_REACH_PX: f64 = 8.0;
/// Distance from the coarse edge of the levels whose difference is the contrast of the width,
/// pixels: near, so the shading of the sphere's interior does not count as blur.
const WIDTH_LEVEL_OFFSET_PX: f64 = 3.0;
/// Spacing of the samples whose differences give the slope, pixels.
const SLOPE_STEP_PX: f64 = 0.5;

/// The boundary points of a blob, and the edge width of every ray that crossed an edge.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EdgeScan {
    /// Sub-pixel boundary points.
    pub points: Vec<EdgePoint>,
    /// Red-minus-blue contrast over steepest slope, pixels, one per ray with an edge (sharpness even where the
    /// sub-pixel location failed).
    pub widths_px: Vec<f64>,
    /// The ray's angle (radians) and the outer half-width of its luma edge (pixels), for rays with
    /// a clear luma step onto a flat background: compression and chroma subsampling leave luma
    /// edges sharp, motion blur widens those crossed along the motion.
    pub luma_widths_px: Vec<(f64, f64)>,
}

/// One boundary point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgePoint {
    /// Position, pixels (distorted image).
    pub px: Point2<f64>,
    /// 20 %–80 % width of the edge profile along the ray, pixels (sharpness).
    pub width_px: f64,
    /// Ray angle, radians.
    pub angle: f64,
    /// The boundary on the luma near `px` (see [`LUMA_LOCATE_PX`]), pixels; `None` where the
    /// sphere has about the luma of its background on this ray, and always in frames with
    /// full-resolution colour.
    pub luma_px: Option<Point2<f64>>,
}

/// The steepest fall of a signal along a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Descent {
    /// Where the signal falls fastest, along the ray.
    t: f64,
    /// The fall over `2 · GRADIENT_STEP_PX` there.
    fall: f64,
    /// Whether the steepest sample lies inside the search window (not at one of its ends).
    interior: bool,
}

/// Where the signal falls fastest within `search_px` of `t0` along the ray (central differences
/// over `GRADIENT_STEP_PX`, refined by a parabola through the peak and its neighbours).
fn steepest_descent(at: &impl Fn(f64) -> Option<f32>, t0: f64, search_px: f64) -> Option<Descent> {
    let h = GRADIENT_STEP_PX;
    let slope = |t: f64| Some(f64::from(at(t - h)? - at(t + h)?));
    let n = (search_px / GRADIENT_SAMPLE_PX).round() as i32;
    let mut best: Option<(f64, i32)> = None;
    for k in -n..=n {
        if let Some(g) = slope(t0 + f64::from(k) * GRADIENT_SAMPLE_PX)
            && best.is_none_or(|(bg, _)| g > bg)
        {
            best = Some((g, k));
        }
    }
    let (g0, k) = best?;
    let t = t0 + f64::from(k) * GRADIENT_SAMPLE_PX;
    let (gm, gp) = (
        slope(t - GRADIENT_SAMPLE_PX)?,
        slope(t + GRADIENT_SAMPLE_PX)?,
    );
    let den = gm - 2.0 * g0 + gp;
    let offset = if den < 0.0 {
        (0.5 * (gm - gp) / den).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    Some(Descent {
        t: t + offset * GRADIENT_SAMPLE_PX,
        fall: g0,
        interior: k.abs() < n,
    })
}

/// The luma boundary near the colour boundary `t_colour` along a ray: the steepest luma change
/// within [`LUMA_LOCATE_PX`] of it, in the direction of the step from the inside to the outside
/// level. `None` where the sphere has about the luma of its background there (step under
/// `MIN_LUMA_STEP`), where the steepest change lies at the end of the window (the step is
/// elsewhere: a board square's edge, a shadow) or is too gradual to be an edge.
fn luma_boundary(at: &impl Fn(f64) -> Option<f32>, t_colour: f64, colour_step: f32) -> Option<f64> {
    let step = at(t_colour - LUMA_LEVEL_OFFSET_PX)? - at(t_colour + LUMA_LEVEL_OFFSET_PX)?;
    if step.abs() < MIN_LUMA_STEP.max(MIN_LUMA_TO_COLOUR_STEP * colour_step) {
        return None;
    }
    let sign = step.signum();
    let signed = |t: f64| Some(sign * at(t)?);
    let d = steepest_descent(&signed, t_colour, LUMA_LOCATE_PX)?;
    let h = GRADIENT_STEP_PX;
    let fall = |t: f64| Some(f64::from(signed(t - h)? - signed(t + h)?));
    let shoulder = fall(d.t - LUMA_SHOULDER_PX)?.max(fall(d.t + LUMA_SHOULDER_PX)?);
    (d.interior
        && d.fall >= f64::from(MIN_LUMA_PEAK_FRACTION * step.abs())
        && shoulder <= MAX_LUMA_SHOULDER_FRACTION * d.fall)
        .then_some(d.t)
}

/// The steepest fall of `sign · at(t)` per pixel between `from` and `to`, in steps of
/// `SLOPE_STEP_PX` (each sample read once: the far end of one step is the near end of the next).
fn steepest_slope(at: &impl Fn(f64) -> Option<f32>, from: f64, to: f64, sign: f32) -> f32 {
    let mut max_slope = 0.0f32;
    let mut t = from;
    let mut near = at(t);
    while t < to {
        let far = at(t + SLOPE_STEP_PX);
        if let (Some(p), Some(q)) = (near, far) {
            max_slope = max_slope.max(sign * (p - q) / SLOPE_STEP_PX as f32);
        }
        t += SLOPE_STEP_PX;
        near = far;
    }
    max_slope
}

/// The outer half-width of the luma edge near the colour boundary `t_colour` along a ray: the luma
/// step from the boundary to the flat outside level over the steepest luma slope at the boundary,
/// pixels; `None` where the step is weak or the outside is not flat. One-sided on purpose: outside,
/// the background's luma is flat, while inside the sphere darkens towards its limb, so a two-sided
/// contrast would count the shading as blur. Luma is the channel JPEG keeps at full resolution;
/// motion blur of length `L` along the ray adds ≈ `L/2` to the width.
fn luma_outer_width(at: &impl Fn(f64) -> Option<f32>, t_colour: f64) -> Option<f64> {
    let h = GRADIENT_STEP_PX;
    let n = (LUMA_LOCATE_PX / GRADIENT_SAMPLE_PX).round() as i32;
    let mut best: Option<(f32, f64)> = None;
    for k in -n..=n {
        let t = t_colour + f64::from(k) * GRADIENT_SAMPLE_PX;
        let g = (at(t - h)? - at(t + h)?).abs();
        if best.is_none_or(|(bg, _)| g > bg) {
            best = Some((g, t));
        }
    }
    let (_, t_edge) = best?;
    let mut outside = Vec::new();
    let mut t = t_edge + LUMA_OUTSIDE_FROM_PX;
    while t <= t_edge + LUMA_OUTSIDE_TO_PX {
        outside.push(at(t)?);
        t += SLOPE_STEP_PX;
    }
    outside.sort_by(f32::total_cmp);
    let (lo, hi) = (outside.first()?, outside.last()?);
    let level_out = outside[outside.len() / 2];
    let step = at(t_edge)? - level_out;
    if step.abs() < MIN_LUMA_STEP || hi - lo > MAX_OUTSIDE_SPREAD * step.abs() {
        return None;
    }
    let max_slope = steepest_slope(at, t_edge - 1.0, t_edge + 1.0, step.signum());
    let width = f64::from(step.abs() / max_slope);
    // A ramp wider than the gap to the outside window is not this boundary's edge (the luma step
    // lies farther in: the sphere's shading or highlight).
    (max_slope > 0.0 && width <= LUMA_OUTSIDE_FROM_PX).then_some(width)
}

/// Boundary points of a blob, one per ray where the edge is clear (rays that leave the image,
/// run into another orange region, or see too little contrast give none).
pub fn edge_points(score: &ScoreImage<'_>, blob: &Blob) -> EdgeScan {
    edge_points_with(score, blob, false)
}

/// [`edge_points`]; with `colour_blurred` (subsampled chroma) each point is then moved to where
/// a blurred step on a ramp fits the profile best ([`super::step_fit`]).
pub fn edge_points_with(score: &ScoreImage<'_>, blob: &Blob, colour_blurred: bool) -> EdgeScan {
    let r0 = blob.equivalent_radius();
    let t_max = RAY_REACH * r0 + RAY_EXTRA_PX;
    let [cx, cy] = blob.centroid;
    let mut out = EdgeScan::default();
    let mut inside = Vec::new();
    for k in 0..RAYS_PER_BLOB {
        let angle = std::f64::consts::TAU * k as f64 / RAYS_PER_BLOB as f64;
        let (ux, uy) = (angle.cos(), angle.sin());
        let at = |t: f64| score.sample(cx + t * ux, cy + t * uy);
        // Inside level: the median along the inner part of the ray (robust to the highlight).
        inside.clear();
        let mut t = 0.0;
        while t < 0.8 * r0 {
            if let Some(s) = at(t) {
                inside.push(s);
            }
            t += COARSE_STEP_PX;
        }
        if inside.is_empty() {
            continue;
        }
        inside.sort_by(f32::total_cmp);
        let level_in = inside[inside.len() / 2];
        let coarse_threshold = 0.5 * level_in;
        // Coarse: walk inwards from outside the blob to the first coloured sample, starting inside
        // the image (a sphere near the border has room for its edge, not for the whole reach).
        let t_start = t_max.min(score.reach_inside(cx, cy, ux, uy) - BORDER_KEEP_PX);
        let Some(s_out) = at(t_start) else { continue };
        if s_out >= coarse_threshold {
            continue;
        }
        let mut t = t_start;
        let mut t_coarse = None;
        while t > 0.0 {
            match at(t) {
                Some(s) if s >= coarse_threshold => {
                    t_coarse = Some(t);
                    break;
                }
                Some(_) => {}
                None => break,
            }
            t -= COARSE_STEP_PX;
        }
        let Some(tc) = t_coarse else { continue };
        // Sharpness: full contrast over the steepest descent near the edge.
        let max_slope = steepest_slope(
            &at,
            (tc - SLOPE_REACH_PX).max(0.0),
            tc + SLOPE_REACH_PX,
            1.0,
        );
        if let (Some(p), Some(q)) = (
            at(tc - WIDTH_LEVEL_OFFSET_PX),
            at(tc + WIDTH_LEVEL_OFFSET_PX),
        ) && p - q >= MIN_CONTRAST
            && max_slope > 0.0
        {
            out.widths_px.push(f64::from((p - q) / max_slope));
        }
        // Fine: local levels on both sides, then the 20/50/80 % crossings walking inwards.
        let (Some(a), Some(b)) = (at(tc - INSIDE_OFFSET_PX), at(tc + LEVEL_OFFSET_PX)) else {
            continue;
        };
        if a - b < MIN_CONTRAST {
            continue;
        }
        let crossing = |fraction: f32| -> Option<f64> {
            let level = b + fraction * (a - b);
            let mut t = tc + LEVEL_OFFSET_PX;
            let mut prev = at(t)?;
            while t > tc - LEVEL_OFFSET_PX {
                let tn = t - FINE_STEP_PX;
                let s = at(tn)?;
                if s >= level {
                    let f = f64::from((level - prev) / (s - prev).max(1e-6));
                    return Some(t - f * FINE_STEP_PX);
                }
                prev = s;
                t = tn;
            }
            None
        };
        let (Some(t50), Some(t20), Some(t80)) =
            (crossing(EDGE_FRACTION), crossing(0.2), crossing(0.8))
        else {
            continue;
        };
        let t_steep = steepest_descent(&at, t50, GRADIENT_SEARCH_PX).map_or(t50, |d| d.t);
        let luma = |t: f64| score.sample_luma(cx + t * ux, cy + t * uy);
        // Sharpness is judged at the steepest colour change, whatever the chroma sampling.
        if let Some(w) = luma_outer_width(&luma, t_steep) {
            out.luma_widths_px.push((angle, w));
        }
        let (t_edge, luma_t) = if colour_blurred {
            let t = super::step_fit::blurred_step_edge(&at, t_steep).unwrap_or(t_steep);
            let colour_step = at(t - LUMA_LEVEL_OFFSET_PX)
                .zip(at(t + LUMA_LEVEL_OFFSET_PX))
                .map_or(f32::INFINITY, |(p, q)| p - q);
            (t, luma_boundary(&luma, t, colour_step))
        } else {
            (t_steep, None)
        };
        out.points.push(EdgePoint {
            px: Point2::new(cx + t_edge * ux, cy + t_edge * uy),
            width_px: t20 - t80,
            angle,
            luma_px: luma_t.map(|t| Point2::new(cx + t * ux, cy + t * uy)),
        });
    }
    out
}
