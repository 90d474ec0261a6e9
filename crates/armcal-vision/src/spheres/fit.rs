//! Fits to boundary points: the direct least-squares ellipse (Fitzgibbon, in the numerically
//! stable form of Halíř and Flusser) and the tangent cone of a sphere.
//!
//! The image of a sphere is a conic whose centre is *not* the projection of the sphere's centre.
//! The viewing rays through the boundary are the generators of the cone tangent to the sphere:
//! as unit vectors `r` they satisfy `r·d = cos α` for the cone axis `d` (the sphere centre
//! direction) and half-angle `α` (`sin α = R / |C|`). That is a plane fit, `r·w = 1` with
//! `w = d / cos α`, linear and unbiased by perspective; the sphere centre is `C = d·R / sin α`.

use nalgebra::{Matrix3, Point2, Point3, Vector3};

/// Residuals beyond this many robust standard deviations are outliers of the cone fit.
const OUTLIER_SIGMAS: f64 = 3.0;
/// Outlier threshold floor, pixels (the noise floor of sub-pixel edge points).
const MIN_OUTLIER_PX: f64 = 0.35;
/// Reweighting rounds of the robust cone fit.
const ROBUST_ROUNDS: usize = 5;
/// Fewest boundary points for a cone or ellipse fit.
pub const MIN_FIT_POINTS: usize = 6;

/// A fitted ellipse in image coordinates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Ellipse {
    /// Centre, pixels.
    #[serde(with = "crate::serde_fields::point2")]
    pub centre: Point2<f64>,
    /// Semi-major and semi-minor axes.
    pub axes: [f64; 2],
    /// Angle of the major axis, radians.
    pub angle: f64,
    /// RMS of the approximate geometric distances of the points to the ellipse.
    pub rms: f64,
}

/// Direct least-squares ellipse fit; `None` for degenerate point sets.
pub fn fit_ellipse(points: &[Point2<f64>]) -> Option<Ellipse> {
    if points.len() < MIN_FIT_POINTS {
        return None;
    }
    let n = points.len() as f64;
    let mean = points
        .iter()
        .fold(Vector3::zeros(), |a, p| a + Vector3::new(p.x, p.y, 0.0))
        / n;
    let scale = (points
        .iter()
        .map(|p| (p.x - mean.x).powi(2) + (p.y - mean.y).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
        .max(1e-12);
    let (mut s1, mut s2, mut s3) = (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
    for p in points {
        let (x, y) = ((p.x - mean.x) / scale, (p.y - mean.y) / scale);
        let d1 = Vector3::new(x * x, x * y, y * y);
        let d2 = Vector3::new(x, y, 1.0);
        s1 += d1 * d1.transpose();
        s2 += d1 * d2.transpose();
        s3 += d2 * d2.transpose();
    }
    let t = -(s3.try_inverse()? * s2.transpose());
    let m = s1 + s2 * t;
    // Premultiply by the inverse of the constraint matrix C1 = [[0,0,2],[0,-1,0],[2,0,0]].
    let m = Matrix3::from_rows(&[m.row(2) / 2.0, -m.row(1), m.row(0) / 2.0]);
    let mut best: Option<Vector3<f64>> = None;
    for lambda in m.complex_eigenvalues().iter() {
        if lambda.im.abs() > 1e-9 * (1.0 + lambda.re.abs()) {
            continue;
        }
        let a = m - Matrix3::identity() * lambda.re;
        let candidates = [
            a.row(0).cross(&a.row(1)),
            a.row(0).cross(&a.row(2)),
            a.row(1).cross(&a.row(2)),
        ];
        let v = candidates
            .iter()
            .max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?
            .transpose();
        if v.norm() < 1e-15 {
            continue;
        }
        if 4.0 * v[0] * v[2] - v[1] * v[1] > 0.0 {
            best = Some(v.normalize());
        }
    }
    let a1 = best?;
    let a2 = t * a1;
    // Conic in the normalised frame: A x² + B xy + C y² + D x + E y + F = 0.
    let (a, b, c, d, e, f) = (a1[0], a1[1], a1[2], a2[0], a2[1], a2[2]);
    let den = b * b - 4.0 * a * c;
    if den.abs() < 1e-15 {
        return None;
    }
    let x0 = (2.0 * c * d - b * e) / den;
    let y0 = (2.0 * a * e - b * d) / den;
    let fc = a * x0 * x0 + b * x0 * y0 + c * y0 * y0 + d * x0 + e * y0 + f;
    let q = nalgebra::Matrix2::new(a, b / 2.0, b / 2.0, c).symmetric_eigen();
    let (l0, l1) = (q.eigenvalues[0], q.eigenvalues[1]);
    if -fc / l0 <= 0.0 || -fc / l1 <= 0.0 {
        return None;
    }
    let (ax0, ax1) = ((-fc / l0).sqrt(), (-fc / l1).sqrt());
    let (major, minor, vec) = if ax0 >= ax1 {
        (ax0, ax1, q.eigenvectors.column(0))
    } else {
        (ax1, ax0, q.eigenvectors.column(1))
    };
    let mut sq = 0.0;
    for p in points {
        let (x, y) = ((p.x - mean.x) / scale, (p.y - mean.y) / scale);
        let val = a * x * x + b * x * y + c * y * y + d * x + e * y + f;
        let grad = ((2.0 * a * x + b * y + d).powi(2) + (b * x + 2.0 * c * y + e).powi(2)).sqrt();
        let dist = if grad > 1e-15 { val / grad } else { 0.0 };
        sq += dist * dist;
    }
    Some(Ellipse {
        centre: Point2::new(x0 * scale + mean.x, y0 * scale + mean.y),
        axes: [major * scale, minor * scale],
        angle: vec[1].atan2(vec[0]),
        rms: (sq / n).sqrt() * scale,
    })
}

/// The tangent cone of a sphere fitted to boundary rays.
#[derive(Debug, Clone, PartialEq)]
pub struct ConeFit {
    /// Unit direction of the sphere centre, camera frame.
    pub axis: Vector3<f64>,
    /// Half-angle of the cone, radians.
    pub half_angle: f64,
    /// RMS of the inliers' angular residuals times the focal length, pixels.
    pub rms_px: f64,
    /// Which input rays were kept.
    pub inliers: Vec<bool>,
}

impl ConeFit {
    /// Centre of a sphere of radius `radius` with this tangent cone, camera frame.
    pub fn sphere_centre(&self, radius: f64) -> Point3<f64> {
        Point3::from(self.axis * (radius / self.half_angle.sin()))
    }
}

/// Robust cone fit to unit rays; `focal_px` converts angles to pixels for the thresholds.
pub fn fit_cone(rays: &[Vector3<f64>], focal_px: f64) -> Option<ConeFit> {
    fit_cone_weighted(rays, &vec![1.0; rays.len()], focal_px)
}

/// Robust cone fit to unit rays whose boundary points have the relative standard deviations
/// `sigmas` (weights `1/σ²`; outliers lie beyond `OUTLIER_SIGMAS` robust deviations scaled by
/// each point's σ); `rms_px` is the weighted RMS of the inliers.
pub fn fit_cone_weighted(rays: &[Vector3<f64>], sigmas: &[f64], focal_px: f64) -> Option<ConeFit> {
    if rays.len() < MIN_FIT_POINTS || sigmas.len() != rays.len() {
        return None;
    }
    let weights: Vec<f64> = sigmas.iter().map(|s| 1.0 / (s * s).max(1e-12)).collect();
    let mut inliers = vec![true; rays.len()];
    let mut fit = None;
    for _ in 0..ROBUST_ROUNDS {
        // Plane through the ray tips: normal = least-variance direction about their mean.
        let (mut mean, mut count, mut total) = (Vector3::zeros(), 0usize, 0.0);
        for ((r, w), _) in rays.iter().zip(&weights).zip(&inliers).filter(|(_, k)| **k) {
            mean += r * *w;
            total += w;
            count += 1;
        }
        if count < MIN_FIT_POINTS {
            return None;
        }
        mean /= total;
        let mut scatter = Matrix3::zeros();
        for ((r, w), _) in rays.iter().zip(&weights).zip(&inliers).filter(|(_, k)| **k) {
            scatter += (r - mean) * (r - mean).transpose() * *w;
        }
        let eig = scatter.symmetric_eigen();
        let k_min = eig.eigenvalues.imin();
        let mut axis: Vector3<f64> = eig.eigenvectors.column(k_min).into_owned();
        if axis.dot(&mean) < 0.0 {
            axis = -axis;
        }
        let cos_a = axis.dot(&mean);
        if !(cos_a > 0.0 && cos_a < 1.0) {
            return None;
        }
        let half_angle = ((1.0 - cos_a) * (1.0 + cos_a)).sqrt().atan2(cos_a);
        let residuals: Vec<f64> = rays
            .iter()
            .map(|r| (r.dot(&axis).clamp(-1.0, 1.0).acos() - half_angle) * focal_px)
            .collect();
        let mut abs: Vec<f64> = residuals
            .iter()
            .zip(sigmas)
            .zip(&inliers)
            .filter(|(_, k)| **k)
            .map(|((e, s), _)| e.abs() / s)
            .collect();
        abs.sort_by(f64::total_cmp);
        let scale = 1.4826 * abs[abs.len() / 2];
        let new_inliers: Vec<bool> = residuals
            .iter()
            .zip(sigmas)
            .map(|(e, s)| e.abs() <= (OUTLIER_SIGMAS * scale * s).max(MIN_OUTLIER_PX))
            .collect();
        let (mut sq, mut w_sum) = (0.0, 0.0);
        for ((e, w), _) in residuals
            .iter()
            .zip(&weights)
            .zip(&inliers)
            .filter(|(_, k)| **k)
        {
            sq += w * e * e;
            w_sum += w;
        }
        let rms_px = (sq / w_sum).sqrt();
        let stable = new_inliers == inliers;
        fit = Some(ConeFit {
            axis,
            half_angle,
            rms_px,
            inliers: inliers.clone(),
        });
        if stable {
            break;
        }
        inliers = new_inliers;
    }
    fit
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipse_fit_recovers_a_rotated_ellipse() {
        let pts: Vec<Point2<f64>> = (0..40)
            .map(|k| {
                let t = k as f64 * 0.157;
                let (x, y) = (12.0 * t.cos(), 7.0 * t.sin());
                let a: f64 = 0.4;
                Point2::new(
                    100.0 + x * a.cos() - y * a.sin(),
                    50.0 + x * a.sin() + y * a.cos(),
                )
            })
            .collect();
        let e = fit_ellipse(&pts);
        assert!(e.is_some());
        let e = e.unwrap_or(Ellipse {
            centre: Point2::origin(),
            axes: [0.0; 2],
            angle: 0.0,
            rms: 1.0,
        });
        assert!((e.centre - Point2::new(100.0, 50.0)).norm() < 1e-9, "{e:?}");
        assert!((e.axes[0] - 12.0).abs() < 1e-9 && (e.axes[1] - 7.0).abs() < 1e-9);
        assert!((e.angle.rem_euclid(std::f64::consts::PI) - 0.4).abs() < 1e-9);
        assert!(e.rms < 1e-9);
    }

    #[test]
    fn cone_fit_recovers_an_off_axis_sphere_and_ignores_an_occluded_ray() {
        let c: Vector3<f64> = Vector3::new(0.2, -0.1, 0.6);
        let radius: f64 = 0.01;
        let axis = c.normalize();
        let alpha = (radius / c.norm()).asin();
        let u = axis.cross(&Vector3::x()).normalize();
        let v = axis.cross(&u);
        let mut rays: Vec<Vector3<f64>> = (0..36)
            .map(|k| {
                let t = k as f64 * std::f64::consts::TAU / 36.0;
                (axis * alpha.cos() + (u * t.cos() + v * t.sin()) * alpha.sin()).normalize()
            })
            .collect();
        rays[3] = (rays[3] + (axis - rays[3]) * 0.3).normalize();
        let fit = fit_cone(&rays, 660.0);
        assert!(fit.as_ref().is_some_and(|f| !f.inliers[3]), "{fit:?}");
        let err = fit.map(|f| (f.sphere_centre(radius).coords - c).norm());
        assert!(err.is_some_and(|e| e < 1e-9), "{err:?}");
    }

    #[test]
    fn ellipse_centre_is_biased_where_the_cone_axis_is_not() {
        // A 20 mm sphere 0.4 m away, seen 30° off the optical axis (an image corner).
        let camera = crate::CameraModel::manus_default();
        let radius: f64 = 0.01;
        let c: Vector3<f64> = Vector3::new(0.2, 0.12, 0.4);
        let axis = c.normalize();
        let alpha = (radius / c.norm()).asin();
        let u = axis.cross(&Vector3::x()).normalize();
        let v = axis.cross(&u);
        let rays: Vec<Vector3<f64>> = (0..72)
            .map(|k| {
                let t = k as f64 * std::f64::consts::TAU / 72.0;
                axis * alpha.cos() + (u * t.cos() + v * t.sin()) * alpha.sin()
            })
            .collect();
        let px: Vec<Point2<f64>> = rays
            .iter()
            .filter_map(|r| camera.project(&Point3::from(*r)))
            .collect();
        let truth = camera.project(&Point3::from(c));
        let ellipse = fit_ellipse(&px);
        let bias = truth.zip(ellipse).map(|(t, e)| (e.centre - t).norm());
        let cone = fit_cone(&rays, camera.fx).map(|f| f.sphere_centre(radius));
        let corrected = cone
            .and_then(|p| camera.project(&p))
            .zip(truth)
            .map(|(a, b)| (a - b).norm());
        println!(
            "perspective bias of the ellipse centre: {bias:?} px; after correction {corrected:?} px"
        );
        assert!(bias.is_some_and(|b| b > 0.2), "{bias:?}");
        assert!(corrected.is_some_and(|e| e < 1e-6), "{corrected:?}");
    }
}
