//! Perspective-n-point: the pose of a known object from its image.
//!
//! [`solve_pnp`] starts from SQPnP (the `sqpnp` crate, on undistorted normalised coordinates, planar or
//! not, ≥ 4 points) or a caller's guess, then refines in f64 with Levenberg–Marquardt on the pixel
//! reprojection error using the analytic Jacobian of the distorted projection.
//! [`p3p`] gives the up to four closed-form poses from three points (a fourth point ranks them).
//!
//! Pose parameters of the refinement and of the covariance: the 6-vector `(δt, δω)` with
//! `t ← t + δt` (metres, camera frame) and `R ← exp(δω)·R` (rotation vector, radians, camera frame),
//! for `camera_from_object = (R, t)`.

use nalgebra::{
    Isometry3, Matrix2x3, Matrix3, Matrix4, Matrix6, Point2, Point3, Rotation3, SMatrix,
};
use nalgebra::{Translation3, UnitQuaternion, Vector3, Vector6};

use crate::camera::CameraModel;
use crate::error::VisionError;

/// SQPnP needs at least four correspondences.
pub const MIN_POINTS_CLOSED_FORM: usize = 4;
/// With an initial guess, three points (six residuals) determine the six pose parameters.
pub const MIN_POINTS_WITH_GUESS: usize = 3;
/// LM from a closed-form start converges in well under this many iterations.
const MAX_ITERATIONS: usize = 100;
/// Relative cost decrease below which the refinement has converged.
const COST_TOLERANCE: f64 = 1e-15;
/// Parameter step (metres / radians) below which the refinement has converged.
const STEP_TOLERANCE: f64 = 1e-13;
/// Initial LM damping, relative to the diagonal of JᵀJ.
const INITIAL_LAMBDA: f64 = 1e-4;
/// Damping beyond which no step can lower the cost: we are at the minimum (or stuck).
const MAX_LAMBDA: f64 = 1e12;
/// Pixel noise assumed for the covariance when there are no redundant residuals (exactly 3 points).
const FALLBACK_SIGMA_PX: f64 = 0.5;
/// Quartic roots with a larger imaginary part (relative) are not real solutions of P3P.
const P3P_IMAG_TOLERANCE: f64 = 1e-6;
/// Relative residual of the distance equations above which a P3P root is rejected as spurious.
const P3P_CONSISTENCY_TOLERANCE: f64 = 1e-6;

/// A refined pose with its quality.
#[derive(Debug, Clone, PartialEq)]
pub struct PnpSolution {
    /// The pose of the object in the camera frame.
    pub camera_from_object: Isometry3<f64>,
    /// Root mean square of the per-point reprojection distances, pixels.
    pub rms_px: f64,
    /// Reprojection distance of each point, pixels, in input order.
    pub residuals_px: Vec<f64>,
    /// Covariance of `(δt [m], δω [rad])` (see the module docs), `σ²·(JᵀJ)⁻¹`
    /// with `σ²` the residual variance `Σr²/(2n − 6)`.
    pub covariance: Matrix6<f64>,
    /// LM iterations used.
    pub iterations: usize,
}

/// One closed-form P3P pose.
#[derive(Debug, Clone, PartialEq)]
pub struct P3pCandidate {
    /// The pose of the object in the camera frame.
    pub camera_from_object: Isometry3<f64>,
    /// Reprojection distance of the fourth point in pixels, when one was given (∞ if behind the camera).
    pub check_error_px: Option<f64>,
}

/// Pose of an object from ≥ 4 (or ≥ 3 with `initial`) point correspondences, refined by LM.
pub fn solve_pnp(
    camera: &CameraModel,
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
    initial: Option<&Isometry3<f64>>,
) -> Result<PnpSolution, VisionError> {
    camera.validate()?;
    check_inputs(object_points, image_px)?;
    let needed = if initial.is_some() {
        MIN_POINTS_WITH_GUESS
    } else {
        MIN_POINTS_CLOSED_FORM
    };
    if object_points.len() < needed {
        return Err(VisionError::TooFewPoints {
            needed,
            got: object_points.len(),
        });
    }
    let start = match initial {
        Some(pose) => *pose,
        None => closed_form(camera, object_points, image_px)?,
    };
    refine(camera, object_points, image_px, start)
}

fn check_inputs(
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
) -> Result<(), VisionError> {
    if object_points.len() != image_px.len() {
        return Err(VisionError::MismatchedLengths {
            what: "object points vs image points",
            left: object_points.len(),
            right: image_px.len(),
        });
    }
    if let Some(i) = object_points
        .iter()
        .position(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(VisionError::NonFinite {
            what: format!("object point {i}"),
        });
    }
    if let Some(i) = image_px
        .iter()
        .position(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(VisionError::NonFinite {
            what: format!("image point {i}"),
        });
    }
    Ok(())
}

/// SQPnP on undistorted normalised coordinates (the crate works in f32; LM restores f64 accuracy).
fn closed_form(
    camera: &CameraModel,
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
) -> Result<Isometry3<f64>, VisionError> {
    // Centre the object so f32 keeps its precision far from the object origin.
    let centroid = object_points
        .iter()
        .fold(Vector3::zeros(), |acc, p| acc + p.coords)
        / object_points.len() as f64;
    let points_3d: Vec<glam::Vec3> = object_points
        .iter()
        .map(|p| {
            let c = p.coords - centroid;
            glam::Vec3::new(c.x as f32, c.y as f32, c.z as f32)
        })
        .collect();
    let points_2d: Vec<glam::Vec2> = image_px
        .iter()
        .map(|px| {
            let n = camera.pixel_to_normalized(px);
            glam::Vec2::new(n.x as f32, n.y as f32)
        })
        .collect();
    let mut solver = sqpnp::Solver::<sqpnp::DefaultParameters>::new();
    if !solver.solve(&points_3d, &points_2d, None) {
        return Err(VisionError::EstimationFailed {
            reason: "SQPnP found no solution".into(),
        });
    }
    let best = solver
        .best_solution()
        .ok_or_else(|| VisionError::EstimationFailed {
            reason: "SQPnP returned no solution".into(),
        })?;
    let cols = best.rotation_matrix().to_cols_array().map(f64::from);
    let m = Matrix3::from_column_slice(&cols);
    let rotation = Rotation3::from_matrix_eps(&m, 1e-12, 100, Rotation3::identity());
    let t = best.translation();
    let t_centred = Vector3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z));
    // camera_from_centred ∘ centred_from_object, with centred = object − centroid.
    let translation = t_centred - rotation * centroid;
    let pose = Isometry3::from_parts(
        Translation3::from(translation),
        UnitQuaternion::from(rotation),
    );
    if !pose
        .rotation
        .coords
        .iter()
        .chain(pose.translation.vector.iter())
        .all(|v| v.is_finite())
    {
        return Err(VisionError::EstimationFailed {
            reason: "SQPnP gave a non-finite pose".into(),
        });
    }
    Ok(pose)
}

/// Normal equations JᵀJ, Jᵀr and the cost Σ|r|² at a pose; `None` if a point is behind the camera.
fn normal_equations(
    camera: &CameraModel,
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
    pose: &Isometry3<f64>,
) -> Option<(Matrix6<f64>, Vector6<f64>, f64)> {
    let mut jtj = Matrix6::zeros();
    let mut jtr = Vector6::zeros();
    let mut cost = 0.0;
    for (p, measured) in object_points.iter().zip(image_px) {
        let rotated = pose.rotation * p.coords;
        let p_cam = Point3::from(rotated + pose.translation.vector);
        let (uv, d_point) = camera.project_with_jacobian(&p_cam)?;
        let r = uv - measured;
        let d_rot: Matrix2x3<f64> = -d_point * rotated.cross_matrix();
        let mut j = SMatrix::<f64, 2, 6>::zeros();
        j.fixed_view_mut::<2, 3>(0, 0).copy_from(&d_point);
        j.fixed_view_mut::<2, 3>(0, 3).copy_from(&d_rot);
        jtj += j.transpose() * j;
        jtr += j.transpose() * r;
        cost += r.norm_squared();
    }
    Some((jtj, jtr, cost))
}

/// Applies a parameter step `(δt, δω)` to a pose.
fn apply_step(pose: &Isometry3<f64>, step: &Vector6<f64>) -> Isometry3<f64> {
    let dt = Vector3::new(step[0], step[1], step[2]);
    let dw = Vector3::new(step[3], step[4], step[5]);
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + dt),
        UnitQuaternion::from_scaled_axis(dw) * pose.rotation,
    )
}

fn refine(
    camera: &CameraModel,
    object_points: &[Point3<f64>],
    image_px: &[Point2<f64>],
    start: Isometry3<f64>,
) -> Result<PnpSolution, VisionError> {
    let behind = || VisionError::EstimationFailed {
        reason: "a point lies behind the camera at the start pose".into(),
    };
    let mut pose = start;
    let (mut jtj, mut jtr, mut cost) =
        normal_equations(camera, object_points, image_px, &pose).ok_or_else(behind)?;
    let mut lambda = INITIAL_LAMBDA;
    let mut iterations = 0;
    while iterations < MAX_ITERATIONS && lambda < MAX_LAMBDA {
        iterations += 1;
        let mut damped = jtj;
        for i in 0..6 {
            damped[(i, i)] += lambda * jtj[(i, i)].max(f64::EPSILON);
        }
        let Some(step) = damped.cholesky().map(|c| c.solve(&(-jtr))) else {
            lambda *= 10.0;
            continue;
        };
        let candidate = apply_step(&pose, &step);
        match normal_equations(camera, object_points, image_px, &candidate) {
            Some((j2, r2, c2)) if c2 <= cost => {
                let decrease = cost - c2;
                (pose, jtj, jtr) = (candidate, j2, r2);
                cost = c2;
                lambda = (lambda * 0.1).max(1e-12);
                if decrease <= COST_TOLERANCE * cost.max(f64::MIN_POSITIVE)
                    || step.norm() < STEP_TOLERANCE
                {
                    break;
                }
            }
            _ => lambda *= 10.0,
        }
    }
    let n = object_points.len();
    let dof = 2 * n - 6;
    let sigma2 = if dof > 0 {
        cost / dof as f64
    } else {
        FALLBACK_SIGMA_PX * FALLBACK_SIGMA_PX
    };
    let information_inverse = jtj
        .try_inverse()
        .ok_or_else(|| VisionError::EstimationFailed {
            reason: "degenerate geometry: the pose is not determined by the points (JᵀJ singular)"
                .into(),
        })?;
    let residuals_px: Vec<f64> = object_points
        .iter()
        .zip(image_px)
        .map(|(p, m)| {
            camera
                .project(&(pose * p))
                .map_or(f64::INFINITY, |uv| (uv - m).norm())
        })
        .collect();
    let rms_px = (residuals_px.iter().map(|r| r * r).sum::<f64>() / n as f64).sqrt();
    Ok(PnpSolution {
        camera_from_object: pose,
        rms_px,
        residuals_px,
        covariance: information_inverse * sigma2,
        iterations,
    })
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
        if let Some(pose) = absolute_orientation(objects, &cam) {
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

/// Rigid transform `camera_from_object` mapping three object points onto three camera points (Kabsch / SVD).
fn absolute_orientation(
    objects: &[Point3<f64>; 3],
    cam: &[Point3<f64>; 3],
) -> Option<Isometry3<f64>> {
    let co = (objects[0].coords + objects[1].coords + objects[2].coords) / 3.0;
    let cc = (cam[0].coords + cam[1].coords + cam[2].coords) / 3.0;
    let mut h = Matrix3::zeros();
    for (o, c) in objects.iter().zip(cam) {
        h += (c.coords - cc) * (o.coords - co).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut fix = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        fix[(2, 2)] = -1.0;
    }
    let r = Rotation3::from_matrix_unchecked(u * fix * v_t);
    let t = cc - r * co;
    Some(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from(r),
    ))
}

/// The values whose `keep` flag is set (correspondences that survived an outlier test).
pub(crate) fn kept<T: Copy>(values: &[T], keep: &[bool]) -> Vec<T> {
    values
        .iter()
        .zip(keep)
        .filter(|(_, k)| **k)
        .map(|(v, _)| *v)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn three_points_with_initial_guess_converge() -> TestResult {
        let mut cam = CameraModel::manus_default();
        cam.dist = [-0.12, 0.05, 0.001, -0.0008, -0.01];
        let truth = Isometry3::from_parts(
            Translation3::new(0.03, -0.02, 0.6),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9),
        );
        let pts = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.08, 0.01, 0.02),
            Point3::new(-0.02, 0.07, -0.03),
        ];
        let px: Vec<Point2<f64>> = pts
            .iter()
            .map(|p| cam.project(&(truth * p)).ok_or("behind"))
            .collect::<Result<_, _>>()?;
        let guess = apply_step(&truth, &Vector6::new(0.01, -0.01, 0.02, 0.02, -0.01, 0.03));
        let sol = solve_pnp(&cam, &pts, &px, Some(&guess))?;
        assert!(sol.rms_px < 1e-6, "rms {}", sol.rms_px);
        assert!(
            sol.camera_from_object
                .translation
                .vector
                .metric_distance(&truth.translation.vector)
                < 1e-9
        );
        assert!(matches!(
            solve_pnp(&cam, &pts, &px, None),
            Err(VisionError::TooFewPoints { needed: 4, got: 3 })
        ));
        Ok(())
    }

    #[test]
    fn bad_inputs_are_errors() {
        let cam = CameraModel::manus_default();
        let pts = vec![Point3::origin(); 5];
        let px = vec![Point2::origin(); 4];
        assert!(matches!(
            solve_pnp(&cam, &pts, &px, None),
            Err(VisionError::MismatchedLengths { .. })
        ));
        let px = vec![Point2::new(f64::NAN, 0.0); 5];
        assert!(matches!(
            solve_pnp(&cam, &pts, &px, None),
            Err(VisionError::NonFinite { .. })
        ));
    }

    #[test]
    fn p3p_rejects_collinear_points() -> TestResult {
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
        Ok(())
    }
}
