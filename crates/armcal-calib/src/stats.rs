//! Error statistics of a model on a dataset.

use armcal_kinematics::{Dataset, Kinematics};
use serde::{Deserialize, Serialize};

use crate::error::CalibError;

/// Statistics of the Euclidean distance between model and measurement, millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Mean distance.
    pub mean_mm: f64,
    /// Standard deviation of the distance.
    pub std_mm: f64,
    /// Root mean square distance.
    pub rms_mm: f64,
    /// Median distance.
    pub median_mm: f64,
    /// 95th percentile.
    pub p95_mm: f64,
    /// Largest distance.
    pub max_mm: f64,
    /// Number of measurements.
    pub n: usize,
    /// Orientation errors, when every measurement has a measured orientation.
    #[serde(default)]
    pub rotation: Option<RotationStats>,
}

/// Statistics of the angle between the model's and the measured tool orientation, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RotationStats {
    /// Mean angle.
    pub mean_deg: f64,
    /// 95th percentile.
    pub p95_deg: f64,
    /// Largest angle.
    pub max_deg: f64,
}

impl RotationStats {
    /// Statistics of a list of angles in radians (`None` when empty).
    pub fn from_angles_rad(a: &[f64]) -> Option<RotationStats> {
        if a.is_empty() {
            return None;
        }
        let mut deg: Vec<f64> = a.iter().map(|v| v.to_degrees()).collect();
        deg.sort_by(f64::total_cmp);
        Some(RotationStats {
            mean_deg: deg.iter().sum::<f64>() / deg.len() as f64,
            p95_deg: percentile_sorted(&deg, 0.95),
            max_deg: deg[deg.len() - 1],
        })
    }
}

impl ErrorStats {
    /// Statistics of a list of distances in metres.
    pub fn from_distances_m(d: &[f64]) -> ErrorStats {
        let n = d.len();
        if n == 0 {
            return ErrorStats {
                mean_mm: 0.0,
                std_mm: 0.0,
                rms_mm: 0.0,
                median_mm: 0.0,
                p95_mm: 0.0,
                max_mm: 0.0,
                n,
                rotation: None,
            };
        }
        let mut mm: Vec<f64> = d.iter().map(|v| v * 1000.0).collect();
        mm.sort_by(f64::total_cmp);
        let nf = n as f64;
        let mean = mm.iter().sum::<f64>() / nf;
        let var = mm.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (nf - 1.0).max(1.0);
        let rms = (mm.iter().map(|v| v * v).sum::<f64>() / nf).sqrt();
        ErrorStats {
            mean_mm: mean,
            std_mm: var.sqrt(),
            rms_mm: rms,
            median_mm: percentile_sorted(&mm, 0.5),
            p95_mm: percentile_sorted(&mm, 0.95),
            max_mm: mm[n - 1],
            n,
            rotation: None,
        }
    }
}

/// Linear-interpolated percentile of sorted values.
pub fn percentile_sorted(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let pos = p.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let t = pos - lo as f64;
    sorted[lo] * (1.0 - t) + sorted[hi] * t
}

/// Distances (metres) between the model's tool point and each measured position.
pub fn distances_m(k: &Kinematics, data: &Dataset) -> Result<Vec<f64>, CalibError> {
    data.measurements
        .iter()
        .map(|m| Ok((k.tool_position_of(&m.q, m.dirs(), m.tool)? - m.position).norm()))
        .collect()
}

/// Angles (radians) between the model's tool orientation and each measured one, when every measurement
/// of the main tool has an orientation (else `None`; a branch's tool orientation is not used).
pub fn angles_rad(k: &Kinematics, data: &Dataset) -> Result<Option<Vec<f64>>, CalibError> {
    if data.is_empty()
        || data
            .measurements
            .iter()
            .any(|m| m.orientation.is_none() || m.tool != 0)
    {
        return Ok(None);
    }
    data.measurements
        .iter()
        .map(|m| {
            let model = k.tool_pose_at(&m.q, m.dirs())?.rotation;
            Ok(m.orientation.map_or(0.0, |o| model.angle_to(&o)))
        })
        .collect::<Result<Vec<f64>, CalibError>>()
        .map(Some)
}

/// Error statistics of a model on a dataset: positions, and orientations when every measurement has one.
pub fn evaluate(k: &Kinematics, data: &Dataset) -> Result<ErrorStats, CalibError> {
    let mut s = ErrorStats::from_distances_m(&distances_m(k, data)?);
    s.rotation = angles_rad(k, data)?.and_then(|a| RotationStats::from_angles_rad(&a));
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_known_values() {
        let s = ErrorStats::from_distances_m(&[0.001, 0.002, 0.003, 0.004]);
        assert!((s.mean_mm - 2.5).abs() < 1e-12);
        assert!((s.median_mm - 2.5).abs() < 1e-12);
        assert!((s.max_mm - 4.0).abs() < 1e-12);
        assert_eq!(s.n, 4);
        assert!(s.rotation.is_none());
        let r =
            RotationStats::from_angles_rad(&[0.0, 1f64.to_radians(), 3f64.to_radians()]).unwrap();
        assert!((r.mean_deg - 4.0 / 3.0).abs() < 1e-12);
        assert!((r.max_deg - 3.0).abs() < 1e-12);
        assert!(RotationStats::from_angles_rad(&[]).is_none());
    }

    #[test]
    fn orientation_errors_are_the_angles_to_the_measured_orientations() -> Result<(), CalibError> {
        let model = armcal_kinematics::builtin("manus")?;
        let k = Kinematics::new(&model)?;
        let tilt = nalgebra::UnitQuaternion::from_euler_angles(2f64.to_radians(), 0.0, 0.0);
        let mut data = Dataset::default();
        for i in 0..5 {
            let q = vec![0.1 * i as f64, 0.2, -0.3, 0.4, 0.1];
            let pose = k.tool_pose(&q)?;
            let mut m = armcal_kinematics::Measurement::position(
                q,
                nalgebra::Point3::from(pose.translation.vector),
            );
            m.orientation = Some(pose.rotation * tilt);
            data.measurements.push(m);
        }
        let rot = evaluate(&k, &data)?
            .rotation
            .ok_or(CalibError::NoMeasurements {
                set: "orientations".into(),
            })?;
        assert!((rot.mean_deg - 2.0).abs() < 1e-9 && (rot.max_deg - 2.0).abs() < 1e-9);
        data.measurements[0].orientation = None;
        assert!(evaluate(&k, &data)?.rotation.is_none());
        Ok(())
    }
}
