//! P3P: the up to four poses that put three object points on three viewing rays (Grunert's
//! law-of-cosines quartic, Newton-polished), ranked by a fourth point.

use nalgebra::{Isometry3, Matrix3, Matrix4, Point2, Point3, Vector3};

use super::check_inputs;
use crate::camera::CameraModel;
use crate::error::VisionError;

/// Quartic roots with a larger imaginary part (relative) are not real solutions of P3P.
const P3P_IMAG_TOLERANCE: f64 = 1e-6;
/// Relative residual of the distance equations above which a P3P root is rejected as spurious.
const P3P_CONSISTENCY_TOLERANCE: f64 = 1e-6;

/// One closed-form P3P pose.
#[derive(Debug, Clone, PartialEq)]
pub struct P3pCandidate {
    /// The pose of the object in the camera frame.
    pub camera_from_object: Isometry3<f64>,
    /// Reprojection distance of the fourth point in pixels, when one was given (∞ if behind the camera).
    pub check_error_px: Option<f64>,
}

/// The up to four poses that put three object points on three pixels; a fourth point (if given) ranks them
/// by its reprojection error, best first. Pixels are undistorted with the camera model.
pub fn p3p(
    camera: &CameraModel,
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
) -> Result<Vec<P3pCandidate>, VisionError> {
    camera.validate()?;
    check_inputs(object_points, image_px)?;
    let n = object_points.len();
    if n < 3 {
        return Err(VisionError::TooFewPoints { needed: 3, got: n });
    }
    if n > 4 {
        return Err(VisionError::MismatchedLengths {
            what: "P3P takes 3 or 4 points (got, at most)",
            left: n,
            right: 4,
        });
    }
    let objects = [object_points[0], object_points[1], object_points[2]];
    let rays = [
        camera.unproject(&image_px[0]),
        camera.unproject(&image_px[1]),
        camera.unproject(&image_px[2]),
    ];
    let mut candidates: Vec<P3pCandidate> = p3p_rays(&objects, &rays)
        .into_iter()
        .map(|pose| {
            let check_error_px = (n == 4).then(|| {
                camera
                    .project(&(pose * object_points[3]))
                    .map_or(f64::INFINITY, |uv| (uv - image_px[3]).norm())
            });
            P3pCandidate {
                camera_from_object: pose,
                check_error_px,
            }
        })
        .collect();
    candidates.sort_by(|a, b| {
        a.check_error_px
            .unwrap_or(0.0)
            .total_cmp(&b.check_error_px.unwrap_or(0.0))
    });
    Ok(candidates)
}

/// Grunert-style P3P on unit rays: object points `P1..P3`, rays `j1..j3` (camera frame, any length > 0).
/// Returns the poses with all three points in front of the camera.
pub fn p3p_rays(objects: &[Point3<f64>; 3], rays: &[Vector3<f64>; 3]) -> Vec<Isometry3<f64>> {
    let [p1, p2, p3] = objects;
    let a2 = (p2 - p3).norm_squared();
    let b2 = (p1 - p3).norm_squared();
    let c2 = (p1 - p2).norm_squared();
    let area = (p2 - p1).cross(&(p3 - p1)).norm();
    let scale2 = a2.max(b2).max(c2);
    if area <= 1e-12 * scale2 || b2 <= 0.0 {
        return Vec::new(); // collinear or coincident points: no unique solution
    }
    let Some(j) = normalize_rays(rays) else {
        return Vec::new();
    };
    let (ca, cb, cg) = (j[1].dot(&j[2]), j[0].dot(&j[2]), j[0].dot(&j[1]));
    // s2 = u·s1, s3 = v·s1; eliminate s1 and u (u = N(v)/D(v)) to get a quartic in v (ascending coefficients).
    let k = (c2 - a2) / b2;
    let m = c2 / b2;
    let q = [1.0, -2.0 * cb, 1.0];
    let num = [q[0] * k - 1.0, q[1] * k, q[2] * k + 1.0];
    let den = [-2.0 * cg, 2.0 * ca];
    let one_minus_mq = [1.0 - m * q[0], -m * q[1], -m * q[2]];
    let nn = poly_mul(&num, &num);
    let nd = poly_mul(&num, &den);
    let dd = poly_mul(&den, &den);
    let tail = poly_mul(&one_minus_mq, &dd);
    let mut quartic = [0.0; 5];
    for (i, c) in quartic.iter_mut().enumerate() {
        *c = nn.get(i).copied().unwrap_or(0.0) - 2.0 * cg * nd.get(i).copied().unwrap_or(0.0)
            + tail.get(i).copied().unwrap_or(0.0);
    }
    let mut poses: Vec<Isometry3<f64>> = Vec::new();
    for v in real_roots(&quartic) {
        let d = den[0] + den[1] * v;
        if v <= 0.0 || d.abs() < 1e-14 {
            continue;
        }
        let u = (num[0] + v * (num[1] + v * num[2])) / d;
        let qv = q[0] + v * (q[1] + v * q[2]);
        if u <= 0.0 || qv <= 0.0 {
            continue;
        }
        let s1 = (b2 / qv).sqrt();
        let law = LawOfCosines {
            a2,
            b2,
            c2,
            ca,
            cb,
            cg,
        };
        let s = law.polish(Vector3::new(s1, u * s1, v * s1));
        let (s1, s2, s3) = (s.x, s.y, s.z);
        if law.residual(&s).abs().sum() > P3P_CONSISTENCY_TOLERANCE * scale2 {
            continue;
        }
        let cam = [
            Point3::from(j[0] * s1),
            Point3::from(j[1] * s2),
            Point3::from(j[2] * s3),
        ];
        if let Some(pose) = armcal_lsq::kabsch(objects, &cam) {
            let duplicate = poses.iter().any(|p| {
                (p.inverse() * pose).translation.vector.norm() < 1e-9 * scale2.sqrt()
                    && p.rotation.angle_to(&pose.rotation) < 1e-9
            });
            if !duplicate {
                poses.push(pose);
            }
        }
    }
    poses
}

/// The three law-of-cosines equations of P3P in the ray distances `s = (s1, s2, s3)`.
struct LawOfCosines {
    a2: f64,
    b2: f64,
    c2: f64,
    ca: f64,
    cb: f64,
    cg: f64,
}

impl LawOfCosines {
    fn residual(&self, s: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(
            s.x * s.x + s.y * s.y - 2.0 * s.x * s.y * self.cg - self.c2,
            s.x * s.x + s.z * s.z - 2.0 * s.x * s.z * self.cb - self.b2,
            s.y * s.y + s.z * s.z - 2.0 * s.y * s.z * self.ca - self.a2,
        )
    }

    /// Newton steps on the distances: recovers the precision the quartic loses near double roots.
    fn polish(&self, mut s: Vector3<f64>) -> Vector3<f64> {
        for _ in 0..5 {
            let f = self.residual(&s);
            let j = Matrix3::new(
                2.0 * (s.x - s.y * self.cg),
                2.0 * (s.y - s.x * self.cg),
                0.0,
                2.0 * (s.x - s.z * self.cb),
                0.0,
                2.0 * (s.z - s.x * self.cb),
                0.0,
                2.0 * (s.y - s.z * self.ca),
                2.0 * (s.z - s.y * self.ca),
            );
            let Some(step) = j.lu().solve(&f) else { break };
            let next = s - step;
            if self.residual(&next).norm() >= f.norm() {
                break;
            }
            s = next;
        }
        s
    }
}

fn normalize_rays(rays: &[Vector3<f64>; 3]) -> Option<[Vector3<f64>; 3]> {
    let mut out = [Vector3::zeros(); 3];
    for (o, r) in out.iter_mut().zip(rays) {
        *o = r.try_normalize(1e-15)?;
    }
    Some(out)
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// Real roots of a polynomial of degree ≤ 4 (ascending coefficients), via companion-matrix eigenvalues,
/// each polished by Newton steps.
fn real_roots(coeffs: &[f64; 5]) -> Vec<f64> {
    let scale = coeffs.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
    if scale == 0.0 {
        return Vec::new();
    }
    let mut degree = 4;
    while degree > 0 && coeffs[degree].abs() <= 1e-13 * scale {
        degree -= 1;
    }
    let eval = |x: f64| {
        coeffs[..=degree]
            .iter()
            .rev()
            .fold((0.0, 0.0), |(p, dp), &c| (p * x + c, dp * x + p))
    };
    let mut roots: Vec<f64> = match degree {
        0 => Vec::new(),
        1 => vec![-coeffs[0] / coeffs[1]],
        _ => {
            let mut companion = Matrix4::zeros();
            for i in 0..degree {
                companion[(0, i)] = -coeffs[degree - 1 - i] / coeffs[degree];
                if i + 1 < degree {
                    companion[(i + 1, i)] = 1.0;
                }
            }
            let sub = companion.view((0, 0), (degree, degree)).clone_owned();
            match nalgebra::linalg::Schur::try_new(sub, 1e-14, 1000) {
                Some(schur) => schur
                    .complex_eigenvalues()
                    .iter()
                    .filter(|z| z.im.abs() <= P3P_IMAG_TOLERANCE * (1.0 + z.re.abs()))
                    .map(|z| z.re)
                    .collect(),
                None => Vec::new(),
            }
        }
    };
    for r in &mut roots {
        for _ in 0..8 {
            let (p, dp) = eval(*r);
            if dp.abs() < f64::MIN_POSITIVE {
                break;
            }
            *r -= p / dp;
        }
    }
    roots
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p3p_rejects_collinear_points() {
        let objects = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.0),
            Point3::new(0.2, 0.0, 0.0),
        ];
        let rays = [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.1, 0.0, 1.0),
            Vector3::new(0.2, 0.0, 1.0),
        ];
        assert!(p3p_rays(&objects, &rays).is_empty());
    }
}
