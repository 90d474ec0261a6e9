//! A [`BodyModel`] from a kinematic model: the origins of the chain's frames and the tool point.

use armcal_kinematics::{Kinematics, Model};
use nalgebra::Point3;

use crate::{BodyModel, HwError};

/// The body of a serial arm as its kinematic model places it: the origin of every frame after each
/// row and the tool point, in the model's world frame (the frame after the base is left out: it is fixed
/// to the base and usually rests on the table).
///
/// Use the nominal model: the safety margins of [`crate::SafetyConfig`] cover its error.
#[derive(Debug, Clone)]
pub struct KinematicsBody {
    kin: Kinematics,
}

impl KinematicsBody {
    /// Compiles `model`; fails if the model is invalid.
    pub fn new(model: &Model) -> Result<Self, HwError> {
        let kin = Kinematics::new(model).map_err(|e| HwError::BodyModel {
            reason: e.to_string(),
        })?;
        Ok(Self { kin })
    }

    /// The compiled model.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }
}

impl BodyModel for KinematicsBody {
    fn body_points(&self, q: &[f64]) -> Result<Vec<Point3<f64>>, HwError> {
        if q.len() != self.kin.n_joints() {
            return Err(HwError::WrongJointCount {
                expected: self.kin.n_joints(),
                got: q.len(),
            });
        }
        let frames = self.kin.frames(q).map_err(|e| HwError::BodyModel {
            reason: e.to_string(),
        })?;
        Ok(frames
            .iter()
            .skip(1)
            .map(|f| Point3::from(f.translation.vector))
            .collect())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn manus_body_points_end_at_the_tool() {
        let model = armcal_kinematics::builtin("manus").unwrap();
        let body = KinematicsBody::new(&model).unwrap();
        let q = [0.3, 1.2, -0.5, 0.2, 0.1];
        let pts = body.body_points(&q).unwrap();
        let tool = body.kinematics().tool_position(&q).unwrap();
        assert!((pts.last().unwrap() - tool).norm() < 1e-12);
        // The first point is the shoulder, 100 mm above the base whatever the joints.
        assert!((pts[0].z - 0.1).abs() < 1e-12);
        assert!(matches!(
            body.body_points(&[0.0; 3]),
            Err(HwError::WrongJointCount { .. })
        ));
    }
}
