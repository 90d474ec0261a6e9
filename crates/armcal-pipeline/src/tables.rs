//! Text tables in the seed's layout (Table 1: mean ± std distance in mm).

use armcal_calib::ErrorStats;
use serde::{Deserialize, Serialize};

use crate::calibrate::CalibrationReport;

/// One row of Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table1Row {
    /// Label (arm number, method).
    pub label: String,
    /// Uncalibrated train.
    pub train_before: ErrorStats,
    /// Uncalibrated test.
    pub test_before: Option<ErrorStats>,
    /// Calibrated train.
    pub train_after: ErrorStats,
    /// Calibrated test.
    pub test_after: Option<ErrorStats>,
    /// Noise floor (true model on the test set).
    pub floor: Option<ErrorStats>,
    /// Calibrated model against the noise-free truth.
    pub vs_truth: Option<ErrorStats>,
}

impl Table1Row {
    /// The row of a calibration report, labelled `label`.
    pub fn from_report(label: impl Into<String>, r: &CalibrationReport) -> Self {
        Self {
            label: label.into(),
            train_before: r.train.before,
            test_before: r.test.map(|t| t.before),
            train_after: r.train.after,
            test_after: r.test.map(|t| t.after),
            floor: r.noise_floor,
            vs_truth: r.vs_truth,
        }
    }
}

fn cell(s: Option<&ErrorStats>) -> String {
    match s {
        Some(s) => format!("{:6.2} ± {:5.2}", s.mean_mm, s.std_mm),
        None => format!("{:>15}", "–"),
    }
}

/// The calibrated orientation error of a row (test set, else training), when measured.
fn rotation_cell(r: &Table1Row) -> String {
    let rot = r
        .test_after
        .as_ref()
        .and_then(|t| t.rotation)
        .or(r.train_after.rotation);
    match rot {
        Some(x) => format!("{:5.2} / {:5.2} / {:5.2}", x.mean_deg, x.p95_deg, x.max_deg),
        None => format!("{:>21}", "–"),
    }
}

/// Formats Table 1 (mean ± std, mm); the floor and truth columns appear when any row has them, and the
/// calibrated orientation error (mean / p95 / max, degrees) when any row has measured orientations.
pub fn table1(rows: &[Table1Row]) -> String {
    let extra = rows.iter().any(|r| r.floor.is_some());
    let mut s = String::new();
    s.push_str(&format!(
        "{:<14} {:>15} {:>15} {:>15} {:>15}",
        "arm", "uncal. train", "uncal. test", "calib. train", "calib. test"
    ));
    if extra {
        s.push_str(&format!(" {:>15} {:>15}", "noise floor", "vs truth"));
    }
    let rotation = rows.iter().any(|r| {
        r.train_after.rotation.is_some() || r.test_after.is_some_and(|t| t.rotation.is_some())
    });
    if rotation {
        s.push_str(&format!(" {:>21}", "calib. rot. deg m/p95/max"));
    }
    s.push('\n');
    for r in rows {
        s.push_str(&format!(
            "{:<14} {} {} {} {}",
            r.label,
            cell(Some(&r.train_before)),
            cell(r.test_before.as_ref()),
            cell(Some(&r.train_after)),
            cell(r.test_after.as_ref())
        ));
        if extra {
            s.push_str(&format!(
                " {} {}",
                cell(r.floor.as_ref()),
                cell(r.vs_truth.as_ref())
            ));
        }
        if rotation {
            s.push(' ');
            s.push_str(&rotation_cell(r));
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use armcal_calib::RotationStats;

    #[test]
    fn the_rotation_column_appears_only_with_measured_orientations() {
        let pos = ErrorStats::from_distances_m(&[0.001, 0.003]);
        let row = |rot: Option<RotationStats>| Table1Row {
            label: "1".into(),
            train_before: pos,
            test_before: Some(pos),
            train_after: ErrorStats {
                rotation: rot,
                ..pos
            },
            test_after: Some(ErrorStats {
                rotation: rot,
                ..pos
            }),
            floor: None,
            vs_truth: None,
        };
        assert!(!table1(&[row(None)]).contains("rot."));
        let t = table1(&[row(RotationStats::from_angles_rad(&[0.01, 0.02]))]);
        assert!(t.contains("calib. rot. deg"), "{t}");
        assert!(t.contains(" 0.86 /  1.12 /  1.15"), "{t}");
    }
}
