//! How the vision result types write their nalgebra fields (serde `with` modules), so the JSON of
//! a frame reads without nalgebra's layout in mind:
//! - a pose (`Isometry3`) is `{"translation_m": [x, y, z], "quaternion_wxyz": [w, x, y, z]}`;
//! - a covariance (`Matrix6`, `Matrix3`) is its rows, `[[…], …]` (units of the field's doc);
//! - a pixel (`Point2`) is `[x, y]`, a point (`Point3`) `[x, y, z]` in metres.

use nalgebra::{Isometry3, Point2, Point3, Quaternion, SMatrix, Translation3, UnitQuaternion};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

#[derive(Serialize, Deserialize)]
struct PoseFields {
    translation_m: [f64; 3],
    quaternion_wxyz: [f64; 4],
}

/// `Isometry3<f64>` as translation (m) and unit quaternion (w, x, y, z).
pub mod pose {
    use super::*;

    /// Writes a pose.
    pub fn serialize<S: Serializer>(p: &Isometry3<f64>, s: S) -> Result<S::Ok, S::Error> {
        let t = p.translation.vector;
        let q = p.rotation.quaternion();
        PoseFields {
            translation_m: [t.x, t.y, t.z],
            quaternion_wxyz: [q.w, q.i, q.j, q.k],
        }
        .serialize(s)
    }

    /// Reads a pose (the quaternion is normalised).
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Isometry3<f64>, D::Error> {
        let f = PoseFields::deserialize(d)?;
        let [w, x, y, z] = f.quaternion_wxyz;
        let [tx, ty, tz] = f.translation_m;
        Ok(Isometry3::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        ))
    }
}

/// A square matrix (`Matrix3<f64>`, `Matrix6<f64>`) as its rows.
pub mod matrix {
    use super::*;

    /// Writes the rows.
    pub fn serialize<S: Serializer, const N: usize>(
        m: &SMatrix<f64, N, N>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        let rows: Vec<Vec<f64>> = (0..N)
            .map(|i| (0..N).map(|j| m[(i, j)]).collect())
            .collect();
        rows.serialize(s)
    }

    /// Reads the rows (exactly `N` of `N` numbers).
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<SMatrix<f64, N, N>, D::Error> {
        let rows = Vec::<Vec<f64>>::deserialize(d)?;
        if rows.len() != N || rows.iter().any(|r| r.len() != N) {
            return Err(serde::de::Error::custom(format!(
                "expected {N} rows of {N} numbers"
            )));
        }
        Ok(SMatrix::from_fn(|i, j| rows[i][j]))
    }
}

/// `Point2<f64>` as `[x, y]`.
pub mod point2 {
    use super::*;

    /// Writes `[x, y]`.
    pub fn serialize<S: Serializer>(p: &Point2<f64>, s: S) -> Result<S::Ok, S::Error> {
        [p.x, p.y].serialize(s)
    }

    /// Reads `[x, y]`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Point2<f64>, D::Error> {
        let [x, y] = <[f64; 2]>::deserialize(d)?;
        Ok(Point2::new(x, y))
    }
}

/// `Point3<f64>` as `[x, y, z]`.
pub mod point3 {
    use super::*;

    /// Writes `[x, y, z]`.
    pub fn serialize<S: Serializer>(p: &Point3<f64>, s: S) -> Result<S::Ok, S::Error> {
        [p.x, p.y, p.z].serialize(s)
    }

    /// Reads `[x, y, z]`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Point3<f64>, D::Error> {
        let [x, y, z] = <[f64; 3]>::deserialize(d)?;
        Ok(Point3::new(x, y, z))
    }
}

/// `Option<Point2<f64>>` as `[x, y]` or `null`.
pub mod opt_point2 {
    use super::*;

    /// Writes `[x, y]` or `null`.
    pub fn serialize<S: Serializer>(p: &Option<Point2<f64>>, s: S) -> Result<S::Ok, S::Error> {
        p.map(|p| [p.x, p.y]).serialize(s)
    }

    /// Reads `[x, y]` or `null`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Point2<f64>>, D::Error> {
        Ok(Option::<[f64; 2]>::deserialize(d)?.map(|[x, y]| Point2::new(x, y)))
    }
}
