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
        .map(|m| Ok((k.tool_position(&m.q)? - m.position).norm()))
        .collect()
}

/// Error statistics of a model on a dataset.
pub fn evaluate(k: &Kinematics, data: &Dataset) -> Result<ErrorStats, CalibError> {
    Ok(ErrorStats::from_distances_m(&distances_m(k, data)?))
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
    }
}
