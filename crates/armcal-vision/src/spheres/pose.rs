//! Pattern pose from sphere centres: absolute orientation (Kabsch) from the 3D centres for a
//! start, then Levenberg–Marquardt on the reprojection of the centres, with covariance.
//!
//! Perturbations are `(δt [m], δω [rad])` in the camera frame: `t ← t + δt`, `R ← exp(δω)·R`
//! (the convention of [`crate::pnp`]'s covariance as well).

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
    Vector6,
};

use crate::CameraModel;

/// Most LM iterations of the pose refinement.
const MAX_ITERATIONS: usize = 50;
/// Stop when the update is smaller than this (metres and radians).
const STEP_TOLERANCE: f64 = 1e-12;
/// Step for the numerical derivative of the projection, metres.
const PROJECTION_STEP_M: f64 = 1e-7;
/// Reprojection noise assumed at least (pixels): the residual variance of 5 points is itself noisy.
pub const MIN_SIGMA_PX: f64 = 0.02;

/// Rigid transform that best maps `from` onto `to` (least squares, proper rotation).
pub fn kabsch(from: &[Point3<f64>], to: &[Point3<f64>]) -> Option<Isometry3<f64>> {
    if from.len() != to.len() || from.len() < 3 {
        return None;
    }
    let n = from.len() as f64;
    let cf = from.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let ct = to.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut h = Matrix3::zeros();
    for (f, t) in from.iter().zip(to) {
        h += (f.coords - cf) * (t.coords - ct).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (v_t.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = v_t.transpose() * d * u.transpose();
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = ct - rot * cf;
    Some(Isometry3::from_parts(Translation3::from(t), rot))
}

/// Applies a perturbation `(δt, δω)`.
pub fn perturb(pose: &Isometry3<f64>, delta: &Vector6<f64>) -> Isometry3<f64> {
    let dt = Vector3::new(delta[0], delta[1], delta[2]);
    let dw = Vector3::new(delta[3], delta[4], delta[5]);
    let rot = UnitQuaternion::from_scaled_axis(dw) * pose.rotation;
    Isometry3::from_parts(Translation3::from(pose.translation.vector + dt), rot)
}

/// The perturbation that takes `from` to `to` (inverse of [`perturb`]).
pub fn difference(to: &Isometry3<f64>, from: &Isometry3<f64>) -> Vector6<f64> {
    let dt = to.translation.vector - from.translation.vector;
    let dw = (to.rotation * from.rotation.inverse()).scaled_axis();
    Vector6::new(dt.x, dt.y, dt.z, dw.x, dw.y, dw.z)
}

/// A refined pose.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinedPose {
    /// The pose.
    pub camera_from_object: Isometry3<f64>,
    /// RMS reprojection distance, pixels.
    pub rms_px: f64,
    /// Reprojection distance per point, pixels.
    pub residuals_px: Vec<f64>,
    /// Covariance of `(δt, δω)`.
    pub covariance: Matrix6<f64>,
    /// Iterations used.
    pub iterations: usize,
}

fn residuals(
    camera: &CameraModel,
    pose: &Isometry3<f64>,
    obj: &[Point3<f64>],
    img: &[Point2<f64>],
) -> Option<Vec<f64>> {
    let mut r = Vec::with_capacity(2 * obj.len());
    for (p, m) in obj.iter().zip(img) {
        let q = camera.project(&(pose * p))?;
        r.push(q.x - m.x);
        r.push(q.y - m.y);
    }
    Some(r)
}

fn jacobian(
    camera: &CameraModel,
    pose: &Isometry3<f64>,
    obj: &[Point3<f64>],
) -> Option<nalgebra::DMatrix<f64>> {
    let mut j = nalgebra::DMatrix::zeros(2 * obj.len(), 6);
    for (i, p) in obj.iter().enumerate() {
        let pc = pose * p;
        // d pixel / d point (numerical, includes distortion).
        let mut dpix = nalgebra::Matrix2x3::zeros();
        for k in 0..3 {
            let mut plus = pc;
            let mut minus = pc;
            plus[k] += PROJECTION_STEP_M;
            minus[k] -= PROJECTION_STEP_M;
            let (a, b) = (camera.project(&plus)?, camera.project(&minus)?);
            dpix[(0, k)] = (a.x - b.x) / (2.0 * PROJECTION_STEP_M);
            dpix[(1, k)] = (a.y - b.y) / (2.0 * PROJECTION_STEP_M);
        }
        // d point / d(δt, δω) = [I, −[R·p]×] (the rotation acts before the translation).
        let skew = (pose.rotation * p.coords).cross_matrix();
        let dt = dpix;
        let dw = -(dpix * skew);
        for c in 0..3 {
            j[(2 * i, c)] = dt[(0, c)];
            j[(2 * i + 1, c)] = dt[(1, c)];
            j[(2 * i, 3 + c)] = dw[(0, c)];
            j[(2 * i + 1, 3 + c)] = dw[(1, c)];
        }
    }
    Some(j)
}

/// Levenberg–Marquardt on the reprojection of `obj` (object frame) onto `img` (pixels).
pub fn refine_pose(
    camera: &CameraModel,
    obj: &[Point3<f64>],
    img: &[Point2<f64>],
    initial: &Isometry3<f64>,
) -> Option<RefinedPose> {
    if obj.len() != img.len() || obj.len() < 3 {
        return None;
    }
    let mut pose = *initial;
    let mut r = residuals(camera, &pose, obj, img)?;
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for it in 0..MAX_ITERATIONS {
        iterations = it + 1;
        let j = jacobian(camera, &pose, obj)?;
        let jtj: Matrix6<f64> = (j.transpose() * &j).fixed_view::<6, 6>(0, 0).into_owned();
        let rv = nalgebra::DVector::from_vec(r.clone());
        let jtr: Vector6<f64> = (j.transpose() * rv).fixed_rows::<6>(0).into_owned();
        let mut improved = false;
        let mut small = false;
        for _ in 0..10 {
            let mut a = jtj;
            for k in 0..6 {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-9);
            }
            let Some(delta) = a.cholesky().map(|c| c.solve(&(-jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = perturb(&pose, &delta);
            if let Some(rn) = residuals(camera, &candidate, obj, img) {
                let cn: f64 = rn.iter().map(|v| v * v).sum();
                if cn <= cost {
                    pose = candidate;
                    r = rn;
                    cost = cn;
                    lambda = (lambda * 0.3).max(1e-12);
                    improved = true;
                    small = delta.norm() < STEP_TOLERANCE;
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved || small {
            break;
        }
    }
    let j = jacobian(camera, &pose, obj)?;
    let jtj: Matrix6<f64> = (j.transpose() * &j).fixed_view::<6, 6>(0, 0).into_owned();
    let n = obj.len();
    let dof = (2 * n).saturating_sub(6).max(1) as f64;
    let sigma2 = (cost / dof).max(MIN_SIGMA_PX * MIN_SIGMA_PX);
    let covariance = jtj.try_inverse()? * sigma2;
    let residuals_px: Vec<f64> = r.chunks(2).map(|c| c[0].hypot(c[1])).collect();
    let rms_px = (cost / n as f64).sqrt();
    Some(RefinedPose {
        camera_from_object: pose,
        rms_px,
        residuals_px,
        covariance,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points() -> Vec<Point3<f64>> {
        crate::pattern::PatternSpec::default().centres()
    }

    #[test]
    fn kabsch_and_refinement_recover_a_pose() {
        let truth = Isometry3::from_parts(
            Translation3::new(0.05, -0.03, 0.6),
            UnitQuaternion::from_euler_angles(0.4, -0.3, 1.1),
        );
        let obj = points();
        let cam_pts: Vec<Point3<f64>> = obj.iter().map(|p| truth * p).collect();
        let k = kabsch(&obj, &cam_pts);
        assert!(k.is_some_and(|k| difference(&k, &truth).norm() < 1e-9));
        let mut camera = CameraModel::manus_default();
        camera.dist = [-0.1, 0.02, 0.001, 0.0, 0.0];
        let img: Vec<Point2<f64>> = cam_pts.iter().filter_map(|p| camera.project(p)).collect();
        let start = perturb(&truth, &Vector6::new(0.01, -0.01, 0.03, 0.05, 0.02, -0.04));
        let r = refine_pose(&camera, &obj, &img, &start);
        assert!(
            r.as_ref()
                .is_some_and(|r| difference(&r.camera_from_object, &truth).norm() < 1e-8),
            "{r:?}"
        );
        assert!(r.is_some_and(|r| r.rms_px < 1e-6));
    }

    #[test]
    fn perturb_and_difference_are_inverse() {
        let a = Isometry3::from_parts(
            Translation3::new(0.1, 0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        let d = Vector6::new(0.01, 0.02, -0.03, 0.1, -0.2, 0.05);
        assert!((difference(&perturb(&a, &d), &a) - d).norm() < 1e-12);
    }
}
