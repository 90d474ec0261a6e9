//! The rigid transform that best maps one point set onto another (Kabsch / absolute orientation).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// `to_from_from`: the proper rigid transform `T` minimising `Σ‖T·from_i − to_i‖²` (SVD of the
/// cross-covariance, with the reflection removed). `None` if the sets differ in length, are empty, or
/// the SVD fails; for fewer than three points or collinear ones the rotation about the degenerate axis
/// is arbitrary.
pub fn kabsch(from: &[Point3<f64>], to: &[Point3<f64>]) -> Option<Isometry3<f64>> {
    if from.len() != to.len() || from.is_empty() {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_rigid_transform_and_never_reflects() {
        let truth = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.4, -0.3, 1.1),
        );
        let from = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.02),
            Point3::new(0.0, 0.08, -0.01),
            Point3::new(0.03, 0.02, 0.09),
        ];
        let to: Vec<Point3<f64>> = from.iter().map(|p| truth * p).collect();
        let fit = kabsch(&from, &to);
        assert!(fit.is_some_and(|f| {
            (f.translation.vector - truth.translation.vector).norm() < 1e-12
                && f.rotation.angle_to(&truth.rotation) < 1e-12
        }));
        // A mirrored target is matched by a proper rotation, not a reflection.
        let mirrored: Vec<Point3<f64>> = to.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
        let fit = kabsch(&from, &mirrored);
        assert!(fit.is_some_and(|f| f.rotation.to_rotation_matrix().matrix().determinant() > 0.0));
        assert!(kabsch(&from, &to[..3]).is_none());
        assert!(kabsch(&[], &[]).is_none());
    }
}
