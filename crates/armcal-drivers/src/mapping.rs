//! Servo ticks ↔ joint radians, per joint, serialisable with the robot model.

use serde::{Deserialize, Serialize};

use crate::DriverError;

/// Whether joint angle grows with the servo's ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Angle grows with ticks.
    Forward,
    /// Angle shrinks as ticks grow.
    Reverse,
}

impl Direction {
    /// +1 or −1.
    pub fn sign(self) -> f64 {
        match self {
            Self::Forward => 1.0,
            Self::Reverse => -1.0,
        }
    }
}

/// One joint: `q = sign · (ticks − zero_ticks) / ticks_per_rad`, commands limited to `min_ticks..=max_ticks`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointMap {
    /// Ticks at joint zero (fractional after a calibration).
    pub zero_ticks: f64,
    /// Sense of rotation.
    pub direction: Direction,
    /// Ticks per radian (4096 / 2π ≈ 651.9 for an STS3215 or XM430).
    pub ticks_per_rad: f64,
    /// Lowest tick value ever commanded.
    pub min_ticks: i32,
    /// Highest tick value ever commanded.
    pub max_ticks: i32,
}

impl JointMap {
    /// Check the map.
    pub fn validate(&self) -> Result<(), DriverError> {
        if !(self.zero_ticks.is_finite()
            && self.ticks_per_rad.is_finite()
            && self.ticks_per_rad > 0.0)
        {
            return Err(DriverError::Mapping {
                reason: format!(
                    "zero {} / ticks per rad {} invalid",
                    self.zero_ticks, self.ticks_per_rad
                ),
            });
        }
        if self.min_ticks >= self.max_ticks {
            return Err(DriverError::Mapping {
                reason: format!(
                    "tick range [{}, {}] is empty",
                    self.min_ticks, self.max_ticks
                ),
            });
        }
        Ok(())
    }

    /// Joint value of a tick reading.
    pub fn rad_from_ticks(&self, ticks: i32) -> f64 {
        self.direction.sign() * (f64::from(ticks) - self.zero_ticks) / self.ticks_per_rad
    }

    /// Ticks to command for joint value `q_rad` (rounded), refusing anything outside the tick range.
    pub fn ticks_from_rad(&self, joint: usize, q_rad: f64) -> Result<i32, DriverError> {
        let ticks = (self.zero_ticks + self.direction.sign() * q_rad * self.ticks_per_rad).round();
        if !(ticks >= f64::from(self.min_ticks) && ticks <= f64::from(self.max_ticks)) {
            return Err(DriverError::TicksOutOfRange {
                joint,
                ticks,
                min_ticks: self.min_ticks,
                max_ticks: self.max_ticks,
            });
        }
        Ok(ticks as i32)
    }

    /// The map after a calibration found `θ_true = gain · q + offset_rad`, `q` this map's angle:
    /// the new map reads `θ_true` directly. The tick range is unchanged.
    pub fn corrected(&self, offset_rad: f64, gain: f64) -> Result<Self, DriverError> {
        if !(offset_rad.is_finite() && gain.is_finite() && gain > 0.0) {
            return Err(DriverError::Mapping {
                reason: format!("correction offset {offset_rad} rad, gain {gain} invalid"),
            });
        }
        let ticks_per_rad = self.ticks_per_rad / gain;
        let zero_ticks = self.zero_ticks - self.direction.sign() * offset_rad * ticks_per_rad;
        let m = Self {
            zero_ticks,
            ticks_per_rad,
            ..*self
        };
        m.validate()?;
        Ok(m)
    }
}

/// One servo of an arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ServoJoint {
    /// Bus id (I²C address for OpenServo).
    pub id: u8,
    /// Ticks ↔ radians.
    pub map: JointMap,
}

/// The servos of an arm, in joint order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmMapping {
    /// One entry per joint.
    pub joints: Vec<ServoJoint>,
}

impl ArmMapping {
    /// Check every map, and that ids are unique.
    pub fn validate(&self) -> Result<(), DriverError> {
        if self.joints.is_empty() {
            return Err(DriverError::Mapping {
                reason: "no joints".into(),
            });
        }
        for (i, j) in self.joints.iter().enumerate() {
            j.map.validate().map_err(|e| DriverError::Mapping {
                reason: format!("joint {i}: {e}"),
            })?;
            if self.joints[..i].iter().any(|k| k.id == j.id) {
                return Err(DriverError::Mapping {
                    reason: format!("servo id {} used twice", j.id),
                });
            }
        }
        Ok(())
    }

    /// The ids in joint order.
    pub fn ids(&self) -> Vec<u8> {
        self.joints.iter().map(|j| j.id).collect()
    }

    /// Apply calibrated per-joint offsets and gains (see [`JointMap::corrected`]).
    pub fn corrected(&self, offsets_rad: &[f64], gains: &[f64]) -> Result<Self, DriverError> {
        let n = self.joints.len();
        if offsets_rad.len() != n || gains.len() != n {
            return Err(DriverError::WrongJointCount {
                expected: n,
                got: offsets_rad.len().min(gains.len()),
            });
        }
        let joints = self
            .joints
            .iter()
            .zip(offsets_rad.iter().zip(gains))
            .map(|(j, (&o, &g))| {
                Ok(ServoJoint {
                    id: j.id,
                    map: j.map.corrected(o, g)?,
                })
            })
            .collect::<Result<Vec<_>, DriverError>>()?;
        Ok(Self { joints })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn map(direction: Direction) -> JointMap {
        JointMap {
            zero_ticks: 2048.0,
            direction,
            ticks_per_rad: 4096.0 / std::f64::consts::TAU,
            min_ticks: 500,
            max_ticks: 3500,
        }
    }

    #[test]
    fn refuses_ticks_outside_the_range() {
        let m = map(Direction::Forward);
        assert_eq!(m.ticks_from_rad(0, 0.0).unwrap(), 2048);
        assert!(matches!(
            m.ticks_from_rad(2, 3.0),
            Err(DriverError::TicksOutOfRange { joint: 2, .. })
        ));
        assert!(m.ticks_from_rad(0, f64::NAN).is_err());
        assert!(m.corrected(0.0, -1.0).is_err());
    }

    #[test]
    fn mapping_survives_toml() {
        let a = ArmMapping {
            joints: vec![ServoJoint {
                id: 1,
                map: map(Direction::Reverse),
            }],
        };
        let s = toml::to_string(&a).unwrap();
        assert!(s.contains("direction = \"reverse\""), "{s}");
        assert_eq!(toml::from_str::<ArmMapping>(&s).unwrap(), a);
    }

    proptest! {
        #[test]
        fn corrected_map_reads_the_true_angle(ticks in 500i32..3500, offset in -0.3..0.3f64, gain in 0.9..1.1f64, rev in any::<bool>()) {
            let m = map(if rev { Direction::Reverse } else { Direction::Forward });
            let c = m.corrected(offset, gain).unwrap();
            let want = gain * m.rad_from_ticks(ticks) + offset;
            prop_assert!((c.rad_from_ticks(ticks) - want).abs() < 1e-12);
        }

        #[test]
        fn ticks_round_trip_within_half_a_tick(q in -2.0..2.0f64, rev in any::<bool>()) {
            let m = map(if rev { Direction::Reverse } else { Direction::Forward });
            let t = m.ticks_from_rad(0, q).unwrap();
            prop_assert!((m.rad_from_ticks(t) - q).abs() <= 0.5 / m.ticks_per_rad + 1e-12);
        }
    }
}
