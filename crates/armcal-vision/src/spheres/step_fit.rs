//! A colour edge blurred by subsampled chroma, located by fitting its profile.
//!
//! Subsampled chroma (a JPEG's 4:2:0 or 4:2:2) is blurred over about two pixels, and a lit
//! sphere's colour signal falls towards its limb: the blurred step's steepest point then lies
//! inside the boundary by about `σ² · slope / step` (σ the blur), on the dark side the most, which
//! moved sphere centres by up to a pixel on rendered webcam frames. So the profile along the ray
//! is fitted with a step at `t_e` blurred by a Gaussian of width σ, on a linear ramp inside:
//! `m(t) = B + A·Φ(z) + S·σ·(z·Φ(z) + φ(z))`, `z = (t_e − t)/σ` (the blurred step plus the
//! blurred ramp `S·(t_e − t)` inside), linear in `(B, A, S)` for given `(t_e, σ)`, which are
//! searched on a grid, coarse then fine.

use nalgebra::{Matrix3, Vector3};

/// The profile is sampled this far inside the first guess, pixels (the shading near the limb is
/// about linear over it)…
const INSIDE_PX: f64 = 3.0;
/// …and this far outside, pixels (the blurred step's outer tail).
const OUTSIDE_PX: f64 = 3.0;
/// Spacing of the profile samples, pixels.
const SAMPLE_PX: f64 = 0.25;
/// The edge is searched this far on both sides of the first guess, pixels.
const SEARCH_PX: f64 = 1.5;
/// Blur widths tried, pixels: from a sharp edge under 4:2:2 to 4:2:0 chroma with defocus.
const SIGMA_RANGE_PX: (f64, f64) = (0.4, 2.4);
/// Coarse grid steps of the position and the blur, pixels.
const COARSE_STEP_PX: (f64, f64) = (0.2, 0.2);
/// Fine grid steps (about the coarse best), pixels.
const FINE_STEP_PX: (f64, f64) = (0.02, 0.05);

/// The standard normal distribution function (Abramowitz and Stegun 7.1.26, error < 1.5·10⁻⁷).
fn normal_cdf(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * (-x * x).exp();
    if z >= 0.0 {
        0.5 * (1.0 + erf)
    } else {
        0.5 * (1.0 - erf)
    }
}

/// The standard normal density.
fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (std::f64::consts::TAU).sqrt()
}

/// Sum of squared residuals of the best `(B, A, S)` for a step at `t_e` blurred by `sigma`.
fn residual(ts: &[f64], ys: &[f64], t_e: f64, sigma: f64) -> Option<f64> {
    let (mut normal, mut rhs, mut yy) = (Matrix3::zeros(), Vector3::zeros(), 0.0);
    for (&t, &y) in ts.iter().zip(ys) {
        let z = (t_e - t) / sigma;
        let cdf = normal_cdf(z);
        let f = Vector3::new(1.0, cdf, sigma * (z * cdf + normal_pdf(z)));
        normal += f * f.transpose();
        rhs += f * y;
        yy += y * y;
    }
    let p = normal.try_inverse()? * rhs;
    Some((yy - p.dot(&rhs)).max(0.0))
}

/// The best `(t_e, σ)` over a grid of `t_e ∈ t_range`, `σ ∈ s_range` with the given steps.
fn grid_best(
    ts: &[f64],
    ys: &[f64],
    t_range: (f64, f64),
    s_range: (f64, f64),
    steps: (f64, f64),
) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64, f64)> = None;
    let nt = ((t_range.1 - t_range.0) / steps.0).round() as i32;
    let ns = ((s_range.1 - s_range.0) / steps.1).round() as i32;
    for j in 0..=ns {
        let sigma = s_range.0 + f64::from(j) * steps.1;
        if sigma <= 0.0 {
            continue;
        }
        for i in 0..=nt {
            let t_e = t_range.0 + f64::from(i) * steps.0;
            if let Some(r) = residual(ts, ys, t_e, sigma)
                && best.is_none_or(|(br, _, _)| r < br)
            {
                best = Some((r, t_e, sigma));
            }
        }
    }
    best.map(|(_, t, s)| (t, s))
}

/// The edge along a ray near `t0` (the signal is high inside, at smaller `t`), by the fit of a
/// blurred step on a ramp; `None` where the profile leaves the image.
pub fn blurred_step_edge(at: &impl Fn(f64) -> Option<f32>, t0: f64) -> Option<f64> {
    let n_in = (INSIDE_PX / SAMPLE_PX).round() as i32;
    let n_out = (OUTSIDE_PX / SAMPLE_PX).round() as i32;
    let ts: Vec<f64> = (-n_in..=n_out)
        .map(|k| t0 + f64::from(k) * SAMPLE_PX)
        .collect();
    let ys: Vec<f64> = ts
        .iter()
        .map(|&t| at(t).map(f64::from))
        .collect::<Option<_>>()?;
    let (t, s) = grid_best(
        &ts,
        &ys,
        (t0 - SEARCH_PX, t0 + SEARCH_PX),
        SIGMA_RANGE_PX,
        COARSE_STEP_PX,
    )?;
    let (t, _) = grid_best(
        &ts,
        &ys,
        (t - COARSE_STEP_PX.0, t + COARSE_STEP_PX.0),
        (
            (s - COARSE_STEP_PX.1).max(SIGMA_RANGE_PX.0),
            s + COARSE_STEP_PX.1,
        ),
        FINE_STEP_PX,
    )?;
    Some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_blurred_step_on_a_ramp_is_found_where_the_steepest_point_is_not() {
        // Step of 100 at t = 10.3, inside ramp of 15 per pixel, blurred by σ = 1.2 (numerically).
        let truth = 10.3;
        let sharp = |t: f64| {
            if t < truth {
                20.0 + 100.0 + 15.0 * (truth - t)
            } else {
                20.0
            }
        };
        let at = |t: f64| -> Option<f32> {
            let (mut sum, mut w) = (0.0, 0.0);
            for k in -400..=400 {
                let u = f64::from(k) * 0.01;
                let g = (-0.5 * (u / 1.2).powi(2)).exp();
                sum += g * sharp(t - u);
                w += g;
            }
            Some((sum / w) as f32)
        };
        let t = blurred_step_edge(&at, 10.0);
        assert!(t.is_some_and(|t| (t - truth).abs() < 0.03), "{t:?}");
    }

    #[test]
    fn the_normal_cdf_is_accurate() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_cdf(1.0) - 0.841_344_746).abs() < 1e-6);
        assert!((normal_cdf(-2.0) - 0.022_750_132).abs() < 1e-6);
    }
}
