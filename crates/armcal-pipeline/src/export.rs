//! Exports that hold only part of a calibration, refitted in the format's own terms.
//!
//! LeRobot's calibration file holds one number per joint that moves the joint's zero (the homing
//! offset). A calibration does not keep its joint-zero corrections in the joint zeros: inside each
//! identifiability group it frees one representative (`row1.yaw`, `row2.beta`, …), so the θ
//! corrections of the calibrated model say little. [`lerobot_export`] therefore refits: from the
//! nominal model, only the joint zeros of the arm's joints (not the gripper, which is no joint of the
//! model) are fitted to the calibrated model's tool positions at the given joint states
//! ([`armcal_calib::fit_subset`]), and those zeros become homing offsets
//! ([`armcal_drivers::export::lerobot::lerobot_calibration`], whole ticks). The report says how much
//! of the accuracy survives — on a test set if one is given: the nominal model, the nominal model read
//! through the exported file, the full calibrated model — and what the rest would need: the joint zeros
//! refitted together with each other kind of parameter in turn.

use armcal_calib::{ErrorStats, LmOptions, ParamGroup, evaluate, fit_subset};
use armcal_drivers::export::lerobot::{
    LEROBOT_RAD_PER_TICK, LerobotCalibration, LerobotExport, apply_lerobot_calibration,
    lerobot_calibration,
};
use armcal_kinematics::{Dataset, JointSampler, Kinematics, Measurement, Model, ParamId};
use rand::SeedableRng;

use crate::error::PipelineError;

/// Joint states sampled within the limits when no data gives them.
pub const DEFAULT_FIT_STATES: usize = 500;
/// Seed of those states.
const FIT_SEED: u64 = 0x1e_40b0;
/// Parameters differing by less than this (m or rad) count as unchanged.
const UNCHANGED: f64 = 1e-12;

/// Errors of the three models on one set of measurements.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Survival {
    /// The nominal model.
    pub nominal: ErrorStats,
    /// The nominal model read through the exported file (whole-tick homing offsets).
    pub exported: ErrorStats,
    /// The full calibrated model.
    pub full: ErrorStats,
}

impl Survival {
    /// The share of the full model's improvement (mean error) the exported file keeps (1 = all).
    pub fn kept_fraction(&self) -> f64 {
        let full_gain = self.nominal.mean_mm - self.full.mean_mm;
        if full_gain.abs() < 1e-12 {
            return 1.0;
        }
        (self.nominal.mean_mm - self.exported.mean_mm) / full_gain
    }
}

/// What adding one more kind of parameter to the joint zeros would reach.
#[derive(Debug, Clone, PartialEq)]
pub struct WouldNeed {
    /// The kind of parameter.
    pub group: ParamGroup,
    /// Joint zeros and this group refitted: distance to the calibrated model at the fit states.
    pub on_fit_states: ErrorStats,
    /// The same model on the test set, if one was given.
    pub on_test: Option<ErrorStats>,
}

/// The result of [`lerobot_export`].
#[derive(Debug, Clone)]
pub struct LerobotReport {
    /// The new calibration file, with per-joint sub-tick residuals and limit shifts.
    pub export: LerobotExport,
    /// The joint zero corrections the refit found (rad), `(joint name, Δθ)`.
    pub zero_corrections_rad: Vec<(String, f64)>,
    /// Distance to the calibrated model's tool positions at the fit states (`full` is zero there).
    pub on_fit_states: Survival,
    /// Errors on the test set, if one was given.
    pub on_test: Option<Survival>,
    /// Parameters the calibration changed that no homing offset can hold.
    pub not_held: Vec<String>,
    /// Joint zeros refitted with each other kind of parameter the calibration changed, best first.
    pub would_need: Vec<WouldNeed>,
}

/// `n` joint states spread within the model's limits (seeded): the fit states when no data is given.
pub fn sample_fit_states(model: &Model, n: usize) -> Vec<Vec<f64>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(FIT_SEED);
    let sampler = JointSampler::new(model);
    (0..n).map(|_| sampler.sample(&mut rng)).collect()
}

/// The calibrated model's tool positions at `states`.
fn targets(calibrated: &Model, states: &[Vec<f64>]) -> Result<Dataset, PipelineError> {
    let k = Kinematics::new(calibrated)?;
    let mut d = Dataset::default();
    for q in states {
        d.measurements
            .push(Measurement::position(q.clone(), k.tool_position(q)?));
    }
    Ok(d)
}

/// Refits the joint zeros of `nominal` to `calibrated` at `states` (the calibration's own joint
/// states are best: the fit then favours the workspace that was measured), writes them on top of
/// `existing` (the LeRobot calibration the joint values were read with) and measures what survives,
/// on `test` too if given.
pub fn lerobot_export(
    nominal: &Model,
    calibrated: &Model,
    existing: &LerobotCalibration,
    states: &[Vec<f64>],
    test: Option<&Dataset>,
) -> Result<LerobotReport, PipelineError> {
    if states.is_empty() {
        return Err(PipelineError::InvalidInput {
            reason: "LeRobot export: no joint states to refit the joint zeros at".into(),
        });
    }
    let fit_data = targets(calibrated, states)?;
    let lm = LmOptions::default();
    let zeros = ParamGroup::JointZeros.params(nominal);
    let fit = fit_subset(nominal, &fit_data, &zeros, &lm)?;
    let export = lerobot_calibration(nominal, &fit.model, existing)?;
    let through_file = apply_lerobot_calibration(nominal, existing, &export.calibration)?;
    let zero_corrections_rad = zeros
        .iter()
        .filter_map(|&id| {
            let ParamId::Dh { row, .. } = id else {
                return None;
            };
            let name = nominal.row(row)?.joint.as_ref()?.name.clone();
            Some((name, fit.model.get(id)? - nominal.get(id)?))
        })
        .collect();
    let k_nom = Kinematics::new(nominal)?;
    let k_file = Kinematics::new(&through_file)?;
    let k_full = Kinematics::new(calibrated)?;
    let survival = |d: &Dataset| -> Result<Survival, PipelineError> {
        Ok(Survival {
            nominal: evaluate(&k_nom, d)?,
            exported: evaluate(&k_file, d)?,
            full: evaluate(&k_full, d)?,
        })
    };
    let on_fit_states = survival(&fit_data)?;
    let on_test = test.map(survival).transpose()?;
    // Point masses are inputs of the compliance model, not calibrated numbers.
    let not_held: Vec<String> = calibrated
        .params()
        .into_iter()
        .filter(|id| !matches!(id, ParamId::Mass { .. }))
        .filter(|&id| ParamGroup::of(calibrated, id) != ParamGroup::JointZeros)
        .filter(|&id| {
            let (a, b) = (nominal.get(id).unwrap_or(0.0), calibrated.get(id));
            b.is_none_or(|b| (a - b).abs() > UNCHANGED)
        })
        .map(|id| id.name())
        .collect();
    let mut would_need = Vec::new();
    for group in ParamGroup::ALL {
        if group == ParamGroup::JointZeros {
            continue;
        }
        let extra = group.params(nominal);
        let changed = extra.iter().any(|id| not_held.contains(&id.name()));
        if extra.is_empty() || !changed {
            continue;
        }
        let mut free = zeros.clone();
        free.extend(extra);
        let f = fit_subset(nominal, &fit_data, &free, &lm)?;
        let on_test = match test {
            Some(t) => Some(evaluate(&Kinematics::new(&f.model)?, t)?),
            None => None,
        };
        would_need.push(WouldNeed {
            group,
            on_fit_states: f.error,
            on_test,
        });
    }
    would_need.sort_by(|a, b| {
        let key = |w: &WouldNeed| w.on_test.unwrap_or(w.on_fit_states).mean_mm;
        key(a).total_cmp(&key(b))
    });
    Ok(LerobotReport {
        export,
        zero_corrections_rad,
        on_fit_states,
        on_test,
        not_held,
        would_need,
    })
}

/// The terms beyond geometry a model carries, in a user's words (masses are inputs, not named).
pub fn non_geometric_terms(model: &Model) -> Vec<&'static str> {
    let rows = || model.rows.iter().map(|r| &r.terms);
    let mut out = Vec::new();
    if rows().any(|t| t.compliance.is_some()) {
        out.push("gravity compliance");
    }
    if rows().any(|t| t.nonlinear.is_some()) {
        out.push("servo non-linearity");
    }
    if rows().any(|t| t.backlash.is_some()) {
        out.push("backlash");
    }
    out
}

/// A geometric stand-in for a calibrated model with terms beyond geometry (compliance, non-linearity,
/// backlash, point masses), for formats that hold geometry only (Manus's files, URDF): the model without
/// those terms (and with unit gains unless `keep_gains`: URDF has none), every geometric parameter refitted to the calibrated model's tool
/// positions at `states`. `None` when there is nothing to drop. The error is the stand-in's distance to
/// the calibrated model at `states`: what the format loses.
pub fn geometric_stand_in(
    calibrated: &Model,
    states: &[Vec<f64>],
    keep_gains: bool,
) -> Result<Option<(Model, ErrorStats)>, PipelineError> {
    let unit_gains = calibrated
        .rows
        .iter()
        .filter_map(|r| r.joint.as_ref())
        .all(|j| j.gain == 1.0);
    if calibrated.rows.iter().all(|r| r.terms.is_empty()) && (keep_gains || unit_gains) {
        return Ok(None);
    }
    if states.is_empty() {
        return Err(PipelineError::InvalidInput {
            reason: "geometric export: no joint states to refit the geometry at".into(),
        });
    }
    let mut stripped = calibrated.clone();
    for r in &mut stripped.rows {
        r.terms = Default::default();
        if let (false, Some(j)) = (keep_gains, r.joint.as_mut()) {
            j.gain = 1.0;
        }
    }
    let data = targets(calibrated, states)?;
    let free: Vec<ParamId> = stripped
        .params()
        .into_iter()
        .filter(|id| keep_gains || !matches!(id, ParamId::Gain { .. }))
        .collect();
    let fit = fit_subset(&stripped, &data, &free, &LmOptions::default())?;
    Ok(Some((fit.model, fit.error)))
}

/// The report as lines for a terminal.
pub fn lerobot_summary(r: &LerobotReport) -> Vec<String> {
    let mut out = Vec::new();
    let fmt = |s: &Survival, what: &str| {
        format!(
            "{what}: nominal {:.2} mm → through the exported file {:.2} mm (full calibrated model {:.2} mm): the file keeps {:.0} % of the improvement",
            s.nominal.mean_mm,
            s.exported.mean_mm,
            s.full.mean_mm,
            100.0 * s.kept_fraction()
        )
    };
    for (j, d) in &r.zero_corrections_rad {
        let shift = r
            .export
            .shift_ticks
            .iter()
            .find(|(n, _)| n == j)
            .map_or(0, |(_, t)| *t);
        out.push(format!(
            "  {j}: zero {:+.3}° → homing offset {shift:+} ticks (the servo limits move by {:+.2}°)",
            d.to_degrees(),
            (shift as f64 * LEROBOT_RAD_PER_TICK).to_degrees()
        ));
    }
    out.push(fmt(
        &r.on_fit_states,
        "mean distance to the calibrated model at the fit states",
    ));
    if let Some(t) = &r.on_test {
        out.push(fmt(t, "test error"));
    }
    let rest = r.on_test.unwrap_or(r.on_fit_states);
    let left = rest.exported.mean_mm - rest.full.mean_mm;
    if let Some(best) = r.would_need.first() {
        let reach = best.on_test.unwrap_or(best.on_fit_states).mean_mm;
        let others: Vec<String> = r
            .would_need
            .iter()
            .skip(1)
            .map(|w| {
                format!(
                    "{} {:.2} mm",
                    w.group.describe(),
                    w.on_test.unwrap_or(w.on_fit_states).mean_mm
                )
            })
            .collect();
        out.push(format!(
            "the remaining {left:.2} mm (to the full model's {:.2} mm) needs parameters LeRobot's file cannot hold: the joint zeros refitted with {} would reach {reach:.2} mm{}; keep using the calibrated model where that matters",
            rest.full.mean_mm,
            best.group.describe(),
            if others.is_empty() {
                String::new()
            } else {
                format!(", with {}", others.join(", "))
            }
        ));
    }
    out
}
