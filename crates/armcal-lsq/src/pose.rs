//! The one SE(3) increment of armcal's pose problems: `(δt, δω)` with `t ← t + δt` and
//! `R ← exp(δω)·R`, both in the frame the pose maps into (e.g. the camera frame for
//! `camera_from_object`). Used as the step of PnP, the pattern pose and every view of a camera
//! calibration, and as the coordinates of their covariances.

use nalgebra::{Isometry3, Matrix3x6, Translation3, UnitQuaternion, Vector3, Vector6};

/// `pose ⊞ δ`: `t ← t + δt`, `R ← exp(δω)·R`.
pub fn perturb(pose: &Isometry3<f64>, delta: &Vector6<f64>) -> Isometry3<f64> {
    let dt = Vector3::new(delta[0], delta[1], delta[2]);
    let dw = Vector3::new(delta[3], delta[4], delta[5]);
    let rot = UnitQuaternion::from_scaled_axis(dw) * pose.rotation;
    Isometry3::from_parts(Translation3::from(pose.translation.vector + dt), rot)
}

/// [`perturb`] with the increment in a slice of at least six values (a solver step); zeros beyond.
pub fn perturb_slice(pose: &Isometry3<f64>, delta: &[f64]) -> Isometry3<f64> {
    let d = |i: usize| delta.get(i).copied().unwrap_or(0.0);
    perturb(pose, &Vector6::new(d(0), d(1), d(2), d(3), d(4), d(5)))
}

/// The increment that takes `from` to `to` (the inverse of [`perturb`]: `perturb(from, difference(to, from)) = to`).
pub fn difference(to: &Isometry3<f64>, from: &Isometry3<f64>) -> Vector6<f64> {
    let dt = to.translation.vector - from.translation.vector;
    let dw = (to.rotation * from.rotation.inverse()).scaled_axis();
    Vector6::new(dt.x, dt.y, dt.z, dw.x, dw.y, dw.z)
}

/// `∂(pose·p)/∂δ = [I, −[R·p]×]` at δ = 0, given `rotated = R·p`.
pub fn point_jacobian(rotated: &Vector3<f64>) -> Matrix3x6<f64> {
    let mut j = Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).fill_with_identity();
    j.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-rotated.cross_matrix()));
    j
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn pose() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.1, 0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        )
    }

    #[test]
    fn perturb_and_difference_are_inverse() {
        let a = pose();
        let d = Vector6::new(0.01, 0.02, -0.03, 0.1, -0.2, 0.05);
        assert!((difference(&perturb(&a, &d), &a) - d).norm() < 1e-12);
        assert!(
            (perturb_slice(&a, d.as_slice()).to_homogeneous() - perturb(&a, &d).to_homogeneous())
                .norm()
                < 1e-15
        );
    }

    #[test]
    fn point_jacobian_matches_central_differences() {
        let a = pose();
        let p = Point3::new(0.05, -0.02, 0.07);
        let j = point_jacobian(&(a.rotation * p.coords));
        let h = 1e-7;
        for c in 0..6 {
            let mut d = Vector6::zeros();
            d[c] = h;
            let plus = perturb(&a, &d) * p;
            let minus = perturb(&a, &(-d)) * p;
            let numeric = (plus - minus) / (2.0 * h);
            assert!((numeric - j.column(c)).norm() < 1e-8, "column {c}");
        }
    }
}
