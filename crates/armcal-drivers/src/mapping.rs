//! Servo ticks ↔ joint radians, per joint, serialisable with the robot model.
//!
//! [`TickScale`] is the one place armcal turns servo ticks into joint values and back:
//! [`JointMap`] (rig files, [`crate::ServoArm`]), the OpenServo tables and the Manus and LeRobot
//! exports ([`crate::export`]) all go through it.

use serde::{Deserialize, Serialize};

use crate::DriverError;

/// The linear map of one servo: `q = (ticks − zero_ticks) · rad_per_tick` (a negative scale for a
/// servo turning against the joint), and what a calibration does to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickScale {
    /// Ticks at joint zero (fractional after a calibration).
    pub zero_ticks: f64,
    /// Joint value per tick (rad, or m for a prismatic joint), signed.
    pub rad_per_tick: f64,
}

impl TickScale {
    /// The joint value at `ticks`.
    pub fn rad_from_ticks(&self, ticks: f64) -> f64 {
        (ticks - self.zero_ticks) * self.rad_per_tick
    }

    /// The (fractional) ticks at joint value `q_rad`.
    pub fn ticks_from_rad(&self, q_rad: f64) -> f64 {
        self.zero_ticks + q_rad / self.rad_per_tick
    }

    /// How far the zero moves, in ticks, for a joint of gain `row_gain` (`θ = θ₀ + row_gain·q`) driven
    /// by this scale to turn `offset_rad` further at every tick.
    pub fn zero_shift_ticks(&self, offset_rad: f64, row_gain: f64) -> f64 {
        -offset_rad / (row_gain * self.rad_per_tick)
    }

    /// The angle a joint of gain `row_gain` turns over `ticks` ticks of this scale.
    pub fn row_angle_of_ticks(&self, ticks: f64, row_gain: f64) -> f64 {
        ticks * row_gain * self.rad_per_tick
    }

    /// The scale after a calibration found `θ_true = gain·q + offset_rad` (`q` this scale's value), for
    /// a joint of gain `row_gain`: the new scale's `q'` gives `row_gain·q' = gain·q + offset_rad` at
    /// every tick.
    pub fn corrected(&self, offset_rad: f64, gain: f64, row_gain: f64) -> Self {
        let rad_per_tick = self.rad_per_tick * gain / row_gain;
        let scaled = Self {
            rad_per_tick,
            ..*self
        };
        Self {
            zero_ticks: self.zero_ticks + scaled.zero_shift_ticks(offset_rad, row_gain),
            rad_per_tick,
        }
    }

    /// `(offset_rad, gain)` with `self.rad_from_ticks(t) = gain·reference.rad_from_ticks(t) + offset_rad`
    /// at every tick: the inverse of [`Self::corrected`] (with a row gain of 1).
    pub fn relative_to(&self, reference: &Self) -> (f64, f64) {
        (
            self.rad_per_tick * (reference.zero_ticks - self.zero_ticks),
            self.rad_per_tick / reference.rad_per_tick,
        )
    }
}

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
    /// The map of `scale`, commands limited to `min_ticks..=max_ticks`.
    pub fn from_scale(
        scale: TickScale,
        min_ticks: i32,
        max_ticks: i32,
    ) -> Result<Self, DriverError> {
        let f = scale.rad_per_tick;
        if !(f.is_finite() && f != 0.0) {
            return Err(DriverError::Mapping {
                reason: format!("scale {f} rad/tick invalid"),
            });
        }
        let m = Self {
            zero_ticks: scale.zero_ticks,
            direction: if f > 0.0 {
                Direction::Forward
            } else {
                Direction::Reverse
            },
            ticks_per_rad: 1.0 / f.abs(),
            min_ticks,
            max_ticks,
        };
        m.validate()?;
        Ok(m)
    }

    /// The map's scale.
    pub fn scale(&self) -> TickScale {
        TickScale {
            zero_ticks: self.zero_ticks,
            rad_per_tick: self.direction.sign() / self.ticks_per_rad,
        }
    }

    /// The joint range the tick range allows, `(lowest, highest)` in radians.
    pub fn range_rad(&self) -> (f64, f64) {
        let s = self.scale();
        let (a, b) = (
            s.rad_from_ticks(f64::from(self.min_ticks)),
            s.rad_from_ticks(f64::from(self.max_ticks)),
        );
        (a.min(b), a.max(b))
    }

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
        self.scale().rad_from_ticks(f64::from(ticks))
    }

    /// Ticks to command for joint value `q_rad` (rounded), refusing anything outside the tick range.
    pub fn ticks_from_rad(&self, joint: usize, q_rad: f64) -> Result<i32, DriverError> {
        let ticks = self.scale().ticks_from_rad(q_rad).round();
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
        Self::from_scale(
            self.scale().corrected(offset_rad, gain, 1.0),
            self.min_ticks,
            self.max_ticks,
        )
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
                reason: format!("q{}: {e}", i + 1),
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
