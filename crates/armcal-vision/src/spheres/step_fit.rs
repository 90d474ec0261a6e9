//! A colour edge blurred by subsampled chroma, located by fitting its profile.
//!
//! Subsampled chroma (a JPEG's 4:2:0 or 4:2:2) is blurred over about two pixels, and a lit
//! sphere's colour signal falls towards its limb: the blurred step's steepest point then lies
//! inside the boundary by about `σ² · slope / step` (σ the blur), on the dark side the most, which
//! moved sphere centres by up to a pixel on rendered webcam frames. So the profile along the ray
//! is fitted with a step at `t_e` blurred by a Gaussian of width σ, on a linear ramp inside:
//! `m(t) = B + A·Φ(z) + S·σ·(z·Φ(z) + φ(z))`, `z = (t_e − t)/σ` (the blurred step plus the
//! blurred ramp `S·(t_e − t)` inside), linear in `(B, A, S)` for given `(t_e, σ)`, which are
//! searched on a coarse grid; `t_e` is then refined at the coarse `σ`. `Φ` and `φ` are read from a table (built once), as the
//! grid needs some ten thousand of each per ray.

use std::sync::OnceLock;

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
/// Spacing of a lattice on which the coarse positions and the samples lie, pixels (divides
/// `SAMPLE_PX`, `SEARCH_PX` and `COARSE_STEP_PX.0`).
const LATTICE_PX: f64 = 0.05;
/// Fine grid step of the position (about the coarse best, at its blur), pixels.
const FINE_STEP_PX: f64 = 0.02;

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

/// Beyond this `|z|` the table takes `Φ` as 0 or 1 and `φ` as 0 (`φ(8) ≈ 5·10⁻¹⁵`).
const TABLE_Z_MAX: f64 = 8.0;
/// Table entries per unit of `z`: linear interpolation between them is off by at most
/// `h²/8 · max|φ'|` ≈ 4·10⁻⁷, about the error of [`normal_cdf`] itself.
const TABLE_PER_UNIT: f64 = 256.0;

/// `(Φ(z), φ(z))` at `z = −TABLE_Z_MAX + k / TABLE_PER_UNIT`.
fn normal_table() -> &'static [(f64, f64)] {
    static TABLE: OnceLock<Vec<(f64, f64)>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let n = (2.0 * TABLE_Z_MAX * TABLE_PER_UNIT).round() as usize;
        (0..=n)
            .map(|k| {
                let z = -TABLE_Z_MAX + k as f64 / TABLE_PER_UNIT;
                (normal_cdf(z), normal_pdf(z))
            })
            .collect()
    })
}

/// `(Φ(z), φ(z))`, interpolated in `table` ([`normal_table`]).
#[inline]
fn normal_cdf_pdf(table: &[(f64, f64)], z: f64) -> (f64, f64) {
    if z <= -TABLE_Z_MAX {
        return (0.0, 0.0);
    }
    let u = (z + TABLE_Z_MAX) * TABLE_PER_UNIT;
    let k = u as usize;
    match (table.get(k), table.get(k + 1)) {
        (Some(&(c0, p0)), Some(&(c1, p1))) => {
            let f = u - k as f64;
            (c0 + f * (c1 - c0), p0 + f * (p1 - p0))
        }
        _ => (1.0, 0.0),
    }
}

/// Sum of squared residuals of the best `(B, A, S)` for the profile `ys`, given the basis
/// `(c, r)` at each sample: `c = Φ(z)`, `r = σ·(z·Φ(z) + φ(z))`.
fn residual_of(basis: impl Iterator<Item = (f64, f64)>, ys: &[f64]) -> Option<f64> {
    // The normal equations' sums, with the basis (1, c, r).
    let (mut sc, mut sr, mut scc, mut scr, mut srr) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut sy, mut scy, mut sry, mut yy) = (0.0, 0.0, 0.0, 0.0);
    for ((c, r), &y) in basis.zip(ys) {
        sc += c;
        sr += r;
        scc += c * c;
        scr += c * r;
        srr += r * r;
        sy += y;
        scy += c * y;
        sry += r * y;
        yy += y * y;
    }
    let n = ys.len() as f64;
    let normal = Matrix3::new(n, sc, sr, sc, scc, scr, sr, scr, srr);
    let rhs = Vector3::new(sy, scy, sry);
    let p = normal.try_inverse()? * rhs;
    Some((yy - p.dot(&rhs)).max(0.0))
}

/// The basis `(c, r)` of a step at `t_e` blurred by `sigma`, at `t_e − t = d`.
#[inline]
fn basis(table: &[(f64, f64)], d: f64, sigma: f64) -> (f64, f64) {
    let z = d / sigma;
    let (c, p) = normal_cdf_pdf(table, z);
    (c, sigma * (z * c + p))
}

/// Sum of squared residuals of the best `(B, A, S)` for a step at `t_e` blurred by `sigma`.
fn residual(table: &[(f64, f64)], ts: &[f64], ys: &[f64], t_e: f64, sigma: f64) -> Option<f64> {
    residual_of(ts.iter().map(|&t| basis(table, t_e - t, sigma)), ys)
}

/// The best `(t_e − t0, σ)` over the coarse grid (`t_e − t0` within ±[`SEARCH_PX`] in steps of
/// `COARSE_STEP_PX.0`, `σ` over [`SIGMA_RANGE_PX`] in steps of `COARSE_STEP_PX.1`) for the profile
/// `ys` sampled at `t0 + k · SAMPLE_PX`, `k = −n_in ..`. Every `t_e − t` of the grid lies on a
/// lattice of [`LATTICE_PX`], so per `σ` the basis is computed once per lattice point.
fn coarse_best(ys: &[f64], n_in: i32) -> Option<(f64, f64)> {
    let table = normal_table();
    let lattice = |x: f64| (x / LATTICE_PX).round() as i32;
    let (step, sample, first) = (
        lattice(COARSE_STEP_PX.0),
        lattice(SAMPLE_PX),
        lattice(-SEARCH_PX),
    );
    let nt = lattice(2.0 * SEARCH_PX) / step;
    let ns = ((SIGMA_RANGE_PX.1 - SIGMA_RANGE_PX.0) / COARSE_STEP_PX.1).round() as i32;
    let n_out = i32::try_from(ys.len()).ok()? - 1 - n_in;
    // (t_e − t) / LATTICE_PX = first + step·i − sample·k, k ∈ [−n_in, n_out].
    let (m_lo, m_hi) = (first - sample * n_out, first + step * nt + sample * n_in);
    let mut lattice_basis = Vec::with_capacity(usize::try_from(m_hi - m_lo + 1).ok()?);
    let mut best: Option<(f64, f64, f64)> = None;
    for j in 0..=ns {
        let sigma = SIGMA_RANGE_PX.0 + f64::from(j) * COARSE_STEP_PX.1;
        lattice_basis.clear();
        lattice_basis.extend((m_lo..=m_hi).map(|m| basis(table, f64::from(m) * LATTICE_PX, sigma)));
        for i in 0..=nt {
            // Sample k = −n_in first: its lattice index is the largest.
            let top = usize::try_from(first + step * i + sample * n_in - m_lo).ok()?;
            let at = (0..ys.len()).map(|q| {
                lattice_basis
                    .get(top.wrapping_sub(q * sample as usize))
                    .copied()
                    .unwrap_or((0.0, 0.0))
            });
            if let Some(r) = residual_of(at, ys)
                && best.is_none_or(|(br, _, _)| r < br)
            {
                best = Some((r, f64::from(first + step * i) * LATTICE_PX, sigma));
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
    let (dt, s) = coarse_best(&ys, n_in)?;
    let t = t0 + dt;
    // The blur is a nuisance here: the position is refined at the coarse blur, on a finer grid,
    // then by a parabola through the best sample and its neighbours.
    let table = normal_table();
    let n = (COARSE_STEP_PX.0 / FINE_STEP_PX).round() as i32;
    let fine: Vec<(f64, f64)> = (-n..=n)
        .filter_map(|k| {
            let t_e = t + f64::from(k) * FINE_STEP_PX;
            residual(table, &ts, &ys, t_e, s).map(|r| (t_e, r))
        })
        .collect();
    let best = (0..fine.len()).min_by(|&i, &j| fine[i].1.total_cmp(&fine[j].1))?;
    let (t_best, r0) = fine[best];
    let (Some(&(_, rm)), Some(&(_, rp))) = (
        best.checked_sub(1).and_then(|i| fine.get(i)),
        fine.get(best + 1),
    ) else {
        return Some(t_best);
    };
    let den = rm - 2.0 * r0 + rp;
    let offset = if den > 0.0 {
        (0.5 * (rm - rp) / den).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    Some(t_best + offset * FINE_STEP_PX)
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
    fn the_normal_table_interpolates_within_a_millionth() {
        let table = normal_table();
        for k in -1000..=1000 {
            let z = f64::from(k) * 0.0097;
            let (c, p) = normal_cdf_pdf(table, z);
            assert!((c - normal_cdf(z)).abs() < 1e-6, "Φ({z})");
            assert!((p - normal_pdf(z)).abs() < 1e-6, "φ({z})");
        }
        assert_eq!(normal_cdf_pdf(table, -9.0), (0.0, 0.0));
        assert_eq!(normal_cdf_pdf(table, 9.0), (1.0, 0.0));
    }

    #[test]
    fn the_normal_cdf_is_accurate() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_cdf(1.0) - 0.841_344_746).abs() < 1e-6);
        assert!((normal_cdf(-2.0) - 0.022_750_132).abs() < 1e-6);
    }
}
