//! Joint limits: range and top speed per joint.

use serde::{Deserialize, Serialize};

use crate::HwError;

/// The allowed range and top speed of one joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointLimit {
    /// Lowest joint value (rad).
    pub min_rad: f64,
    /// Highest joint value (rad).
    pub max_rad: f64,
    /// Top joint speed (rad/s).
    pub max_speed_rad_s: f64,
}

/// Limits for every joint of an arm, validated on construction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<JointLimit>", into = "Vec<JointLimit>")]
pub struct JointLimits {
    joints: Vec<JointLimit>,
}

impl JointLimits {
    /// Limits from one entry per joint; refuses `min >= max`, non-finite values and non-positive speeds.
    pub fn new(joints: Vec<JointLimit>) -> Result<Self, HwError> {
        for (j, l) in joints.iter().enumerate() {
            if !(l.min_rad.is_finite() && l.max_rad.is_finite() && l.min_rad < l.max_rad) {
                return Err(HwError::InvalidConfig {
                    reason: format!(
                        "q{}: range [{}, {}] rad is empty or not finite",
                        j + 1,
                        l.min_rad,
                        l.max_rad
                    ),
                });
            }
            if !(l.max_speed_rad_s.is_finite() && l.max_speed_rad_s > 0.0) {
                return Err(HwError::InvalidConfig {
                    reason: format!(
                        "q{}: max speed {} rad/s must be positive",
                        j + 1,
                        l.max_speed_rad_s
                    ),
                });
            }
        }
        Ok(Self { joints })
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether there are no joints.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// The limit of each joint.
    pub fn joints(&self) -> &[JointLimit] {
        &self.joints
    }

    /// These limits narrowed to `ranges` (one `(lowest, highest)` per joint, e.g. what an arm's servos
    /// allow: [`crate::Arm::joint_ranges`]); refuses ranges that do not overlap the limits.
    pub fn intersect(&self, ranges: &[(f64, f64)]) -> Result<Self, HwError> {
        if ranges.len() != self.joints.len() {
            return Err(HwError::WrongJointCount {
                expected: self.joints.len(),
                got: ranges.len(),
            });
        }
        let joints = self
            .joints
            .iter()
            .zip(ranges)
            .enumerate()
            .map(|(j, (l, &(lo, hi)))| {
                let (min_rad, max_rad) = (l.min_rad.max(lo), l.max_rad.min(hi));
                if min_rad.partial_cmp(&max_rad) != Some(std::cmp::Ordering::Less) {
                    return Err(HwError::InvalidConfig {
                        reason: format!(
                            "q{}: the limits [{}, {}] rad and the range the arm allows [{lo}, {hi}] rad do not overlap",
                            j + 1,
                            l.min_rad,
                            l.max_rad
                        ),
                    });
                }
                Ok(JointLimit {
                    min_rad,
                    max_rad,
                    ..*l
                })
            })
            .collect::<Result<Vec<_>, HwError>>()?;
        Self::new(joints)
    }

    /// Check `q` against the limits shrunk by `margin_rad` on both sides.
    pub fn check(&self, q: &[f64], margin_rad: f64) -> Result<(), HwError> {
        if q.len() != self.joints.len() {
            return Err(HwError::WrongJointCount {
                expected: self.joints.len(),
                got: q.len(),
            });
        }
        for (joint, (&v, l)) in q.iter().zip(&self.joints).enumerate() {
            if !v.is_finite() {
                return Err(HwError::NotFinite { joint });
            }
            let (min_rad, max_rad) = (l.min_rad + margin_rad, l.max_rad - margin_rad);
            if !(v >= min_rad && v <= max_rad) {
                return Err(HwError::OutsideLimits {
                    joint,
                    value_rad: v,
                    min_rad,
                    max_rad,
                });
            }
        }
        Ok(())
    }
}

impl TryFrom<Vec<JointLimit>> for JointLimits {
    type Error = HwError;
    fn try_from(joints: Vec<JointLimit>) -> Result<Self, HwError> {
        Self::new(joints)
    }
}

impl From<JointLimits> for Vec<JointLimit> {
    fn from(l: JointLimits) -> Self {
        l.joints
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn lim(min_rad: f64, max_rad: f64) -> JointLimit {
        JointLimit {
            min_rad,
            max_rad,
            max_speed_rad_s: 1.0,
        }
    }

    #[test]
    fn refuses_empty_range_and_bad_speed() {
        assert!(JointLimits::new(vec![lim(1.0, 1.0)]).is_err());
        assert!(JointLimits::new(vec![lim(f64::NAN, 1.0)]).is_err());
        assert!(
            JointLimits::new(vec![JointLimit {
                min_rad: 0.0,
                max_rad: 1.0,
                max_speed_rad_s: 0.0
            }])
            .is_err()
        );
        assert!(JointLimits::new(vec![lim(-1.0, 1.0)]).is_ok());
    }

    #[test]
    fn check_applies_margin_and_refuses_nan() {
        let l = JointLimits::new(vec![lim(-1.0, 1.0), lim(0.0, 2.0)]).unwrap();
        assert!(l.check(&[0.95, 1.0], 0.0).is_ok());
        assert!(matches!(
            l.check(&[0.95, 1.0], 0.1),
            Err(HwError::OutsideLimits { joint: 0, .. })
        ));
        assert!(matches!(
            l.check(&[0.0, f64::NAN], 0.0),
            Err(HwError::NotFinite { joint: 1 })
        ));
        assert!(matches!(
            l.check(&[0.0], 0.0),
            Err(HwError::WrongJointCount {
                expected: 2,
                got: 1
            })
        ));
    }
}
