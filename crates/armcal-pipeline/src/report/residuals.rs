//! Per-measurement residuals of the nominal and the calibrated model on one dataset (`residuals.json`),
//! for the report's Figure 5, the error histograms and the residual-against-joint plots.

use std::path::Path;

use armcal_kinematics::{Dataset, JointKind, Kinematics, Model};
use serde::{Deserialize, Serialize};

use crate::error::{PipelineError, io_err};

/// File name of the residuals next to `report.json`.
pub const RESIDUALS_FILE: &str = "residuals.json";

/// A joint as the residual plots need it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointInfo {
    /// Joint name (`q1`, `shoulder_pan`, …).
    pub name: String,
    /// Revolute (shown in degrees) or prismatic (shown in mm).
    pub revolute: bool,
}

/// Per-measurement errors of one dataset before and after calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Residuals {
    /// Which set (`test` or `train`).
    pub set: String,
    /// The joints, in chain order.
    pub joints: Vec<JointInfo>,
    /// Joint values per measurement, as in the dataset (radians or metres).
    pub q: Vec<Vec<f64>>,
    /// Distance between the nominal model and the measurement, mm.
    pub before_mm: Vec<f64>,
    /// Distance between the calibrated model and the measurement, mm.
    pub after_mm: Vec<f64>,
    /// Measured tool position, mm.
    pub position_mm: Vec<[f64; 3]>,
    /// Calibrated model − measurement, mm.
    pub after_vec_mm: Vec<[f64; 3]>,
}

impl Residuals {
    /// Number of measurements.
    pub fn len(&self) -> usize {
        self.before_mm.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.before_mm.is_empty()
    }
}

fn mm(v: nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x * 1000.0, v.y * 1000.0, v.z * 1000.0]
}

/// Residuals of `nominal` and `calibrated` on `data` (`set` names it in the report).
pub fn residuals_of(
    nominal: &Model,
    calibrated: &Model,
    data: &Dataset,
    set: &str,
) -> Result<Residuals, PipelineError> {
    let k_nom = Kinematics::new(nominal)?;
    let k_cal = Kinematics::new(calibrated)?;
    let joints = calibrated
        .joints()
        .map(|j| JointInfo {
            name: j.name.clone(),
            revolute: j.kind == JointKind::Revolute,
        })
        .collect();
    let n = data.len();
    let mut r = Residuals {
        set: set.to_string(),
        joints,
        q: Vec::with_capacity(n),
        before_mm: Vec::with_capacity(n),
        after_mm: Vec::with_capacity(n),
        position_mm: Vec::with_capacity(n),
        after_vec_mm: Vec::with_capacity(n),
    };
    for m in &data.measurements {
        let before = k_nom.tool_position_of(&m.q, m.dirs(), m.tool)? - m.position;
        let after = k_cal.tool_position_of(&m.q, m.dirs(), m.tool)? - m.position;
        r.q.push(m.q.clone());
        r.before_mm.push(before.norm() * 1000.0);
        r.after_mm.push(after.norm() * 1000.0);
        r.position_mm.push(mm(m.position.coords));
        r.after_vec_mm.push(mm(after));
    }
    Ok(r)
}

/// Writes `residuals.json` into `dir` (created if needed); returns its path.
pub fn write_residuals(
    dir: &Path,
    residuals: &Residuals,
) -> Result<std::path::PathBuf, PipelineError> {
    let mut staged = crate::atomic::Staged::new();
    let path = stage_residuals(dir, residuals, &mut staged)?;
    staged.commit()?;
    Ok(path)
}

/// Stages `residuals.json` of `dir` (created if needed) into `staged`; returns its path.
pub fn stage_residuals(
    dir: &Path,
    residuals: &Residuals,
    staged: &mut crate::atomic::Staged,
) -> Result<std::path::PathBuf, PipelineError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let path = dir.join(RESIDUALS_FILE);
    let text = serde_json::to_string(residuals).map_err(|e| PipelineError::Json {
        path: path.clone(),
        message: e.to_string(),
    })?;
    staged.add(&path, text.as_bytes())?;
    Ok(path)
}

/// Reads `residuals.json` from `dir`, if there is one.
pub fn read_residuals(dir: &Path) -> Result<Option<Residuals>, PipelineError> {
    let path = dir.join(RESIDUALS_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| PipelineError::Json {
            path: path.clone(),
            message: e.to_string(),
        })
}
