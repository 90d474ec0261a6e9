//! Pattern pose from sphere centres: the core's Kabsch fit ([`armcal_lsq::kabsch`]) of the 3D
//! centres for a start, then PnP's refinement on the reprojection of the centres
//! ([`crate::pnp`], the least-squares core), with covariance.
//!
//! Perturbations are the core's pose increment ([`armcal_lsq::pose`]): `(δt [m], δω [rad])` in the
//! camera frame, `t ← t + δt`, `R ← exp(δω)·R` (the convention of [`crate::pnp`]'s covariance as well).

use nalgebra::{Isometry3, Point2, Point3};

use crate::CameraModel;
use crate::pnp::{MIN_POINTS_WITH_GUESS, refine};

pub use crate::pnp::PnpSolution as RefinedPose;

/// Reprojection noise assumed at least (pixels): the residual variance of 5 points is itself noisy.
pub const MIN_SIGMA_PX: f64 = 0.02;

/// Levenberg–Marquardt on the reprojection of `obj` (object frame) onto `img` (pixels), with the
/// covariance `max(σ², MIN_SIGMA_PX²)·(JᵀJ)⁻¹`; `None` if it cannot be computed.
pub fn refine_pose(
    camera: &CameraModel,
    obj: &[Point3<f64>],
    img: &[Point2<f64>],
    initial: &Isometry3<f64>,
) -> Option<RefinedPose> {
    if obj.len() != img.len() || obj.len() < MIN_POINTS_WITH_GUESS {
        return None;
    }
    let refined = refine(camera, obj, img, *initial).ok()?;
    let dof = (2 * obj.len()).saturating_sub(6).max(1) as f64;
    let sigma2 = (refined.cost / dof).max(MIN_SIGMA_PX * MIN_SIGMA_PX);
    let covariance = refined.covariance(sigma2)?;
    Some(refined.into_solution(covariance))
}

#[cfg(test)]
mod tests {
    use super::*;
    use armcal_lsq::pose::{difference, perturb};
    use nalgebra::{Translation3, UnitQuaternion, Vector6};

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
        let k = armcal_lsq::kabsch(&obj, &cam_pts);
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
}
