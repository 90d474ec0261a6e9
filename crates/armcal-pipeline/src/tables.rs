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

/// Formats Table 1 (mean ± std, mm); the floor and truth columns appear when any row has them.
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
        s.push('\n');
    }
    s
}
