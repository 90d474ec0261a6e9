//! The `report` stage: one self-contained HTML page (`report.html`, no network: inline CSS, inline SVG
//! plots) from a folder holding one or several `report.json` (the folder itself and/or its direct
//! subfolders, e.g. the demo's `arm1-paper/`, `arm1-lm/`), with optional `residuals.json` beside each and
//! an optional `grasp.json` (the seed's Table 2) in the folder.
//!
//! Written next to `report.html`: `report-data.json` (everything the page was made from) and
//! `plots/*.svg`, `plots/*.png`.
//!
//! `report.json` has no per-measurement errors; a stage that still has the datasets writes them with
//! `write_residuals(out, &residuals_of(&nominal, &report.calibration.model, &test, "test")?)`.

mod advice;
mod charts;
mod html;
pub mod plots;
mod residuals;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use advice::{Advice, Level, advise, plain_name};
pub use residuals::{
    JointInfo, RESIDUALS_FILE, Residuals, read_residuals, residuals_of, stage_residuals,
    write_residuals,
};

use crate::calibrate::CalibrationReport;
use crate::error::{PipelineError, io_err};

/// The HTML page's file name.
pub const REPORT_HTML: &str = "report.html";
/// The calibration report's file name.
pub const REPORT_JSON: &str = "report.json";
/// The optional grasp results (seed's Table 2).
pub use crate::grasp::{GRASP_JSON, GraspTable};
/// Everything the page was made from.
pub const REPORT_DATA_JSON: &str = "report-data.json";
/// Folder of the plot files.
pub const PLOTS_DIR: &str = "plots";

/// One calibration found in the folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// Label: the subfolder's name, or the folder's own name.
    pub label: String,
    /// Folder of its `report.json`, relative to the report folder (`.` for the folder itself).
    pub folder: PathBuf,
    /// The calibration report.
    pub report: CalibrationReport,
    /// Its per-measurement residuals, if `residuals.json` was there.
    pub residuals: Option<Residuals>,
}

/// Everything a report page is made from (written as `report-data.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportData {
    /// The calibrations, in folder order.
    pub runs: Vec<Run>,
    /// Grasp results, if `grasp.json` was there.
    pub grasp: Option<GraspTable>,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, PipelineError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    serde_json::from_str(&text).map_err(|e| PipelineError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), PipelineError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| PipelineError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    crate::atomic::write_atomic(path, text.as_bytes())
}

fn load_run(dir: &Path, rel: &Path, label: String) -> Result<Run, PipelineError> {
    let folder = dir.join(rel);
    let report = read_json(&folder.join(REPORT_JSON))?;
    let residuals = read_residuals(&folder)?;
    Ok(Run {
        label,
        folder: rel.to_path_buf(),
        report,
        residuals,
    })
}

/// Reads every `report.json` in `dir` and its direct subfolders, and `grasp.json` if present.
pub fn load(dir: &Path) -> Result<ReportData, PipelineError> {
    let mut runs = Vec::new();
    if dir.join(REPORT_JSON).is_file() {
        let label = dir
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "calibration".into());
        runs.push(load_run(dir, Path::new("."), label)?);
    }
    let mut subs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(REPORT_JSON).is_file())
        .collect();
    subs.sort();
    for sub in subs {
        let name = sub
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        runs.push(load_run(dir, Path::new(&name), name.clone())?);
    }
    if runs.is_empty() {
        return Err(PipelineError::Report {
            path: dir.to_path_buf(),
            message: format!("no {REPORT_JSON} in it or in its subfolders"),
        });
    }
    let grasp_path = dir.join(GRASP_JSON);
    let grasp = if grasp_path.is_file() {
        Some(read_json(&grasp_path)?)
    } else {
        None
    };
    Ok(ReportData { runs, grasp })
}

/// Makes every plot of the page: Figure 4 over all runs with a curve, then per run Figure 5, 5b,
/// histograms, joints (when residuals exist) and the parameter corrections.
pub fn figures(data: &ReportData) -> Result<Vec<(Option<usize>, plots::Figure)>, PipelineError> {
    use plots::{CurveSeries, Plot};
    let mut out = Vec::new();
    let series: Vec<CurveSeries> = data
        .runs
        .iter()
        .filter(|r| !r.report.calibration.curve.is_empty())
        .map(|r| CurveSeries {
            label: r.label.clone(),
            curve: &r.report.calibration.curve,
        })
        .collect();
    if !series.is_empty() {
        out.push((None, Plot::Curves(&series).render("figure4")?));
    }
    for (i, run) in data.runs.iter().enumerate() {
        let stem = html::slug(&run.label);
        if let Some(r) = run.residuals.as_ref().filter(|r| !r.is_empty()) {
            out.push((Some(i), Plot::Sorted(r).render(&format!("{stem}-figure5"))?));
            out.push((
                Some(i),
                Plot::Workspace(r).render(&format!("{stem}-workspace"))?,
            ));
            out.push((
                Some(i),
                Plot::Histogram(r).render(&format!("{stem}-histogram"))?,
            ));
            out.push((Some(i), Plot::Joints(r).render(&format!("{stem}-joints"))?));
        }
        for unit in ["mm", "deg", "ratio"] {
            let rows: Vec<&crate::calibrate::ParamRow> = run
                .report
                .parameters
                .iter()
                .filter(|p| p.estimated && p.unit == unit)
                .collect();
            if !rows.is_empty() {
                let plot = Plot::Params { unit, rows: &rows };
                out.push((Some(i), plot.render(&format!("{stem}-params-{unit}"))?));
            }
        }
    }
    Ok(out)
}

/// Builds `report.html` in `dir` from the `report.json` files found there (see the module docs);
/// also writes `report-data.json` and `plots/`. Returns the page's path.
pub fn write_report(dir: &Path) -> Result<PathBuf, PipelineError> {
    let data = load(dir)?;
    let figs = figures(&data)?;
    let plots_dir = dir.join(PLOTS_DIR);
    std::fs::create_dir_all(&plots_dir).map_err(io_err(&plots_dir))?;
    for (_, f) in &figs {
        let svg = plots_dir.join(format!("{}.svg", f.name));
        crate::atomic::write_atomic(&svg, f.svg.as_bytes())?;
        let png = plots_dir.join(format!("{}.png", f.name));
        crate::atomic::write_atomic(&png, &f.png)?;
    }
    write_json(&dir.join(REPORT_DATA_JSON), &data)?;
    let page = html::page(&data, &figs);
    let path = dir.join(REPORT_HTML);
    crate::atomic::write_atomic(&path, page.as_bytes())?;
    Ok(path)
}
