//! The `calibrate` stage: calibrate a model on a training set, evaluate, and write
//! `<out>/model.toml` and `<out>/report.json`.

use std::path::{Path, PathBuf};

use armcal_calib::{
    BeforeAfter, CalibOptions, Calibration, ErrorStats, Method, SelectOptions, calibrate,
    calibrate_selecting,
};
use armcal_kinematics::{Dataset, Model, ParamKind, model_to_toml, read_dataset};
use serde::{Deserialize, Serialize};

use crate::atomic::Staged;
use crate::error::{PipelineError, io_err};

/// A parameter in display units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamRow {
    /// Name (`row2.a`).
    pub name: String,
    /// Display unit: `mm`, `deg` or `ratio`.
    pub unit: String,
    /// Nominal value.
    pub nominal: f64,
    /// Calibrated value.
    pub calibrated: f64,
    /// Calibrated − nominal.
    pub correction: f64,
    /// ± one standard deviation, if estimated with an uncertainty.
    pub std: Option<f64>,
    /// Whether it was estimated (otherwise kept).
    pub estimated: bool,
}

/// The JSON report of one calibration (`report.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationReport {
    /// Tool version.
    pub armcal_version: String,
    /// Name of the nominal model.
    pub model: String,
    /// Training set statistics (mm).
    pub train: BeforeAfter,
    /// Test set statistics (mm), if a test set was given.
    pub test: Option<BeforeAfter>,
    /// Error of the true model on the test set (simulations only): the noise floor.
    pub noise_floor: Option<ErrorStats>,
    /// Error of the calibrated model against the noise-free truth (simulations only).
    pub vs_truth: Option<ErrorStats>,
    /// Every parameter, in display units.
    pub parameters: Vec<ParamRow>,
    /// Everything the calibration found (identifiability, solver, correlations, uncertainty, curve), SI units.
    pub calibration: Calibration,
}

fn display(kind: ParamKind) -> (&'static str, f64) {
    match kind {
        ParamKind::Length => ("mm", 1000.0),
        ParamKind::Angle => ("deg", 180.0 / std::f64::consts::PI),
        ParamKind::Scale => ("ratio", 1.0),
    }
}

impl CalibrationReport {
    /// Adds a simulation's truth: the noise floor and the error against the noise-free truth.
    pub fn set_truth(&mut self, t: crate::evaluate::TruthEvaluation) {
        self.noise_floor = Some(t.noise_floor);
        self.vs_truth = Some(t.vs_truth);
    }
}

/// Builds the report of a calibration.
pub fn report_of(nominal: &Model, cal: &Calibration) -> CalibrationReport {
    let parameters = cal
        .params
        .iter()
        .map(|p| {
            let (unit, s) = display(p.kind);
            ParamRow {
                name: p.name.clone(),
                unit: unit.into(),
                nominal: p.nominal * s,
                calibrated: p.calibrated * s,
                correction: (p.calibrated - p.nominal) * s,
                std: p.std.map(|v| v * s),
                estimated: p.estimated,
            }
        })
        .collect();
    CalibrationReport {
        armcal_version: env!("CARGO_PKG_VERSION").into(),
        model: nominal.name.clone(),
        train: cal.train,
        test: cal.test,
        noise_floor: None,
        vs_truth: None,
        parameters,
        calibration: cal.clone(),
    }
}

/// Calibrates and builds the report (nothing written).
pub fn run(
    nominal: &Model,
    train: &Dataset,
    test: Option<&Dataset>,
    opts: &CalibOptions,
) -> Result<CalibrationReport, PipelineError> {
    let cal = calibrate(nominal, train, test, opts)?;
    Ok(report_of(nominal, &cal))
}

/// Calibrates with the terms beyond geometry chosen from the training data (`select`; `None`: exactly
/// the terms `opts` frees) and builds the report (nothing written).
pub fn run_selecting(
    nominal: &Model,
    train: &Dataset,
    test: Option<&Dataset>,
    opts: &CalibOptions,
    select: Option<&SelectOptions>,
) -> Result<CalibrationReport, PipelineError> {
    let cal = match select {
        Some(sel) => calibrate_selecting(nominal, train, test, opts, sel)?,
        None => calibrate(nominal, train, test, opts)?,
    };
    Ok(report_of(nominal, &cal))
}

/// Writes `model.toml` and `report.json` into `out`, both or neither (see [`crate::atomic`]).
pub fn write(report: &CalibrationReport, out: &Path) -> Result<(), PipelineError> {
    let mut staged = Staged::new();
    stage(report, out, &mut staged)?;
    staged.commit()
}

/// Stages `model.toml` and `report.json` of `out` into `staged`.
fn stage(report: &CalibrationReport, out: &Path, staged: &mut Staged) -> Result<(), PipelineError> {
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    staged.add(
        &out.join("model.toml"),
        model_to_toml(&report.calibration.model).as_bytes(),
    )?;
    let path = out.join("report.json");
    let text = serde_json::to_string_pretty(report).map_err(|e| PipelineError::Json {
        path: path.clone(),
        message: e.to_string(),
    })?;
    staged.add(&path, text.as_bytes())
}

/// The method's name as on the command line.
pub fn method_name(m: Method) -> &'static str {
    match m {
        Method::Lm => "lm",
        Method::Paper => "paper",
    }
}

/// The whole `calibrate` command.
#[derive(Debug, Clone)]
pub struct CalibrateJob {
    /// The nominal model.
    pub nominal: Model,
    /// Training dataset file.
    pub train: PathBuf,
    /// Test dataset file, if any.
    pub test: Option<PathBuf>,
    /// A simulation's true model: adds the noise floor and the error against the truth (with a test set).
    pub truth: Option<Model>,
    /// The calibration's options.
    pub opts: CalibOptions,
    /// How the terms beyond geometry are chosen from the data (`None`: exactly those `opts` frees).
    pub select: Option<SelectOptions>,
    /// Output folder.
    pub out: PathBuf,
}

/// What [`calibrate_files`] made.
#[derive(Debug, Clone)]
pub struct CalibrateResult {
    /// The report (also written as `report.json`).
    pub report: CalibrationReport,
    /// Wall-clock time of the calibration itself, seconds.
    pub seconds: f64,
}

/// Reads the datasets, calibrates, evaluates (against the truth too, when given) and writes
/// `model.toml`, `report.json` and, with a test set, `residuals.json` into the job's folder.
pub fn calibrate_files(job: &CalibrateJob) -> Result<CalibrateResult, PipelineError> {
    let n = job.nominal.n_joints();
    let train = read_dataset(&job.train, Some(n))?;
    let test = match &job.test {
        Some(p) => Some(read_dataset(p, Some(n))?),
        None => None,
    };
    let t0 = std::time::Instant::now();
    let mut report = run_selecting(
        &job.nominal,
        &train,
        test.as_ref(),
        &job.opts,
        job.select.as_ref(),
    )?;
    let seconds = t0.elapsed().as_secs_f64();
    if let (Some(truth), Some(t)) = (&job.truth, &test) {
        report.set_truth(crate::evaluate::against_truth(
            truth,
            &report.calibration.model,
            t,
        )?);
    }
    // model.toml, report.json and residuals.json: all new or all old.
    let mut staged = Staged::new();
    stage(&report, &job.out, &mut staged)?;
    if let Some(t) = &test {
        let r = crate::report::residuals_of(&job.nominal, &report.calibration.model, t, "test")?;
        crate::report::stage_residuals(&job.out, &r, &mut staged)?;
    }
    staged.commit()?;
    Ok(CalibrateResult { report, seconds })
}
