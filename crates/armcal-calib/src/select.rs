//! The model chosen from the data: which terms beyond geometry (servo scale, gravity compliance, servo
//! non-linearity, backlash) the training measurements support, decided by k-fold cross-validation on the training
//! set alone (never the test set).
//!
//! Forward selection: starting from the geometric model (plus any term forced on), each round calibrates
//! every remaining candidate on k − 1 folds and measures the held-out error on the k-th; the candidate that
//! lowers the held-out error most is freed if it lowers it by at least [`SelectOptions::min_gain`]
//! (relative); the search stops when no candidate does. The final model is calibrated on the whole training
//! set. Gravity compliance is fitted with the model's own point masses, or the nominal lumped masses
//! ([`LumpedMasses`]) where it has none: only the compliances are free (a common scale of masses and
//! compliances is not identifiable).
//!
//! The held-out error of a fold is the mean distance over its best [`TRIM_KEEP`] of measurements, so a few
//! outliers in a fold do not decide. A term must also lower the held-out distances clearly: their mean
//! paired fall, measurement by measurement, must exceed [`MIN_STANDARD_ERRORS`] standard errors, so that
//! with few measurements a term is not freed for a fall that is within their scatter.

use armcal_kinematics::{Dataset, Kinematics, LumpedMasses, Model, Scratch};
use serde::{Deserialize, Serialize};

use crate::calibrate::{
    CalibOptions, Calibration, Method, WorldFrame, calibrate, fit_lm, fit_start,
};
use crate::error::CalibError;
use crate::findings::findings_in_words;
use crate::fit::{Schedule, StructuralCache};
use crate::lm::FinalNormal;

/// Share of each fold's held-out distances (the smallest) that the held-out error averages.
pub const TRIM_KEEP: f64 = 0.95;
/// Largest believable joint compliance, rad per N·m (57°/N·m; a hobby servo gives about 1°/N·m).
pub const MAX_COMPLIANCE_RAD_PER_NM: f64 = 1.0;
/// A freed term's mean paired fall of the held-out distances must exceed this many of its standard
/// errors (about 98 % one-sided for a normal scatter).
pub const MIN_STANDARD_ERRORS: f64 = 2.0;
/// Fewest training measurements for which terms are chosen by cross-validation.
pub const MIN_MEASUREMENTS_TO_SELECT: usize = 40;
/// Relative cost reduction at which a fold's solves stop (the default stops at 1e-9): the last step
/// before it moves the held-out errors by under 1e-4 mm, and saves about one Jacobian pass per solve.
pub const FOLD_COST_TOLERANCE: f64 = 1e-6;
/// Robust rounds of a fold's solve (the final calibration makes [`crate::calibrate::ROBUST_ROUNDS`]):
/// after the first, the robust scale hardly changes and each later round is one more Jacobian pass.
/// Measured on simulated Manus arms (geometric and physics; 2 seeds with 500 measurements, 6 with
/// fewer): the held-out errors move by at most 2e-5 mm with 500 measurements, 1e-4 mm with 200,
/// 7e-4 mm with 100 and 5e-3 mm with 45, and no decision changes.
pub const FOLD_ROBUST_ROUNDS: usize = 1;
/// Relative cost reduction at which a fold's plain (not robust) solve stops: it only starts the
/// robust round and sets its robust scale, and its last step before 1e-3 moves the held-out errors
/// by at most 3e-5 mm (same arms, 45 to 500 measurements).
pub const FOLD_PLAIN_COST_TOLERANCE: f64 = 1e-3;

/// How far a fold's solves go.
const FOLD_SCHEDULE: Schedule = Schedule {
    plain_ftol: FOLD_PLAIN_COST_TOLERANCE,
    robust_rounds: FOLD_ROBUST_ROUNDS,
    // A fold needs its solution only.
    final_normal: FinalNormal::CostOnly,
};

/// A term beyond the geometric model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Term {
    /// Joint gains (servo scale errors).
    Gains,
    /// Joint compliance under gravity.
    Compliance,
    /// Servo non-linearity (`nl_sin`, `nl_cos` per joint).
    Nonlinear,
    /// Backlash: a joint offset by the direction the joint approached its pose from (needs the
    /// approach directions in the data).
    Backlash,
}

impl Term {
    /// Every term, in the order they are tried.
    pub const ALL: [Term; 4] = [
        Term::Gains,
        Term::Compliance,
        Term::Nonlinear,
        Term::Backlash,
    ];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Term::Gains => "gains",
            Term::Compliance => "compliance",
            Term::Nonlinear => "nonlinear",
            Term::Backlash => "backlash",
        }
    }

    /// What it is, in a user's words.
    pub fn describe(self) -> &'static str {
        match self {
            Term::Gains => "servo scale (joint gains)",
            Term::Compliance => "gravity compliance of the joints",
            Term::Nonlinear => "servo non-linearity",
            Term::Backlash => "backlash (by approach direction)",
        }
    }

    /// The term named `s` on the command line.
    pub fn parse(s: &str) -> Option<Term> {
        Term::ALL.into_iter().find(|t| t.name() == s)
    }
}

/// How the terms are chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectOptions {
    /// Terms freed whatever the data says.
    pub forced_on: Vec<Term>,
    /// Terms never freed.
    pub forced_off: Vec<Term>,
    /// Number of folds.
    pub folds: usize,
    /// Smallest relative fall of the held-out error for which a term is freed.
    pub min_gain: f64,
    /// The masses gravity compliance is fitted with when the model has none.
    pub masses: LumpedMasses,
}

impl Default for SelectOptions {
    fn default() -> Self {
        SelectOptions {
            forced_on: Vec::new(),
            forced_off: Vec::new(),
            folds: 4,
            min_gain: 0.01,
            masses: LumpedMasses::default(),
        }
    }
}

/// What was decided about one term.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TermDecision {
    /// The term.
    pub term: Term,
    /// Whether it is free in the final model.
    pub freed: bool,
    /// Forced on or off by the options (not decided by the data).
    pub forced: bool,
    /// Held-out error before and with it, mm (when it was tried).
    pub held_out_mm: Option<(f64, f64)>,
    /// The decision in plain words.
    pub summary: String,
}

/// The model chosen from the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// Number of folds (0 when there were too few measurements to choose).
    pub folds: usize,
    /// Held-out error of the geometric model (with the forced terms), mm.
    pub geometric_held_out_mm: Option<f64>,
    /// Held-out error of the chosen model, mm.
    pub chosen_held_out_mm: Option<f64>,
    /// One decision per term.
    pub decisions: Vec<TermDecision>,
    /// Notes in plain words (why nothing was chosen, what the freed terms came to).
    pub notes: Vec<String>,
}

impl Selection {
    /// The freed terms.
    pub fn freed(&self) -> Vec<Term> {
        self.decisions
            .iter()
            .filter(|d| d.freed)
            .map(|d| d.term)
            .collect()
    }
}

/// A joint gets a compliance only if its largest gravity torque over the training poses is at least this
/// share of the most loaded joint's: a joint that carries almost no torque (a wrist roll, a base yaw)
/// cannot show a compliance, and a free one there only fits noise.
pub const MIN_TORQUE_SHARE: f64 = 0.2;

/// `nominal` with its (or the nominal lumped) masses and a free-able compliance on every joint that
/// carries a gravity torque in the training poses (see [`MIN_TORQUE_SHARE`]).
fn with_compliance(
    nominal: &Model,
    train: &Dataset,
    masses: &LumpedMasses,
) -> Result<Model, CalibError> {
    let mut model = nominal.with_lumped_masses(masses);
    let peak = model.gravity_torque_peaks(train.measurements.iter().map(|m| m.q.as_slice()))?;
    let rows = model.add_joint_compliance();
    let most = peak.iter().copied().fold(0.0, f64::max);
    for &r in &rows {
        if !(most > 0.0 && peak[r] >= MIN_TORQUE_SHARE * most) {
            model.rows[r].terms.compliance = None;
        }
    }
    Ok(model)
}

/// The nominal model and options that calibrate with `terms` free.
fn prepared(
    nominal: &Model,
    compliant: &Model,
    opts: &CalibOptions,
    terms: &[Term],
) -> (Model, CalibOptions) {
    let mut model = nominal.clone();
    let mut o = opts.clone();
    o.free_gains = opts.free_gains || terms.contains(&Term::Gains);
    if terms.contains(&Term::Compliance) {
        model = compliant.clone();
        o.free_compliance = true;
    }
    if terms.contains(&Term::Nonlinear) {
        model.add_servo_nonlinearity();
        o.free_nonlinear = true;
    }
    if terms.contains(&Term::Backlash) {
        model.add_backlash();
        o.free_backlash = true;
    }
    (model, o)
}

/// Backlash is tried only if some joint approached its poses from each side in at least this share of
/// the training measurements: one side alone makes it a constant joint offset.
pub const MIN_APPROACH_SHARE: f64 = 0.1;

/// Why the training data cannot show term `t`, if it cannot.
fn cannot_show(t: Term, train: &Dataset) -> Option<String> {
    if t != Term::Backlash {
        return None;
    }
    if !train.has_dirs() {
        return Some(
            "the measurements do not record the direction each joint approached its pose from \
             (columns dir1..dirN; capture records them)"
                .into(),
        );
    }
    let n = train.n_joints().unwrap_or(0);
    let share = |j: usize, side: f64| {
        train
            .measurements
            .iter()
            .filter(|m| m.dirs.as_ref().is_some_and(|d| d[j] * side > 0.5))
            .count() as f64
            / train.len() as f64
    };
    let both = (0..n).any(|j| share(j, 1.0).min(share(j, -1.0)) >= MIN_APPROACH_SHARE);
    (!both).then(|| {
        format!(
            "no joint approached its poses from both sides (each side in at least {:.0} % of the \
             measurements): backlash is then a constant joint offset, which geometry already fits",
            MIN_APPROACH_SHARE * 100.0
        )
    })
}

fn subset(data: &Dataset, keep: impl Fn(usize) -> bool) -> Dataset {
    Dataset {
        measurements: data
            .measurements
            .iter()
            .enumerate()
            .filter(|(i, _)| keep(*i))
            .map(|(_, m)| m.clone())
            .collect(),
    }
}

/// Mean of the smallest [`TRIM_KEEP`] of `distances` (0 when there are none).
fn trimmed_mean(mut distances: Vec<f64>) -> f64 {
    distances.sort_by(f64::total_cmp);
    let n = distances.len();
    let keep = ((n as f64 * TRIM_KEEP).ceil() as usize).clamp(1, n.max(1));
    distances[..keep.min(n)].iter().sum::<f64>() / keep as f64
}

/// The held-out error of one set of terms.
#[derive(Debug, Clone)]
struct HeldOut {
    /// Mean over the folds of each fold's trimmed mean distance, metres.
    mean_m: f64,
    /// Each training measurement's held-out distance (from the fold that left it out), metres.
    dists: Vec<f64>,
}

/// Whether `cand` lowers `base`'s held-out distances by more than [`MIN_STANDARD_ERRORS`] standard
/// errors of their mean paired fall (over the measurements `base` does not trim as outliers).
fn clearly_better(base: &HeldOut, cand: &HeldOut) -> bool {
    let n = base.dists.len().min(cand.dists.len());
    if n < 2 {
        return false;
    }
    let mut sorted = base.dists.clone();
    sorted.sort_by(f64::total_cmp);
    let keep = ((n as f64 * TRIM_KEEP).ceil() as usize).clamp(1, n);
    let cut = sorted[keep - 1];
    let d: Vec<f64> = base
        .dists
        .iter()
        .zip(&cand.dists)
        .filter(|(b, _)| **b <= cut)
        .map(|(b, c)| b - c)
        .collect();
    let m = d.len() as f64;
    if m < 2.0 {
        return false;
    }
    let mean = d.iter().sum::<f64>() / m;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1.0);
    mean > MIN_STANDARD_ERRORS * (var / m).sqrt()
}

/// Held-out error of calibrating with `terms` free, over `sel.folds` interleaved folds; `None` when a
/// fold cannot be calibrated with these terms.
fn held_out(
    nominal: &Model,
    compliant: &Model,
    train: &Dataset,
    opts: &CalibOptions,
    terms: &[Term],
    sel: &SelectOptions,
) -> Result<Option<HeldOut>, CalibError> {
    let (model, mut o) = prepared(nominal, compliant, opts, terms);
    o.lm.ftol = o.lm.ftol.max(FOLD_COST_TOLERANCE);
    let k = sel.folds;
    let mut sum = 0.0;
    let mut dists = vec![0.0; train.len()];
    // The folds calibrate the same model: its structural identifiability is analysed once, and with
    // a known world frame they start from the same state, where each measurement is evaluated once.
    let mut structural = StructuralCache::default();
    let start = match o.world {
        WorldFrame::Known => fit_start(&model, train, &o),
        WorldFrame::Unknown { .. } => None,
    };
    for f in 0..k {
        let fit = subset(train, |i| i % k != f);
        let rows = start.as_ref().map(|r| r.subset(|i| i % k != f));
        let fitted = match fit_lm(&model, &fit, &o, &mut structural, FOLD_SCHEDULE, rows) {
            Ok(m) => m,
            // A fold these terms cannot fit: too few measurements, or a solution that runs off to
            // values no arm has (which the model refuses).
            Err(
                CalibError::Degenerate { .. }
                | CalibError::TooFewMeasurements { .. }
                | CalibError::Kinematics(armcal_kinematics::KinError::InvalidModel { .. }),
            ) => {
                return Ok(None);
            }
            Err(e) => return Err(e),
        };
        // A solution that ran off to values no arm has (the model refuses them): these terms do not
        // fit these measurements.
        let kin = match Kinematics::new(&fitted) {
            Ok(k) => k,
            Err(armcal_kinematics::KinError::InvalidModel { .. }) => return Ok(None),
            Err(e) => return Err(e.into()),
        };
        let mut fold_dists = Vec::with_capacity(train.len() / k + 1);
        let mut scratch = Scratch::default();
        for (i, m) in train
            .measurements
            .iter()
            .enumerate()
            .filter(|(i, _)| i % k == f)
        {
            let d =
                (kin.tool_position_with(&m.q, m.dirs(), m.tool, &mut scratch)? - m.position).norm();
            dists[i] = d;
            fold_dists.push(d);
        }
        sum += trimmed_mean(fold_dists);
    }
    Ok(Some(HeldOut {
        mean_m: sum / k as f64,
        dists,
    }))
}

/// Calibrates `nominal` on `train` with the terms the training data supports (see the module docs);
/// evaluates on `test` if given. The calibration's `selection` says what was decided and why.
pub fn calibrate_selecting(
    nominal: &Model,
    train: &Dataset,
    test: Option<&Dataset>,
    opts: &CalibOptions,
    sel: &SelectOptions,
) -> Result<Calibration, CalibError> {
    if sel.folds < 2 {
        return Err(CalibError::InvalidOption {
            reason: format!("model selection needs at least 2 folds, not {}", sel.folds),
        });
    }
    // Before any fold: a fold's errors would count the measurements of its own subset.
    crate::calibrate::check_data(nominal, train, "train")?;
    if let Some(t) = test {
        crate::calibrate::check_data(nominal, t, "test")?;
    }
    let mut chosen: Vec<Term> = sel.forced_on.clone();
    if opts.free_gains && !chosen.contains(&Term::Gains) {
        chosen.push(Term::Gains);
    }
    let mut decisions: Vec<TermDecision> = Vec::new();
    let mut notes = Vec::new();
    chosen.retain(|&t| cannot_show(t, train).is_none());
    let candidates: Vec<Term> = Term::ALL
        .into_iter()
        .filter(|&t| {
            !chosen.contains(&t) && !sel.forced_off.contains(&t) && cannot_show(t, train).is_none()
        })
        .collect();
    let too_few = train.len() < MIN_MEASUREMENTS_TO_SELECT;
    let compliant = with_compliance(nominal, train, &sel.masses)?;
    let mut geometric = None;
    let mut current = None;
    if opts.method == Method::Paper {
        notes.push("the seed's method fits geometry only: no term beyond it was tried".into());
    } else if too_few && !candidates.is_empty() {
        notes.push(format!(
            "{} training measurements are too few to choose terms beyond geometry by cross-validation \
             (at least {MIN_MEASUREMENTS_TO_SELECT}): geometry only",
            train.len()
        ));
    } else if !candidates.is_empty() {
        current = held_out(nominal, &compliant, train, opts, &chosen, sel)?;
        geometric = current.as_ref().map(|h| h.mean_m);
        let mut left = candidates.clone();
        // (term, held-out before, with it, clearly better)
        let mut tried: Vec<(Term, f64, f64, bool)> = Vec::new();
        while let (false, Some(base_h)) = (left.is_empty(), current.clone()) {
            let base = base_h.mean_m;
            let mut best: Option<(Term, HeldOut, bool)> = None;
            for &t in &left {
                let mut with = chosen.clone();
                with.push(t);
                if let Some(h) = held_out(nominal, &compliant, train, opts, &with, sel)? {
                    let clear = clearly_better(&base_h, &h);
                    tried.retain(|x| x.0 != t);
                    tried.push((t, base, h.mean_m, clear));
                    if best.as_ref().is_none_or(|b| h.mean_m < b.1.mean_m) {
                        best = Some((t, h, clear));
                    }
                }
            }
            match best {
                Some((t, h, true)) if h.mean_m < base * (1.0 - sel.min_gain) => {
                    let e = h.mean_m;
                    chosen.push(t);
                    left.retain(|&x| x != t);
                    decisions.push(TermDecision {
                        term: t,
                        freed: true,
                        forced: false,
                        held_out_mm: Some((base * 1e3, e * 1e3)),
                        summary: format!(
                            "{}: freed (held-out error {:.2} → {:.2} mm)",
                            t.describe(),
                            base * 1e3,
                            e * 1e3
                        ),
                    });
                    current = Some(h);
                }
                _ => break,
            }
        }
        for t in left {
            let found = tried.iter().find(|x| x.0 == t);
            let held = found.map(|x| (x.1 * 1e3, x.2 * 1e3));
            let summary = match found {
                Some(&(_, a, b, clear)) if b < a * (1.0 - sel.min_gain) && !clear => format!(
                    "{}: not freed (held-out error {:.2} → {:.2} mm, a fall within the scatter of these measurements)",
                    t.describe(),
                    a * 1e3,
                    b * 1e3
                ),
                Some(&(_, a, b, _)) => format!(
                    "{}: not freed (held-out error {:.2} → {:.2} mm, less than {:.0} % better)",
                    t.describe(),
                    a * 1e3,
                    b * 1e3,
                    sel.min_gain * 100.0
                ),
                None => format!(
                    "{}: not freed (these measurements cannot fit it)",
                    t.describe()
                ),
            };
            decisions.push(TermDecision {
                term: t,
                freed: false,
                forced: false,
                held_out_mm: held,
                summary,
            });
        }
    }
    for t in Term::ALL {
        if decisions.iter().any(|d| d.term == t) {
            continue;
        }
        if let Some(why) = cannot_show(t, train) {
            decisions.push(TermDecision {
                term: t,
                freed: false,
                forced: false,
                held_out_mm: None,
                summary: format!("{}: not tried ({why})", t.describe()),
            });
            continue;
        }
        let on = chosen.contains(&t);
        let how = if sel.forced_off.contains(&t) || sel.forced_on.contains(&t) || opts.free_gains {
            "as asked"
        } else {
            "not tried"
        };
        // A term kept off as asked: what the data would say of it, when there is data to say it.
        let mut held = None;
        if !on && opts.method == Method::Lm && !too_few {
            if current.is_none() {
                current = held_out(nominal, &compliant, train, opts, &chosen, sel)?;
                geometric = geometric.or(current.as_ref().map(|h| h.mean_m));
            }
            let mut with = chosen.clone();
            with.push(t);
            if let (Some(base), Some(e)) = (
                current.as_ref(),
                held_out(nominal, &compliant, train, opts, &with, sel)?,
            ) {
                held = Some((base.mean_m * 1e3, e.mean_m * 1e3));
            }
        }
        let summary = match held {
            Some((a, b)) => format!(
                "{}: not freed ({how}; freeing it would take the held-out error {a:.2} → {b:.2} mm)",
                t.describe()
            ),
            None => format!(
                "{}: {} ({how})",
                t.describe(),
                if on { "freed" } else { "not freed" }
            ),
        };
        decisions.push(TermDecision {
            term: t,
            freed: on,
            forced: true,
            held_out_mm: held,
            summary,
        });
    }
    decisions.sort_by_key(|d| d.term);
    let (model, o) = prepared(nominal, &compliant, opts, &chosen);
    let mut cal = calibrate(&model, train, test, &o)?;
    let wild = cal
        .model
        .rows
        .iter()
        .filter_map(|r| r.terms.compliance)
        .find(|c| c.joint.abs() > MAX_COMPLIANCE_RAD_PER_NM);
    if let (Some(c), true) = (wild, chosen.contains(&Term::Compliance)) {
        chosen.retain(|&t| t != Term::Compliance);
        for d in decisions.iter_mut().filter(|d| d.term == Term::Compliance) {
            d.freed = false;
            d.summary = format!(
                "{}: not freed (a fitted compliance of {:.0}°/N·m is no servo's: it fits something else)",
                Term::Compliance.describe(),
                c.joint.to_degrees()
            );
        }
        let (model, o) = prepared(nominal, &compliant, opts, &chosen);
        cal = calibrate(&model, train, test, &o)?;
        // The held-out error of what is now chosen, not of the set with the compliance.
        if geometric.is_some() {
            current = held_out(nominal, &compliant, train, opts, &chosen, sel)?;
        }
    }
    notes.extend(findings_in_words(&cal, train, &chosen)?);
    if chosen.contains(&Term::Compliance) && !nominal.has_masses() {
        notes.push(format!(
            "the compliances are per N·m of gravity torque from a nominal lumped mass model ({:.0} g per \
             servo, {:.0} g at the tool): they scale inversely with the arm's real masses",
            sel.masses.servo_kg * 1e3,
            sel.masses.payload_kg * 1e3
        ));
    }
    cal.selection = Some(Selection {
        folds: if geometric.is_some() { sel.folds } else { 0 },
        geometric_held_out_mm: geometric.map(|e| e * 1e3),
        chosen_held_out_mm: current.map(|e| e.mean_m * 1e3),
        decisions,
        notes,
    });
    Ok(cal)
}
