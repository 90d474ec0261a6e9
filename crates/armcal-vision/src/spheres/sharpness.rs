//! Motion blur of the sphere pattern, judged on all its spheres' luma edges at once.
//!
//! A moving arm smears its spheres along one image direction during the exposure: the edges
//! crossed along that direction widen by about the smear length, the edges along it do not. JPEG
//! compression and chroma subsampling leave luma at full resolution (they blur only the colour),
//! and a slight defocus widens every direction alike. So the measure is directional and on luma:
//! the outer half-widths of the luma edges of every candidate sphere (see
//! [`super::edges::EdgeScan::luma_widths_px`]) pooled by ray direction (the pattern is small and
//! rigid, so its spheres share the smear), and for each direction the median width there minus
//! half the median width across it, so widening common to all directions counts only by half.

/// Directions (over 180°, opposite rays together) at which the pooled widths are compared.
const DIRECTIONS: usize = 12;
/// Rays within this angle of a direction count for it, radians (30°: a smear widens the edges
/// crossed within ±45° of it by at least 70 % of its length).
const WINDOW_RAD: f64 = std::f64::consts::PI / 6.0;
/// Fewest rays for a direction's median to count.
const MIN_RAYS_PER_DIRECTION: usize = 8;
/// The weight of the width across a direction subtracted from the width along it: isotropic
/// widening (defocus, luma quantisation) is discounted by this much.
const ACROSS_WEIGHT: f64 = 0.5;

/// The pattern's directional edge widening, pixels: over the directions, the largest median luma
/// outer half-width along a direction minus half the median across it; `None`
/// when no direction and its perpendicular both have enough rays.
pub fn directional_widening(rays: &[(f64, f64)]) -> Option<f64> {
    let median_near = |centre: f64| -> Option<f64> {
        let mut widths: Vec<f64> = rays
            .iter()
            .filter(|(angle, _)| {
                let d = (angle - centre).rem_euclid(std::f64::consts::PI);
                d.min(std::f64::consts::PI - d) <= WINDOW_RAD
            })
            .map(|&(_, w)| w)
            .collect();
        if widths.len() < MIN_RAYS_PER_DIRECTION {
            return None;
        }
        widths.sort_by(f64::total_cmp);
        Some(widths[widths.len() / 2])
    };
    let medians: Vec<Option<f64>> = (0..DIRECTIONS)
        .map(|k| median_near(std::f64::consts::PI * k as f64 / DIRECTIONS as f64))
        .collect();
    (0..DIRECTIONS)
        .filter_map(|k| {
            let along = medians[k]?;
            let across = medians[(k + DIRECTIONS / 2) % DIRECTIONS]?;
            Some(along - ACROSS_WEIGHT * across)
        })
        .reduce(f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rays every 5° round `spheres` spheres, with widths `w(angle)`.
    fn rays(spheres: usize, w: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
        (0..spheres * 72)
            .map(|k| {
                let a = std::f64::consts::TAU * (k % 72) as f64 / 72.0;
                (a, w(a))
            })
            .collect()
    }

    #[test]
    fn isotropic_widening_counts_by_half_and_a_smear_fully() {
        let sharp = directional_widening(&rays(5, |_| 0.9)).unwrap_or(f64::NAN);
        assert!((sharp - 0.45).abs() < 1e-9, "{sharp}");
        let defocused = directional_widening(&rays(5, |_| 1.3)).unwrap_or(f64::NAN);
        assert!((defocused - 0.65).abs() < 1e-9, "{defocused}");
        // 3 px along 30°: edges crossed along it widen by up to 1.5 px (outer half).
        let smear = |a: f64| 0.9 + 1.5 * (a - 30f64.to_radians()).cos().abs();
        let smeared = directional_widening(&rays(5, smear)).unwrap_or(f64::NAN);
        assert!(smeared > 1.5, "{smeared}");
    }

    #[test]
    fn too_few_rays_say_nothing() {
        assert_eq!(directional_widening(&[]), None);
        assert_eq!(directional_widening(&rays(1, |_| 1.0)[..10]), None);
    }
}
