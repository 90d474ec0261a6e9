//! The bench file's units: SI inside, the file's unit in the key (used as serde `with` modules).

use std::time::Duration;

use serde::{Deserialize, Deserializer, Serializer};

/// Metres inside, millimetres in the file.
pub mod mm {
    use super::*;

    /// Writes millimetres.
    pub fn serialize<S: Serializer>(m: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(m * 1000.0)
    }

    /// Reads millimetres.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(f64::deserialize(d)? / 1000.0)
    }
}

/// A pair of lengths: metres inside, millimetres in the file.
pub mod mm_pair {
    use super::*;

    /// Writes millimetres.
    pub fn serialize<S: Serializer>(m: &(f64, f64), s: S) -> Result<S::Ok, S::Error> {
        serde::Serialize::serialize(&[m.0 * 1000.0, m.1 * 1000.0], s)
    }

    /// Reads millimetres.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<(f64, f64), D::Error> {
        let [a, b] = <[f64; 2]>::deserialize(d)?;
        Ok((a / 1000.0, b / 1000.0))
    }
}

/// Radians inside, degrees in the file.
pub mod deg {
    use super::*;

    /// Writes degrees.
    pub fn serialize<S: Serializer>(rad: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(rad.to_degrees())
    }

    /// Reads degrees.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(f64::deserialize(d)?.to_radians())
    }
}

/// A duration inside, seconds in the file.
pub mod secs {
    use super::*;

    /// Writes seconds.
    pub fn serialize<S: Serializer>(t: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(t.as_secs_f64())
    }

    /// Reads seconds (not negative).
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        Duration::try_from_secs_f64(f64::deserialize(d)?).map_err(serde::de::Error::custom)
    }
}

/// An angle step inside, steps per turn in the file (an encoder's counts per turn).
pub mod per_turn {
    use super::*;

    /// Writes the steps per turn.
    pub fn serialize<S: Serializer>(step_rad: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(std::f64::consts::TAU / step_rad)
    }

    /// Reads the steps per turn (positive).
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        let n = f64::deserialize(d)?;
        if !(n > 0.0 && n.is_finite()) {
            return Err(serde::de::Error::custom(format!(
                "{n} steps per turn: must be positive"
            )));
        }
        Ok(std::f64::consts::TAU / n)
    }
}

/// An optional list of angles: radians inside, degrees in the file.
pub mod opt_deg_vec {
    use super::*;

    /// Writes degrees.
    pub fn serialize<S: Serializer>(rad: &Option<Vec<f64>>, s: S) -> Result<S::Ok, S::Error> {
        let deg = rad
            .as_ref()
            .map(|v| v.iter().map(|r| r.to_degrees()).collect::<Vec<_>>());
        serde::Serialize::serialize(&deg, s)
    }

    /// Reads degrees.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<f64>>, D::Error> {
        Ok(Option::<Vec<f64>>::deserialize(d)?.map(|v| v.iter().map(|d| d.to_radians()).collect()))
    }
}
